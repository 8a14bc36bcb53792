"""The session a recording belongs to: experiment, trial, note, reference angles, host.

Stored as the `tiltlog.session` metadata record; replay reads the experiment type from it to
choose the metrics, and the reference angles to score accuracy.
"""

from __future__ import annotations

import getpass
import math
import platform
import socket
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from tiltlog import __version__
from tiltlog.errors import ConfigError
from tiltlog.experiments import Experiment
from tiltlog.recording import layout


@dataclass(frozen=True)
class Session:
    experiment: Experiment = Experiment.FREE  # a name (str) is accepted and checked
    trial: int = 1
    note: str = ""
    ref_angles: tuple[float, ...] = ()
    started_utc: str = ""  # ISO 8601, set when recording starts
    port: str = ""
    scenario: str = ""  # the sim:// URL when simulated, else empty

    def __post_init__(self) -> None:
        object.__setattr__(self, "experiment", Experiment.parse(self.experiment))
        if self.trial < 1:
            raise ConfigError(f"The trial number must be 1 or more, not {self.trial}.")

    def to_metadata(self) -> dict[str, str]:
        return {
            "experiment": self.experiment.value,
            "trial": str(self.trial),
            "note": self.note,
            "ref_angles_deg": ",".join(_fmt(a) for a in self.ref_angles),
            "started_utc": self.started_utc,
            "port": self.port,
            "scenario": self.scenario,
            "host": socket.gethostname(),
            "user": _user(),
            "platform": platform.platform(),
            "tiltlog_version": __version__,
            "layout_version": layout.FORMAT_VERSION,
        }

    @classmethod
    def from_metadata(cls, meta: dict[str, str]) -> Session:
        experiment = meta.get("experiment", "")
        known = {e.value for e in Experiment}
        return cls(
            # a recording of a newer tiltlog may name an experiment this one does not know
            experiment=experiment if experiment in known else Experiment.FREE,
            trial=int(meta.get("trial", "1") or 1),
            note=meta.get("note", ""),
            ref_angles=parse_ref_angles(meta.get("ref_angles_deg") or None),
            started_utc=meta.get("started_utc", ""),
            port=meta.get("port", ""),
            scenario=meta.get("scenario", ""),
        )


def _fmt(angle: float) -> str:
    return f"{angle:g}"


def _user() -> str:
    try:
        return getpass.getuser()
    except (KeyError, OSError):
        return ""


def parse_ref_angles(text: str | None) -> tuple[float, ...]:
    """'0,30,45,60' -> (0.0, 30.0, 45.0, 60.0); a clear sentence for anything else."""
    if not text:
        return ()
    angles = []
    for part in text.split(","):
        part = part.strip()
        try:
            value = float(part)
        except ValueError:
            raise ConfigError(
                f"Reference angle {part!r} is not a number; give degrees separated by commas, "
                "e.g. --ref-angles 0,30,45,60."
            ) from None
        if not math.isfinite(value) or abs(value) > 360:
            raise ConfigError(f"Reference angle {part} is outside -360…360 degrees.")
        angles.append(value)
    return tuple(angles)


def utc_now_iso() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def default_output_path(session: Session, started: datetime, folder: Path = Path(".")) -> Path:
    """e.g. static-trial1-20261214-193005.mcap: experiment, trial and local start time."""
    stamp = started.strftime("%Y%m%d-%H%M%S")
    return folder / f"{session.experiment}-trial{session.trial}-{stamp}.mcap"
