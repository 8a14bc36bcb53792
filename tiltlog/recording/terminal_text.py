"""Text a device sent, made safe to show on the user's terminal.

The board's REPL lines, its ERROR messages and anything else it prints can hold control
characters: ``ESC [2J`` clears the screen, an OSC sequence retitles the window, a C1 ``CSI``
(U+009B) does what ``ESC [`` does. Wherever tiltlog shows device text (the "not a tiltlog
board" message, a refused command, the live panel's board line) it passes it through
``for_terminal``, which writes such characters as the escapes Python's ``repr`` uses
(``\\x1b``, ``\\t``, ``\\u2028``) and keeps every other character, printable Unicode
included. The recording keeps the text verbatim (the ``/log`` topic); only its display changes.
"""

from __future__ import annotations

import re

# Characters a terminal acts on rather than shows: the C0 controls, DEL and the C1 controls;
# the line and paragraph separators (a line break in some terminals); the bidirectional
# controls, which reorder what follows them on the line; and lone surrogates (not encodable).
_ACTIVE = re.compile(
    "[\x00-\x1f\x7f-\x9f\u2028\u2029\u061c\u200e\u200f\u202a-\u202e\u2066-\u2069\ud800-\udfff]"
)
_NAMED = {"\t": "\\t", "\n": "\\n", "\r": "\\r"}
ELLIPSIS = "…"


def _escape(ch: str) -> str:
    code = ord(ch)
    if ch in _NAMED:
        return _NAMED[ch]
    return f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}"


def for_terminal(text: str, limit: int | None = None) -> str:
    """text with its control characters escaped (``"\\x1b[2J"`` becomes ``\\x1b[2J``, the six
    characters), at most ``limit`` characters long: a longer result is cut before the escape or
    character that would pass the limit and ends in an ellipsis."""
    shown = _ACTIVE.sub(lambda m: _escape(m.group()), text)
    if limit is None or len(shown) <= limit:
        return shown
    budget = max(limit - len(ELLIPSIS), 0)
    pieces: list[str] = []
    used = 0
    for ch in text:
        piece = _escape(ch) if _ACTIVE.match(ch) else ch
        if used + len(piece) > budget:
            break
        pieces.append(piece)
        used += len(piece)
    return "".join(pieces) + ELLIPSIS
