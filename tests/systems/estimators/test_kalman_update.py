"""The one Kalman update kernel: the textbook result where the textbook is
well posed, a symmetric positive semi-definite P where it is not."""

import numpy as np
import pytest

from uavlab.systems.estimators.kalman_update import (
    joseph_update,
    solve_spd,
    textbook_update,
)


def _spd(rng, n, cond=10.0):
    """A random symmetric positive definite matrix of condition ``cond``."""
    q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return q @ np.diag(np.geomspace(1.0, 1.0 / cond, n)) @ q.T


@pytest.mark.parametrize("seed", range(20))
@pytest.mark.parametrize("diagonal_r", [True, False])
def test_agrees_with_the_textbook_form_when_well_conditioned(seed,
                                                             diagonal_r):
    rng = np.random.default_rng(seed)
    n, m = rng.integers(2, 13), rng.integers(1, 6)
    x = rng.standard_normal(n)
    P = _spd(rng, n)
    H = rng.standard_normal((m, n))
    R = (rng.uniform(0.1, 1.0, m) if diagonal_r else _spd(rng, m) + 0.1
         * np.eye(m))
    y = rng.standard_normal(m)
    x1, P1, S1 = joseph_update(x, P, y, H, R)
    x0, P0, S0 = textbook_update(x, P, y, H, R)
    np.testing.assert_allclose(S1, S0, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(x1, x0, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(P1, P0, rtol=1e-9, atol=1e-10)
    assert np.array_equal(P1, P1.T)


@pytest.mark.parametrize("seed", range(20))
def test_stays_symmetric_psd_when_ill_conditioned(seed):
    """P spanning 12 decades, two near-identical near-exact sensors (R
    1e-12): P+ is exactly symmetric, its eigenvalues >= 0 to round-off,
    the update finite."""
    rng = np.random.default_rng(100 + seed)
    n, m = 12, 4
    P = _spd(rng, n, cond=1e12)
    H = rng.standard_normal((m, n))
    H[1] = H[0] * (1.0 + 1e-9)  # two almost identical rows
    R = np.full(m, 1e-12)
    x, y = rng.standard_normal(n), rng.standard_normal(m)
    x1, P1, _ = joseph_update(x, P, y, H, R)
    assert np.all(np.isfinite(x1)) and np.all(np.isfinite(P1))
    assert np.array_equal(P1, P1.T)
    eig = np.linalg.eigvalsh(P1)
    assert eig.min() >= -1e-12 * np.abs(eig).max()
    # the update never adds uncertainty: trace(P+) <= trace(P)
    assert np.trace(P1) <= np.trace(P) * (1.0 + 1e-9)


def test_inputs_are_not_modified():
    rng = np.random.default_rng(7)
    x, P = rng.standard_normal(4), _spd(rng, 4)
    H, R, y = rng.standard_normal((2, 4)), np.array([0.1, 0.2]), np.ones(2)
    copies = [a.copy() for a in (x, P, H, R, y)]
    joseph_update(x, P, y, H, R)
    for a, b in zip((x, P, H, R, y), copies):
        assert np.array_equal(a, b)


def test_a_singular_innovation_covariance_still_solves():
    """R = 0 and H P H^T of rank 1: dposv refuses S, least squares gives
    a finite gain."""
    S = np.array([[1.0, 1.0], [1.0, 1.0]])
    X = solve_spd(S, np.array([[1.0], [1.0]]))
    assert np.all(np.isfinite(X))
    np.testing.assert_allclose(S @ X, [[1.0], [1.0]], atol=1e-12)


def test_every_filter_calls_the_one_kernel():
    """The fusion EKF and the face tracker's KF give the kernel's result
    (no second update formula); the visual EKF keeps its own arithmetic
    (explicit inverse, bit-identical SLAM logs) and agrees to round-off."""
    from types import SimpleNamespace

    from uavlab.systems.estimators import fusion_model, kalman, visual_ekf

    rng = np.random.default_rng(3)
    x, P = rng.standard_normal(6), _spd(rng, 6)
    H, R = rng.standard_normal((3, 6)), np.array([0.2, 0.3, 0.4])
    z = rng.standard_normal(3)
    ref_x, ref_P, _ = joseph_update(x, P, z - H @ x, H, R)
    ex, eP, _ = fusion_model.ekf_update(x, P, z, H @ x, H, R)
    assert np.array_equal(ex, ref_x) and np.array_equal(eP, ref_P)
    kx, kP = kalman.kf_update(x, P, z, H, np.diag(R))
    np.testing.assert_allclose(kx, ref_x, rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(kP, ref_P, rtol=1e-13, atol=1e-14)
    assert "joseph_update" not in \
        visual_ekf.VisualEkf._update.__code__.co_names
    n = visual_ekf._N
    x, P = rng.standard_normal(n), _spd(rng, n)
    H, R = rng.standard_normal((3, n)), np.diag([0.2, 0.3, 0.4])
    y = rng.standard_normal(3)
    ref_x, ref_P, ref_S = joseph_update(x, P, y, H, R)
    s = SimpleNamespace(x=x.copy(), P=P.copy())
    S = visual_ekf.VisualEkf._update(None, s, y, H, R)
    np.testing.assert_allclose(S, ref_S, rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(s.x, ref_x, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(s.P, ref_P, rtol=1e-10, atol=1e-12)
