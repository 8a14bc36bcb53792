"""Real clients that judge tiltlog's output, driven from pytest.

The clients are Node.js programs in tests/js (installed by scripts/install_js.sh):

* run_micropython(): the real MicroPython interpreter (wasm build) runs a driver script with the
  firmware modules importable; this is what catches CPython-only code in the firmware.
* check_mcap(): the MCAP file opened the way Foxglove opens it (indexed reader, compressed chunks)
  and every JSON message validated against its JSON Schema, optionally also against Foxglove's
  official schema for foxglove.* types.

Both fail (AssertionError) rather than skip when the Node side is missing: a test that silently
skips its real client proves nothing.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
JS_DIR = REPO / "tests" / "js"
NODE_MODULES = JS_DIR / "node_modules"
# Written by scripts/install_js.sh after `npm ci`: the sha256 of the lockfile it installed from.
INSTALL_STAMP = NODE_MODULES / ".tiltlog-install-stamp"
INSTALL_HINT = "run scripts/install_js.sh"

# Where a driver script writes the raw bytes it wants to hand back (see run_micropython.mjs).
MICROPYTHON_OUT = "/out.bin"


@dataclass(frozen=True)
class MicroPythonResult:
    stdout: str
    out_bytes: bytes  # what the driver wrote to /out.bin; b"" if it wrote nothing


def _node() -> str:
    node = shutil.which("node")
    if node is None:
        raise AssertionError("node is not on PATH; the real-client tests need Node.js >= 18")
    if not NODE_MODULES.is_dir():
        raise AssertionError(f"{NODE_MODULES} is missing: {INSTALL_HINT}")
    lock = hashlib.sha256((JS_DIR / "package-lock.json").read_bytes()).hexdigest()
    stamp = INSTALL_STAMP.read_text().strip() if INSTALL_STAMP.exists() else ""
    if stamp != lock:
        raise AssertionError(f"{NODE_MODULES} does not match package-lock.json: {INSTALL_HINT}")
    return node


def _run(args: list[str], timeout: float) -> subprocess.CompletedProcess[bytes]:
    try:
        return subprocess.run(
            [_node(), *args], cwd=JS_DIR, capture_output=True, timeout=timeout, check=False
        )
    except subprocess.TimeoutExpired as e:
        raise AssertionError(f"node {' '.join(args)} did not finish within {timeout}s") from e


def run_micropython(
    files: list[Path], driver_source: str, timeout: float = 60, heapsize: int | None = None
) -> MicroPythonResult:
    """Run driver_source under real MicroPython with `files` (modules or directories of them)
    in the FS root so they import by name. The driver hands back binary data by writing it to
    MICROPYTHON_OUT ("/out.bin"). Raises AssertionError with the MicroPython traceback if the
    driver raised (or exited non-zero)."""
    with tempfile.TemporaryDirectory(prefix="tiltlog-mp-") as tmp:
        driver = Path(tmp) / "driver.py"
        driver.write_text(driver_source)
        out = Path(tmp) / "out.bin"
        args = ["run_micropython.mjs", "--script", str(driver), "--out", str(out)]
        if files:
            args += ["--files", *(str(Path(f).resolve()) for f in files)]
        if heapsize is not None:
            args += ["--heapsize", str(heapsize)]
        proc = _run(args, timeout)
        stdout = proc.stdout.decode("utf-8", errors="replace")
        if proc.returncode != 0:
            raise AssertionError(
                f"MicroPython driver failed (exit {proc.returncode}):\n"
                f"{proc.stderr.decode('utf-8', errors='replace')}\n--- stdout ---\n{stdout}"
            )
        return MicroPythonResult(stdout=stdout, out_bytes=out.read_bytes() if out.exists() else b"")


def check_mcap(path: Path | str, foxglove_schemas: bool = True, timeout: float = 120) -> dict:
    """Open `path` with the MCAP indexed reader Foxglove uses and validate every JSON message
    against its channel's schema (and, with foxglove_schemas, Foxglove's official schema for
    foxglove.* types). Returns the report from check_mcap.mjs; raises AssertionError listing
    the errors if the file is unreadable or any message fails."""
    args = ["check_mcap.mjs", str(Path(path).resolve())]
    if foxglove_schemas:
        args.append("--foxglove-schemas")
    proc = _run(args, timeout)
    stderr = proc.stderr.decode("utf-8", errors="replace")
    try:
        report = json.loads(proc.stdout)
    except json.JSONDecodeError as e:
        raise AssertionError(f"check_mcap.mjs crashed (exit {proc.returncode}):\n{stderr}") from e
    if proc.returncode != 0:
        errors = "\n".join(json.dumps(err) for err in report.get("errors", []))
        raise AssertionError(
            f"{path}: {report.get('errorCount', '?')} error(s) as Foxglove reads it:\n{errors}"
            + (f"\n{stderr}" if stderr else "")
        )
    return report


# ---- R (Debian's r-base-core) reads the CSV exports ----
CHECK_R = REPO / "tests" / "r" / "check_csv.R"


def rscript() -> str:
    found = shutil.which("Rscript")
    if found is None:
        pytest.fail("Rscript is missing: run scripts/test.sh, which installs r-base-core.")
    return found


def check_csv_in_r(csv: Path, spec: list[tuple[str, str, int]], rows: int) -> dict:
    """R reads the CSV with plain read.csv(): each (name, class, NA count) of spec and the row
    count must be what it finds (tests/r/check_csv.R); returns what R reported."""
    spec_path = csv.with_suffix(".spec.csv")
    spec_path.write_text(
        "name,class,na\n" + "".join(f"{n},{c},{na}\n" for n, c, na in spec), encoding="utf-8"
    )
    done = subprocess.run(
        [rscript(), str(CHECK_R), str(csv), str(spec_path), str(rows)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, f"check_csv.R failed:\n{done.stderr}{done.stdout}"
    return json.loads(done.stdout)
