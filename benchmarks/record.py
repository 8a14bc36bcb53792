"""Recorder host cost per sample, each figure beside its floor, timed in one process with
benchmarks/harness.py (interleaved, the same repeats, minimum and median, ratio of each).

1. Decode + convert + write: StreamDecoder.feed + RecordingWriter.handle (with a flush, i.e. a
   closed zstd chunk + fsync, every second of data) over a 1 kHz board's byte stream fed in
   16 KB reads, BESIDE the floor of mcap's own ``mcap.writer.Writer`` adding the same number
   of pre-encoded messages (2 per sample: the /imu and /tilt bodies).
2. A port that hands over 64 bytes at a time, as a USB full-speed CDC port does: a whole
   ``record_session`` on a pty that a fake board in another process feeds at 1 kHz, in real
   time, in 64-byte writes. The recorder's CPU seconds per sample (this process only: the fake
   board is another), in two comparisons: (a) its batched reads (tiltlog.record.BATCH_WAIT_S)
   beside reading whatever is waiting at once (BATCH_WAIT_S = 0, how it read first); (b) the
   batches of samples written together, up to tiltlog.record.WRITE_EVERY_S (subject), beside
   each read's batch written as it came (WRITE_EVERY_S = 0, the recorder before). Target:
   <= 10 us per sample.
3. Resident memory (VmRSS) over a long run of part 1 (``--memory-seconds`` of data, made one
   second at a time and never all in memory), sampled every tenth of it: the growth after the
   first tenth (chunk buffers, zstd and numpy caches are warm by then) says whether it stays
   flat. Runs shorter than 10 s of data give no figure (too few points to tell).

    .venv/bin/python benchmarks/record.py
    .venv/bin/python benchmarks/record.py --seconds 60 --pty-seconds 5 --memory-seconds 3600
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import os
import select
import struct
import sys
import tempfile
import time
import tty
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a source checkout
sys.path.insert(0, str(Path(__file__).resolve().parent))

from harness import Comparison, Timing, compare, print_comparison  # noqa: E402

from tests.helpers.streams import HELLO  # noqa: E402
from tiltlog import record as record_module  # noqa: E402
from tiltlog.firmware import binary_protocol as bp  # noqa: E402
from tiltlog.recording.session import Session  # noqa: E402
from tiltlog.recording.writer import RecordingWriter  # noqa: E402
from tiltlog.wire.decoder import StreamDecoder  # noqa: E402

RATE = 1000
READ = 16384  # bytes per feed, like a serial read of a backlog
PACKET = 64  # bytes per write of the fake board: one USB full-speed bulk packet
BATCH_S = record_module.BATCH_WAIT_S  # the recorder's own wait, before any run changes it


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return math.nan


def sample_frames(enc: bp.Encoder, first: int, count: int) -> bytearray:
    out = bytearray()
    for k in range(first, first + count):
        t = (k * 1000) % (1 << 30)
        ay = int(8192 + 40 * math.sin(k / 50))
        raw = struct.pack(bp.RAW_FMT, 10, ay, 14189, -1200, 12 + k % 7, -3, 1)
        out += enc.sample(t, raw, 30.0 + 0.001 * (k % 11))
    return out


def status_frame(enc: bp.Encoder, second: int) -> bytes:
    t = (second * 1_000_000 + 999_000) % (1 << 30)
    return bytes(
        enc.status(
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
    )


def seconds_of_stream(enc: bp.Encoder, second: int) -> bytes:
    out = bytearray(enc.hello(dict(HELLO, sample_rate_hz=RATE)) if second == 0 else b"")
    out += sample_frames(enc, second * RATE, RATE)
    out += status_frame(enc, second)
    return bytes(out)


# ---- 1. decode + convert + write -------------------------------------------------------------


def record(seconds: int, path: Path, rss: list | None = None) -> int:
    """Decodes and writes `seconds` of stream; returns samples. Only this is timed (the stream
    is made beforehand by the caller's cache, see main)."""
    enc = bp.Encoder()
    decoder = StreamDecoder()
    every = max(1, seconds // 10)
    with RecordingWriter(path, Session(experiment="long")) as writer:
        host = time.time_ns()
        for s in range(seconds):
            data = seconds_of_stream(enc, s)
            for i in range(0, len(data), READ):
                writer.handle(decoder.feed(data[i : i + READ]), host)
            writer.flush()
            host += 1_000_000_000
            if rss is not None and (s + 1) % every == 0:
                rss.append((s + 1, rss_mb()))
        writer.handle(decoder.finish(), host)
        writer.close(decoder.stats)
        return writer.samples_written


def recorder_on_stream(chunks: list[bytes], path: Path) -> int:
    """RecordingWriter.handle(StreamDecoder.feed(chunk)) over pre-made chunks, flushing at
    every second of data (each chunk list entry is one second, cut in READ-byte feeds)."""
    decoder = StreamDecoder()
    with RecordingWriter(path, Session(experiment="long")) as writer:
        host = time.time_ns()
        for second in chunks:
            for i in range(0, len(second), READ):
                writer.handle(decoder.feed(second[i : i + READ]), host)
            writer.flush()
            host += 1_000_000_000
        writer.handle(decoder.finish(), host)
        writer.close(decoder.stats)
        return writer.samples_written


def mcap_floor(samples: int, path: Path) -> None:
    """mcap.writer.Writer adding 2 pre-encoded messages per sample."""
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
        ts = 0
        for k in range(samples):
            j = k % n
            w.add_message(a, ts, imu[j], ts)
            w.add_message(b, ts, tilt[j], ts)
            ts += 1_000_000
        w.finish()


# ---- 2. a pty fed 64 bytes at a time ---------------------------------------------------------


def fake_board(master: int, stop) -> None:
    """A 1 kHz board on the pty's master: answers GET_INFO (HELLO, ACK), START and STOP (ACK),
    and while streaming makes a sample each millisecond of wall time and a STATUS each second,
    all written PACKET bytes at a time as they become due."""
    enc = bp.Encoder()
    reader = bp.FrameReader()
    pending = bytearray()
    streaming, t0, made = False, 0.0, 0
    while not stop.is_set():
        readable, _, _ = select.select([master], [], [], 0.0005)
        if readable:
            for ftype, seq, _payload in reader.feed(os.read(master, 4096)):
                if ftype == bp.CMD_GET_INFO:
                    pending += enc.hello(dict(HELLO, sample_rate_hz=RATE))
                elif ftype == bp.CMD_START and not streaming:
                    streaming, t0, made = True, time.monotonic(), 0
                elif ftype == bp.CMD_STOP:
                    streaming = False
                pending += enc.ack(ftype, seq)
        if streaming:
            due = int((time.monotonic() - t0) * RATE)
            while made < due:
                pending += sample_frames(enc, made, 1)
                made += 1
                if made % RATE == 0:
                    pending += status_frame(enc, made // RATE - 1)
        while pending:
            sent = os.write(master, bytes(pending[:PACKET]))
            del pending[:sent]


def record_on_pty(
    seconds: float, path: Path, batch_s: float, write_s: float | None = None
) -> tuple[float, int]:
    """(CPU seconds of this process, samples) for a recording of `seconds` from a fake board
    on a fresh pty, with the recorder's BATCH_WAIT_S set to batch_s and its WRITE_EVERY_S to
    write_s (None: as it is)."""
    master, slave = os.openpty()
    tty.setraw(slave)
    context = multiprocessing.get_context("fork")
    stop = context.Event()
    board = context.Process(target=fake_board, args=(master, stop), daemon=True)
    board.start()
    saved = record_module.BATCH_WAIT_S, record_module.WRITE_EVERY_S
    record_module.BATCH_WAIT_S = batch_s
    if write_s is not None:
        record_module.WRITE_EVERY_S = write_s
    try:
        cpu = time.process_time()
        result = record_module.record_session(
            record_module.RecordOptions(
                port=os.ttyname(slave), output=path, duration_s=seconds, force=True
            )
        )
        cpu = time.process_time() - cpu
    finally:
        record_module.BATCH_WAIT_S, record_module.WRITE_EVERY_S = saved
        stop.set()
        board.join(5)
        os.close(master)
        os.close(slave)
    return cpu, result.samples


# ---- main -------------------------------------------------------------------------------------


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=int, default=60, help="1 kHz data per run (part 1)")
    parser.add_argument("--pty-seconds", type=float, default=5.0, help="real time per run (2)")
    parser.add_argument(
        "--memory-seconds", type=int, default=600, help="1 kHz data for the RSS figure (3)"
    )
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="tiltlog-bench-") as tmp:
        tmp = Path(tmp)
        enc = bp.Encoder()
        stream = [seconds_of_stream(enc, s) for s in range(args.seconds)]
        samples = args.seconds * RATE

        print(f"1. decode + convert + write, {samples} samples ({args.seconds} s at {RATE} Hz)")
        result = compare(
            "mcap Writer floor (2 msgs/sample)",
            lambda: mcap_floor(samples, tmp / "floor.mcap"),
            "tiltlog decode+convert+write",
            lambda: recorder_on_stream(stream, tmp / "r.mcap"),
            repeats=args.repeats,
        )
        print_comparison(result, unit_count=samples, unit="sample", scale=1e6, scale_name="us")
        print(f"  recording {os.path.getsize(tmp / 'r.mcap') / 1e6:.1f} MB")

        print(
            f"\n2. record_session on a pty fed {PACKET} bytes at a time, {args.pty_seconds:g} s "
            f"at {RATE} Hz, CPU seconds of the recorder (wall time is the data's own)"
        )
        cpu: dict[str, list[float]] = {}
        counts: list[int] = []

        def run(name: str, batch_s: float, write_s: float | None = None):
            def call() -> None:
                seconds, n = record_on_pty(args.pty_seconds, tmp / f"{name}.mcap", batch_s, write_s)
                cpu.setdefault(name, []).append(seconds)
                counts.append(n)

            return call

        repeats = max(3, args.repeats // 2)

        def pty_comparison(label: str, baseline: tuple, subject: tuple) -> None:
            """baseline and subject: (name, key, BATCH_WAIT_S, WRITE_EVERY_S or None)."""
            (base_name, base_key, *base_settings), (subj_name, subj_key, *subj_settings) = (
                baseline,
                subject,
            )
            compare(
                base_name,
                run(base_key, *base_settings),
                subj_name,
                run(subj_key, *subj_settings),
                repeats=repeats,
                warmup=False,
            )
            print(f"  ({label})")
            print_comparison(
                Comparison(
                    Timing(f"{base_name}, CPU", tuple(cpu[base_key])),
                    Timing(f"{subj_name}, CPU", tuple(cpu[subj_key])),
                ),
                unit_count=min(counts),
                unit="sample",
                scale=1e6,
                scale_name="us",
            )

        batched = f"reads batched ({BATCH_S * 1e3:g} ms), each written at once"
        pty_comparison(
            "a", ("reads as they come", "come", 0.0, 0.0), (batched, "read", BATCH_S, 0.0)
        )
        pty_comparison(
            "b",
            (batched, "read2", BATCH_S, 0.0),
            (
                f"reads batched, written every {record_module.WRITE_EVERY_S * 1e3:g} ms",
                "held",
                BATCH_S,
                None,
            ),
        )

        print(f"\n3. resident memory over {args.memory_seconds} s of 1 kHz data")
        rss = [(0, rss_mb())]
        record(args.memory_seconds, tmp / "long.mcap", rss)
        print("  RSS (MB) at seconds of data: " + ", ".join(f"{s}: {m:.1f}" for s, m in rss))
        if args.memory_seconds >= 10 and len(rss) >= 3:
            growth = rss[-1][1] - rss[1][1]
            span = rss[-1][0] - rss[1][0]
            print(
                f"  growth after the first tenth ({rss[1][0]} s): {growth:+.1f} MB over the "
                f"next {span} s of data ({growth / span * 3600:+.1f} MB per hour at that pace)"
            )
        else:
            print("  no growth figure: fewer than 10 s of data give too few points to tell")


if __name__ == "__main__":
    main()
