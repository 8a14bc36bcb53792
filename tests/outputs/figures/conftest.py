"""Short simulated recordings shared by the figure tests (made once a session: a few seconds)."""

from __future__ import annotations

import pytest

from tests.helpers.recordings import simulated_on_first_use

RECORDINGS = {  # name -> (scenario, options)
    "static": ("static", {"seed": "1", "duration": "12"}),
    "static2": ("static", {"seed": "2", "duration": "12"}),
    "steps": ("steps", {"seed": "1", "hold": "3"}),  # 0, 30, 45, 60°: three steps, 3-s holds
    "angles": ("angles", {"seed": "1", "hold": "3", "move": "1"}),  # four 3-s holds
    "wheel": ("wheel", {"seed": "1", "duration": "8"}),  # 2 s rest, 1 s spin-up, 2.5 turns
    # the study's Exp 5 failure: the firmware integrates the y gyro, the wheel turns about x
    "wheel_y": ("wheel", {"seed": "1", "duration": "6", "gyro_axis": "1"}),
}


@pytest.fixture(scope="session")
def recording(tmp_path_factory):
    """recording(name) -> the path of that simulated recording, made on first use."""
    return simulated_on_first_use(tmp_path_factory.mktemp("figures"), RECORDINGS)
