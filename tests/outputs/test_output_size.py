"""Large outputs are announced before any work: the estimate is near the size written, and
above the limit replay refuses in one sentence unless --force."""

from __future__ import annotations

import pytest

from tests.helpers.recordings import simulated_on_first_use
from tiltlog.errors import OutputError
from tiltlog.estimation.sweep import kalman_grid
from tiltlog.outputs import output_size
from tiltlog.outputs.replay_run import ReplayRequest, run_replay
from tiltlog.replay import ReplayOptions

GRID = kalman_grid("1e-4:1e-2:10log", "0.001:0.01:4log", None)  # 40 configurations


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    return simulated_on_first_use(tmp_path_factory.mktemp("size"),
                                  {"steps": ("steps", {"seed": "2"})})("steps")  # fmt: skip


def _request(recording, folder, **kw):
    return ReplayRequest(files=(recording,), options=ReplayOptions(configs=GRID),
                         mcap_out=folder / "r.mcap", csv_out=folder / "r.csv", **kw)  # fmt: skip


def test_the_estimates_are_near_what_is_written(recording, tmp_path):
    run_replay(_request(recording, tmp_path), show_progress=False)
    n = 2045  # the steps scenario: 20.4 s at 100 Hz
    mcap = output_size.estimated_mcap_bytes(recording.stat().st_size, n, len(GRID))
    csv = output_size.estimated_csv_bytes(n, len(GRID))
    assert 0.67 < (tmp_path / "r.mcap").stat().st_size / mcap < 1.5
    assert 0.67 < (tmp_path / "r.csv").stat().st_size / csv < 1.5


def test_above_the_limit_replay_refuses_before_any_work(recording, tmp_path, monkeypatch):
    monkeypatch.setattr(output_size, "LARGE_OUTPUT_BYTES", 100_000)
    with pytest.raises(OutputError) as refused:
        run_replay(_request(recording, tmp_path), show_progress=False)
    message = str(refused.value)
    assert message.startswith("Replay would write about ")
    assert "(40 series × 2045 samples); give --force to write it" in message
    assert list(tmp_path.iterdir()) == []  # nothing written, not even a temporary file
    run_replay(_request(recording, tmp_path, force=True), show_progress=False)
    assert (tmp_path / "r.mcap").stat().st_size > 100_000


SIZES = [(999, "999 bytes"), (1_500, "1.5 kB"), (826_000_000, "826.0 MB"), (1.2e9, "1.2 GB")]


@pytest.mark.parametrize(("size", "text"), SIZES)
def test_sizes_are_said_plainly(size, text):
    assert output_size.human_size(size) == text
