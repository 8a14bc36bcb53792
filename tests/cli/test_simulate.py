"""`tiltlog simulate` as a user runs it: a simulated recording is written whole or not at all.
Ctrl-C, SIGTERM or a failure part-way leaves the target as it was and no temporary file; a
recording from a board (`tiltlog record`) keeps writing its file directly (tests/
test_record_process.py: kill -9 keeps all but the last second)."""

from __future__ import annotations

import json
import signal
import subprocess
from pathlib import Path

import pytest

from tests.helpers.cli import TILTLOG, assert_one_sentence_error, run
from tests.helpers.recordings import full_disk_soon, wait_for
from tiltlog.cli.simulate import simulate_to_file
from tiltlog.errors import TiltlogError

OLD = b"an existing file the user asked to replace"


def _temporaries(folder: Path) -> list[str]:
    return [p.name for p in folder.iterdir() if p.name.startswith(".")]


def _growing_temporary(folder: Path, size: int) -> bool:
    return any(
        p.name.endswith(".tmp") and p.stat().st_size > size
        for p in folder.iterdir()
        if p.name.startswith(".")
    )


@pytest.mark.parametrize(
    ("sig", "by", "code"), [(signal.SIGINT, "Ctrl-C", 130), (signal.SIGTERM, "SIGTERM", 143)]
)
def test_a_signal_part_way_leaves_the_target_as_it_was_and_no_temporary_file(
    tmp_path, sig, by, code
):
    target = tmp_path / "long.mcap"
    target.write_bytes(OLD)
    args = ["simulate", "long", "-o", str(target), "--force", "--rate", "1000"]
    proc = subprocess.Popen(
        [*TILTLOG, *args, "--duration", "120"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    wait_for(lambda: _growing_temporary(tmp_path, 500_000), "the simulation to be recording")
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=60)
    done = subprocess.CompletedProcess(proc.args, proc.returncode, out, err)
    assert done.returncode == code, err
    assert "Traceback" not in err and out == ""
    (line,) = err.splitlines()
    assert line == (
        f"tiltlog: Stopped by {by}; {target} was not written (a simulation is kept only when "
        "it reaches its end)."
    )
    assert target.read_bytes() == OLD
    assert _temporaries(tmp_path) == []

    # run to its end, the same command replaces the target, named as such
    done = run(*args, "--duration", "2")
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""  # stderr is no terminal: no progress bar (tests/outputs/test_progress)
    assert f"to {target};" in done.stdout and "stopped by the duration" in done.stdout
    facts = json.loads(run("info", str(target), "--json").stdout)
    assert facts["samples"] == 2000 and facts["complete"] is True
    assert _temporaries(tmp_path) == []


@pytest.mark.parametrize("options", [{"duration": "20"}, {"rate": "0"}])
def test_a_wrong_option_is_said_the_same_with_a_progress_bar(tmp_path, options):
    """The bar needs the scenario's length from the URL; a URL that gives none leaves the bar
    out, and the sentence is the recorder's, as without a bar."""
    errors = []
    for told in (None, lambda done, total: None):
        with pytest.raises(TiltlogError) as caught:
            simulate_to_file("steps", tmp_path / "s.mcap", options=options,
                             show_progress=told is not None, progress=told)  # fmt: skip
        errors.append((type(caught.value), str(caught.value)))
    assert errors[0] == errors[1]
    assert list(tmp_path.iterdir()) == []


def test_a_simulated_unplug_part_way_leaves_no_file(tmp_path):
    target = tmp_path / "static.mcap"
    target.write_bytes(OLD)
    done = run("simulate", "static", "-o", str(target), "--force", "--faults", "unplug:3")
    assert_one_sentence_error(
        done, "The simulated board disconnected before the scenario's end", f"{target} was not"
    )
    assert ".tmp" not in done.stderr
    assert target.read_bytes() == OLD
    assert _temporaries(tmp_path) == []


def test_a_full_disk_part_way_leaves_no_file(tmp_path):
    """A real ENOSPC: a 512 KiB tmpfs (mounting needs root; this sandbox allows it), filled by
    a 1 kHz simulation within a few seconds of it."""
    with full_disk_soon(tmp_path / "disk") as disk:
        target = disk / "static.mcap"
        done = run("simulate", "static", "-o", str(target), "--rate", "1000", "--duration", "60")
        assert_one_sentence_error(done, f"The disk is full; {target} was not written")
        assert ".tmp" not in done.stderr
        assert list(disk.iterdir()) == []
