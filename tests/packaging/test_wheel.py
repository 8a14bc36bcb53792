"""A built wheel, installed into a fresh venv, carries the firmware and runs on its own."""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
import venv
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_wheel_in_a_fresh_venv_imports_the_shipped_firmware(tmp_path):
    dist = tmp_path / "dist"
    subprocess.run(
        [sys.executable, "-m", "build", "--wheel", "--outdir", str(dist), str(ROOT)],
        check=True,
        capture_output=True,
        timeout=300,
    )
    (wheel,) = dist.glob("tiltlog-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "tiltlog/py.typed" in names  # type checkers read our annotations
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names), names
    env_dir = tmp_path / "fresh"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    python = env_dir / "bin" / "python"
    # The wheel alone (no dependencies fetched): they come from this environment's
    # site-packages on PYTHONPATH, which does not run the .pth of our editable install, so
    # `tiltlog` can only be the wheel's.
    subprocess.run(
        [str(python), "-m", "pip", "install", "--no-deps", "--quiet", str(wheel)],
        check=True,
        capture_output=True,
        timeout=300,
    )
    env = dict(os.environ, PYTHONPATH=sysconfig.get_paths()["purelib"])
    probe = (
        "import tiltlog, tiltlog.firmware as fw;"
        "from tiltlog.firmware import binary_protocol, main;"
        "print(tiltlog.__file__); print(binary_protocol.__file__); print(fw.firmware_dir())"
    )
    done = subprocess.run(
        [str(python), "-c", probe],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        check=True,
        timeout=120,
    )
    package, protocol, firmware = (Path(line) for line in done.stdout.split())
    site = env_dir / "lib"
    assert site in package.parents, package
    assert protocol.parent == package.parent / "firmware"
    assert {"main.py", "mpu6050.py", "kalman.py", "config.py", "binary_protocol.py"} <= {
        p.name for p in firmware.iterdir()
    }
    assert protocol.read_bytes() == (ROOT / "firmware" / "binary_protocol.py").read_bytes()
    # And the installed command records from the simulator through the wheel's firmware.
    out = tmp_path / "w.mcap"
    run = subprocess.run(
        [str(env_dir / "bin" / "tiltlog"), "simulate", "static", "-o", str(out), "--duration", "2"],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr
    assert "Recorded 200 samples" in run.stdout
    version = subprocess.run(
        [str(python), "-m", "tiltlog", "--version"], capture_output=True, text=True, env=env,
        cwd=tmp_path, timeout=60,
    )  # fmt: skip
    assert version.returncode == 0 and version.stdout.startswith("tiltlog "), version.stderr
