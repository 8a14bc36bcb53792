"""import_numba: numba's CPU target without scipy.linalg, and BLAS still there when asked for."""

import subprocess
import sys

import pytest

from tiltlog.kalman import numba_available

pytestmark = pytest.mark.skipif(not numba_available(), reason="numba is not installed")

CHECK = """
import sys
from tiltlog.numba_start import import_numba
numba = import_numba()
import numba.np.arraymath as arraymath
import numba.np.linalg as linalg
assert "scipy.linalg" not in sys.modules, "scipy.linalg was imported"
assert arraymath._HAVE_BLAS, "arraymath was told there is no BLAS"
assert linalg.ensure_blas.__module__ == "numba.np.linalg", "numba's own check was not put back"
import numpy as np
from tiltlog.kalman import KalmanConfig, kalman_filter
kalman_filter(np.zeros(50), np.zeros(50), 0.01, [KalmanConfig()] * 3, backend="numba")
assert "scipy.linalg" not in sys.modules, "the kernel's load imported scipy.linalg"
dot = numba.njit(lambda a: np.dot(a, a))  # a BLAS call still compiles (and imports scipy)
assert dot(np.ones(3)) == 3.0
print("ok")
"""


def test_numba_loads_without_scipy_linalg_and_keeps_blas():
    done = subprocess.run([sys.executable, "-c", CHECK], capture_output=True, text=True,
                          timeout=600)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "ok"
