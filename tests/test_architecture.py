"""The package's layers (pyproject.toml's import-linter contracts) hold, and the check bites:
the same contracts on a copy of the package with one import pointing back up the flow fail."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")
# (read with a pattern: tomllib is Python 3.11+, and we support 3.10)
CONTRACTS = re.findall(
    r'^\[\[tool\.importlinter\.contracts\]\]\nname = "(.+)"$',
    (REPO / "pyproject.toml").read_text(),
    flags=re.M,
)


def lint_imports(package_parent: Path) -> subprocess.CompletedProcess:
    """lint-imports with the repository's contracts on the tiltlog package in package_parent."""
    env = dict(os.environ, PYTHONPATH=str(package_parent))
    return subprocess.run(
        [str(LINT_IMPORTS), "--config", str(REPO / "pyproject.toml"), "--no-cache"],
        capture_output=True,
        text=True,
        env=env,
        cwd=package_parent,
        timeout=120,
    )


def test_the_layers_hold():
    assert len(CONTRACTS) == 3  # the layers, the simulator beside them, pure filters/metrics
    done = lint_imports(REPO)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "0 broken" in done.stdout


@pytest.mark.parametrize(
    ("module", "bad_import", "contract"),
    [
        ("wire/units.py", "from tiltlog.recording import layout", "Each stage"),
        ("metrics/noise.py", "from tiltlog.recording import reader", "Filters and metrics"),
        ("sim/clock.py", "from tiltlog.replay import replay_recording", "simulated board"),
        ("outputs/report.py", "from tiltlog.cli import app", "Each stage"),
    ],
)
def test_an_import_against_the_flow_is_caught(tmp_path, module, bad_import, contract):
    shutil.copytree(REPO / "tiltlog", tmp_path / "tiltlog", ignore=shutil.ignore_patterns("*.pyc"))
    target = tmp_path / "tiltlog" / module
    target.write_text(target.read_text() + f"\n{bad_import}  # noqa\n")
    done = lint_imports(tmp_path)
    assert done.returncode != 0
    text = " ".join(done.stdout.split())  # contract names wrap in lint-imports' output
    for name in CONTRACTS:
        verdict = "BROKEN" if contract in name else "KEPT"
        assert f"{name} {verdict}" in text, (name, verdict, done.stdout)
    assert "tiltlog." + module.replace("/", ".").removesuffix(".py") in done.stdout
