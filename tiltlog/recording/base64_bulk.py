"""The lossless store's base64 (tiltlog.FrameBatch), decoded in bulk: for every input exactly
what binascii.a2b_base64 gives, or raises.

binascii decodes one character at a time with its checks, 65-80 MB/s on this machine: the
3.2-3.7 s that decoding the frames, their device times and the truth took of the 7.7 s that
loading an hour at 1 kHz took. A compiled loop decodes four characters at a time, ten to
twenty times faster. It takes only canonical base64 (the alphabet, a length that is a multiple
of 4, "=" only as the last one or two characters, what base64.b64encode writes); anything else
is handed to binascii itself, so damaged or foreign text decodes, or fails, as it always did.
The reader's strict decoders (canonical, or binascii's strict mode for smaller files) say
instead when text is not base64 alone: the reader then reads the message as JSON.

Compiling (or loading numba and its cached kernel) costs more than binascii takes on a few
megabytes, so the compiled loop is used for large work only, or when numba is loaded anyway.
"""

from __future__ import annotations

import binascii
import sys
from collections.abc import Callable

import numpy as np

# Characters of base64 text at which the compiled loop pays for loading numba (~1 s here, at
# ~4 ns a character saved): 200 MB, about 35 minutes of 1 kHz samples with their truth.
BULK_CHARS = 200_000_000
_ALPHABET = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/"
_INVALID = 0x80  # a lookup value with this bit: not a character of the alphabet
_STRICT_MODE = sys.version_info >= (3, 11)  # binascii.a2b_base64(..., strict_mode=True)

Decode = Callable[[str | bytes], bytes]
Strict = Callable[[bytes], "bytes | None"]  # the bytes of text that is base64 alone, or None

_kernel = None


def decoder_for(chars: int) -> Decode:
    """The decoder for this many characters of base64 in all: the compiled one for large work
    (or when numba is loaded anyway), else binascii's."""
    if chars < BULK_CHARS and not _numba_loaded():
        return binascii.a2b_base64
    try:
        _compiled()
    except ImportError:  # (numba is a dependency; a broken install still loads, slower)
        return binascii.a2b_base64
    return decode


def strict_decoder_for(chars: int) -> Strict:
    """canonical() for this many characters in all: compiled for large work (as decoder_for),
    else binascii's strict mode, None where either finds a character outside the alphabet."""
    return canonical if decoder_for(chars) is decode else strict_binascii


def strict_binascii(data: bytes) -> bytes | None:
    """binascii.a2b_base64(data) for text of the alphabet and its padding alone, else None."""
    try:
        if _STRICT_MODE:
            return binascii.a2b_base64(data, strict_mode=True)
        # (Python 3.10, no strict mode: the characters checked here)
        return None if data.translate(None, _ALPHABET + b"=") else binascii.a2b_base64(data)
    except binascii.Error:
        return None


def _numba_loaded() -> bool:
    return "numba" in sys.modules


def decode(text: str | bytes) -> bytes:
    """binascii.a2b_base64(text), four characters at a time when the text is canonical."""
    try:
        data = text.encode("ascii") if isinstance(text, str) else text
    except UnicodeEncodeError:
        data = None
    decoded = canonical(data) if isinstance(data, bytes) else None
    return binascii.a2b_base64(text) if decoded is None else decoded


def canonical(data: bytes) -> bytes | None:
    """The bytes of canonical base64 text (compiled), or None for any other text. Canonical
    text holds nothing but the alphabet and its padding, so it is also, byte for byte, the
    content of the JSON string that holds it (no escapes)."""
    src = np.frombuffer(data, dtype=np.uint8)
    n = src.size
    if n % 4:
        return None
    pad = 0 if n == 0 else (data[-1] == 61) + (data[-1] == 61 and data[-2] == 61)  # n >= 4
    out = np.empty(n // 4 * 3 - pad, dtype=np.uint8)
    kernel, lookup = _compiled()
    if not kernel(src, lookup, out):
        return None
    return out.tobytes()


def _lookup() -> np.ndarray:
    table = np.full(256, _INVALID, dtype=np.uint8)
    table[np.frombuffer(_ALPHABET, dtype=np.uint8)] = np.arange(64, dtype=np.uint8)
    return table


def _compiled():
    global _kernel
    if _kernel is None:
        from tiltlog.numba_start import import_numba

        numba = import_numba()
        _kernel = (numba.njit(cache=True, nogil=True, boundscheck=False)(_decode_into), _lookup())
    return _kernel


def _decode_into(src, lookup, out):
    """Decodes canonical base64 src into out (sized for it); False when a character is not of
    the alphabet where it stands (out is then partly written, and not used)."""
    n = src.size
    pad = len(src) // 4 * 3 - len(out)
    full = n - 4 if pad else n  # characters in groups without padding
    bad = 0
    j = 0
    for i in range(0, full, 4):
        a = np.uint32(lookup[src[i]])
        b = np.uint32(lookup[src[i + 1]])
        c = np.uint32(lookup[src[i + 2]])
        d = np.uint32(lookup[src[i + 3]])
        bad |= a | b | c | d
        word = (a << 18) | (b << 12) | (c << 6) | d
        out[j] = (word >> 16) & 255
        out[j + 1] = (word >> 8) & 255
        out[j + 2] = word & 255
        j += 3
    if pad:
        a = np.uint32(lookup[src[full]])
        b = np.uint32(lookup[src[full + 1]])
        bad |= a | b
        word = (a << 18) | (b << 12)
        out[j] = (word >> 16) & 255
        if pad == 1:
            c = np.uint32(lookup[src[full + 2]])
            bad |= c
            word |= c << 6
            out[j + 1] = (word >> 8) & 255
    return (bad & _INVALID) == 0
