"""Estimates as the rows of one array, so a metric can score a block of configurations at once.

A sweep's Kalman estimates come out of the filter as one (k, n) block; handing the metrics a
dict of k separate series would make them copy the block back together (np.stack) for every
metric. An :class:`EstimateBlock` is that dict without the copy: a read-only mapping from label
to row view, which :func:`estimate_rows` gives back as the block itself.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence

import numpy as np

from tiltlog.errors import DataError


class EstimateBlock(Mapping[str, np.ndarray]):
    """Estimates that are the rows of one 2-D float64 array (k, n), C-contiguous: row i is
    labels[i]."""

    def __init__(self, labels: Sequence[str], values: np.ndarray):
        labels = tuple(labels)
        if not isinstance(values, np.ndarray) or values.ndim != 2 or values.dtype != np.float64:
            raise DataError("An estimate block is a 2-D float64 array, one row per estimate.")
        if not values.flags.c_contiguous:
            raise DataError("An estimate block must be C-contiguous (each row in one piece).")
        if len(labels) != values.shape[0] or len(set(labels)) != len(labels):
            raise DataError(
                f"An estimate block needs one distinct label per row: {len(labels)} labels "
                f"for {values.shape[0]} rows."
            )
        self.labels: tuple[str, ...] = labels
        self.values: np.ndarray = values
        self._index = {label: i for i, label in enumerate(labels)}

    def __getitem__(self, label: str) -> np.ndarray:
        return self.values[self._index[label]]

    def __iter__(self) -> Iterator[str]:
        return iter(self.labels)

    def __len__(self) -> int:
        return len(self.labels)

    def __repr__(self) -> str:
        return f"EstimateBlock({len(self.labels)} × {self.values.shape[1]})"


def estimate_rows(estimates: Mapping[str, np.ndarray]) -> tuple[tuple[str, ...], np.ndarray]:
    """(labels, (k, n) array): the block itself for an EstimateBlock (no copy), else np.stack."""
    if isinstance(estimates, EstimateBlock):
        return estimates.labels, estimates.values
    labels = tuple(estimates)
    if not labels:
        return labels, np.empty((0, 0))
    return labels, np.stack([np.asarray(estimates[name], dtype=np.float64) for name in labels])
