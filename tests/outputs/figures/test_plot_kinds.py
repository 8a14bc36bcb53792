"""`tiltlog plot` as a library: which figure a recording gets, where it goes by default, and
the checks that come before any work."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.helpers.recordings import record_bytes
from tests.helpers.streams import board_stream
from tiltlog.errors import ConfigError, ReplayError
from tiltlog.experiments import Experiment
from tiltlog.outputs.figures.kinds import Kind, choose_kind, kind_for
from tiltlog.outputs.figures.study import PlotRequest, default_output, plot_recordings
from tiltlog.outputs.figures.trials import load_trials
from tiltlog.recording.reader import open_recording
from tiltlog.recording.session import Session

STUDY = {
    Experiment.STATIC: Kind.NOISE,
    Experiment.LONG: Kind.NOISE,
    Experiment.ANGLES: Kind.ACCURACY,
    Experiment.STEPS: Kind.STEPS,
    Experiment.WHEEL: Kind.WHEEL,
    Experiment.FREE: Kind.SERIES,
}


def test_every_experiment_has_its_figure():
    assert {e: kind_for(e) for e in Experiment} == STUDY


def test_trials_of_one_experiment_get_its_figure_and_kind_overrides():
    files = [Path("a.mcap"), Path("b.mcap")]
    assert choose_kind([Experiment.ANGLES] * 2, files) is Kind.ACCURACY
    assert choose_kind([Experiment.ANGLES] * 2, files, Kind.SERIES) is Kind.SERIES
    assert choose_kind([Experiment.STATIC, Experiment.WHEEL], files, Kind.SERIES) is Kind.SERIES


def test_mixed_experiments_need_a_kind():
    files = [Path("s1.mcap"), Path("w.mcap"), Path("s2.mcap")]
    experiments = [Experiment.STATIC, Experiment.WHEEL, Experiment.STATIC]
    with pytest.raises(ConfigError) as err:
        choose_kind(experiments, files)
    assert str(err.value) == (
        "These recordings are of different experiments (s1.mcap is static, w.mcap is wheel), so "
        "they are not trials of one; plot them separately, or choose one figure for all with "
        "--kind."
    )


def test_the_default_output_is_beside_the_first_recording():
    assert default_output([Path("d/static.mcap")], Kind.NOISE) == Path("d/static-noise.png")
    assert default_output([Path("d/s1.mcap"), Path("e/s2.mcap")], Kind.NOISE) == Path(
        "d/s1-trials-noise.png"
    )


def test_the_output_is_checked_before_the_recordings_are_opened(tmp_path):
    missing = tmp_path / "missing.mcap"  # would fail to open, were it opened first
    with pytest.raises(ConfigError, match="has no figure suffix"):
        plot_recordings(PlotRequest(files=(missing,), output=tmp_path / "f.jpg"))


def test_a_figure_the_recording_cannot_give_says_what_to_draw_instead(recording):
    # replay's sentence names its own way out (--metrics); plot's is another figure
    with pytest.raises(ReplayError) as err:
        load_trials([open_recording(recording("static"))], Kind.WHEEL)
    text = str(err.value)
    assert "needs a periodic motion" in text and "--metrics" not in text
    assert text.endswith("; draw another figure with --kind (series draws any recording).")


def test_accuracy_without_reference_angles_says_what_to_draw_instead(tmp_path):
    path = tmp_path / "board.mcap"
    record_bytes(path, board_stream(400)[0], session=Session(experiment="free"))
    with pytest.raises(ReplayError) as err:
        load_trials([open_recording(path)], Kind.ACCURACY)
    text = str(err.value)
    assert "has no reference angles" in text and "--metrics" not in text
    assert text.endswith(", or draw another figure with --kind (series draws any recording).")
