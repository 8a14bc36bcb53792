"""`tiltlog plot`: glue between the command line and tiltlog.outputs.figures.study."""

from __future__ import annotations

from pathlib import Path

import typer

from tiltlog.outputs.figures.kinds import Kind
from tiltlog.outputs.figures.study import PlotRequest, plot_recordings


def plot_files(files: list[Path], *, output: Path | None, kind: Kind | None, force: bool) -> str:
    """Draws and writes the figure; the replay's warnings go to stderr, the summary is
    returned for stdout."""
    run = plot_recordings(PlotRequest(files=tuple(files), output=output, kind=kind, force=force))
    for warning in run.warnings:
        typer.echo(f"tiltlog: warning: {warning}", err=True)
    return run.summary()
