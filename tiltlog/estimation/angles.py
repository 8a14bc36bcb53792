"""Angle helpers shared by the filters and metrics: everything here is in degrees."""

from __future__ import annotations

import numpy as np

FULL_TURN_DEG = 360.0
HALF_TURN_DEG = 180.0


def wrap_deg(angle: np.ndarray | float) -> np.ndarray | float:
    """Wrap degrees into [-180, 180)."""
    wrapped = np.mod(np.asarray(angle, dtype=float) + HALF_TURN_DEG, FULL_TURN_DEG) - HALF_TURN_DEG
    return float(wrapped) if np.ndim(wrapped) == 0 else wrapped


def unwrap_deg(angle: np.ndarray) -> np.ndarray:
    """Remove ±360° jumps so a rotation through ±180° becomes a continuous series."""
    return np.unwrap(np.asarray(angle, dtype=float), period=FULL_TURN_DEG)


def wrapped_difference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a − b as the shortest signed angle, in [-180, 180)."""
    return wrap_deg(np.asarray(a, dtype=float) - np.asarray(b, dtype=float))
