"""Metric scale of the monocular map, the closed-form ML estimator of [28, 29].

Engel, Sturm and Cremers (tum_ardrone) collect pairs of displacements over
the same time interval: x_i from the visual SLAM (map units) and y_i from the
metric sensors (optic-flow velocity integrated, ultrasonic altitude
differences) [m]. With x_i ~ N(mu_i, sigma_x^2 I) and
y_i ~ N(lambda mu_i, sigma_y^2 I), maximising the likelihood over the unknown
true displacements mu_i and the scale lambda gives, with

    s_xx = sigma_y^2 sum x_i.x_i,  s_yy = sigma_x^2 sum y_i.y_i,
    s_xy = sigma_x sigma_y sum x_i.y_i,

the closed form

    lambda* = (s_yy - s_xx + sign(s_xy) sqrt((s_yy - s_xx)^2 + 4 s_xy^2))
              / (2 (sigma_x / sigma_y) s_xy)

(metres per map unit). Unlike least squares on either side it is unbiased
by the noise of both sensors. Outlier pairs are removed by comparing each
pair's own estimate with the median of all (as tum_ardrone does). The
visual noise is given in metres and converted to map units with the current
estimate (sigma_x = sigma_visual / lambda), so the weighting does not depend
on the map's arbitrary unit; the closed form is iterated on that.

`ScaleState` holds the pairs (copyable, for a Drake Context); the pure
functions are `ml_scale` and `add_pair`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from uavlab.systems.validation import require


@dataclass(frozen=True)
class ScaleEstimatorParams:
    """Noise of the two displacement sources and the pair bookkeeping."""

    sigma_visual: float = 0.005  # std of a visual displacement, in metres
    #                             (converted to map units with the current
    #                             scale: sigma_x = sigma_visual / lambda)
    sigma_metric: float = 0.015  # std of a metric displacement [m]: optic
    #                             flow integrated over ~0.5 s + altimeter
    max_pairs: int = 400  # oldest pairs dropped beyond
    outlier_ratio: float = 0.5  # |lambda_i / median - 1| above -> dropped
    min_pairs: int = 1  # pairs needed before a scale is reported

    def __post_init__(self):
        for name in ("sigma_visual", "sigma_metric", "outlier_ratio"):
            require(getattr(self, name) > 0, name, "must be > 0")
        require(self.max_pairs >= 1, "max_pairs", "must be >= 1")
        require(self.min_pairs >= 1, "min_pairs", "must be >= 1")


def ml_scale(x, y, sigma_x: float, sigma_y: float) -> float:
    """Closed-form ML scale lambda with y ~ lambda x, pairs (N, d) [28, 29].

    Returns NaN when the pairs carry no information (sum x.y == 0). When
    the closed form's denominator underflows (sigma_x tiny against sigma_y:
    a map whose scale estimate ran away), the same root in its
    cancellation-free form, 2 s_xy' / (sign(s_xy) root' - d'), with every
    term divided by sigma_y^2 (its limit at sigma_x -> 0 is least squares,
    sum x.y / sum x.x).
    """
    x = np.atleast_2d(np.asarray(x, float))
    y = np.atleast_2d(np.asarray(y, float))
    s_xx = sigma_y ** 2 * float((x * x).sum())
    s_yy = sigma_x ** 2 * float((y * y).sum())
    s_xy = sigma_x * sigma_y * float((x * y).sum())
    if s_xy == 0.0:
        return math.nan
    d = s_yy - s_xx
    root = math.copysign(math.sqrt(d * d + 4.0 * s_xy * s_xy), s_xy)
    den = 2.0 * (sigma_x / sigma_y) * s_xy
    if den != 0.0 and math.isfinite(den) and math.isfinite(root):
        return (d + root) / den
    r2 = (sigma_x / sigma_y) ** 2
    sxy, sxx = float((x * y).sum()), float((x * x).sum())
    d = r2 * float((y * y).sum()) - sxx
    below = math.copysign(math.sqrt(d * d + 4.0 * r2 * sxy * sxy), sxy) - d
    return 2.0 * sxy / below if below != 0.0 else math.nan


def single_pair_scales(x, y, sigma_x: float, sigma_y: float) -> np.ndarray:
    """ml_scale of every pair alone (vectorised), (N,)."""
    x = np.atleast_2d(np.asarray(x, float))
    y = np.atleast_2d(np.asarray(y, float))
    s_xx = sigma_y ** 2 * (x * x).sum(1)
    s_yy = sigma_x ** 2 * (y * y).sum(1)
    s_xy = sigma_x * sigma_y * (x * y).sum(1)
    d = s_yy - s_xx
    root = np.copysign(np.sqrt(d * d + 4.0 * s_xy * s_xy), s_xy)
    with np.errstate(divide="ignore", invalid="ignore"):
        return (d + root) / (2.0 * (sigma_x / sigma_y) * s_xy)


@dataclass
class ScaleState:
    """The displacement pairs collected for the current map."""

    visual: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    metric: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    scale: float = math.nan  # current estimate [m per map unit]
    n_used: int = 0  # pairs kept after outlier rejection


class ScaleEstimator:
    """Pairs in, scale out; the state is a `ScaleState`."""

    def __init__(self, params: ScaleEstimatorParams = None):
        self.params = params if params is not None else ScaleEstimatorParams()

    def new_state(self) -> ScaleState:
        return ScaleState()

    def add_pair(self, state: ScaleState, visual_displacement,
                 metric_displacement) -> bool:
        """Adds one pair (both in the same axes) and re-estimates the scale.

        Returns False (pair ignored) when either is not finite or zero.
        Choose pairs by their duration or their *visual* length, never by
        the noisy metric length (that selection biases the scale upward).
        """
        p = self.params
        x = np.asarray(visual_displacement, float).reshape(3)
        y = np.asarray(metric_displacement, float).reshape(3)
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
            return False
        if not (np.any(x) and np.any(y)):
            return False
        state.visual = np.vstack((state.visual, x))[-p.max_pairs:]
        state.metric = np.vstack((state.metric, y))[-p.max_pairs:]
        self._estimate(state)
        return True

    def _estimate(self, state: ScaleState):
        p = self.params
        if len(state.visual) < p.min_pairs:
            return
        lam0 = state.scale if math.isfinite(state.scale) else 1.0
        lam_i = single_pair_scales(state.visual, state.metric,
                                   p.sigma_visual / lam0, p.sigma_metric)
        ok = np.isfinite(lam_i) & (lam_i > 0)
        if not ok.any():
            return
        med = float(np.median(lam_i[ok]))
        ok &= np.abs(lam_i / med - 1.0) <= p.outlier_ratio
        # sigma_visual is metric: in map units it is sigma_visual / lambda,
        # so iterate the closed form from the median (converges in a few)
        lam = med
        for _ in range(3):
            lam_new = ml_scale(state.visual[ok], state.metric[ok],
                               p.sigma_visual / lam, p.sigma_metric)
            if not (math.isfinite(lam_new) and lam_new > 0):
                break
            lam = lam_new
        if math.isfinite(lam) and lam > 0:
            state.scale = lam
            state.n_used = int(ok.sum())
