"""CSV that R's plain `read.csv()` reads as it is, written fast enough for an hour at 1 kHz.

The conventions (docs/export.md): a header line of snake_case names, one row per sample, `,`
between fields and `\\n` after each row, UTF-8, no index column, `NA` for a missing value,
`Inf`/`-Inf` for infinities, text fields in double quotes. Numbers are plain fixed-point
decimals (`.` decimal mark, no thousands separators, no exponent below 1e14), each float
column with a fixed number of decimals, trailing zeros dropped but one kept, so that R always
reads a float column as `numeric` and an integer column as `integer`; a column given
``decimals=None`` (EXACT) instead gets each value's shortest decimal that reads back as the same
float (for small tables of parameters). Booleans are `TRUE`/`FALSE`, which R reads as `logical`.

Why not `DataFrame.to_csv(float_format="%.9g")`: pandas formats every float with a Python-level
`%` (about 30 000 rows/s for the export's 26 columns, two minutes for an hour at 1 kHz). Here
each column becomes a matrix of ASCII digits with a few vectorised numpy operations, the padding
bytes are dropped in one pass, and a chunk of rows is written at a time.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from tiltlog.errors import OutputError
from tiltlog.files import atomic_output, check_output_path

DEFAULT_DECIMALS = 9
# decimals[name] = EXACT: every value as its shortest round-trip decimal (one at a time: slow)
EXACT = None
# A float64 holds 15 significant decimal digits exactly; a column never prints more than that.
MAX_SIGNIFICANT = 15
CHUNK_ROWS = 65_536
CHUNK_CELLS = 4_000_000  # values formatted at once, each up to ~25 bytes of text
# Names R's read.csv keeps as they are (check.names would rewrite anything else).
_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_.]*\Z")
_PAD = 0  # matrix byte meaning "no character here"; dropped before writing
_COMMA, _NEWLINE, _DOT, _MINUS, _ZERO = (ord(c) for c in ",\n.-0")


def write_series_csv(
    path: Path | str,
    columns: Mapping[str, np.ndarray],
    *,
    decimals: Mapping[str, int | None] | None = None,
    force: bool = False,
    inputs: Sequence[Path | str] = (),
    rows_written: Callable[[int, int], None] | None = None,
) -> int:
    """Writes equally long columns (name → array) as one CSV table; returns the row count.

    Integer arrays are written as integers, booleans as TRUE/FALSE; float arrays with
    ``decimals[name]`` decimals (default DEFAULT_DECIMALS; EXACT: each value's shortest
    round-trip decimal), NaN as NA; object arrays as quoted text, None/NaN as NA.
    The file appears complete or not at all: it is written beside the target and renamed.
    ``inputs`` are the files the columns came from: the output may not be one of them.
    ``rows_written(done, total)`` hears each chunk of rows written (a progress bar).
    """
    path = check_output_path(path, force=force, inputs=inputs)
    names = list(columns)
    _check_names(names)
    # an array, or a column that reads its slices on demand (tiltlog.outputs.series_spool)
    arrays = [_column(columns[name]) for name in names]
    lengths = {len(a) for a in arrays}
    if len(lengths) > 1:
        sizes = ", ".join(f"{n}={len(a)}" for n, a in zip(names, arrays, strict=True))
        raise OutputError(f"The CSV columns must all have the same length, not {sizes}.")
    rows = lengths.pop() if lengths else 0
    formats = [
        _ColumnFormat.for_array(a, (decimals or {}).get(n, DEFAULT_DECIMALS))
        for n, a in zip(names, arrays, strict=True)
    ]
    # rows a chunk: fewer when there are many columns, so a chunk's text stays ~100 MB at most
    chunk = max(1, min(CHUNK_ROWS, CHUNK_CELLS // max(1, len(arrays))))
    with atomic_output(path, force=force) as f:
        f.write((",".join(names) + "\n").encode())
        for lo in range(0, rows, chunk):
            hi = min(lo + chunk, rows)
            f.write(format_rows([a[lo:hi] for a in arrays], formats))
            if rows_written is not None:
                rows_written(hi, rows)
    return rows


def _column(values):
    return values if hasattr(values, "max_abs_finite") else np.asarray(values)


def _check_names(names: list[str]) -> None:
    if not names:
        raise OutputError("There are no columns to write.")
    bad = [n for n in names if not _NAME.match(n)]
    if bad:
        raise OutputError(
            f"Column names {', '.join(map(repr, bad))} would be renamed by R's read.csv; use "
            "letters, digits and underscores, starting with a letter."
        )
    if len(set(names)) != len(names):
        raise OutputError(f"Column names must be unique: {', '.join(names)}.")


class _ColumnFormat:
    """How one column is written, fixed for the whole file so every chunk looks the same."""

    def __init__(self, kind: str, decimals: int = 0) -> None:
        self.kind = kind  # "int", "logical", "float", "exact", "huge" or "text"
        self.decimals = decimals

    @classmethod
    def for_array(cls, array: np.ndarray, decimals: int | None) -> _ColumnFormat:
        if array.dtype.kind == "b":
            return cls("logical")
        if array.dtype.kind in "iu":
            return cls("int")
        if array.dtype.kind == "f":
            if decimals is EXACT:
                return cls("exact")
            if hasattr(array, "max_abs_finite"):  # a column read on demand (series_spool)
                biggest = array.max_abs_finite()
            else:
                finite = array[np.isfinite(array)]
                biggest = float(np.max(np.abs(finite))) if len(finite) else 0.0
            int_digits = len(str(int(biggest)))
            if int_digits + 1 > MAX_SIGNIFICANT:
                return cls("huge")  # beyond fixed-point: rare, formatted one by one
            # At least one decimal, so R reads the column as numeric, not integer.
            return cls("float", max(1, min(decimals, MAX_SIGNIFICANT - int_digits)))
        return cls("text")

    def matrix(self, values: np.ndarray) -> np.ndarray:
        if self.kind == "int":
            return _integer_matrix(values.astype(np.int64))
        if self.kind == "logical":
            return _text_matrix([b"TRUE" if v else b"FALSE" for v in values.tolist()])
        if self.kind == "exact":
            return _text_matrix([_exact(float(v)) for v in values])
        if self.kind == "float":
            return _float_matrix(values.astype(np.float64), self.decimals)
        if self.kind == "huge":
            return _text_matrix([_huge(float(v)) for v in values])
        return _text_matrix([_quote(v) for v in values.tolist()])


def format_rows(arrays: list[np.ndarray], formats: list[_ColumnFormat]) -> bytes:
    """The CSV text of one chunk of rows (no header)."""
    n = len(arrays[0])
    if n == 0:
        return b""
    comma = np.full((n, 1), _COMMA, np.uint8)
    parts = []
    for array, fmt in zip(arrays, formats, strict=True):
        parts += [fmt.matrix(array), comma]
    parts[-1] = np.full((n, 1), _NEWLINE, np.uint8)
    flat = np.hstack(parts).ravel()
    return flat[flat != _PAD].tobytes()


# The ASCII digits of 0000…9999: numbers are split into base-10^4 limbs (one 1-D division
# each) and looked up, because numpy's 64-bit division per digit is the slow part.
_LIMB = 10_000
_LIMB_DIGITS = np.array([list(f"{i:04d}".encode()) for i in range(_LIMB)], np.uint8)
_LIMB_WORDS = _LIMB_DIGITS.view(np.uint32).ravel()  # the same 4 bytes as one word: one gather


def _digits(values: np.ndarray, width: int) -> np.ndarray:
    """(n, width) ASCII decimal digits of non-negative integers, most significant first."""
    count = -(-width // 4)
    words = np.empty((len(values), count), np.uint32)
    rest = values.astype(np.uint64)
    for i in range(count - 1, -1, -1):
        rest, limb = np.divmod(rest, np.uint64(_LIMB))
        words[:, i] = np.take(_LIMB_WORDS, limb.astype(np.intp))
    return words.view(np.uint8)[:, 4 * count - width :]


def _integer_matrix(values: np.ndarray) -> np.ndarray:
    return _fixed_point_matrix(values, 0)


def _fixed_point_matrix(q: np.ndarray, decimals: int) -> np.ndarray:
    """Rows of ASCII for the fixed-point numbers q · 10^-decimals (q int64), padding elsewhere.

    All digits come from one pass over the magnitude; then the leading zeros of the whole part
    and the trailing zeros of the fraction are found per row and blanked.
    """
    n = len(q)
    magnitude = np.abs(q).astype(np.uint64)
    width = len(str(int(magnitude.max()) // 10**decimals)) if n else 1
    out = np.zeros((n, 1 + width + (1 + decimals if decimals else 0)), np.uint8)
    out[:, 0] = np.where(q < 0, _MINUS, _PAD)
    digits = _digits(magnitude, width + decimals)
    whole = digits[:, :width]
    # Leading zeros: up to the first non-zero digit, but "0" itself is kept.
    lead = np.argmax(whole[:, :-1] != _ZERO, axis=1) if width > 1 else np.zeros(n, np.int64)
    if width > 1:
        lead[(whole[:, :-1] == _ZERO).all(axis=1)] = width - 1
    out[:, 1 : 1 + width] = np.where(np.arange(width) < lead[:, None], _PAD, whole)
    if decimals:
        out[:, 1 + width] = _DOT
        frac = digits[:, width:]
        # Trailing zeros are dropped, but one digit stays ("30.0", not "30."): R must read
        # the column as numeric, not integer.
        tail = frac[:, :0:-1] != _ZERO  # right to left, the first digit excluded
        zeros = np.where(tail.any(axis=1), np.argmax(tail, axis=1), decimals - 1)
        out[:, 2 + width :] = np.where(np.arange(decimals) >= decimals - zeros[:, None], _PAD, frac)
    return out


def _float_matrix(values: np.ndarray, decimals: int) -> np.ndarray:
    finite = np.isfinite(values)
    q = np.rint(np.where(finite, values, 0.0) * 10.0**decimals).astype(np.int64)
    out = _fixed_point_matrix(q, decimals)
    if not finite.all():
        if out.shape[1] < 4:
            out = np.hstack([out, np.zeros((len(out), 4 - out.shape[1]), np.uint8)])
        for token, mask in (
            (b"NA", np.isnan(values)),
            (b"Inf", values == np.inf),
            (b"-Inf", values == -np.inf),
        ):
            out[mask] = _PAD
            out[mask, : len(token)] = np.frombuffer(token, np.uint8)
    return out


def _huge(value: float) -> str:
    if np.isnan(value):
        return "NA"
    if np.isinf(value):
        return "Inf" if value > 0 else "-Inf"
    return repr(value)  # e.g. 1.2e+16: R reads the exponent; only here is one written


def _exact(value: float) -> str:
    """The shortest plain decimal that reads back as exactly this float (never an exponent)."""
    if np.isnan(value):
        return "NA"
    if np.isinf(value):
        return "Inf" if value > 0 else "-Inf"
    return np.format_float_positional(value, unique=True, trim="0")  # "30.0", "0.00001"


def _quote(value) -> bytes:
    if value is None or (isinstance(value, float) and np.isnan(value)):
        return b"NA"
    text = str(value).replace("\x00", "").replace('"', '""')
    return b'"' + text.encode("utf-8") + b'"'


def _text_matrix(items: list) -> np.ndarray:
    encoded = [i if isinstance(i, bytes) else i.encode() for i in items]
    width = max(map(len, encoded), default=1)
    # numpy's fixed-width bytes pad with NUL, which is exactly the padding byte.
    return np.array(encoded, dtype=f"S{width}").view(np.uint8).reshape(len(encoded), width)
