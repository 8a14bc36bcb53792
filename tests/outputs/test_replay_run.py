"""run_replay over several files: a process per file (--jobs) gives what one process gives."""

from __future__ import annotations

import json

import pytest

from tests.helpers.cli import assert_one_sentence_error, run
from tests.helpers.recordings import simulated_on_first_use
from tiltlog.errors import ConfigError
from tiltlog.outputs.replay_run import ReplayRequest, run_replay
from tiltlog.outputs.report import results_json
from tiltlog.replay import ReplayOptions


@pytest.fixture(scope="module")
def trials(tmp_path_factory):
    path = simulated_on_first_use(tmp_path_factory.mktemp("jobs"), {
        f"static-{k}": ("static", {"seed": str(k), "duration": "12"}) for k in (1, 2, 3)
    })  # fmt: skip
    return tuple(path(f"static-{k}") for k in (1, 2, 3))


def test_files_in_processes_give_the_figures_and_files_of_one_process(trials, tmp_path):
    outputs = {}
    for jobs in (1, 2):
        folder = tmp_path / f"jobs{jobs}"
        folder.mkdir()
        request = ReplayRequest(files=trials, options=ReplayOptions(), csv_out=folder, jobs=jobs)
        ran = run_replay(request, show_progress=False)
        outputs[jobs] = (
            json.dumps(results_json(ran.results)),
            ran.report(False).replace(str(folder), "OUT"),
            {p.name: p.read_bytes() for p in sorted(folder.iterdir())},
        )
    assert outputs[1] == outputs[2]
    assert len(outputs[2][2]) == 6  # a CSV and its configuration table per file


def test_jobs_must_be_a_count():
    with pytest.raises(ConfigError, match=r"^--jobs must be 1 or more, not 0\.$"):
        ReplayRequest(files=(), options=ReplayOptions(), jobs=0)


def test_a_memory_that_is_not_a_size_is_one_sentence(trials):
    assert_one_sentence_error(run("replay", str(trials[0]), "--memory", "lots"), "--memory",
                              "is not a size")  # fmt: skip
    assert_one_sentence_error(run("replay", str(trials[0]), "--memory", "10K"), "memory budget",
                              "at least 1 MB")  # fmt: skip
