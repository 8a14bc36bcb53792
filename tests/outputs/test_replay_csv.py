"""tiltlog replay --csv: a column name means one thing in every tiltlog CSV (the same values as
export's column of that name), every column is documented, and OUT.configs.csv says which
configuration each replay_* column is, exactly enough to reproduce it (real Rscript reads it)."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tests.helpers.realclients import check_csv_in_r, rscript
from tiltlog.cli.simulate import simulate_to_file
from tiltlog.errors import OutputError
from tiltlog.estimation.angles import wrapped_difference
from tiltlog.estimation.baselines import ComplementaryConfig, complementary_filter
from tiltlog.estimation.sweep import kalman_grid
from tiltlog.kalman import KalmanConfig, kalman_filter
from tiltlog.outputs.export import export_csv
from tiltlog.outputs.replay_run import ReplayRequest, run_replay
from tiltlog.recording.reader import open_recording
from tiltlog.replay import ReplayOptions, prepare, replay_recording

ROOT = Path(__file__).resolve().parents[2]
CONFIG_COLUMNS = ["column", "topic", "filter", "q_angle", "q_bias", "r_measure", "alpha",
                  "precision", "unwrapped", "is_default"]  # fmt: skip


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    """30 rpm for 6 s after 2 s at rest: the angle passes ±180° three times."""
    path = tmp_path_factory.mktemp("wheel") / "w.mcap"
    simulate_to_file("wheel", path, options={"seed": "1", "duration": "8"})
    return path


@pytest.fixture(scope="module")
def reset(tmp_path_factory):
    """`tiltlog simulate steps --faults reset:2.5`: two boots, each with its own calibration."""
    path = tmp_path_factory.mktemp("reset") / "r.mcap"
    simulate_to_file("steps", path, options={"seed": "1", "faults": "reset:2.5"})
    return path


def _replay_csv(path: Path, out: Path, options: ReplayOptions, force: bool = False) -> Path:
    run_replay(
        ReplayRequest(files=(path,), options=options, csv_out=out, force=force),
        show_progress=False,
    )
    return out


def _read(path: Path) -> pd.DataFrame:
    return pd.read_csv(path)


PARAMETERS = ("q_angle", "q_bias", "r_measure", "alpha")


def _read_configs(path: Path) -> pd.DataFrame:
    """The parameters parsed by Python's float(), correctly rounded (pandas 2's fast parser
    may be one ulp off), to check they read back exactly."""
    table = pd.read_csv(path, dtype={name: str for name in PARAMETERS})
    for name in PARAMETERS:
        table[name] = [float(v) if isinstance(v, str) else np.nan for v in table[name]]
    return table


# ---- item: one column name, one meaning ----
def test_on_a_wheel_a_column_export_writes_holds_the_same_series_in_replays_csv(wheel, tmp_path):
    options = ReplayOptions(filters=("kalman", "complementary"))
    replayed = _read(_replay_csv(wheel, tmp_path / "w.csv", options))
    export_csv(wheel, tmp_path / "export.csv")
    exported = _read(tmp_path / "export.csv")
    assert list(replayed.columns) == [
        "time_s", "angle_acc_deg", "angle_acc_unwrapped_deg", "angle_gyro_deg",
        "angle_board_kalman_deg", "angle_board_kalman_unwrapped_deg", "truth_angle_deg",
        "replay_kalman_unwrapped_deg", "replay_complementary_unwrapped_deg",
    ]  # fmt: skip
    shared = [c for c in replayed.columns if c in exported.columns]
    assert shared == ["time_s", "angle_acc_deg", "angle_gyro_deg", "angle_board_kalman_deg",
                      "truth_angle_deg"]  # fmt: skip
    for column in shared:  # the same text in both files, so the same numbers
        assert np.array_equal(replayed[column], exported[column]), column
    # the wrapped angles stay in [-180, 180); the unwrapped ones are the same angles, continuous
    for name in ("angle_acc", "angle_board_kalman"):
        wrapped, unwrapped = replayed[f"{name}_deg"], replayed[f"{name}_unwrapped_deg"]
        assert wrapped.min() >= -180 and wrapped.max() < 180 and np.ptp(wrapped) > 350
        assert unwrapped.max() > 720 and np.abs(np.diff(unwrapped)).max() < 10
        np.testing.assert_allclose(wrapped_difference(unwrapped, wrapped), 0, atol=2e-6)
    # the unwrapped columns are the series replay scored, to the 9 (board: 6) decimals written
    result = replay_recording(prepare(open_recording(wheel)), options)
    for column, estimate, atol in (
        ("angle_acc_unwrapped_deg", "acc", 5e-10),
        ("angle_board_kalman_unwrapped_deg", "board", 5e-7),
        ("replay_kalman_unwrapped_deg", "kalman", 5e-10),
        ("replay_complementary_unwrapped_deg", "complementary", 5e-10),
    ):
        np.testing.assert_allclose(replayed[column], result.estimates[estimate], rtol=0,
                                   atol=atol + 1e-12)  # fmt: skip


def test_without_unwrapping_the_names_are_exports_and_so_are_the_values(reset, tmp_path):
    replayed = _read(_replay_csv(reset, tmp_path / "r.csv", ReplayOptions()))
    export_csv(reset, tmp_path / "export.csv")
    exported = _read(tmp_path / "export.csv")
    assert list(replayed.columns) == ["time_s", "angle_acc_deg", "angle_gyro_deg",
                                      "angle_board_kalman_deg", "truth_angle_deg",
                                      "replay_kalman_deg"]  # fmt: skip
    for column in replayed.columns[:-1]:
        assert np.array_equal(replayed[column], exported[column]), column


def _documented_patterns() -> list[re.Pattern]:
    """The replay CSV's column names listed in docs/export.md (NN: two digits, …: anything)."""
    doc = (ROOT / "docs" / "export.md").read_text(encoding="utf-8")
    section = doc[doc.index("## Replay's CSV") :]
    section = section[: section.index("`OUT.configs.csv` (named")]
    names = re.findall(r"^\| `([^`]+)` \|", section, flags=re.M)
    assert "replay_kalman_NN_deg" in names
    return [
        re.compile(re.escape(n).replace("NN", r"\d{2}").replace("…", ".+") + r"\Z") for n in names
    ]


def test_every_replay_csv_column_is_documented(wheel, reset, tmp_path):
    patterns = _documented_patterns()
    sweep = ReplayOptions(configs=kalman_grid("0.001,0.01", None, None),
                          filters=("kalman", "complementary"))  # fmt: skip
    columns = set()
    for i, (path, options) in enumerate(
        [(wheel, sweep), (reset, sweep), (reset, ReplayOptions()), (wheel, ReplayOptions())]
    ):
        columns |= set(_read(_replay_csv(path, tmp_path / f"{i}.csv", options)).columns)
        configs = _read_configs(tmp_path / f"{i}.configs.csv")
        assert list(configs.columns) == CONFIG_COLUMNS
    expected = {"replay_kalman_01_unwrapped_deg", "replay_kalman_00_deg", "replay_kalman_deg"}
    assert expected <= columns
    undocumented = [c for c in sorted(columns) if not any(p.match(c) for p in patterns)]
    assert not undocumented
    doc = (ROOT / "docs" / "export.md").read_text(encoding="utf-8")
    for name in CONFIG_COLUMNS:
        assert f"`{name}`" in doc[doc.index("`OUT.configs.csv` (named") :], name


# ---- item: which configuration each replay_* column is ----
def _reproduce(inputs, row) -> np.ndarray:
    """The column a configs row describes, recomputed with its parameters, boot by boot."""
    parts = []
    for span in inputs.spans:
        acc, rate, dt = (a[span.lo : span.hi] for a in (inputs.acc_angle, inputs.gyro_rate,
                                                        inputs.dt))  # fmt: skip
        if row["filter"] == "kalman":
            config = KalmanConfig(q_angle=row["q_angle"], q_bias=row["q_bias"],
                                  r_measure=row["r_measure"])  # fmt: skip
            angle = kalman_filter(acc, rate, dt, config, precision=row["precision"],
                                  unwrap_output=bool(row["unwrapped"])).angle[0]  # fmt: skip
        else:
            angle = complementary_filter(acc, rate, dt, ComplementaryConfig(alpha=row["alpha"]),
                                         unwrap_output=bool(row["unwrapped"]))  # fmt: skip
        parts.append(np.asarray(angle, np.float64))
    return np.concatenate(parts)


@pytest.mark.parametrize("case", ["sweep", "wheel_float32"])
def test_every_replay_column_has_a_configs_row_that_reproduces_it(case, wheel, reset, tmp_path):
    if case == "sweep":  # two boots; a log range whose values are not short decimals
        path = reset
        grid = kalman_grid("1e-4:1e-2:5log", "0.003,0.03", None)
        options = ReplayOptions(configs=grid, filters=("kalman", "complementary"), alpha=0.95)
    else:
        path, grid = wheel, (KalmanConfig(),)
        options = ReplayOptions(configs=grid, filters=("kalman", "complementary"),
                                precision="float32")  # fmt: skip
    series = _read(_replay_csv(path, tmp_path / "s.csv", options))
    configs = _read_configs(tmp_path / "s.configs.csv")
    assert list(configs.columns) == CONFIG_COLUMNS
    replay_cols = [c for c in series.columns if c.startswith("replay_")]
    assert sorted(configs["column"]) == sorted(replay_cols)  # one row each, no more
    kalman = configs[configs["filter"] == "kalman"]
    # the parameters read back as exactly the grid's floats, in the order of the topics
    assert list(zip(kalman["q_angle"], kalman["q_bias"], kalman["r_measure"])) == [
        (c.q_angle, c.q_bias, c.r_measure) for c in grid
    ]
    assert kalman["is_default"].tolist() == [c == KalmanConfig() for c in grid]
    if case == "sweep":
        assert kalman["is_default"].sum() == 1  # q=0.001, qb=0.003 is in the grid
        assert kalman["topic"].tolist() == [f"/replay/kalman_{i:02d}" for i in range(len(grid))]
    comp = configs[configs["filter"] == "complementary"].iloc[0]
    assert comp["alpha"] == options.alpha and np.isnan(comp["q_angle"])
    assert comp["is_default"] == (options.alpha == 0.98)
    assert set(configs["precision"]) == {"float64"} | {options.precision}
    assert set(configs["unwrapped"]) == {case == "wheel_float32"}
    inputs = prepare(open_recording(path))
    assert len(inputs.spans) == (2 if case == "sweep" else 1)
    reproduced = {}
    for _, row in configs.iterrows():
        reproduced[row["column"]] = expected = _reproduce(inputs, row)
        np.testing.assert_allclose(series[row["column"]], expected, rtol=0,
                                   atol=5e-10 + 4 * np.spacing(np.abs(expected)).max())  # fmt: skip
    # the columns differ from each other, so a row pointing at another column would fail above
    values = list(reproduced.values())
    for i in range(len(values)):
        for j in range(i + 1, len(values)):
            assert np.abs(values[i] - values[j]).max() > 1e-4


def test_r_reads_the_configs_table_and_the_docs_r_lookup_runs(reset, tmp_path):
    options = ReplayOptions(configs=kalman_grid("0.001,0.01", None, None),
                            filters=("kalman", "complementary"))  # fmt: skip
    _replay_csv(reset, tmp_path / "sweep.csv", options)
    spec = [("column", "character", 0), ("topic", "character", 0), ("filter", "character", 0),
            ("q_angle", "numeric", 1), ("q_bias", "numeric", 1), ("r_measure", "numeric", 1),
            ("alpha", "numeric", 2), ("precision", "character", 0),
            ("unwrapped", "logical", 0), ("is_default", "logical", 0)]  # fmt: skip
    summary = check_csv_in_r(tmp_path / "sweep.configs.csv", spec, 3)
    assert summary["time_s"] is None
    # the R lookup in docs/export.md finds the column of q_angle = 0.01
    doc = (ROOT / "docs" / "export.md").read_text(encoding="utf-8")
    block = re.search(r"In R, a sweep's column.*?```\n(.*?)```", doc, flags=re.S).group(1)
    script = tmp_path / "lookup.R"
    tail = 'cat("COLUMN", column, format(mean(s[[column]]), digits = 17), "\\n")\n'
    script.write_text(block + tail, encoding="utf-8")
    done = subprocess.run([rscript(), str(script)], cwd=tmp_path, capture_output=True, text=True,
                          timeout=120)  # fmt: skip
    assert done.returncode == 0, done.stderr
    found = re.search(r"^COLUMN (\S+) (\S+)", done.stdout, flags=re.M)
    assert found is not None and found.group(1) == "replay_kalman_01_deg", done.stdout
    mean = _read(tmp_path / "sweep.csv")["replay_kalman_01_deg"].mean()
    assert float(found.group(2)) == pytest.approx(mean, rel=1e-12)
    assert "Mean" in done.stdout  # and it printed the summary


def test_the_configs_table_is_refused_like_the_csv(reset, tmp_path):
    existing = tmp_path / "s.configs.csv"
    existing.write_text("keep me\n")
    with pytest.raises(OutputError, match=r"s\.configs\.csv already exists"):
        _replay_csv(reset, tmp_path / "s.csv", ReplayOptions())
    assert existing.read_text() == "keep me\n"
    assert not (tmp_path / "s.csv").exists()  # refused before any work
    # never over an input, --force or not
    source = tmp_path / "t.configs.csv"
    shutil.copy(reset, source)
    with pytest.raises(OutputError, match="is also an input"):
        _replay_csv(source, tmp_path / "t.csv", ReplayOptions(), force=True)
    assert source.read_bytes() == reset.read_bytes()
    assert not (tmp_path / "t.csv").exists()
    _replay_csv(reset, tmp_path / "s.csv", ReplayOptions(), force=True)
    assert _read(existing)["column"].tolist() == ["replay_kalman_deg"]
