"""for_terminal: device text shown on the terminal with every control character escaped, and
printable text, Unicode included, as it is."""

from __future__ import annotations

import pytest

from tiltlog.recording.terminal_text import for_terminal


@pytest.mark.parametrize(
    ("text", "shown"),
    [
        ("\x1b[2Jcleared", "\\x1b[2Jcleared"),  # ESC: erase the screen
        ("\x1b]0;pwned\x07ok", "\\x1b]0;pwned\\x07ok"),  # OSC window title, BEL-terminated
        ("\x1b]0;pwned\x1b\\ok", "\\x1b]0;pwned\\x1b\\ok"),  # the same, ST-terminated
        ("\x9b31mred", "\\x9b31mred"),  # C1 CSI: what ESC [ does, in one character
        ("\x85\x9c\x80", "\\x85\\x9c\\x80"),  # C1: NEL, ST, the first
        ("a\x7fb", "a\\x7fb"),  # DEL
        ("\x00\x04\x08", "\\x00\\x04\\x08"),  # NUL, Ctrl-D, backspace
        ("x\ty\rz\n", "x\\ty\\rz\\n"),
        ("a\u2028b", "a\\u2028b"),  # line separator: a line break in some terminals
        ("\u202etxt.exe", "\\u202etxt.exe"),  # right-to-left override
    ],
)
def test_control_characters_are_shown_as_escapes(text, shown):
    assert for_terminal(text) == shown


def test_the_result_holds_no_control_character():
    every = "".join(chr(c) for c in range(0x00, 0xA0))
    shown = for_terminal(every)
    assert all(ch.isprintable() for ch in shown)
    assert shown.startswith("\\x00\\x01") and "\\x1b" in shown and shown.endswith("\\x9f")
    assert " !\"#$%&'()*+,-./0123456789" in shown and "~\\x7f" in shown


@pytest.mark.parametrize(
    "text",
    [
        "free memory: 1000 bytes",
        "Température 23,5 °C — α β γ ✓ 温度 😀",
        "👩‍🔬 lab",  # a ZWJ sequence stays one glyph
        "C:\\path [m] {x} <b> %d 'q' \"qq\"",  # backslashes, brackets and quotes as printed
        "non\xa0breaking",
        "",
    ],
)
def test_printable_text_is_kept_as_it_is(text):
    assert for_terminal(text) == text


def test_a_long_line_is_cut_with_an_ellipsis():
    assert for_terminal("x" * 1024, 70) == "x" * 69 + "…"
    assert len(for_terminal("é" * 500, 70)) == 70
    assert for_terminal("x" * 70, 70) == "x" * 70  # exactly the limit: whole


def test_a_cut_never_splits_an_escape():
    # "ab" + "\x1b" (4 characters) would end at 6 > 5: the escape goes whole, not as "\x1".
    assert for_terminal("ab\x1b[2J and more", 6) == "ab…"
    assert for_terminal("ab\x1b[2J and more", 7) == "ab\\x1b…"
    assert for_terminal("\x1b" * 100, 20) == "\\x1b" * 4 + "…"
