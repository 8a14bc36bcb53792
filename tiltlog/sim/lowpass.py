"""A first-order IIR low-pass evaluated in blocks with numpy instead of a Python loop per sample.

``y[n] = y[n-1] + a * (x[n] - y[n-1])`` is recursive, so it cannot be one ufunc; but within a
short chunk of L samples it is a fixed lower-triangular matrix (the truncated impulse response)
times the input, plus the carried state times a decaying vector. One matrix product handles every
chunk at once; only the state hand-over between chunks is a (short) Python loop.
"""

from __future__ import annotations

import math

import numpy as np

_CHUNK = 64


def lowpass_coefficient(cutoff_hz: float, rate_hz: float) -> float:
    """Smoothing factor ``a`` giving a first-order response with time constant 1/(2π·cutoff)."""
    return 1.0 - math.exp(-2.0 * math.pi * cutoff_hz / rate_hz)


def first_order_lowpass(x: np.ndarray, a: np.ndarray, y0: np.ndarray) -> np.ndarray:
    """Filter each column of ``x`` (shape (n, channels)) with its own factor ``a[c]``.

    ``y0`` is the filter output just before ``x[0]``; returns ``y`` with ``y[-1]`` being the state
    to pass as the next block's ``y0``. A factor of 1 passes the channel through unchanged.
    """
    n, channels = x.shape
    chunks = -(-n // _CHUNK)
    padded = np.zeros((chunks * _CHUNK, channels))
    padded[:n] = x
    lag = np.arange(_CHUNK)[:, None] - np.arange(_CHUNK)[None, :]  # i - j
    keep = 1.0 - a  # per channel
    # response[c, i, j]: weight of input j on output i within one chunk, from a zero state.
    with np.errstate(divide="ignore", invalid="ignore"):
        response = np.where(lag >= 0, a[:, None, None] * keep[:, None, None] ** lag, 0.0)
    carry = keep[None, :] ** np.arange(1, _CHUNK + 1)[:, None]  # (L, channels)
    blocks = padded.reshape(chunks, _CHUNK, channels)
    zero_state = np.einsum("cij,mjc->mic", response, blocks)
    out = np.empty_like(zero_state)
    state = np.asarray(y0, dtype=float)
    for m in range(chunks):
        out[m] = zero_state[m] + carry * state
        state = out[m, -1]
    return out.reshape(-1, channels)[:n]
