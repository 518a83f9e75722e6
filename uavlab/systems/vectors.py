"""Row-wise helpers for (N, 2) and (N, 3) arrays of points, pixels and
directions.

`row_norm` is the Euclidean norm of every row, the same floats as
``np.linalg.norm(X, axis=1)`` (numpy reduces a short row left to right:
sqrt((x*x + y*y) + z*z)) at a third of its cost: a reduction along a
length-3 axis runs numpy's inner loop once per row.
"""

from __future__ import annotations

import numpy as np


def row_norm(X: np.ndarray) -> np.ndarray:
    """|X_i| for every row of an (N, 2) or (N, 3) float64 array (else
    np.linalg.norm along the last axis)."""
    X = np.asarray(X)
    if X.ndim != 2 or X.shape[1] not in (2, 3) or X.dtype != np.float64:
        return np.linalg.norm(X, axis=-1)
    x, y = X[:, 0], X[:, 1]
    if X.shape[1] == 2:
        return np.sqrt(x * x + y * y)
    z = X[:, 2]
    return np.sqrt(x * x + y * y + z * z)
