"""Bulk SAMPLE decoding agrees with the protocol module's own unpacking, frame by frame."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tiltlog.firmware import binary_protocol as bp
from tiltlog.wire import columns as bulk

sample_args = st.tuples(
    st.integers(0, 2**32 - 1),
    st.binary(min_size=14, max_size=14),
    st.floats(width=32, allow_nan=False),
)


def decode(buf):
    rec = bulk.records(buf)
    return bulk.Samples.from_records(rec, np.zeros(len(rec)), np.zeros(len(rec)))


def encode(rows):
    enc = bp.Encoder()
    enc.seq = 65000  # cross the u16 wrap too
    return b"".join(bytes(enc.sample(*row)) for row in rows)


@settings(max_examples=100, deadline=None)
@given(st.lists(sample_args, max_size=50))
def test_decode_matches_unpack_sample(rows):
    buf = encode(rows)
    cols = decode(buf)
    size = bp.SAMPLE_FRAME_SIZE
    for k, (t_us, raw, angle) in enumerate(rows):
        frame = buf[k * size : (k + 1) * size]
        want_t, want_raw, want_angle = bp.unpack_sample(frame[bp.HEADER_SIZE :])
        assert cols.t_us[k] == want_t == t_us
        assert tuple(cols.raw[k].tolist()) == want_raw
        assert cols.raw[k].astype(">i2").tobytes() == raw
        assert cols.board_angle[k] == np.float32(want_angle) == np.float32(angle)
        assert cols.seq[k] == bp.frame_header(frame, 0)[1]
    assert cols.raw.dtype == np.int16 and cols.raw.flags.c_contiguous
    assert bulk.validate(buf).all()


def test_dtype_is_the_frame():
    assert bulk.SAMPLE_DTYPE.itemsize == bp.SAMPLE_FRAME_SIZE
    assert bulk.SAMPLE_DTYPE.fields["raw"][0].shape == (len(bp.RAW_FIELDS),)


@settings(max_examples=100, deadline=None)
@given(st.lists(sample_args, min_size=1, max_size=20), st.data())
def test_validator_flags_exactly_the_damaged_frames(rows, data):
    buf = bytearray(encode(rows))
    size = bp.SAMPLE_FRAME_SIZE
    bad = data.draw(st.sets(st.integers(0, len(rows) - 1)))
    header_hits = set()
    for k in bad:
        at = data.draw(st.integers(0, size - 1))
        buf[k * size + at] ^= 1 << data.draw(st.integers(0, 7))
        if at < 4:
            header_hits.add(k)
    ok = bulk.validate(buf)
    assert set(np.flatnonzero(~ok).tolist()) == bad
    assert set(np.flatnonzero(~bulk.check_structure(buf)).tolist()) == header_hits
    # a flipped sync byte is outside the CRC; everything else is inside it
    crc_hits = {k for k in bad if k not in header_hits} | {
        k for k in header_hits if bytes(buf[k * size + 2 : k * size + 4]) != bulk.SAMPLE_HEAD[2:]
    }
    assert set(np.flatnonzero(~bulk.check_crc(buf)).tolist()) == crc_hits


def test_partial_frame_buffer_is_refused():
    with pytest.raises(ValueError, match="whole number"):
        bulk.records(b"\x00" * (bp.SAMPLE_FRAME_SIZE + 1))
    with pytest.raises(ValueError, match="whole number"):
        bulk.check_crc(b"\x00" * 5)


def test_empty_buffer_gives_empty_columns():
    cols = decode(b"")
    assert len(cols.seq) == 0 and cols.raw.shape == (0, len(bp.RAW_FIELDS))


def aligned_by_hand(truth_ns, angle, sample_ns):
    """Each sample's truth by a plain search: the first sample at each TRUTH frame's time."""
    out = np.full(len(sample_ns), np.nan)
    for t, a in zip(truth_ns.tolist(), angle.tolist()):
        hits = np.flatnonzero(sample_ns == t)
        if hits.size:
            out[hits[0]] = a
    return out


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.integers(0, 40), min_size=0, max_size=30),  # sample time steps (0: a repeat)
    st.data(),
)
def test_truth_aligned_to_the_samples_is_the_plain_match(steps, data):
    sample_ns = np.cumsum(np.asarray(steps, dtype=np.int64)) * 1000
    keep = data.draw(st.lists(st.booleans(), min_size=len(steps), max_size=len(steps)))
    truth_ns = sample_ns[np.asarray(keep, dtype=bool)] if steps else sample_ns
    if data.draw(st.booleans()):
        truth_ns = sample_ns.copy()  # every frame there: the common case
    angle = np.arange(len(truth_ns), dtype=np.float64) * 0.5
    truth = bulk.TruthColumns(truth_ns, angle, -angle)
    got, rate = truth.aligned_to(sample_ns)
    want = aligned_by_hand(truth_ns, angle, sample_ns)
    assert np.array_equal(got, want, equal_nan=True)
    assert np.array_equal(rate, -want, equal_nan=True)
