"""A progress bar for anything that takes more than a moment (rich, on stderr, TTY only)."""

from __future__ import annotations

import contextlib


@contextlib.contextmanager
def progress(description: str, *, total: int, enabled: bool = True):
    """Yields step(n=1); draws a bar on stderr when enabled, does nothing otherwise."""
    if not enabled:
        yield lambda n=1: None
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

    with Progress(
        "[progress.description]{task.description}",
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        console=Console(stderr=True),
        transient=True,
    ) as bar:
        task = bar.add_task(description, total=total)
        yield lambda n=1: bar.advance(task, n)
