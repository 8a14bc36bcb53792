"""Export throughput: `tiltlog export --csv` against pandas' own `DataFrame.to_csv`.

Records a 100 000-sample file at 1 kHz (the protocol's encoder, no hardware), then times
export_csv (reading the file, building the table, writing the CSV) and, as the baseline,
writing the same table with `to_csv(float_format="%.9g", na_rep="NA")`. Prints rows/s, the
ratio, and what an hour at 1 kHz (3.6 M rows) would take.

    .venv/bin/python benchmarks/export_csv.py
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a source checkout

from tests.helpers.streams import board_stream  # noqa: E402
from tiltlog.outputs.export import ExportOptions, build_table, export_csv  # noqa: E402
from tiltlog.recording.reader import open_recording  # noqa: E402
from tiltlog.recording.session import Session  # noqa: E402
from tiltlog.recording.writer import RecordingWriter  # noqa: E402
from tiltlog.wire.decoder import StreamDecoder  # noqa: E402

N_SAMPLES = 100_000
HOUR_ROWS = 3_600_000


def record(path: Path, n: int) -> None:
    data, _ = board_stream(n, rate_hz=1000, truth=True, text=False)
    decoder = StreamDecoder()
    host = 1_765_000_000_000_000_000
    with RecordingWriter(path, Session()) as writer:
        for i in range(0, len(data), 65536):
            writer.handle(decoder.feed(data[i : i + 65536]), host)
            host += 10_000_000
        writer.handle(decoder.finish(), host)
        writer.close(decoder.stats)


def best_of(repeats: int, fn) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "bench.mcap"
        record(src, N_SAMPLES)
        out = Path(tmp) / "out.csv"
        options = ExportOptions(force=True)
        ours = best_of(3, lambda: export_csv(src, out, options=options))
        table = build_table(open_recording(src))
        columns = len(table.columns)
        build = best_of(3, lambda: build_table(open_recording(src)))
        baseline = best_of(
            1, lambda: table.to_csv(Path(tmp) / "pd.csv", index=False, float_format="%.9g")
        )
    print(f"{N_SAMPLES} rows x {columns} columns")
    print(f"  export_csv (read + table + write): {N_SAMPLES / ours:10.0f} rows/s  ({ours:.2f} s)")
    print(f"  of which reading + table:          {N_SAMPLES / build:10.0f} rows/s  ({build:.2f} s)")
    print(f"  baseline to_csv('%.9g'), write only: {N_SAMPLES / baseline:8.0f} rows/s")
    print(f"  ratio export_csv / baseline: {baseline / ours:.1f}x")
    print(f"  an hour at 1 kHz: about {HOUR_ROWS * ours / N_SAMPLES:.0f} s")


if __name__ == "__main__":
    main()
