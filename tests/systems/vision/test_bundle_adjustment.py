"""Sparse bundle adjustment against a known synthetic reconstruction."""

import numpy as np

from uavlab.systems.vision import bundle_adjustment as dut

K = np.array([[560.0, 0, 320], [0, 560.0, 180], [0, 0, 1]])


def problem(seed=0, n_cams=5, n_pts=200):
    rng = np.random.default_rng(seed)
    X = np.column_stack((rng.uniform(-2, 2, n_pts), rng.uniform(-1, 1, n_pts),
                         rng.uniform(3, 6, n_pts)))
    R = np.stack([dut._exp_so3(rng.normal(0, 0.05, (1, 3)))[0]
                  for _ in range(n_cams)])
    R[0] = np.eye(3)
    c = np.column_stack((np.linspace(0, 1.0, n_cams), rng.normal(0, .1, n_cams),
                         rng.normal(0, .1, n_cams)))
    c[0] = 0
    t = -np.einsum("nij,nj->ni", R, c)
    cam = np.repeat(np.arange(n_cams), n_pts)
    pt = np.tile(np.arange(n_pts), n_cams)
    r, _ = dut._residuals(K, R, t, X, cam, pt, np.zeros((len(cam), 2)))
    uv = r + rng.normal(0, 0.5, r.shape)  # pixels with 0.5 px noise
    return R, t, X, cam, pt, uv


def test_recovers_poses_and_points_from_perturbed_start():
    R, t, X, cam, pt, uv = problem()
    rng = np.random.default_rng(5)
    R0 = np.array(R)
    R0[2:] = dut._exp_so3(rng.normal(0, 0.01, (3, 3))) @ R[2:]
    t0 = t + np.r_[np.zeros((2, 3)), rng.normal(0, 0.03, (3, 3))]
    X0 = X + rng.normal(0, 0.05, X.shape)
    fixed = np.array([True, True, False, False, False])
    res = dut.bundle_adjust(K, R0, t0, X0, cam, pt, uv, fixed, iterations=10)
    assert res.final_cost < 0.05 * res.initial_cost
    assert np.median(res.residual_px) < 1.0  # at the noise level
    assert np.abs(res.t - t).max() < 0.01
    assert np.median(np.linalg.norm(res.points - X, axis=1)) < 0.02
    np.testing.assert_array_equal(res.R[:2], R0[:2])  # fixed stay fixed


def test_scale_anchor_holds_the_baseline():
    R, t, X, cam, pt, uv = problem(seed=1)
    fixed = np.zeros(5, bool)
    fixed[0] = True
    c = -np.einsum("nji,nj->ni", R, t)
    d01 = np.linalg.norm(c[1] - c[0])
    X0 = X * 1.0 + 0.02
    res = dut.bundle_adjust(K, R, t * 1.05, X0, cam, pt, uv, fixed,
                            scale_anchor=(0, 1, d01), iterations=10)
    c_new = -np.einsum("nji,nj->ni", res.R, res.t)
    assert abs(np.linalg.norm(c_new[1] - c_new[0]) - d01) < 1e-9
    assert np.abs(c_new - c).max() < 0.02
