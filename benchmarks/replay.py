"""Replay speed, each figure beside a baseline measured in the same run.

Every subject is timed interleaved with its baseline, the same number of repeats, minimum and
median both printed (benchmarks/harness.py).

(a) load: samples/s from a 1 kHz recording into columns (tiltlog.recording.reader's load_samples:
    every /imu/frames chunk's CRC and every frame's CRC-32 checked, tiltlog.recording.mcap_scan),
    beside two floors on the same /imu/frames topic decoded into the same columns: mcap's own
    reader (iter_messages), and an unchecked hand-written chunk and Message Index parser that
    decompresses on all cores. Target >= 1 M samples/s.
(b) filter: ns per sample-configuration for 1 and 100 configurations (tiltlog.kalman, the
    numba path) beside the pure-Python loop of the same model (benchmarks/replay_filter.py).
(c) whole process: `python -m tiltlog replay FILE` of a 2-minute 100 Hz recording, wall
    time, beside the `python -c pass` floor. Target < 1 s.
(Sweeps end to end, an hour at 1 kHz × 100 configurations, memory, tune: benchmarks/sweep.py.)

    .venv/bin/python benchmarks/replay.py [--minutes 3] [--repeats 5]
"""

from __future__ import annotations

import argparse
import base64
import json
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # run from a source checkout
sys.path.insert(0, str(HERE))

import numpy as np  # noqa: E402
from harness import compare, print_comparison  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from replay_filter import python_loop_seconds, recording, sweep_configs  # noqa: E402

from tiltlog.cli.simulate import simulate_to_file  # noqa: E402
from tiltlog.kalman import kalman_filter, numba_available  # noqa: E402
from tiltlog.recording.reader import open_recording  # noqa: E402
from tiltlog.wire import columns  # noqa: E402
from tiltlog.wire.columns import Samples  # noqa: E402


def handwritten_load(path: Path) -> int:
    """The unchecked floor (no CRC checked): from the summary's chunk index, seek to each
    /imu/frames chunk and its Message Index, decompress the chunks on all cores, parse just
    those messages. The rest is tiltlog's own: open_recording (summary, metadata) and the
    columns built from the messages."""
    from concurrent.futures import ThreadPoolExecutor

    import zstandard

    open_recording(path)
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
        channel = next(c for c, ch in summary.channels.items() if ch.topic == "/imu/frames")
        wanted = []
        for chunk in sorted(summary.chunk_indexes, key=lambda c: c.message_start_time):
            index_offset = chunk.message_index_offsets.get(channel)
            if index_offset is None:
                continue
            f.seek(index_offset + 9 + 2)  # opcode, record length, channel id
            (nbytes,) = struct.unpack("<I", f.read(4))
            entries = sorted(struct.iter_unpack("<QQ", f.read(nbytes)))
            f.seek(chunk.chunk_start_offset + 9 + 8 + 8)  # start and end times
            size, _crc, clen = struct.unpack("<QII", f.read(16))
            f.read(clen)  # the compression's name: zstd
            (stored,) = struct.unpack("<Q", f.read(8))
            wanted.append((entries, f.read(stored), size))

    def inflate(item):
        return zstandard.ZstdDecompressor().decompress(item[1], max_output_size=item[2])

    with ThreadPoolExecutor() as pool:
        chunks = list(pool.map(inflate, wanted))
    batches = []
    for (entries, _, _), records in zip(wanted, chunks):
        for _log_time, offset in entries:
            (length,) = struct.unpack_from("<Q", records, offset + 1)
            batches.append(json.loads(records[offset + 31 : offset + 9 + length]))
    frames = b"".join(base64.b64decode(m["sample_frames"]) for m in batches)
    times = b"".join(base64.b64decode(m["sample_device_time_ns"]) for m in batches)
    boots = [np.full(m["sample_count"], m["boot"], np.int32) for m in batches]
    samples = Samples.from_records(
        columns.records(frames), np.frombuffer(times, "<i8"), np.concatenate(boots)
    )
    return len(samples)


def mcap_reader_load(path: Path) -> int:
    """The floor with mcap's own reader: iter_messages over the same /imu/frames topic (its
    chunk and message parsing, no CRC of ours), the batches decoded into the same columns."""
    batches = []
    with path.open("rb") as f:
        for _schema, _channel, message in make_reader(f).iter_messages(topics=["/imu/frames"]):
            batches.append(json.loads(message.data))
    frames = b"".join(base64.b64decode(m["sample_frames"]) for m in batches)
    times = b"".join(base64.b64decode(m["sample_device_time_ns"]) for m in batches)
    boots = [np.full(m["sample_count"], m["boot"], np.int32) for m in batches]
    samples = Samples.from_records(
        columns.records(frames), np.frombuffer(times, "<i8"), np.concatenate(boots)
    )
    return len(samples)


def bench_load(folder: Path, minutes: float, repeats: int) -> None:
    path = folder / "load-1khz.mcap"
    start = time.perf_counter()
    simulate_to_file("long", path, options={"seed": "1", "rate": "1000",
                                             "duration": f"{minutes * 60:g}"})  # fmt: skip
    made = time.perf_counter() - start
    n = len(open_recording(path).load_samples())
    print(f"(a) load: {n} samples ({minutes:g} min at 1 kHz, simulated in {made:.1f} s)")
    assert handwritten_load(path) == n and mcap_reader_load(path) == n

    def ours() -> None:
        open_recording(path).load_samples()

    floors = (
        ("mcap iter_messages('/imu/frames')", lambda: mcap_reader_load(path)),
        ("unchecked hand-written parser", lambda: handwritten_load(path)),
    )
    best = float("inf")
    for name, floor in floors:
        result = compare(name, floor, "tiltlog load_samples (checked)", ours, repeats=repeats)
        print_comparison(result, unit_count=n, unit="sample")
        best = min(best, result.subject.best)
    print(f"    tiltlog: {n / best / 1e6:.2f} M samples/s; target >= 1 M samples/s: "
          f"{'met' if n / best >= 1e6 else 'MISSED'}")  # fmt: skip


def bench_filter(repeats: int) -> None:
    n = 12_000  # the study's long experiment: 2 min at 100 Hz
    acc, rate, dt = recording(n)
    kalman_filter(acc[:8], rate[:8], dt[:8], sweep_configs(2))  # compile or load the cache
    lists = acc.tolist(), rate.tolist(), dt.tolist()
    print(f"\n(b) filter: {n} samples, numba {'on' if numba_available() else 'OFF'}")
    for count in (1, 100):
        configs = sweep_configs(count)
        result = compare(
            "pure Python loop (kalman_reference)",
            lambda c=configs: python_loop_seconds(*lists, c),
            "tiltlog.kalman (numba)",
            lambda c=configs: kalman_filter(acc, rate, dt, c),
            repeats=repeats,
        )
        print(f"  {count} configuration(s):")
        print_comparison(result, unit_count=n * count, unit="sample·configuration")


def bench_process(folder: Path, repeats: int) -> None:
    path = folder / "long-100hz.mcap"
    simulate_to_file("long", path, options={"seed": "1", "duration": "120"})
    python = sys.executable

    def run(args: list[str]):
        return lambda: subprocess.run(args, check=True, stdout=subprocess.DEVNULL, cwd=HERE.parent)

    print("\n(c) whole process, a 2-minute 100 Hz recording:")
    replay = run([python, "-m", "tiltlog", "replay", str(path)])
    floor = run([python, "-c", "pass"])
    result = compare("python -c pass (the floor)", floor, "python -m tiltlog replay FILE", replay,
                     repeats=repeats)  # fmt: skip
    print_comparison(result)
    print(f"    target < 1 s: {'met' if result.subject.best < 1.0 else 'MISSED'}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=3.0, help="length of the 1 kHz file")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        bench_load(folder, args.minutes, args.repeats)
        bench_filter(max(2, args.repeats // 2))
        bench_process(folder, args.repeats)


if __name__ == "__main__":
    main()
