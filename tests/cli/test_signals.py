"""Ctrl-C and SIGTERM stop a long command (here a replay sweep) with one sentence and exit code
130 or 143, the command's cleanup done: no -o output half-written, no temporary file left.
(`tiltlog record` takes both as the end of its recording: tests/test_record_process.py.)"""

from __future__ import annotations

import os
import signal
import subprocess
from pathlib import Path

import pytest

from tests.helpers.cli import TILTLOG, run
from tests.helpers.recordings import wait_for

SWEEP = ["--q", "1e-4:1e-2:30log", "--r", "0.003:0.3:10log"]  # 300 configurations


@pytest.fixture(scope="module")
def long_recording(tmp_path_factory) -> Path:
    """20 s at 1 kHz: a 300-configuration sweep over it takes several seconds, and writing its
    replayed MCAP many more."""
    path = tmp_path_factory.mktemp("signals") / "long.mcap"
    done = run("simulate", "long", "-o", str(path), "--rate", "1000", "--duration", "20")
    assert done.returncode == 0, done.stderr
    return path


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime + stime


def _temporary_in(folder: Path) -> bool:
    return any(p.name.startswith(".") and p.name.endswith(".tmp") for p in folder.iterdir())


def _start_replay(recording: Path, output: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [*TILTLOG, "replay", str(recording), *SWEEP, "-o", str(output)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _assert_stopped(proc: subprocess.Popen, by: str, code: int, output: Path) -> None:
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == code, (proc.returncode, err)
    assert out == "" and "Traceback" not in err
    (line,) = err.splitlines()
    assert line == (
        f"tiltlog: Stopped by {by}; the command did not finish, and no output file was left "
        "half-written."
    )
    assert not output.exists()
    assert not _temporary_in(output.parent)


@pytest.mark.parametrize(
    ("sig", "by", "code"), [(signal.SIGTERM, "SIGTERM", 143), (signal.SIGINT, "Ctrl-C", 130)]
)
def test_a_signal_during_the_sweep_is_one_sentence(long_recording, tmp_path, sig, by, code):
    output = tmp_path / "sweep.mcap"
    proc = _start_replay(long_recording, output)
    # working: past its start-up (imports, reading the file), into the filters
    wait_for(lambda: _cpu_seconds(proc.pid) > 3.0, "the replay to be working", timeout=120)
    assert proc.poll() is None and not output.exists()
    proc.send_signal(sig)
    _assert_stopped(proc, by, code, output)


def test_sigterm_while_the_output_is_written_leaves_neither_half(long_recording, tmp_path):
    output = tmp_path / "sweep.mcap"
    proc = _start_replay(long_recording, output)
    wait_for(lambda: _temporary_in(tmp_path), "the replayed MCAP to be written", timeout=300)
    proc.send_signal(signal.SIGTERM)
    _assert_stopped(proc, "SIGTERM", 143, output)


def _frame_in(filename: str):
    """A frame whose code comes from ``filename``, as a handler's frame argument would be."""
    namespace: dict = {}
    exec(compile("import sys\ndef here():\n    return sys._getframe()\n", filename, "exec"),
         namespace)  # fmt: skip
    return namespace["here"]()


def test_a_signal_inside_llvmlite_is_handed_over_again_rather_than_dropped():
    """ctypes drops an exception raised in one of llvmlite's callbacks (numba compiling): the
    handler raises nothing there and the signal comes again a moment later, outside it."""
    import time

    from tiltlog.cli import signals

    llvm = _frame_in("/site-packages/llvmlite/binding/executionengine.py")
    previous = signal.signal(signal.SIGINT, signals.interrupt)
    try:
        signals.interrupt(signal.SIGINT, llvm)  # returns: nothing raised in the callback
        with pytest.raises(KeyboardInterrupt):
            time.sleep(5)  # handed over after RETRY_S, to this (the main) thread
        with pytest.raises(KeyboardInterrupt):
            signals.interrupt(signal.SIGINT, _frame_in(__file__))  # elsewhere: at once
    finally:
        signal.signal(signal.SIGINT, previous)


def test_a_signal_in_numbas_code_called_by_llvmlite_is_handed_over_too():
    """llvmlite's object-cache callback calls numba's Python code: a signal handled there has
    numba's frame innermost, with llvmlite's beneath it, and ctypes would drop it all the same."""
    import time

    from tiltlog.cli import signals

    namespace: dict = {"signals": signals, "signal": signal}
    numba_code = (
        "import sys\ndef in_numba():\n    signals.interrupt(signal.SIGINT, sys._getframe())\n"
    )
    exec(compile(numba_code, "/site-packages/numba/core/codegen.py", "exec"), namespace)
    llvmlite_code = "def callback(notify):\n    notify()\n"
    llvmlite_file = "/site-packages/llvmlite/binding/executionengine.py"
    exec(compile(llvmlite_code, llvmlite_file, "exec"), namespace)
    previous = signal.signal(signal.SIGINT, signals.interrupt)
    try:
        try:
            namespace["callback"](namespace["in_numba"])
        except KeyboardInterrupt:
            pytest.fail("the handler raised inside llvmlite's callback, where ctypes drops it")
        with pytest.raises(KeyboardInterrupt):
            time.sleep(5)
    finally:
        signal.signal(signal.SIGINT, previous)


# A command whose work is a string exec, as numba's compiler runs generated source, stopped by
# Ctrl-C there: CPython marks a process whose string exec ended in a KeyboardInterrupt as ended
# by Ctrl-C, and `python -m` then killed itself with SIGINT at exit (-2) instead of exit 130.
_SPIN = """
import importlib

cli = importlib.import_module("tiltlog.cli.app")  # (tiltlog.cli.app is also the Typer's name)

@cli.app.command("spin")
def spin() -> None:
    exec("import os, signal\\nos.kill(os.getpid(), signal.SIGINT)\\nwhile True:\\n    pass\\n")

cli.main()
"""


def test_ctrl_c_inside_a_string_exec_still_exits_130(tmp_path):
    (tmp_path / "spin_command.py").write_text(_SPIN)
    env = dict(os.environ, PYTHONPATH=str(tmp_path))  # (tiltlog itself: installed)
    proc = subprocess.Popen([TILTLOG[0], "-m", "spin_command", "spin"], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    _assert_stopped(proc, "Ctrl-C", 130, tmp_path / "none")
