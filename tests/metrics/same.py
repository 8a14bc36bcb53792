"""Bit-for-bit equality of metric results: floats by their IEEE bytes (NaN equal to NaN, -0.0
not equal to 0.0), records field by field."""

from __future__ import annotations

import dataclasses
import struct

import numpy as np


def same(a, b) -> bool:
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        return type(a) is type(b) and all(
            same(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a)
        )
    if isinstance(a, (tuple, list)):
        return isinstance(b, (tuple, list)) and len(a) == len(b) and all(map(same, a, b))
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, np.ndarray):
        if not (isinstance(b, np.ndarray) and a.shape == b.shape and a.dtype == b.dtype):
            return False
        if a.dtype.kind != "f":
            return bool(np.array_equal(a, b))
        nan = np.isnan(a)  # any NaN is NaN (its sign and payload are nobody's figure)
        return bool(np.array_equal(nan, np.isnan(b))) and a[~nan].tobytes() == b[~nan].tobytes()
    if isinstance(a, float) or isinstance(b, float):
        return (
            isinstance(a, float)
            and isinstance(b, float)
            and (struct.pack("<d", a) == struct.pack("<d", b) or (a != a and b != b))
        )
    return type(a) is type(b) and a == b
