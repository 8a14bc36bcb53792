"""Progress bars for anything that takes more than a moment (rich, on stderr, TTY only).

Library code that works long on one file reports through a plain callback, a Report:
``report(stage, done, total)``, called a few times per stage (never per sample), with ``done``
growing to ``total`` (``None``: not known, e.g. while a file loads). It knows nothing of
terminals; :func:`bars` turns those calls into a transient bar on stderr, and with
``enabled=False`` draws nothing and never imports rich. Nothing here writes to stdout or to
an output file.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator

Report = Callable[[str, float, "float | None"], None]

# Redraws a second, however often the callers report: each costs the work some CPU (a bar
# alone at rich's default of 10 took 2.6 % of a core, at 4 about 1 %), and a few a second
# still show it moving.
REFRESH_PER_SECOND = 4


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


def chain(*reports: Report | None) -> Report:
    """One Report that passes each call to every report given (None ones left out)."""
    given = [r for r in reports if r is not None]
    if len(given) == 1:
        return given[0]

    def report(stage: str, done: float, total: float | None) -> None:
        for each in given:
            each(stage, done, total)

    return report


class Bar:
    """One line of a :func:`bars` display, moved by reports (it is itself a Report): a new
    stage starts the line afresh (its own total and time estimate), the same stage moves it."""

    def __init__(self, progress, title: str, *, unit: str, rate: str) -> None:
        self._progress = progress
        self._title = title
        self._fields = {"unit": unit, "rate": rate}
        self._stage: str | None = None
        self._task = None

    def __call__(self, stage: str, done: float, total: float | None = None) -> None:
        if stage != self._stage or self._task is None:
            # A fresh task rather than rich's reset(): reset cannot make a total unknown again,
            # and a stage's time estimate must not count the stage before it.
            if self._task is not None:
                self._progress.remove_task(self._task)
            text = " ".join(part for part in (self._title, stage) if part)
            self._task = self._progress.add_task(text, total=total, **self._fields)
            self._stage = stage
        self._progress.update(self._task, completed=done, total=total)

    def advance(self, n: float = 1) -> None:
        """One more of the line's amount (a count of files, say), in its current stage."""
        if self._task is None:
            self("", 0, None)
        self._progress.advance(self._task, n)


class _NoBar:
    """A Bar that draws nothing (no terminal)."""

    def __call__(self, stage: str, done: float, total: float | None = None) -> None:
        pass

    def advance(self, n: float = 1) -> None:
        pass


class Bars:
    """The lines of one display (e.g. files done, and the stage within the current one)."""

    def __init__(self, progress=None) -> None:
        self._progress = progress

    def add(self, title: str = "", *, total: float | None = None, unit: str = "",
            rate: str = "") -> Bar | _NoBar:  # fmt: skip
        """A line. unit follows its amounts ("600/3600 s"); rate names the amount per second
        (shown as "12× real time" for rate "real time": device seconds per wall second)."""
        if self._progress is None:
            return _NoBar()
        line = Bar(self._progress, title, unit=unit, rate=rate)
        if total is not None:
            line("", 0, total)
        return line


@contextlib.contextmanager
def bars(*, enabled: bool) -> Iterator[Bars]:
    """A transient display of progress lines on stderr while the block runs; removed when it
    ends, by an error or Ctrl-C too, before any message is printed. Nothing when disabled."""
    if not enabled:
        yield Bars()
        return
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn

    with Progress(
        # markup off: a file name such as "run[2].mcap" is not a rich tag
        TextColumn("{task.description}", style="progress.description", markup=False),
        BarColumn(),
        *_columns(),
        console=Console(stderr=True),
        transient=True,
        refresh_per_second=REFRESH_PER_SECOND,
    ) as shown:
        yield Bars(shown)


def _columns() -> tuple:
    """The columns rich lacks (defined here: rich is imported only when a bar is drawn)."""
    from rich.progress import ProgressColumn, TimeElapsedColumn, TimeRemainingColumn
    from rich.text import Text

    class Amount(ProgressColumn):
        """done/total in the line's unit ("120/600 s", "3/300"); nothing while unknown."""

        def render(self, task) -> Text:
            if task.total is None:
                return Text("")
            unit = task.fields.get("unit", "")
            text = f"{task.completed:.0f}/{task.total:.0f}" + (f" {unit}" if unit else "")
            return Text(text, style="progress.download")

    class Rate(ProgressColumn):
        """The amount per wall second, for a line that names its rate ("12× real time")."""

        def render(self, task) -> Text:
            rate, speed = task.fields.get("rate", ""), task.speed
            if not rate or speed is None:
                return Text("")
            return Text(f"{speed:.{0 if speed >= 10 else 1}f}× {rate}", style="progress.data.speed")

    class Time(ProgressColumn):
        """The time left; while the amount is unknown, the time so far (it is still working)."""

        def __init__(self) -> None:
            super().__init__()
            self._left, self._spent = TimeRemainingColumn(), TimeElapsedColumn()

        def render(self, task):
            return (self._spent if task.total is None else self._left).render(task)

    return Amount(), Rate(), Time()
