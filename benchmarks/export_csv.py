"""Export throughput: `tiltlog export --csv` against pandas' own `DataFrame.to_csv`.

Records a 100 000-sample file at 1 kHz (the protocol's encoder, no hardware), then times
export_csv (reading the file, building the table, writing the CSV) against the baseline,
pandas writing the same table with `to_csv(float_format="%.9g", na_rep="NA")` (write only),
and reading + building the table (build_table) against the same baseline; each pair with
benchmarks/harness.py (interleaved, REPEATS runs each; min and median of both and the ratio of
each). Prints rows/s, the ratios, and what an hour at 1 kHz (3.6 M rows) would take.

    .venv/bin/python benchmarks/export_csv.py
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a source checkout

from harness import compare, print_comparison  # noqa: E402

from tests.helpers.streams import board_stream  # noqa: E402
from tiltlog.outputs.export import ExportOptions, build_table, export_csv  # noqa: E402
from tiltlog.recording.reader import open_recording  # noqa: E402
from tiltlog.recording.session import Session  # noqa: E402
from tiltlog.recording.writer import RecordingWriter  # noqa: E402
from tiltlog.wire.decoder import StreamDecoder  # noqa: E402

N_SAMPLES = 100_000
HOUR_ROWS = 3_600_000
REPEATS = 5  # pandas' to_csv takes seconds a run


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


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "bench.mcap"
        record(src, N_SAMPLES)
        out = Path(tmp) / "out.csv"
        options = ExportOptions(force=True)
        table = build_table(open_recording(src))
        rows, columns = table.shape
        assert rows == N_SAMPLES, f"the table has {rows} rows, not {N_SAMPLES}"
        assert export_csv(src, out, options=options).rows == N_SAMPLES

        def baseline() -> None:
            table.to_csv(Path(tmp) / "pd.csv", index=False, float_format="%.9g", na_rep="NA")

        baseline_name = "baseline to_csv('%.9g'), write only"
        print(f"{N_SAMPLES} rows x {columns} columns; {REPEATS} runs of each, interleaved")
        whole = compare(
            baseline_name,
            baseline,
            "export_csv (read + table + write)",
            lambda: export_csv(src, out, options=options),
            repeats=REPEATS,
        )
        print_comparison(whole, unit_count=N_SAMPLES, unit="row", scale=1e6, scale_name="us")
        part = compare(
            baseline_name,
            baseline,
            "of which reading + table",
            lambda: build_table(open_recording(src)),
            repeats=REPEATS,
        )
        print_comparison(part, unit_count=N_SAMPLES, unit="row", scale=1e6, scale_name="us")
    for name, timing in (("export_csv", whole.subject), ("baseline", whole.baseline)):
        print(
            f"  {name}: {N_SAMPLES / timing.best:8.0f} rows/s (min), "
            f"{N_SAMPLES / timing.median:8.0f} rows/s (median)"
        )
    print(
        f"  export_csv is {1 / whole.ratio_best:.1f}x as fast as the baseline (min), "
        f"{1 / whole.ratio_median:.1f}x (median)"
    )
    print(
        f"  an hour at 1 kHz: about {HOUR_ROWS * whole.subject.best / N_SAMPLES:.0f} s (min), "
        f"{HOUR_ROWS * whole.subject.median / N_SAMPLES:.0f} s (median)"
    )


if __name__ == "__main__":
    main()
