"""Saving a figure: the format follows the suffix, the file appears whole or not at all."""

from __future__ import annotations

import pytest

from tiltlog.errors import ConfigError, OutputError
from tiltlog.outputs.figures import canvas

MAGIC = {".png": b"\x89PNG\r\n\x1a\n", ".pdf": b"%PDF-", ".svg": b"<?xml"}


def _figure():
    fig, ax = canvas.new_figure()
    ax.plot([0, 1], [0, 1])
    return fig


@pytest.mark.parametrize("suffix", sorted(MAGIC))
def test_the_suffix_chooses_the_format(tmp_path, suffix):
    path = canvas.save(_figure(), tmp_path / f"f{suffix.upper()}")
    assert path.read_bytes().startswith(MAGIC[suffix])
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temporary file left


def test_an_unknown_suffix_is_refused_before_drawing(tmp_path):
    with pytest.raises(ConfigError, match=r"end it in \.png, \.svg, \.pdf"):
        canvas.check_figure_path(tmp_path / "f.jpg")


def test_an_input_is_never_an_output(tmp_path):
    source = tmp_path / "rec.png"
    source.write_bytes(b"not a figure")
    with pytest.raises(OutputError, match="also an input"):
        canvas.check_figure_path(source, force=True, inputs=[source])
    assert source.read_bytes() == b"not a figure"


def test_a_failed_save_leaves_the_old_file(tmp_path):
    old = tmp_path / "f.png"
    old.write_bytes(b"old")
    fig = _figure()
    fig.axes[0].set_title("$\\unknowncommand$")  # mathtext fails while saving
    with pytest.raises(ValueError):
        canvas.save(fig, old, force=True)
    assert old.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["f.png"]
