"""Shared fusion model: Jacobians, batch forms, resampling, Joseph update."""

import numpy as np
import pytest

from uavlab.systems.estimators import fusion_model as dut

BLOCKS = ("rpy", "rates", "flow", "range", "baro", "gps")


def model(bias=False):
    return dut.FusionModel(1.38, 9.81, (0.016, 0.016, 0.03), 0.01,
                           bias_tau_s=100.0 if bias else None)


def random_state(rng, n):
    chi = rng.normal(0, 0.3, n)
    chi[2] = 3.0
    chi[3:6] = rng.normal(0, 1.0, 3)
    return chi


def numeric_jacobian(fun, x, eps=1e-6):
    f0 = fun(x)
    J = np.zeros((len(f0), len(x)))
    for i in range(len(x)):
        dx = np.zeros(len(x))
        dx[i] = eps
        J[:, i] = (fun(x + dx) - fun(x - dx)) / (2 * eps)
    return J


@pytest.mark.parametrize("bias", [False, True])
def test_jacobians_match_finite_differences(bias):
    m = model(bias)
    rng = np.random.default_rng(1)
    for _ in range(5):
        chi = random_state(rng, m.n)
        thrust, gamma = 15.0, rng.normal(0, 1, 3)
        A = m.F(chi, thrust)
        A_num = numeric_jacobian(lambda x: m.f(x, thrust, gamma), chi)
        assert np.allclose(A, A_num, atol=1e-7)
        _, H = m.h(chi, BLOCKS)
        H_num = numeric_jacobian(lambda x: m.h(x, BLOCKS)[0], chi)
        assert np.allclose(H, H_num, atol=1e-6)


@pytest.mark.parametrize("bias", [False, True])
def test_batch_forms_match_single(bias):
    m = model(bias)
    rng = np.random.default_rng(2)
    X = np.array([random_state(rng, m.n) for _ in range(7)])
    gamma = np.array([0.1, -0.2, 0.3])
    Xb = m.f_batch(X.copy(), 14.0, gamma)
    Zb = m.h_batch(X, BLOCKS)
    for i in range(len(X)):
        assert np.allclose(Xb[i], m.f(X[i], 14.0, gamma))
        assert np.allclose(Zb[i], m.h(X[i], BLOCKS)[0])
    # the shared-attitude form (one rotation for all rows) agrees when the
    # rows do share that attitude
    X[:, 6:9] = (0.05, -0.1, 0.7)
    assert np.allclose(m.h_batch(X, BLOCKS, X[0, 6:9]), m.h_batch(X, BLOCKS))


def test_plant_order_round_trip():
    x = np.arange(12.0)
    chi = dut.to_thesis_order(x)
    assert np.array_equal(chi[3:6], x[6:9])  # velocity
    assert np.array_equal(chi[6:9], x[3:6])  # angles
    assert np.array_equal(dut.to_plant_order(chi), x)


def test_systematic_resampling_counts():
    rng = np.random.default_rng(3)
    n = 1000
    w = rng.random(n) ** 4
    w /= w.sum()
    for u0 in (0.0, 0.37, 0.999):
        idx = dut.systematic_resample(w, u0)
        assert len(idx) == n and np.all(np.diff(idx) >= 0)
        counts = np.bincount(idx, minlength=n)
        # systematic resampling: each count is floor or ceil of N w_i
        assert np.all(np.abs(counts - n * w) < 1.0 + 1e-9)
    uniform = np.full(10, 0.1)
    assert np.array_equal(dut.systematic_resample(uniform, 0.5),
                          np.arange(10))


def test_effective_sample_size_bounds():
    assert dut.effective_sample_size(np.full(50, 1 / 50)) == pytest.approx(50)
    w = np.zeros(50)
    w[3] = 1.0
    assert dut.effective_sample_size(w) == pytest.approx(1.0)


def test_joseph_update_equals_standard_form_and_is_symmetric():
    rng = np.random.default_rng(4)
    m = model()
    chi = random_state(rng, 12)
    L = rng.normal(0, 0.3, (12, 12))
    P = L @ L.T + 0.01 * np.eye(12)
    z_pred, H = m.h(chi, BLOCKS)
    R = rng.uniform(0.01, 1.0, len(z_pred))
    z = z_pred + rng.normal(0, 0.1, len(z_pred))
    chi2, P2, _ = dut.ekf_update(chi, P, z, z_pred, H, R)
    S = H @ P @ H.T + np.diag(R)
    K = P @ H.T @ np.linalg.inv(S)
    assert np.allclose(chi2, chi + K @ (z - z_pred))
    assert np.allclose(P2, P - K @ H @ P, atol=1e-10)
    assert np.array_equal(P2, P2.T)


def test_yaw_innovation_is_wrapped():
    m = model()
    chi = np.zeros(12)
    chi[8] = np.pi - 0.01
    P = np.eye(12) * 0.1
    z_pred, H = m.h(chi, ("rpy",))
    z = z_pred.copy()
    z[2] = -np.pi + 0.01  # 0.02 rad away across the seam
    _, _, y = dut.ekf_update(chi, P, z, z_pred, H, np.full(3, 0.01),
                             dut.yaw_rows(("rpy",)))
    assert abs(y[2] - 0.02) < 1e-12
