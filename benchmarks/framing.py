"""Resync cost of the sync-marker framing (this protocol) versus COBS framing, same stream.

Both carry the same bytes per frame (LEN, TYPE, SEQ, payload, CRC-32): the sync-marker frames
are those of bp.Encoder, decoded by tiltlog.wire.decoder.StreamDecoder; the COBS frames are the same
bytes minus the sync, COBS-encoded and ended by 00, decoded by the minimal COBS decoder below
(written here for the comparison only). The same frames get the same one-bit flips at the same
byte (1 % of frames). COBS is the baseline: on the clean stream and on the corrupted one, the
two decoders are timed with benchmarks/harness.py (interleaved, REPEATS runs each; min and
median of both and the ratio of each). Prints frames/s clean and corrupted and valid frames lost
to resync, and the markdown table docs/protocol.md carries (frames/s at the minimum, as before).

    .venv/bin/python benchmarks/framing.py
"""

from __future__ import annotations

import random
import sys
from binascii import crc32
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a source checkout

from harness import compare, print_comparison  # noqa: E402

from tiltlog.firmware import binary_protocol as bp  # noqa: E402
from tiltlog.wire.columns import CRC_RESIDUE  # noqa: E402
from tiltlog.wire.decoder import StreamDecoder  # noqa: E402

N_FRAMES = 100_000
CORRUPT_FRACTION = 0.01
CHUNK = 4096
REPEATS = 5


# ---------------------------------------------------------------- minimal COBS + CRC


def cobs_encode(data: bytes) -> bytes:
    """COBS: no 00 inside; each block is a code byte (distance to the next zero) and data."""
    out = bytearray()
    for piece in data.split(b"\x00"):
        while len(piece) >= 254:
            out.append(0xFF)
            out += piece[:254]
            piece = piece[254:]
        out.append(len(piece) + 1)
        out += piece
    return bytes(out)


def cobs_decode(enc: bytes) -> bytes | None:
    """The bytes COBS-encoded in enc, or None when enc is not a well-formed encoding."""
    out = bytearray()
    i, n = 0, len(enc)
    while i < n:
        code = enc[i]
        j = i + code
        if code == 0 or j > n:
            return None
        out += enc[i + 1 : j]
        if code != 0xFF and j < n:
            out.append(0)
        i = j
    return bytes(out)


class CobsDecoder:
    """Frames are 00-delimited; a segment is a frame if it decodes and its CRC matches."""

    def __init__(self) -> None:
        self._pending = b""
        self.frames_ok = 0
        self.rejected = 0

    def feed(self, data: bytes) -> list[bytes]:
        buf = self._pending + data
        segments = buf.split(b"\x00")
        self._pending = segments.pop()  # after the last delimiter: not yet ended
        out = []
        for seg in segments:
            body = cobs_decode(seg) if seg else None
            if (
                body is not None
                and len(body) >= bp.OVERHEAD - 2
                and len(body) == bp.OVERHEAD - 2 + body[0]
                and crc32(body) == CRC_RESIDUE
            ):
                out.append(body)
            else:
                self.rejected += 1
        self.frames_ok += len(out)
        return out


# ---------------------------------------------------------------- the streams


def make_frames(n: int, rng: random.Random) -> list[bytes]:
    enc = bp.Encoder()
    return [
        bytes(enc.sample((k * 1000) % bp.TICKS_PERIOD_RP2040, rng.randbytes(14), 0.5))
        for k in range(n)
    ]


def flip_plan(n: int, rng: random.Random) -> dict[int, tuple[float, int]]:
    """Which frames are hit: frame index -> (relative byte position in [0, 1), bit)."""
    hit = rng.sample(range(n), int(n * CORRUPT_FRACTION))
    return {k: (rng.random(), rng.randrange(8)) for k in hit}


def build(encoded: list[bytes], plan: dict[int, tuple[float, int]]) -> bytes:
    out = []
    for k, frame in enumerate(encoded):
        if k in plan:
            where, bit = plan[k]
            damaged = bytearray(frame)
            damaged[int(where * len(frame))] ^= 1 << bit
            frame = bytes(damaged)
        out.append(frame)
    return b"".join(out)


def run_sync(data: bytes) -> list[bytes]:
    dec = StreamDecoder()
    got = [dec.feed(data[o : o + CHUNK]).frames for o in range(0, len(data), CHUNK)]
    got.append(dec.finish().frames)
    flat = b"".join(got)
    size = bp.SAMPLE_FRAME_SIZE
    return [flat[o + 2 : o + size] for o in range(0, len(flat), size)]  # minus the sync


def run_cobs(data: bytes) -> list[bytes]:
    dec = CobsDecoder()
    got = []
    for o in range(0, len(data), CHUNK):
        got.extend(dec.feed(data[o : o + CHUNK]))
    return got


def lost_valid(got: list[bytes], bodies: list[bytes], plan: dict) -> int:
    received = set(got)
    return sum(1 for k, body in enumerate(bodies) if k not in plan and body not in received)


def main() -> None:
    rng = random.Random(7)
    frames = make_frames(N_FRAMES, rng)
    bodies = [f[2:] for f in frames]  # LEN..CRC: what both framings carry
    plan = flip_plan(N_FRAMES, rng)
    cobs_frames = [cobs_encode(b) + b"\x00" for b in bodies]
    sync_name, cobs_name = "sync marker + len + CRC (this protocol)", "COBS + CRC"
    print(
        f"{N_FRAMES} SAMPLE frames, {len(plan)} ({CORRUPT_FRACTION:.0%}) with one bit flipped, "
        f"{CHUNK}-byte feeds; {REPEATS} runs of each, interleaved"
    )
    rates: dict[tuple[str, str], float] = {}  # (framing, stream) -> frames/s at the minimum
    sizes: dict[str, float] = {}  # framing -> bytes per frame
    checks: dict[str, tuple[int, int]] = {}  # framing -> (valid frames lost, corrupt accepted)
    for stream, stream_plan in (("clean", {}), ("corrupted", plan)):
        sync_data, cobs_data = build(frames, stream_plan), build(cobs_frames, stream_plan)
        for name, fn, data in ((sync_name, run_sync, sync_data), (cobs_name, run_cobs, cobs_data)):
            got = fn(data)  # the correctness check, on a run of its own
            if not stream_plan:
                assert got == bodies, f"{name}: the clean stream did not decode exactly"
                sizes[name] = len(data) / N_FRAMES
            else:
                lost = lost_valid(got, bodies, plan)
                checks[name] = (lost, len(got) - (N_FRAMES - len(plan) - lost))
        result = compare(
            f"{cobs_name}, {stream}",
            lambda d=cobs_data: run_cobs(d),
            f"{sync_name}, {stream}",
            lambda d=sync_data: run_sync(d),
            repeats=REPEATS,
        )
        print_comparison(result, unit_count=N_FRAMES, unit="frame")
        rates[sync_name, stream] = N_FRAMES / result.subject.best
        rates[cobs_name, stream] = N_FRAMES / result.baseline.best
    for name in (sync_name, cobs_name):
        lost, bad = checks[name]
        print(
            f"  {name}: {rates[name, 'clean'] / 1e3:7.0f} k frames/s clean, "
            f"{rates[name, 'corrupted'] / 1e3:7.0f} k corrupted (at the minimum), valid frames "
            f"lost {lost}, corrupt accepted {bad}, {sizes[name]:.2f} bytes/frame"
        )
    print()
    print("| framing | frames/s, clean | frames/s, 1 % corrupted | valid frames lost to resync |")
    print("|---|---|---|---|")
    for name in (sync_name, cobs_name):
        clean_rate, bad_rate = rates[name, "clean"], rates[name, "corrupted"]
        print(f"| {name} | {clean_rate / 1e3:.0f} k | {bad_rate / 1e3:.0f} k | {checks[name][0]} |")


if __name__ == "__main__":
    main()
