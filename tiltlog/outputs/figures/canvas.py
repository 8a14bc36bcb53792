"""A figure to draw on, and saving it whole: the Agg backend, the format from the suffix.

Every figure module draws on what new_figure() returns and ends with save(); nothing else
here knows about files.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from tiltlog.errors import ConfigError
from tiltlog.files import atomic_output, check_output_path

# The file formats a figure can be written in, by suffix (matplotlib's own names).
FORMATS = {".png": "png", ".svg": "svg", ".pdf": "pdf"}
DPI = 150  # PNG: sharp on a laptop screen and in a README, ~100-200 KB a figure


def pyplot():
    """matplotlib.pyplot on the Agg backend (no screen needed, nothing shown)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def new_figure(rows: int = 1, cols: int = 1, *, width: float = 9.0, height: float = 4.5, **kw):
    """(figure, axes) on the Agg backend; `kw` goes to plt.subplots (sharex, squeeze, ...)."""
    plt = pyplot()
    fig, axes = plt.subplots(rows, cols, figsize=(width, height), **kw)
    return fig, axes


def figure_format(path: Path) -> str:
    """The format `path`'s suffix asks for, or a ConfigError naming the ones there are."""
    fmt = FORMATS.get(Path(path).suffix.lower())
    if fmt is None:
        raise ConfigError(
            f"{path} has no figure suffix tiltlog writes; end it in " + ", ".join(FORMATS) + "."
        )
    return fmt


def check_figure_path(path: Path, *, force: bool = False, inputs: Iterable[Path] = ()) -> Path:
    """The checks before any work: a known suffix, and the output rules of tiltlog.files."""
    figure_format(path)
    return check_output_path(path, force=force, inputs=inputs)


def save(fig, path: Path, *, force: bool = False) -> Path:
    """Writes the figure to `path` whole (temporary file, then rename) and closes it."""
    path = Path(path)
    fmt = figure_format(path)
    try:
        with atomic_output(path, force=force) as out:
            fig.savefig(out, format=fmt, dpi=DPI, bbox_inches="tight")
    finally:
        pyplot().close(fig)
    return path
