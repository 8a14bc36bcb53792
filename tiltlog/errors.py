"""The errors tiltlog reports to the user: each one a whole sentence saying what went wrong and
what to do. The CLI turns any TiltlogError into that sentence and a non-zero exit code."""


class TiltlogError(Exception):
    """Base of every error tiltlog reports to the user as one plain sentence."""

    exit_code = 1


class ConfigError(TiltlogError):
    """An invalid option or filter parameter, such as a non-positive noise variance."""
