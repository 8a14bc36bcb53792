"""The series spool: a sweep's blocks on disk, read back as CSV columns a chunk at a time."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from tiltlog.outputs.csv_writer import write_series_csv
from tiltlog.outputs.series_spool import SeriesSpool


def test_blocks_come_back_as_the_columns_they_were(tmp_path):
    rng = np.random.default_rng(4)
    series = rng.normal(0.0, 50.0, (7, 1001))
    series[2, 10] = np.nan
    labels = [f"c{i}" for i in range(7)]
    with SeriesSpool(tmp_path, labels, 1001) as spool:
        for lo, hi in ((0, 3), (3, 6), (6, 7)):  # blocks of a sweep, one reused buffer's worth
            spool.add_block(labels[lo:hi], series[lo:hi].copy(), None)
        columns = spool.columns()
        assert list(columns) == labels
        for i, label in enumerate(labels):
            column = columns[label]
            assert len(column) == 1001
            np.testing.assert_array_equal(column[0:1001], series[i])
            np.testing.assert_array_equal(column[500:733], series[i, 500:733])
            finite = series[i][np.isfinite(series[i])]
            assert column.max_abs_finite() == np.max(np.abs(finite))
        assert len(list(tmp_path.iterdir())) == 1  # the spool itself, hidden beside the output
    assert list(tmp_path.iterdir()) == []  # and gone when closed


def test_a_spooled_csv_is_the_csv_of_the_arrays(tmp_path):
    rng = np.random.default_rng(5)
    series = rng.normal(0.0, 90.0, (5, 2500))
    labels = [f"replay_kalman_{i:02d}_deg" for i in range(5)]
    t = np.arange(2500) * 0.01
    write_series_csv(tmp_path / "direct.csv", {"time_s": t, **dict(zip(labels, series))})
    with SeriesSpool(tmp_path, labels, 2500) as spool:
        spool.add_block(labels[:2], series[:2], None)
        spool.add_block(labels[2:], series[2:], None)
        write_series_csv(tmp_path / "spooled.csv", {"time_s": t, **spool.columns()})
    assert (tmp_path / "spooled.csv").read_bytes() == (tmp_path / "direct.csv").read_bytes()
    back = pd.read_csv(tmp_path / "spooled.csv")
    np.testing.assert_allclose(back[labels].to_numpy().T, series, rtol=0, atol=5e-10)


def test_the_spool_is_removed_when_the_replay_fails(tmp_path):
    with pytest.raises(KeyboardInterrupt), SeriesSpool(tmp_path, ["a", "b"], 10) as spool:
        spool.add_block(["a"], np.zeros((1, 10)), None)
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


def test_blocks_out_of_order_are_refused(tmp_path):
    with SeriesSpool(tmp_path, ["a", "b"], 10) as spool, pytest.raises(ValueError, match="order"):
        spool.add_block(["b"], np.zeros((1, 10)), None)
