"""numba, imported so that its first compile or cache load does not import scipy.linalg.

numba's first compile or cache load in a process imports numba.np.arraymath (with the rest of its
CPU target), and that module asks at import time whether a BLAS is there by importing
``scipy.linalg.cython_blas``: scipy.linalg's whole package, 0.5-0.8 s, in every replay,
though no kernel of tiltlog's calls a BLAS function. The answer only sets a flag that np.cov
and np.corrcoef consult when they are compiled. Here arraymath is imported with that check
answered by whether scipy's BLAS module exists (its file, found without importing anything),
the same answer wherever scipy is installed whole; numba's own check is put back at once, so
a kernel that does call a BLAS function still imports scipy.linalg when it is compiled, as
numba always does (benchmarks/replay_filter.py --cold measures the saving).
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path


def import_numba():
    """The numba module, its CPU target's arraymath imported without scipy.linalg (once)."""
    import numba

    if "numba.np.arraymath" not in sys.modules:
        import numba.np.linalg as linalg

        checked = linalg.ensure_blas
        linalg.ensure_blas = _blas_present
        try:
            import numba.np.arraymath  # noqa: F401
        finally:
            linalg.ensure_blas = checked
    return numba


def _blas_present() -> None:
    """Raises ImportError, as numba's ensure_blas does, unless scipy's cython_blas is there."""
    spec = importlib.util.find_spec("scipy")  # the top-level spec: imports nothing
    locations = spec.submodule_search_locations if spec is not None else None
    if not locations or not any(
        next((Path(place) / "linalg").glob("cython_blas*"), None) for place in locations
    ):
        raise ImportError("scipy 0.16+ is required for linear algebra")
