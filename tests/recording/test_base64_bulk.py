"""The bulk base64 decoder against binascii itself, the independent reference: the same bytes
for every canonical text, and for any other text what binascii gives or raises."""

from __future__ import annotations

import base64
import binascii
import random

import pytest

from tiltlog.recording import base64_bulk
from tiltlog.recording.base64_bulk import decode, decoder_for


def outcome(call, text):
    try:
        return ("ok", call(text))
    except Exception as err:  # noqa: BLE001 - the exception is the outcome compared
        return (type(err), str(err))


def test_canonical_text_of_every_length_decodes_as_binascii_does():
    rng = random.Random(13)
    for size in [*range(0, 70), 1000, 4095, 4096, 4097, 250_000]:
        raw = rng.randbytes(size)
        text = base64.b64encode(raw)
        assert decode(text) == raw == binascii.a2b_base64(text)
        assert decode(text.decode()) == raw


NOT_CANONICAL = [
    "QUJD\n",  # a newline (base64.encodebytes writes them)
    "QU JD",
    "QUJ",  # a length that is not a multiple of 4
    "QUJDRA",
    "QU=D",  # padding inside
    "Q===",
    "====",
    "QQ=A",
    "QUJD=",
    "QR==",  # non-zero bits after the last byte (binascii ignores them)
    "QUI=",
    "QUJ*",  # a character outside the alphabet
    "QUJ-",  # the URL-safe alphabet's
    "QUJ_",
    "QUJé",  # not ASCII
    "\x00\x00\x00\x00",
    "////",
    "++++",
]


@pytest.mark.parametrize("text", NOT_CANONICAL)
def test_any_other_text_decodes_or_fails_exactly_as_binascii(text):
    assert outcome(decode, text) == outcome(binascii.a2b_base64, text)
    if text.isascii():
        assert outcome(decode, text.encode()) == outcome(binascii.a2b_base64, text.encode())


def test_a_stray_character_anywhere_in_long_text_is_left_to_binascii():
    rng = random.Random(5)
    text = bytearray(base64.b64encode(rng.randbytes(3000)))
    for position in rng.sample(range(len(text)), 40):
        damaged = bytearray(text)
        damaged[position] = rng.choice(b"*-_ .\n\x00\xff=")
        assert outcome(decode, bytes(damaged)) == outcome(binascii.a2b_base64, bytes(damaged))


def test_large_work_takes_the_compiled_loop_and_small_work_binascii(monkeypatch):
    assert decoder_for(base64_bulk.BULK_CHARS) is decode
    monkeypatch.setattr(base64_bulk, "_numba_loaded", lambda: False)  # as in a fresh process
    assert decoder_for(1000) is binascii.a2b_base64


@pytest.mark.parametrize("strict_mode", [True, False], ids=["3.11 strict mode", "3.10"])
def test_the_strict_decoders_refuse_any_character_outside_the_alphabet(strict_mode, monkeypatch):
    """What lets the reader take a JSON string's raw bytes for its value: whatever a strict
    decoder accepts is base64 alone (no escape, no quote) and decodes as binascii does."""
    monkeypatch.setattr(base64_bulk, "_STRICT_MODE", strict_mode)
    texts = [t.encode("utf-8") for t in NOT_CANONICAL] + [base64.b64encode(b"tilt" * n)
                                                          for n in range(9)]  # fmt: skip
    backslash, quote = b"\\", b'"'
    texts += [b"QUJ" + backslash, b"QU" + quote + b"D", b"QU" + backslash + b"u0041"]
    for strict in (base64_bulk.canonical, base64_bulk.strict_binascii):
        for text in texts:
            decoded = strict(text)
            outside = text.translate(None, base64_bulk._ALPHABET + b"=")
            if outside:
                assert decoded is None, (strict, text)
            elif decoded is not None:
                assert decoded == binascii.a2b_base64(text)
        assert strict(base64.b64encode(b"tilt")) == b"tilt"
