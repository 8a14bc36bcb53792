"""The command line: thin typer commands (tiltlog.cli.app) over the library, plus the commands
that are only glue (demo, info, simulate, firmware install)."""

from tiltlog.cli.app import app, main

__all__ = ["app", "main"]
