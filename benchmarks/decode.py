"""Decode throughput: incremental decoder and bulk path, each against the bare loop.

The baseline, the bare loop, is the least any Python decoder must do per SAMPLE frame: one
``struct.unpack_from`` of the header and one ``binascii.crc32``, over the same clean bytes, in
the same process. Each path is timed against it with benchmarks/harness.py (the two interleaved,
REPEATS runs each; min and median of both and the ratio of each). Prints time per frame, frames/s
and speed relative to the bare loop (targets: incremental >= 0.5x, bulk >= 10x), the encode cost
of bp.Encoder.sample against the bare encode (one ``pack_into`` of the fields, one ``crc32``, one
``pack_into`` of the CRC), and a check that corruption costs no valid frame beyond the corrupted
ones.

    .venv/bin/python benchmarks/decode.py
"""

from __future__ import annotations

import random
import struct
import sys
from binascii import crc32
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a source checkout

from harness import Comparison, compare, print_comparison  # noqa: E402

from tiltlog.firmware import binary_protocol as bp  # noqa: E402
from tiltlog.wire import columns as bulk  # noqa: E402
from tiltlog.wire.decoder import StreamDecoder  # noqa: E402

N_FRAMES = 200_000
CORRUPT_FRACTION = 0.01
CHUNKS = (4096, 16384, 65536)  # bytes per feed(): serial reads of growing backlog
REPEATS = 5


def print_speed(result: Comparison, n_frames: int, target: str = "") -> None:
    """The harness's lines, then the subject's frames/s and its speed relative to the baseline
    (baseline time / subject time, the inverse of the harness's ratio) at the min and median."""
    print_comparison(result, unit_count=n_frames, unit="frame")
    subject = result.subject
    print(
        f"  = {n_frames / subject.best / 1e6:.3f} M frames/s (min), "
        f"{n_frames / subject.median / 1e6:.3f} (median): {1 / result.ratio_best:.3g}x the "
        f"baseline's speed (min), {1 / result.ratio_median:.3g}x (median){target}"
    )


def clean_stream(n: int, rng: random.Random) -> tuple[bytes, list[bytes]]:
    enc = bp.Encoder()
    frames = [
        bytes(enc.sample((k * 1000) % bp.TICKS_PERIOD_RP2040, rng.randbytes(14), 0.5))
        for k in range(n)
    ]
    return b"".join(frames), frames


def corrupt(frames: list[bytes], rng: random.Random) -> tuple[bytes, set[int]]:
    """The stream with one bit flipped in CORRUPT_FRACTION of the frames, and their indices."""
    hit = set(rng.sample(range(len(frames)), int(len(frames) * CORRUPT_FRACTION)))
    out = []
    for k, frame in enumerate(frames):
        if k in hit:
            damaged = bytearray(frame)
            damaged[rng.randrange(len(frame))] ^= 1 << rng.randrange(8)
            frame = bytes(damaged)
        out.append(frame)
    return b"".join(out), hit


def bare_loop(buf: bytes) -> None:
    mv = memoryview(buf)
    unpack = struct.Struct(bp.HEADER_FMT).unpack_from
    end = bp.SAMPLE_FRAME_SIZE - bp.CRC_SIZE
    for o in range(0, len(buf), bp.SAMPLE_FRAME_SIZE):
        unpack(buf, o + 2)
        crc32(mv[o + 2 : o + end])


def bare_encode(n: int, raw14: bytes, angle: float) -> None:
    """The least a Python encoder must do per SAMPLE frame, into one preallocated buffer."""
    buf = bytearray(bp.SAMPLE_FRAME_SIZE)
    view = memoryview(buf)
    fields, crc = struct.Struct("<HI14sf").pack_into, struct.Struct("<I").pack_into
    end = bp.SAMPLE_FRAME_SIZE - bp.CRC_SIZE
    for k in range(n):
        fields(buf, 4, k & 0xFFFF, k, raw14, angle)
        crc(buf, end, crc32(view[2:end]))


def incremental(buf: bytes, chunk: int) -> list:
    dec = StreamDecoder()
    out = [dec.feed(buf[o : o + chunk]).frames for o in range(0, len(buf), chunk)]
    out.append(dec.finish().frames)
    return out


def main() -> None:
    rng = random.Random(1)
    clean, frames = clean_stream(N_FRAMES, rng)
    damaged, hit = corrupt(frames, rng)

    print(
        f"{N_FRAMES} SAMPLE frames; each path against the bare loop (unpack_from + crc32 per "
        f"frame, clean stream), {REPEATS} runs of each, interleaved"
    )
    bare = ("bare loop", lambda: bare_loop(clean))
    for chunk in CHUNKS:
        name = f"incremental, clean, {chunk}-byte feeds"
        result = compare(*bare, name, lambda c=chunk: incremental(clean, c), repeats=REPEATS)
        print_speed(result, N_FRAMES, " (target >= 0.5x)")
    for chunk in CHUNKS:
        name = f"incremental, {CORRUPT_FRACTION:.0%} corrupted, {chunk}-byte feeds"
        result = compare(*bare, name, lambda c=chunk: incremental(damaged, c), repeats=REPEATS)
        print_speed(result, N_FRAMES)

    def decode_columns(buf):
        rec = bulk.records(buf)
        return bulk.Samples.from_records(rec, np.zeros(len(rec)), np.zeros(len(rec)))

    for name, fn, target in (
        ("bulk decode to Samples (validated)", decode_columns, " (target >= 10x)"),
        ("bulk check_structure (sync/len/type)", bulk.check_structure, ""),
        ("bulk validate (structure + crc32 each)", bulk.validate, ""),
    ):
        result = compare(*bare, name, lambda f=fn: f(clean), repeats=REPEATS)
        print_speed(result, N_FRAMES, target)

    enc = bp.Encoder()
    raw = bytes(14)
    n_enc = 100_000
    result = compare(
        "bare encode (pack_into + crc32)",
        lambda: bare_encode(n_enc, raw, 0.25),
        "bp.Encoder.sample on CPython",
        lambda: [enc.sample(k, raw, 0.25) for k in range(n_enc)],
        repeats=REPEATS,
    )
    print_comparison(result, unit_count=n_enc, unit="frame")

    got = b"".join(incremental(damaged, CHUNKS[0]))
    want = b"".join(f for k, f in enumerate(frames) if k not in hit)
    size = bp.SAMPLE_FRAME_SIZE
    got_set = {got[o : o + size] for o in range(0, len(got), size)}
    lost = sum(1 for k, f in enumerate(frames) if k not in hit and f not in got_set)
    accepted_bad = len(got) // size - (len(frames) - len(hit) - lost)
    print(f"corrupted frames: {len(hit)}; decoded {len(got) // size} of "
          f"{len(frames) - len(hit)} valid; identical stream: {got == want}")  # fmt: skip
    print(f"after corruption, valid frames lost beyond the corrupted ones: {lost}")
    print(f"corrupted frames accepted: {accepted_bad}")


if __name__ == "__main__":
    main()
