"""A block of estimates is a mapping of its rows, handed back without a copy."""

import numpy as np
import pytest

from tiltlog.errors import DataError
from tiltlog.metrics.rows import EstimateBlock, estimate_rows


def test_a_block_maps_labels_to_its_rows_without_copying():
    values = np.arange(12.0).reshape(3, 4)
    block = EstimateBlock(["a", "b", "c"], values)
    assert list(block) == ["a", "b", "c"] and len(block) == 3
    assert np.shares_memory(block["b"], values) and block["b"].tolist() == [4, 5, 6, 7]
    labels, rows = estimate_rows(block)
    assert labels == ("a", "b", "c") and rows is values


def test_a_mapping_is_stacked():
    labels, rows = estimate_rows({"x": [1.0, 2.0], "y": np.array([3.0, 4.0])})
    assert labels == ("x", "y") and rows.tolist() == [[1, 2], [3, 4]]
    assert estimate_rows({})[1].shape == (0, 0)


def test_a_block_says_what_it_needs():
    with pytest.raises(DataError, match="one distinct label per row"):
        EstimateBlock(["a", "a"], np.zeros((2, 3)))
    with pytest.raises(DataError, match="2-D float64"):
        EstimateBlock(["a"], np.zeros(3))
    with pytest.raises(DataError, match="C-contiguous"):
        EstimateBlock(["a", "b"], np.zeros((3, 2)).T)
