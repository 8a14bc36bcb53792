"""Replay speed, each figure beside a baseline measured in the same run.

(a) load: samples/s from a 1 kHz recording into columns (tiltlog.recording.reader's load_samples:
    every /imu/frames chunk's CRC and every frame's CRC-32 checked, tiltlog.recording.mcap_scan),
    beside two baselines: an unchecked hand-written chunk and Message Index parser that
    decompresses on all cores (the floor the checks cost against), and mcap's
    iter_messages(topics=["/imu"]) with json.loads per message (the per-sample JSON topic).
    Target >= 1 M samples/s.
(b) filter: ns per sample-configuration for 1 and 100 configurations (tiltlog.kalman, the
    numba path) beside the pure-Python loop of the same model (benchmarks/replay_filter.py).
(c) whole process: `python -m tiltlog replay FILE` of a 2-minute 100 Hz recording, wall
    time, beside the `python -c pass` floor. Target < 1 s.

    .venv/bin/python benchmarks/replay.py [--minutes 3]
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
from mcap.reader import make_reader  # noqa: E402
from replay_filter import best_seconds, python_loop_seconds, recording, sweep_configs  # noqa: E402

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


def bench_load(folder: Path, minutes: float) -> None:
    path = folder / "load-1khz.mcap"
    start = time.perf_counter()
    simulate_to_file("long", path, options={"seed": "1", "rate": "1000",
                                             "duration": f"{minutes * 60:g}"})  # fmt: skip
    made = time.perf_counter() - start
    n = len(open_recording(path).load_samples())
    print(f"(a) load: {n} samples ({minutes:g} min at 1 kHz, simulated in {made:.1f} s)")
    ours = best_seconds(lambda: open_recording(path).load_samples(), 5)

    def baseline() -> int:
        count = 0
        with path.open("rb") as f:
            for _schema, _channel, message in make_reader(f).iter_messages(topics=["/imu"]):
                json.loads(message.data)
                count += 1
        return count

    assert handwritten_load(path) == n
    handwritten = best_seconds(lambda: handwritten_load(path), 5)
    start = time.perf_counter()
    assert baseline() == n
    theirs = time.perf_counter() - start
    print(f"    tiltlog open_recording().load_samples()  {n / ours / 1e6:8.2f} M samples/s "
          f"({ours * 1e3:.0f} ms, best of 5)")  # fmt: skip
    print(f"    unchecked hand-written parsing (floor)   {n / handwritten / 1e6:8.2f} M samples/s "
          f"({handwritten * 1e3:.0f} ms, best of 5): the checks cost "
          f"{ours / handwritten:.2f}x its time")  # fmt: skip
    print(f"    mcap iter_messages('/imu') + json.loads  {n / theirs / 1e6:8.3f} M samples/s "
          f"({theirs * 1e3:.0f} ms)")  # fmt: skip
    print(f"    ratio {theirs / ours:.0f}x; target >= 1 M samples/s: "
          f"{'met' if n / ours >= 1e6 else 'MISSED'}")  # fmt: skip


def bench_filter() -> None:
    n = 12_000  # the study's long experiment: 2 min at 100 Hz
    acc, rate, dt = recording(n)
    kalman_filter(acc[:8], rate[:8], dt[:8], sweep_configs(2))  # compile or load the cache
    lists = acc.tolist(), rate.tolist(), dt.tolist()
    print(f"\n(b) filter: {n} samples, numba {'on' if numba_available() else 'OFF'}")
    for count in (1, 100):
        configs = sweep_configs(count)
        elements = n * count
        pure = python_loop_seconds(*lists, configs) / elements * 1e9
        fast = best_seconds(lambda c=configs: kalman_filter(acc, rate, dt, c), 20) / elements * 1e9
        print(f"    {count:>3} config(s): {fast:7.2f} ns/sample-config, pure Python "
              f"{pure:7.1f} ns: {pure / fast:5.0f}x")  # fmt: skip


def wall(args: list[str], repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        subprocess.run(args, check=True, stdout=subprocess.DEVNULL, cwd=HERE.parent)
        best = min(best, time.perf_counter() - start)
    return best


def bench_process(folder: Path) -> None:
    path = folder / "long-100hz.mcap"
    simulate_to_file("long", path, options={"seed": "1", "duration": "120"})
    python = sys.executable
    floor = wall([python, "-c", "pass"], 5)
    replay = wall([python, "-m", "tiltlog", "replay", str(path)], 5)
    print("\n(c) whole process, best of 5, a 2-minute 100 Hz recording:")
    print(f"    python -m tiltlog replay FILE   {replay:6.3f} s")
    print(f"    python -c pass (the floor)          {floor:6.3f} s   ratio {replay / floor:.0f}x")
    print(f"    target < 1 s: {'met' if replay < 1.0 else 'MISSED'}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=3.0, help="length of the 1 kHz file")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        bench_load(folder, args.minutes)
        bench_filter()
        bench_process(folder)


if __name__ == "__main__":
    main()
