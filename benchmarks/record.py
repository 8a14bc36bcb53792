"""Recorder host cost per sample: StreamDecoder.feed + RecordingWriter.handle (with a flush, i.e.
closed zstd chunk + fsync, every second of data) over a 1 kHz board's byte stream, BESIDE the
floor of mcap's own ``mcap.writer.Writer`` adding the same number of pre-encoded messages (2 per
sample: the /imu and /tilt bodies) in the same run; and resident memory (VmRSS) at the start and
the end of an hour of accelerated 1 kHz data (3.6 M samples), to show it stays flat.

The byte stream is made one second at a time with bp.Encoder (HELLO, 1000 SAMPLEs, a STATUS),
never all in memory; only decode + convert + write are timed. Target: <= 10 us per sample.

    .venv/bin/python benchmarks/record.py            # an hour of data (a few minutes)
    .venv/bin/python benchmarks/record.py --seconds 120
"""

from __future__ import annotations

import argparse
import math
import os
import struct
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a source checkout

from tests.helpers.streams import HELLO  # noqa: E402
from tiltlog.firmware import binary_protocol as bp  # noqa: E402
from tiltlog.recording.session import Session  # noqa: E402
from tiltlog.recording.writer import RecordingWriter  # noqa: E402
from tiltlog.wire.decoder import StreamDecoder  # noqa: E402

RATE = 1000
READ = 16384  # bytes per feed, like a serial read of a backlog


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return math.nan


def seconds_of_stream(enc: bp.Encoder, second: int) -> bytes:
    out = bytearray(enc.hello(dict(HELLO, sample_rate_hz=RATE)) if second == 0 else b"")
    base = second * 1_000_000
    for k in range(RATE):
        t = (base + k * 1000) % (1 << 30)
        ay = int(8192 + 40 * math.sin(k / 50))
        out += enc.sample(
            t,
            struct.pack(bp.RAW_FMT, 10, ay, 14189, -1200, 12 + k % 7, -3, 1),
            30.0 + 0.001 * (k % 11),
        )
    out += enc.status(
        {
            "t_us": t,
            "uptime_ms": second * 1000,
            "samples": (second + 1) * RATE,
            "overruns": 0,
            "i2c_errors": 0,
            "dropped": 0,
            "loop_max_us": 150,
        }
    )
    return bytes(out)


def record(seconds: int, path: Path) -> tuple[float, int, list[tuple[int, float]]]:
    enc = bp.Encoder()
    decoder = StreamDecoder()
    busy = 0.0
    rss = [(0, rss_mb())]
    with RecordingWriter(path, Session(experiment="long")) as writer:
        host = time.time_ns()
        for s in range(seconds):
            data = seconds_of_stream(enc, s)
            t0 = time.perf_counter()
            for i in range(0, len(data), READ):
                writer.handle(decoder.feed(data[i : i + READ]), host)
            writer.flush()
            busy += time.perf_counter() - t0
            host += 1_000_000_000
            if s % 600 == 599 or s == seconds - 1:
                rss.append((s + 1, rss_mb()))
        t0 = time.perf_counter()
        writer.handle(decoder.finish(), host)
        writer.close(decoder.stats)
        busy += time.perf_counter() - t0
        return busy, writer.samples_written, rss


def mcap_floor(samples: int, path: Path) -> float:
    """mcap.writer.Writer adding 2 pre-encoded messages per sample, chunked like ours."""
    import numpy as np
    from mcap.writer import CompressionType, Writer

    from tiltlog.recording import messages  # the very bodies RecordingWriter writes

    n = 1000
    t = np.arange(n) * 1e-3
    raw = np.tile(np.array([10, 8192, 14189, -1200, 12, -3, 1], np.int16), (n, 1))
    imu = messages.imu_messages(
        t,
        np.arange(n) % 65536,
        np.zeros(n, int),
        np.arange(n) * 1000,
        raw,
        np.zeros((n, 3)),
        np.zeros((n, 3)),
        np.zeros(n),
    )
    tilt = messages.tilt_messages(t, t, t, t, t)
    with path.open("wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile="bench", library="bench")
        sid = w.register_schema("s", "jsonschema", b"{}")
        a = w.register_channel("/imu", "json", sid)
        b = w.register_channel("/tilt", "json", sid)
        t0 = time.perf_counter()
        ts = 0
        for k in range(samples):
            j = k % n
            w.add_message(a, ts, imu[j], ts)
            w.add_message(b, ts, tilt[j], ts)
            ts += 1_000_000
        w.finish()
        return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--seconds", type=int, default=3600, help="seconds of 1 kHz data (default: an hour)"
    )
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="tiltlog-bench-") as tmp:
        rec = Path(tmp) / "r.mcap"
        busy, samples, rss = record(args.seconds, rec)
        size = os.path.getsize(rec)
        floor = mcap_floor(samples, Path(tmp) / "floor.mcap")
    per = busy / samples * 1e6
    per_floor = floor / samples * 1e6
    print(f"{samples} samples ({args.seconds} s at {RATE} Hz), recording {size / 1e6:.1f} MB")
    print(
        f"tiltlog decode+convert+write: {per:6.2f} us/sample -> sustains {1e6 / per:9.0f} Hz"
        f"  (target <= 10 us: {'ok' if per <= 10 else 'MISSED'})"
    )
    print(f"mcap Writer floor (2 msgs):   {per_floor:6.2f} us/sample -> {1e6 / per_floor:9.0f} Hz")
    print(f"ratio tiltlog / mcap floor:   {per / per_floor:6.2f}x")
    print(f"headroom at 1 kHz:            {1e6 / per / RATE:6.1f}x real time")
    print("RSS (MB) at seconds of data: " + ", ".join(f"{s}: {m:.1f}" for s, m in rss))
    growth = rss[-1][1] - rss[1][1] if len(rss) > 2 else math.nan
    print(
        f"RSS growth after the first {rss[1][0]} s: {growth:+.1f} MB (end/start "
        f"{rss[-1][1] / rss[0][1]:.2f}x)"
    )


if __name__ == "__main__":
    main()
