"""The tiltlog command as a user runs it: a real process, and what its errors must look like."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

TILTLOG = [sys.executable, "-m", "tiltlog"]


def run(*args: str, cwd: Path | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    env = dict(os.environ, COLUMNS="120")
    return subprocess.run(
        [*TILTLOG, *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd,
        env=env,
        check=False,
    )


def assert_one_sentence_error(done: subprocess.CompletedProcess, *fragments: str) -> None:
    """Exit code 1, no traceback, one line on stderr that holds every fragment."""
    assert done.returncode == 1, (done.returncode, done.stderr)
    assert "Traceback" not in done.stderr
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith("tiltlog: ")
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
