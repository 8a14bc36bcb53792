"""Decode throughput: incremental decoder and bulk path, each against the bare loop.

The bare loop is the least any Python decoder must do per SAMPLE frame: one
``struct.unpack_from`` of the header and one ``binascii.crc32``, over the same clean bytes, in
the same process. Prints frames/s and ratios (targets: incremental >= 0.5x, bulk >= 10x), the
encode cost of bp.Encoder.sample, and a check that corruption costs no valid frame beyond the
corrupted ones.

    .venv/bin/python benchmarks/decode.py
"""

from __future__ import annotations

import random
import struct
import sys
import time
from binascii import crc32
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a source checkout

from tiltlog.firmware import binary_protocol as bp  # noqa: E402
from tiltlog.wire import columns as bulk  # noqa: E402
from tiltlog.wire.decoder import StreamDecoder  # noqa: E402

N_FRAMES = 200_000
CORRUPT_FRACTION = 0.01
CHUNKS = (4096, 16384, 65536)  # bytes per feed(): serial reads of growing backlog
REPEATS = 5


def best_rate(fn, n_frames: int) -> float:
    """Frames per second of the fastest of REPEATS runs (the least disturbed one)."""
    best = min(_timed(fn) for _ in range(REPEATS))
    return n_frames / best


def ratio_to_bare(fn, buf: bytes, n_frames: int) -> tuple[float, float]:
    """(frames/s of fn, that / frames/s of the bare loop), runs interleaved with the bare
    loop's so that a busy machine slows both alike; best of REPEATS each."""
    fn_best = bare_best = float("inf")
    for _ in range(REPEATS):
        bare_best = min(bare_best, _timed(lambda: bare_loop(buf)))
        fn_best = min(fn_best, _timed(fn))
    return n_frames / fn_best, bare_best / fn_best


def _timed(fn) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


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


def incremental(buf: bytes, chunk: int) -> list:
    dec = StreamDecoder()
    out = [dec.feed(buf[o : o + chunk]).frames for o in range(0, len(buf), chunk)]
    out.append(dec.finish().frames)
    return out


def main() -> None:
    rng = random.Random(1)
    clean, frames = clean_stream(N_FRAMES, rng)
    damaged, hit = corrupt(frames, rng)

    bare = best_rate(lambda: bare_loop(clean), N_FRAMES)
    print(f"bare loop (unpack_from + crc32 per frame): {bare / 1e6:6.3f} M frames/s")
    for chunk in CHUNKS:
        rate, ratio = ratio_to_bare(lambda c=chunk: incremental(clean, c), clean, N_FRAMES)
        print(f"incremental, clean, {chunk:5d}-byte feeds: {rate / 1e6:6.3f} M frames/s"
              f"  = {ratio:5.2f}x bare (target >= 0.5x)")  # fmt: skip
    for chunk in CHUNKS:
        rate, ratio = ratio_to_bare(lambda c=chunk: incremental(damaged, c), clean, N_FRAMES)
        print(f"incremental, {CORRUPT_FRACTION:.0%} corrupted, {chunk:5d}-byte feeds: "
              f"{rate / 1e6:6.3f} M frames/s  = {ratio:5.2f}x bare")  # fmt: skip

    def decode_columns(buf):
        rec = bulk.records(buf)
        return bulk.Samples.from_records(rec, np.zeros(len(rec)), np.zeros(len(rec)))

    for label, fn, note in (
        ("bulk decode to Samples (validated)    ", decode_columns, " (target >= 10x)"),
        ("bulk check_structure (sync/len/type)  ", bulk.check_structure, ""),
        ("bulk validate (structure + crc32 each)", bulk.validate, ""),
    ):
        rate, ratio = ratio_to_bare(lambda f=fn: f(clean), clean, N_FRAMES)
        print(f"{label}: {rate / 1e6:8.3f} M frames/s  = {ratio:6.1f}x bare{note}")

    enc = bp.Encoder()
    raw = bytes(14)
    n_enc = 100_000
    best = min(_timed(lambda: [enc.sample(k, raw, 0.25) for k in range(n_enc)])
               for _ in range(REPEATS))  # fmt: skip
    print(f"encode bp.Encoder.sample on CPython: {best / n_enc * 1e6:.3f} us/frame")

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
