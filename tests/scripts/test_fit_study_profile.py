"""scripts/fit_study_profile.py: the study profile's stored values are what its fit finds, and
they put the study's six figures within ±20 % for most other seeds too.

The whole fit takes about 25 minutes (scipy least squares, a few dozen evaluations of three
seed triples); here one Gauss-Newton step from the stored values, on the same three triples,
must move no value by more than a few per cent: the stored values are the fit's optimum.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from tiltlog.sim import profiles

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "fit_study_profile.py"


@pytest.fixture(scope="module")
def fit():
    spec = importlib.util.spec_from_file_location("fit_study_profile", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


STORED = (
    profiles.STUDY_VIBRATION_G,
    profiles.STUDY_GYRO_TEMPCO_DPS_PER_C,
    profiles.STUDY_WARMUP_TAU_S,
)


def test_the_stored_values_are_the_fits_optimum(fit):
    step = fit.newton_step(STORED, range(3))
    assert np.all(np.abs(step) < 0.05), dict(zip(("vibration", "tempco", "tau"), step))


def test_the_study_figures_hold_for_most_seed_triples_and_its_ordering_for_all(fit):
    """The issue's target is five of any six triples. A triple passes all six figures with a
    probability of about 0.85 here (docs/simulator.md, "How robust"): on nine triples, the
    fit's three and six more, at least seven pass, and every one keeps the study's ordering."""
    rows = fit.table(STORED, range(9))
    ratio = rows / np.array(fit.STUDY)
    inside = np.all(np.abs(ratio - 1.0) <= fit.TOLERANCE, axis=1)
    assert inside[0], np.round(ratio[0], 2)  # the demo's seeds, 1-3
    assert inside.sum() >= 7, np.round(ratio, 2)
    ordered = (rows[:, 2] < rows[:, 0]) & (rows[:, 5] < rows[:, 3]) & (rows[:, 4] > rows[:, 1])
    assert ordered.all(), np.round(rows, 3)
