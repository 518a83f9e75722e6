"""ORB front-end: the bucketed (grid) keypoint selection."""

import numpy as np
import pytest

from uavlab.systems.validation import ConfigError
from fractions import Fraction

from uavlab.systems.vision.features import (
    OrbExtractor,
    OrbParams,
    _strongest_first,
    contrast_below,
    grid_select,
)


def test_grid_select_keeps_per_cell_then_strongest():
    # 2 x 1 grid over a 100 x 10 image: 6 strong points on the left,
    # 3 weak ones on the right.
    xy = np.array([[5.0 + i, 5.0] for i in range(6)]
                  + [[60.0 + i, 5.0] for i in range(3)])
    response = np.array([10, 9, 8, 7, 6, 5, 1, 0.5, 0.2])
    keep = grid_select(xy, response, (100, 10), (2, 1), per_cell=2, total=5)
    # two of each cell first (0, 1 and 6, 7), then the strongest left (2)
    assert keep.tolist() == [0, 1, 2, 6, 7]
    # fewer candidates than the total: all of them
    assert grid_select(xy, response, (100, 10), (2, 1), 2, 20).size == 9


def _grid_select_lexsort(xy, response, image_size, cells, per_cell, total):
    """The two-lexsort formulation grid_select replaced (reference)."""
    n = len(response)
    if n <= total:
        return np.arange(n)
    cols, rows = cells
    cx = np.clip((xy[:, 0] * cols / image_size[0]).astype(int), 0, cols - 1)
    cy = np.clip((xy[:, 1] * rows / image_size[1]).astype(int), 0, rows - 1)
    cell = cy * cols + cx
    order = np.lexsort((-response, cell))
    sorted_cell = cell[order]
    rank = np.empty(n, dtype=np.int64)
    rank[order] = np.arange(n) - np.searchsorted(sorted_cell, sorted_cell)
    keep = np.lexsort((-response, np.minimum(rank, per_cell)))[:total]
    return np.sort(keep)


@pytest.mark.parametrize("seed", range(40))
def test_grid_select_equals_the_lexsort_reference(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 13000))
    xy = rng.uniform(0, 1, (n, 2)) * [640, 360]
    # ties in the response (float32 Harris scores repeat) on odd seeds
    response = (rng.choice(rng.uniform(-1e-4, 1e-3, 40), n) if seed % 2
                else rng.uniform(-1e-4, 1e-3, n))
    cells = (int(rng.integers(1, 10)), int(rng.integers(1, 8)))
    per_cell, total = int(rng.integers(1, 30)), int(rng.integers(10, 1000))
    assert np.array_equal(
        grid_select(xy, response, (640, 360), cells, per_cell, total),
        _grid_select_lexsort(xy, response, (640, 360), cells, per_cell,
                             total))


def _two_contrast_image(seed=0):
    """Left half sharp noise, right half the same texture at 1/6 contrast
    (a textured obstacle in front of a sharper wall)."""
    import cv2

    rng = np.random.default_rng(seed)
    tex = cv2.resize(rng.uniform(0, 255, (45, 80)).astype(np.float32),
                     (640, 360), interpolation=cv2.INTER_NEAREST)
    tex = cv2.GaussianBlur(tex, (0, 0), 1.0)
    image = tex.copy()
    image[:, 320:] = 128 + (tex[:, 320:] - 128) / 6
    return np.clip(image, 0, 255).astype(np.uint8)


def test_grid_detection_spreads_keypoints_to_the_weaker_half():
    gray = _two_contrast_image()
    ranked = OrbExtractor(OrbParams(n_features=400)).extract(gray)
    grid = OrbExtractor(OrbParams(n_features=400,
                                  detection="grid")).extract(gray)
    right_ranked = float(np.mean(ranked.xy[:, 0] > 330))
    right_grid = float(np.mean(grid.xy[:, 0] > 330))
    assert len(grid) == 400 and grid.descriptors.shape == (400, 32)
    assert right_ranked < 0.1  # the sharp half takes the global ranking
    assert right_grid > 0.3  # bucketing keeps the weak half's corners


@pytest.mark.parametrize("key, value", [
    ("detection", "fast"), ("per_cell", 0), ("grid_cells", (0, 5)),
    ("grid_candidates", 10)])
def test_bad_grid_settings_name_the_field(key, value):
    with pytest.raises(ConfigError, match=f"'{key}'"):
        OrbParams(**{key: value})


@pytest.mark.parametrize("seed", range(3))
def test_contrast_below_decides_like_numpy_std(seed):
    # the exact integer test against np.std < min_std on images of every
    # contrast, except where the exact deviation equals min_std (a tie
    # np.std's rounding breaks either way)
    rng = np.random.default_rng(seed)
    checked = 0
    for k in range(400):
        h, w = rng.integers(1, 70, 2)
        if k % 3:
            image = (rng.integers(0, 3, (h, w)) * rng.integers(0, 9)
                     + rng.integers(0, 250)).astype(np.uint8)
        else:
            image = rng.integers(0, 256, (h, w)).astype(np.uint8)
        x = [int(v) for v in image.ravel()]
        n2_var = len(x) * sum(v * v for v in x) - sum(x) ** 2
        for min_std in (0.0, 0.1, 1 / 3, 1.0, 2.0, 4.0, 50.0, 80.0):
            if n2_var == (Fraction(min_std) * len(x)) ** 2:
                continue
            assert contrast_below(image, min_std) == (
                float(image.std()) < min_std), (h, w, min_std)
            checked += 1
    assert checked > 3000
    assert contrast_below(np.zeros((0, 0), np.uint8), 4.0)
    assert not contrast_below(np.full((5, 5), 7, np.uint8), 0.0)
    assert contrast_below(np.full((5, 5), 7, np.uint8), float("inf"))
    assert not contrast_below(np.full((5, 5), 7, np.uint8), float("nan"))
    # a full frame: sums far beyond 2^32
    frame = rng.integers(0, 256, (360, 640)).astype(np.uint8)
    assert not contrast_below(frame, 4.0) and contrast_below(frame, 80.0)


@pytest.mark.parametrize("seed", range(3))
def test_strongest_first_is_the_stable_descending_argsort(seed):
    # float32 values with many ties, -0.0 beside +0.0, infinities; and
    # values the keys cannot hold (float64, NaN): the argsort itself
    rng = np.random.default_rng(seed)
    for k in range(60):
        n = int(rng.integers(0, 4000))
        v = (rng.integers(-6, 6, n) * 0.25).astype(np.float32).astype(float)
        v[rng.random(n) < 0.1] = -0.0
        if n > 3:
            v[:2] = np.inf, -np.inf
        cases = [v, rng.standard_normal(n).astype(np.float32).astype(float),
                 rng.standard_normal(n)]
        if n:
            w = v.copy()
            w[0] = np.nan
            cases.append(w)
        for values in cases:
            assert np.array_equal(_strongest_first(values),
                                  np.argsort(-values, kind="stable"))
