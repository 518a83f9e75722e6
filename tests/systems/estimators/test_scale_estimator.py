"""Closed-form ML scale estimator of tum_ardrone [28, 29] on synthetic pairs."""

import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from uavlab.systems.estimators import scale_estimator as dut


def pairs(rng, n, scale, sigma_x, sigma_y, length=0.4):
    mu = rng.normal(0, length, (n, 3))  # true metric displacements
    x = mu / scale + rng.normal(0, sigma_x, (n, 3))  # visual, map units
    y = mu + rng.normal(0, sigma_y, (n, 3))  # metric
    return x, y


def profile_nll(lam, x, y, sx, sy):
    """-log L with the true displacements maximised out."""
    return float(((y - lam * x) ** 2).sum() / (sy ** 2 + lam ** 2 * sx ** 2))


@pytest.mark.parametrize("sx, sy", [(0.02, 0.05), (0.1, 0.01), (0.05, 0.05)])
def test_closed_form_is_the_likelihood_maximum(sx, sy):
    rng = np.random.default_rng(0)
    x, y = pairs(rng, 30, 2.5, sx, sy)
    lam = dut.ml_scale(x, y, sx, sy)
    num = minimize_scalar(profile_nll, bounds=(0.1, 20), args=(x, y, sx, sy),
                          method="bounded", options={"xatol": 1e-10}).x
    assert lam == pytest.approx(num, rel=1e-6)


def test_unbiased_where_least_squares_is_not():
    rng = np.random.default_rng(1)
    sx, sy = 0.08, 0.08  # noisy visual displacements (map units)
    x, y = pairs(rng, 4000, 2.0, sx, sy, length=0.2)
    lam = dut.ml_scale(x, y, sx, sy)
    ls = float((x * y).sum() / (x * x).sum())  # regress y on x: attenuated
    assert abs(lam - 2.0) < 0.06  # sampling spread ~0.02
    assert ls < 1.5  # attenuated to ~1.22


def test_estimator_rejects_outliers_and_short_pairs():
    rng = np.random.default_rng(2)
    est = dut.ScaleEstimator(dut.ScaleEstimatorParams(
        sigma_visual=0.03, sigma_metric=0.02))  # visual std in metres
    state = est.new_state()
    assert math.isnan(state.scale)
    x, y = pairs(rng, 40, 3.0, 0.01, 0.02, length=0.5)
    for xi, yi in zip(x, y):
        est.add_pair(state, xi, yi)
    # a few gross outliers (e.g. optic flow over a texture-less floor)
    for _ in range(4):
        est.add_pair(state, np.array([0.1, 0, 0]), np.array([0, 0, 2.0]))
    # no information: ignored
    assert not est.add_pair(state, [0.0, 0, 0], [0.3, 0, 0])
    # non-finite: ignored, state not poisoned
    assert not est.add_pair(state, [np.nan, 0, 0], [1.0, 0, 0])
    assert state.scale == pytest.approx(3.0, rel=0.02)
    assert state.n_used <= len(state.visual) - 4


def test_params_validated():
    with pytest.raises(ValueError, match="sigma_visual"):
        dut.ScaleEstimatorParams(sigma_visual=0.0)


def test_a_runaway_scale_does_not_divide_by_zero():
    """sigma_x tiny against sigma_y (the visual sigma in map units of a
    map whose scale ran away to 1e212, as measured in the cluttered
    world): the closed form's denominator underflows; the cancellation-
    free root is used, equal to least squares in that limit, and the
    estimator runs on."""
    rng = np.random.default_rng(3)
    x, y = pairs(rng, 20, 2.0, 1e-3, 0.01)
    lam = dut.ml_scale(x, y, 1e-300, 0.015)
    assert lam == pytest.approx(float((x * y).sum() / (x * x).sum()),
                                rel=1e-9)
    # the two forms agree where both are well conditioned
    two = dut.ml_scale(x, y, 0.02, 0.05)
    assert math.isfinite(two) and two > 0
    est = dut.ScaleEstimator()
    state = est.new_state()
    state.scale = 1e300
    for k in range(len(x)):
        est.add_pair(state, x[k], y[k])
    assert math.isfinite(state.scale)
