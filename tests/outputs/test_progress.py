"""Progress of long work on one file: each command's callback hears amounts that grow to their
total, and on a terminal (a real pty on stderr) the bar is drawn there, transient, while stdout
and the output files stay exactly what they are without one; without a terminal there is none.
Ctrl-C during a bar still ends with the one sentence and exit code 130."""

from __future__ import annotations

import fcntl
import json
import os
import re
import signal
import struct
import subprocess
import termios
import threading
import time
from pathlib import Path

import pytest

from tests.helpers.cli import TILTLOG, run
from tests.helpers.recordings import record_bytes, wait_for
from tests.helpers.streams import board_stream
from tiltlog.cli.simulate import simulate_to_file
from tiltlog.estimation.sweep import kalman_grid
from tiltlog.outputs.export import export_csv
from tiltlog.outputs.replay_run import ReplayRequest, run_replay
from tiltlog.outputs.report import results_json
from tiltlog.outputs.tune import TuneOptions, _Scorer, _Trial
from tiltlog.recording.reader import open_recording
from tiltlog.recording.session import Session
from tiltlog.replay import ReplayOptions, prepare, replay_recording

SWEEP = ("--q", "0.0005,0.001,0.004", "--q-bias", "0.003,0.01")  # 6 configurations
# what would tell rich the terminal is not one (or a pipe that it is): the pty must decide
TERMINAL_OVERRIDES = ("FORCE_COLOR", "NO_COLOR", "TTY_INTERACTIVE", "TTY_COMPATIBLE", "TERM")
ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]|\x1b[()][A-Z0-9]|\x1b[=>78]")


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    data, _ = board_stream(1500, truth=True)  # 15 s at 100 Hz
    path = tmp_path_factory.mktemp("progress") / "static.mcap"
    record_bytes(path, data, session=Session(experiment="static", trial=1))
    return path


def _by_stage(calls: list[tuple]) -> dict[str, list[tuple]]:
    stages: dict[str, list[tuple]] = {}
    for stage, done, total in calls:
        stages.setdefault(stage, []).append((done, total))
    return stages


def _assert_grows_to_its_total(amounts: list[tuple]) -> None:
    """Each stage: done never falls, and its last call is done == total (a known total)."""
    done = [d for d, _ in amounts]
    assert done == sorted(done), amounts
    assert amounts[-1][0] == amounts[-1][1] is not None, amounts
    known = {t for _, t in amounts if t is not None}
    assert len(known) == 1, amounts  # one total a stage, once known


# ---- the callbacks ----
def test_replay_of_one_file_reports_each_stage_up_to_its_total(recording, tmp_path):
    options = ReplayOptions(configs=kalman_grid(*SWEEP[1::2], None), filters=("kalman", "ahrs"))
    request = ReplayRequest(
        files=(recording,), options=options, mcap_out=tmp_path / "r.mcap",
        csv_out=tmp_path / "r.csv",
    )  # fmt: skip
    calls: list[tuple] = []
    run = run_replay(request, show_progress=False, progress=lambda *c: calls.append(c))
    stages = _by_stage(calls)
    name = recording.name
    assert list(stages) == [f"{name}: {s}" for s in (
        "loading", "copying to MCAP", "filtering", "scoring", "writing MCAP", "writing CSV"
    )]  # fmt: skip
    for amounts in stages.values():
        _assert_grows_to_its_total(amounts)
    # the AHRS, then the six configurations as one block (filtered and scored together)
    assert stages[f"{name}: filtering"] == [(0, 7), (1, 7), (7, 7)]
    assert stages[f"{name}: scoring"] == [(0, 1), (1, 1)]  # the baselines' metrics

    # what is computed and printed is the same without anyone listening
    quiet = ReplayRequest(files=(recording,), options=options)
    alone = run_replay(quiet, show_progress=False)
    assert json.dumps(results_json(alone.results)) == json.dumps(results_json(run.results))
    assert alone.report(False) == run.report(False).split("\n\nWrote")[0]


def test_several_files_report_the_stages_of_each(recording, tmp_path):
    other = tmp_path / "static-2.mcap"
    other.write_bytes(recording.read_bytes())
    calls: list[tuple] = []
    request = ReplayRequest(files=(recording, other), options=ReplayOptions())
    run_replay(request, show_progress=False, progress=lambda *c: calls.append(c))
    names = [stage.split(": ")[0] for stage, _, _ in calls]
    first = names.index(other.name)
    assert set(names[:first]) == {recording.name} and set(names[first:]) == {other.name}


def test_simulate_reports_device_seconds_up_to_the_scenario_length(tmp_path):
    calls: list[tuple] = []
    started = time.monotonic()
    # 8x real time, so that half a second passes: the bar must move before the end
    options = {"duration": "4", "rate": "500", "speed": "8"}
    result = simulate_to_file(
        "long", tmp_path / "long.mcap", options=options,
        progress=lambda done, total: calls.append((done, total)),
    )  # fmt: skip
    took = time.monotonic() - started
    assert result.samples == 2000
    done = [d for d, _ in calls]
    assert done == sorted(set(done)) and done[-1] == 4.0  # strictly growing, to the length
    assert {t for _, t in calls} == {4.0}
    assert 0 < done[0] < 4.0
    assert len(calls) <= 4 * took + 2  # the recorder's loop hands its state over 4 times a second


def test_export_reports_its_rows(recording, tmp_path):
    calls: list[tuple] = []
    result = export_csv(recording, tmp_path / "t.csv", progress=lambda *c: calls.append(c))
    stages = _by_stage(calls)
    assert list(stages) == ["reading", "writing"]
    for amounts in stages.values():
        _assert_grows_to_its_total(amounts)
    assert stages["writing"][-1] == (result.rows, result.rows) == (1500, 1500)


def test_export_writing_moves_with_each_chunk_of_rows(recording, tmp_path, monkeypatch):
    from tiltlog.outputs import csv_writer

    monkeypatch.setattr(csv_writer, "CHUNK_ROWS", 400)  # 1500 rows: four chunks
    calls: list[tuple] = []
    export_csv(recording, tmp_path / "t.csv", progress=lambda *c: calls.append(c))
    writing = [(done, total) for stage, done, total in calls if stage == "writing"]
    assert writing == [(0, 1500), (400, 1500), (800, 1500), (1200, 1500), (1500, 1500)] + [
        (1500, 1500)
    ]


def test_the_tune_grid_moves_as_each_recording_filters_and_scores_its_block(recording):
    """A block of configurations is filtered and then scored as rows, all at once: the bar
    moves half way for each recording when its block is filtered, the rest when scored."""
    trials = [_Trial(prepare(open_recording(recording))) for _ in range(2)]
    scorer = _Scorer(trials, TuneOptions())
    configs = kalman_grid("0.0005,0.001,0.004", "0.003,0.01", None)
    shares: list[float] = []
    scorer.evaluate(configs, refined=False, done=shares.append)
    assert shares == [0.25, 0.5, 0.75, 1.0]


# ---- the terminal ----
def _on_terminal(*args: str, stop_when: str | None = None) -> tuple[int, str, str]:
    """Runs tiltlog with stderr on a real pty (120 columns) and stdout on a pipe: (exit code,
    stdout, what the terminal received). With stop_when, Ctrl-C is sent once the terminal
    shows that text."""
    master, slave = os.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 120, 0, 0))
    env = {k: v for k, v in os.environ.items() if k not in TERMINAL_OVERRIDES}
    env.update(TERM="xterm-256color", COLUMNS="120")
    proc = subprocess.Popen(
        [*TILTLOG, *args], stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=slave,
        env=env,
    )  # fmt: skip
    os.close(slave)
    received = bytearray()

    def drain() -> None:
        while True:
            try:
                chunk = os.read(master, 65536)
            except OSError:  # EIO: the last writer closed its end
                return
            if not chunk:
                return
            received.extend(chunk)

    reader = threading.Thread(target=drain, daemon=True)
    reader.start()
    try:
        if stop_when is not None:
            wait_for(lambda: stop_when in _text(bytes(received).decode(errors="replace")),
                     f"{stop_when!r} on the terminal")  # fmt: skip
            proc.send_signal(signal.SIGINT)
        out = proc.stdout.read().decode()
        proc.wait(timeout=60)
        reader.join(timeout=10)
    finally:
        proc.kill()
        os.close(master)
    return proc.returncode, out, bytes(received).decode(errors="replace")


def _text(terminal: str) -> str:
    """What the terminal received, escape sequences removed."""
    return ANSI.sub("", terminal).replace("\r", "")


def _lines(terminal: str) -> list[str]:
    return [line for line in _text(terminal).split("\n") if line.strip()]


def _cleared(terminal: str, bar: str) -> bool:
    """The bar's last drawing was erased (a transient bar): an erase-line after it."""
    return terminal.rfind("\x1b[2K") > terminal.rfind(bar) >= 0


def test_replay_draws_its_bar_on_a_terminal_only(recording, tmp_path):
    args = ["replay", str(recording), *SWEEP]
    code, out, terminal = _on_terminal(*args)
    assert code == 0, terminal
    assert f"{recording.name}: scoring" in _text(terminal) and "━" in terminal
    assert re.search(rf"{recording.name}: scoring ━+ \d+/\d+", _text(terminal))
    assert _cleared(terminal, "scoring")
    piped = run(*args)
    assert piped.returncode == 0 and piped.stderr == ""  # no bar, nor any trace of one
    assert out == piped.stdout  # the report, unchanged
    assert f"{recording.name}: scoring" not in out


def test_export_draws_its_bar_on_a_terminal_and_writes_the_same_file(recording, tmp_path):
    shown, piped_csv = tmp_path / "shown.csv", tmp_path / "piped.csv"
    code, out, terminal = _on_terminal("export", str(recording), "--csv", str(shown))
    assert code == 0, terminal
    assert f"exporting {recording.name}: writing ━" in _text(terminal)
    assert _cleared(terminal, "exporting")
    piped = run("export", str(recording), "--csv", str(piped_csv))
    assert piped.returncode == 0 and piped.stderr == ""
    assert out == piped.stdout.replace(str(piped_csv), str(shown))
    assert shown.read_bytes() == piped_csv.read_bytes()


def test_simulate_draws_device_seconds_on_a_terminal_only(tmp_path):
    target = tmp_path / "long.mcap"
    args = ["simulate", "long", "-o", str(target), "--force", "--rate", "1000", "--duration", "3"]
    code, out, terminal = _on_terminal(*args)
    assert code == 0, terminal
    assert re.search(r"simulating long ━+ \d/3 s", _text(terminal))
    assert _cleared(terminal, "simulating long")
    piped = run(*args)
    assert piped.returncode == 0 and piped.stderr == ""
    assert out == piped.stdout  # the summary, unchanged
    assert json.loads(run("info", str(target), "--json").stdout)["samples"] == 3000


def test_ctrl_c_during_the_simulate_bar_is_one_sentence(tmp_path):
    target = tmp_path / "long.mcap"
    code, out, terminal = _on_terminal(
        "simulate", "long", "-o", str(target), "--rate", "1000", "--duration", "120",
        stop_when="× real time",
    )  # fmt: skip
    assert code == 130, terminal
    assert out == "" and "Traceback" not in terminal
    assert re.search(r"simulating long ━+ \d+/120 s", _text(terminal))  # of the length
    # the bar is gone (transient) before the sentence, which ends what the terminal shows
    assert _cleared(terminal, "simulating long")
    assert _lines(terminal)[-1] == (
        f"tiltlog: Stopped by Ctrl-C; {target} was not written (a simulation is kept only when "
        "it reaches its end)."
    )
    assert not target.exists()


def test_a_long_sweep_moves_block_by_block(recording):
    """300 configurations in five blocks (at least 64 configurations a block, ~20 steps at
    most), each counted as it is filtered and scored."""
    grid = kalman_grid("1e-4:1e-2:30log", "0.001:0.01:10log", None)
    inputs = prepare(open_recording(recording))
    calls: list[tuple] = []
    replay_recording(inputs, ReplayOptions(configs=grid), progress=lambda *c: calls.append(c))
    filtering = [(done, total) for stage, done, total in calls if stage == "filtering"]
    # ceil(300 / 64) = 5 blocks, made equal: 60 configurations each
    assert filtering == [(k, 300) for k in range(0, 301, 60)]
