"""row_norm: the same floats as np.linalg.norm(axis=1)."""

import numpy as np
import pytest

from uavlab.systems.vectors import row_norm


@pytest.mark.parametrize("n", [0, 1, 2, 3, 7, 8, 9, 100, 5000])
@pytest.mark.parametrize("columns", [2, 3])
def test_row_norm_equals_numpy_bit_for_bit(n, columns):
    rng = np.random.default_rng(n)
    X = rng.normal(size=(n, columns)) * 10.0 ** rng.uniform(-6, 6, (n, 1))
    assert np.array_equal(row_norm(X), np.linalg.norm(X, axis=1))
    # a strided view (a column slice of a wider array) too
    W = rng.normal(size=(n, 5))
    assert np.array_equal(row_norm(W[:, 1:1 + columns]),
                          np.linalg.norm(W[:, 1:1 + columns], axis=1))


def test_row_norm_of_other_shapes_is_numpy_norm():
    X = np.arange(8.0).reshape(2, 4)
    assert np.array_equal(row_norm(X), np.linalg.norm(X, axis=1))
    assert np.isnan(row_norm(np.array([[np.nan, 0.0, 0.0]]))[0])
