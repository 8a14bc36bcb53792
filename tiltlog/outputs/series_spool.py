"""A sweep's series on disk while it runs, for the CSV written row by row after it.

The CSV has one row per sample and one column per configuration, but a sweep produces its
series a block of configurations at a time (tiltlog.replay): holding them all to write the rows
would cost 8 bytes per sample·configuration in memory. Instead each block's rows go to a
temporary file beside the CSV as they come (raw float64, one configuration after another), and
the CSV writer reads them back a chunk of samples at a time (SpooledColumn), so memory follows
the chunk, not the sweep. The file is removed when the spool is closed, whatever happened.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

_ITEM = 8  # float64


class SpooledColumn:
    """One configuration's series in the spool, read on demand: ``column[lo:hi]`` is a fresh
    float64 array (tiltlog.outputs.csv_writer takes it like an array)."""

    dtype = np.dtype(np.float64)

    def __init__(self, fd: int, offset: int, n: int, max_abs: float) -> None:
        self._fd, self._offset, self._n, self._max_abs = fd, offset, n, max_abs

    def __len__(self) -> int:
        return self._n

    def max_abs_finite(self) -> float:
        """The largest |value| among the finite ones (the CSV's column width)."""
        return self._max_abs

    def __getitem__(self, index: slice) -> np.ndarray:
        lo, hi, step = index.indices(self._n)
        if step != 1:
            raise IndexError("A spooled column reads contiguous slices only.")
        count = max(0, hi - lo)
        data = os.pread(self._fd, count * _ITEM, self._offset + lo * _ITEM)
        return np.frombuffer(data, dtype=np.float64).copy()


class SeriesSpool:
    """Writes each block of series as a replay hands it over (``add_block``, a SeriesSink),
    then gives them back as columns by label. Use as a context manager: the temporary file
    lives in ``directory`` (beside the output, so it is on the same disk) until the end."""

    def __init__(self, directory: Path, labels: Sequence[str], n_samples: int) -> None:
        self._directory = Path(directory)
        self._expected = tuple(labels)
        self._n = n_samples
        self._written: list[tuple[str, float]] = []  # (label, max |finite value|) in order
        self._fd = -1
        self._path: Path | None = None

    def __enter__(self) -> SeriesSpool:
        fd, name = tempfile.mkstemp(prefix=".tiltlog-series-", suffix=".f64", dir=self._directory)
        self._fd, self._path = fd, Path(name)
        return self

    def add_block(self, labels: Sequence[str], angle: np.ndarray, _bias=None) -> None:
        position = len(self._written)
        if tuple(labels) != self._expected[position : position + len(labels)]:
            raise ValueError("A series spool takes the blocks in the sweep's order.")
        rows = np.ascontiguousarray(angle, dtype=np.float64)
        os.pwrite(self._fd, rows.tobytes(), position * self._n * _ITEM)
        for label, row in zip(labels, rows):
            finite = row[np.isfinite(row)]
            self._written.append((label, float(np.max(np.abs(finite))) if finite.size else 0.0))

    def columns(self) -> dict[str, SpooledColumn]:
        """Every series written, by label, in the order written."""
        return {
            label: SpooledColumn(self._fd, k * self._n * _ITEM, self._n, max_abs)
            for k, (label, max_abs) in enumerate(self._written)
        }

    def __exit__(self, *exc) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1
        if self._path is not None:
            self._path.unlink(missing_ok=True)
            self._path = None
