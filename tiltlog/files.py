"""Output files: the one check before writing one, and writing one whole or not at all.

Every command that writes a file (record, simulate, replay -o/--csv, export, demo) checks its
output here first, before any work: the folder must exist, a file there is only replaced with
--force, and an output is never one of the command's inputs, --force or not. Outputs that are
written after the work is done (replayed MCAP, CSV) and simulated recordings go to a temporary
file beside the target and are renamed onto it only when complete, so a failure, Ctrl-C or
SIGTERM never leaves half a file where a complete one, or nothing, was. (`tiltlog record`
from a board writes its file directly: a crash keeps everything up to the last second.)
"""

from __future__ import annotations

import contextlib
import errno
import os
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import BinaryIO

from tiltlog.errors import DiskFullError, OutputError


def check_output_path(
    path: Path | str, *, force: bool = False, inputs: Iterable[Path | str] = ()
) -> Path:
    """The output file, if it may be written (see the module docstring); else OutputError."""
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{path} is a folder; give the name of a file to write in it.")
    for source in inputs:
        if _same_file(path, Path(source)):
            raise OutputError(
                f"{path} is also an input of this command; write the output to another file."
            )
    if not path.parent.is_dir():
        raise OutputError(
            f"The folder {path.parent} does not exist; create it first or choose another path."
        )
    if not os.access(path.parent, os.W_OK | os.X_OK):
        raise _unwritable(path)
    if path.exists() and not force:
        raise OutputError(f"{path} already exists; choose another name, or add --force.")
    return path


def check_distinct_outputs(outputs: dict[str, Path | str | None]) -> None:
    """Each of a command's outputs (option name -> path; None: not asked for) is its own file:
    one written over another would lose it, --force or not."""
    seen: dict[Path, str] = {}
    for option, path in outputs.items():
        if path is None:
            continue
        key = Path(os.path.abspath(path))
        if key in seen:
            raise OutputError(
                f"{path} is given to both {seen[key]} and {option}; give each output its own file."
            )
        seen[key] = option


def _unwritable(path: Path) -> OutputError:
    return OutputError(
        f"{path} cannot be written: the folder {path.parent} is read-only for you; choose a "
        "folder you can write to."
    )


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return a.resolve() == b.resolve()


@contextlib.contextmanager
def atomic_path(path: Path, *, force: bool = False) -> Iterator[Path]:
    """A temporary path beside `path`, for a writer that opens its file itself (a simulated
    recording): renamed onto `path` when the block ends normally, removed when it raises (also
    on Ctrl-C and SIGTERM), so `path` is left as it was."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        try:
            yield tmp
            if path.exists() and not force:  # created by someone else while we wrote
                raise OutputError(f"{path} already exists; choose another name, or add --force.")
            os.replace(tmp, path)
        except OSError as err:
            if err.errno == errno.ENOSPC:
                raise DiskFullError(
                    f"The disk is full; {path} was not written. Free some space and try again."
                ) from err
            if err.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
                raise _unwritable(path) from err
            raise OutputError(f"Writing {path} failed: {err.strerror or err}.") from err
    finally:
        tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def atomic_output(path: Path, *, force: bool = False) -> Iterator[BinaryIO]:
    """A binary file to write `path` through: a temporary file beside it, renamed onto it when
    the block ends normally, removed when it raises (also on Ctrl-C)."""
    with atomic_path(path, force=force) as tmp, tmp.open("wb") as out:
        yield out
