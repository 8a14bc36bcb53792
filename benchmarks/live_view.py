"""Recorder host cost per sample with a live Foxglove view (tiltlog.recording.live_view) and a
real client connected and reading (tests/js/ws_client.mjs), BESIDE the baseline, the same
recording without a view, in the same run: StreamDecoder.feed + RecordingWriter.handle (+ a
flush, i.e. closed zstd chunk + fsync, every second of data) over a 1 kHz board's byte stream,
the two interleaved with benchmarks/harness.py (the same repeats, after one warm-up run of
each); min and median of each and their ratios are printed. The stream is built once, before
any timing, with benchmarks/record.py's seconds_of_stream; a run is one whole recording of it
(opening the file, decode + convert + write + the view's thinning and logging, closing it).

    .venv/bin/python benchmarks/live_view.py                 # 20 s of 1 kHz data, 5 repeats
    .venv/bin/python benchmarks/live_view.py --seconds 60 --repeats 7
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a source checkout

from harness import compare, print_comparison  # noqa: E402

from benchmarks.record import RATE, READ, seconds_of_stream  # noqa: E402
from tests.helpers.realclients import JS_DIR, _node  # noqa: E402
from tiltlog.firmware import binary_protocol as bp  # noqa: E402
from tiltlog.recording.live_view import LiveView  # noqa: E402
from tiltlog.recording.session import Session  # noqa: E402
from tiltlog.recording.writer import RecordingWriter  # noqa: E402
from tiltlog.wire.decoder import StreamDecoder  # noqa: E402


def record(seconds: list[bytes], path: Path, listener) -> int:
    """Records the stream into path (listener: the view's send, or None); the samples written."""
    decoder = StreamDecoder()
    with RecordingWriter(path, Session(experiment="long")) as writer:
        writer.listener = listener
        host = time.time_ns()
        for data in seconds:
            for i in range(0, len(data), READ):
                writer.handle(decoder.feed(data[i : i + READ]), host)
            writer.flush()
            host += 1_000_000_000
        writer.handle(decoder.finish(), host)
        writer.close(decoder.stats)
        return writer.samples_written


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=int, default=20, help="seconds of 1 kHz data")
    parser.add_argument("--repeats", type=int, default=5, help="runs of each, interleaved")
    args = parser.parse_args()
    enc = bp.Encoder()
    stream = [seconds_of_stream(enc, s) for s in range(args.seconds)]
    view = LiveView.start("127.0.0.1:0")
    with tempfile.TemporaryDirectory(prefix="tiltlog-bench-") as tmp:
        seen = Path(tmp) / "client.jsonl"
        client = subprocess.Popen(
            [_node(), "ws_client.mjs", "--url", view.url, "--timeout", "3600"],
            cwd=JS_DIR,
            stdout=seen.open("w"),
        )
        try:
            deadline = time.monotonic() + 30
            while b'"subscribed"' not in seen.read_bytes():
                if time.monotonic() > deadline or client.poll() is not None:
                    raise SystemExit("the client did not subscribe within 30 s")
                time.sleep(0.05)
            in_send = [0.0]  # seconds spent in the view's send, on the recorder's thread

            def send(topic, log_times, bodies):
                t0 = time.perf_counter()
                view.send(topic, log_times, bodies)
                in_send[0] += time.perf_counter() - t0

            out = Path(tmp) / "r.mcap"
            samples = record(stream, out, None)  # warm-up runs: imports, caches, the client
            assert record(stream, out, send) == samples, "the view changed what was recorded"
            in_send[0] = 0.0
            result = compare(
                "without a view",
                lambda: record(stream, out, None),
                "view + 1 client",
                lambda: record(stream, out, send),
                repeats=args.repeats,
                warmup=False,
            )
            time.sleep(0.5)  # what is still queued reaches the client
            received = seen.read_bytes().count(b'"kind":"message"')
        finally:
            view.stop()
            client.kill()
            client.wait()
    print(
        f"{samples} samples a run ({args.seconds} s at {RATE} Hz), {args.repeats} runs of each, "
        "interleaved"
    )
    print_comparison(result, unit_count=samples, unit="sample", scale=1e6, scale_name="us")
    for timing in (result.baseline, result.subject):
        print(
            f"  {timing.name}: {samples / timing.best:8.0f} Hz (min), "
            f"{samples / timing.median:8.0f} Hz (median)"
        )
    print(f"of which in the view's send: {in_send[0] / args.repeats / samples * 1e6:.2f} us/sample")
    # At many times real time the client's bounded queue overflows and the SDK drops the oldest
    # (as it would for a slow client); in real time at 1 kHz a reading client gets them all.
    print(
        f"the client received {received} messages ({received / (args.repeats + 1):.0f} a run of "
        f"{args.seconds} s of data, recorded in well under that: the rest dropped from its queue)"
    )


if __name__ == "__main__":
    main()
