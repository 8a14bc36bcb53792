"""`python -m tiltlog`: the same command line as the `tiltlog` script."""

from tiltlog.cli import main

main()
