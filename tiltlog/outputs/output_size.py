"""How large a replay's outputs will be, said before any work, and refused above a limit.

A sweep's MCAP holds one message per sample per configuration, its CSV one value: 10⁴
configurations over a 30 s recording of 650 KB make an 826 MB MCAP and a 357 MB CSV. Nobody
should find that out from a full disk, so before writing more than LARGE_OUTPUT_BYTES, replay
says how large the file will be and goes on only with --force.
"""

from __future__ import annotations

from pathlib import Path

from tiltlog.errors import OutputError

LARGE_OUTPUT_BYTES = 1_000_000_000
# Measured on sweeps of simulated recordings (docs/replay.md, "Scale"): a replayed message in
# its zstd chunk, and a CSV value with its comma, at the replay's 9 decimals.
MCAP_BYTES_PER_MESSAGE = 28
CSV_BYTES_PER_VALUE = 12
CSV_BASE_COLUMNS = 7  # time, the acc, gyro and board angles (and unwrapped forms), the truth


def estimated_mcap_bytes(source_bytes: int, n_samples: int, n_series: int) -> int:
    return source_bytes + n_samples * n_series * MCAP_BYTES_PER_MESSAGE


def estimated_csv_bytes(n_samples: int, n_series: int) -> int:
    return n_samples * (CSV_BASE_COLUMNS + n_series) * CSV_BYTES_PER_VALUE


def human_size(n_bytes: float) -> str:
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n_bytes >= size:
            return f"{n_bytes / size:.1f} {unit}"
    return f"{int(n_bytes)} bytes"


def check_output_sizes(inputs, recording, topics, mcap_out: Path | None, csv_out: Path | None,
                       *, force: bool) -> None:  # fmt: skip
    """Raises OutputError for an output estimated above LARGE_OUTPUT_BYTES, unless ``force``."""
    if force:
        return
    n, series = len(inputs.t), len(topics)
    planned = []
    if mcap_out is not None:
        source = Path(recording.path).stat().st_size
        planned.append((mcap_out, estimated_mcap_bytes(source, n, series)))
    if csv_out is not None:
        planned.append((csv_out, estimated_csv_bytes(n, series)))
    for path, size in planned:
        if size > LARGE_OUTPUT_BYTES:
            raise OutputError(
                f"Replay would write about {human_size(size)} to {path} ({series} series × {n} "
                "samples); give --force to write it, or sweep fewer configurations."
            )
