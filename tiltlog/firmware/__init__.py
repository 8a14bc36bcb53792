"""The board's own firmware modules, importable on the host as ``tiltlog.firmware.<name>``.

The files live once, in the repository's ``firmware/`` folder (that is what is copied onto the
board). A built wheel ships them inside this package; in a source checkout this package's search
path is extended to that folder, so both cases import the same code the board runs.
"""

from pathlib import Path

_HERE = Path(__file__).resolve().parent
_CHECKOUT = _HERE.parent.parent / "firmware"

if not (_HERE / "binary_protocol.py").exists() and (_CHECKOUT / "binary_protocol.py").exists():
    __path__.append(str(_CHECKOUT))  # noqa: F821  (package __path__ is defined by the import system)


def firmware_dir() -> Path:
    """The folder holding the firmware files to copy onto a board."""
    for candidate in (_HERE, _CHECKOUT):
        if (candidate / "main.py").exists():
            return candidate
    raise FileNotFoundError("the tiltlog firmware files are missing from this installation")
