"""Bootstrap PF (3.16)-(3.23): against a closed-form KF, seeds, NaN."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from uavlab.systems.estimators import particle_filter as dut
from uavlab.systems.estimators.fusion_system import FusionParams, Measurements
from tests.systems.estimators.fusion_helpers import (
    G,
    fix_hover_inputs,
    model,
    sensor_noise,
)


def test_linear_gaussian_case_matches_closed_form_kalman_filter():
    """Translational PF, T = 0 (affine process), GPS + optic flow at zero
    attitude (linear): the particle mean and spread must match the KF."""
    m = model()
    fusion = FusionParams(accel_noise_std=1.0, position_noise_std=0.05)
    n = 20000
    pf = dut.ParticleFilterCore(
        m, fusion.process_noise_std(),
        dut.ParticleFilterParams(particles=n, resample_threshold=n / 2,
                                 seed=3))
    chi0 = np.zeros(12)
    std0 = fusion.initial_std()
    X = pf.initial_particles(chi0, std0)
    w = np.full(n, 1.0 / n)
    q = fusion.process_noise_std() ** 2
    dt = 0.01
    A = np.eye(6)
    A[0:3, 3:6] = dt * np.eye(3)
    b = np.r_[0, 0, 0, 0, 0, -G * dt]
    x_kf = np.zeros(6)
    P_kf = np.diag(std0[:6] ** 2)
    H = np.zeros((5, 6))
    H[0:2, 3:5] = np.eye(2)
    H[2:5, 0:3] = np.eye(3)
    std = np.r_[0.1, 0.1, 0.5, 0.5, 0.5]
    rng = np.random.default_rng(0)
    truth = np.zeros(6)
    for k in range(60):
        truth = A @ truth + b
        z = H @ truth + std * rng.standard_normal(5)
        meas = Measurements(("rpy", "rates", "flow", "gps"),
                            np.r_[np.zeros(6), z], np.r_[[0.01] * 6, std])
        X, w, mean, cov, _ = pf.step(X, w, 0.0, np.zeros(3), meas, k)
        x_kf = A @ x_kf + b
        P_kf = A @ P_kf @ A.T + np.diag(q[:6])
        S = H @ P_kf @ H.T + np.diag(std**2)
        K = P_kf @ H.T @ np.linalg.inv(S)
        x_kf = x_kf + K @ (z - H @ x_kf)
        P_kf = (np.eye(6) - K @ H) @ P_kf
    kf_std = np.sqrt(np.diag(P_kf))
    # Monte Carlo error of a bootstrap PF: well inside the KF's spread
    assert np.all(np.abs(mean[:6] - x_kf) < 0.5 * kf_std)
    assert np.allclose(np.sqrt(np.diag(cov)[:6]), kf_std, rtol=0.25)
    assert np.allclose(mean[6:12], 0.0)  # attitude taken from the IMU


def test_resampling_happens_below_threshold_and_resets_weights():
    m = model()
    p = dut.ParticleFilterParams(particles=200, resample_threshold=100)
    pf = dut.ParticleFilterCore(m, FusionParams().process_noise_std(), p)
    X = pf.initial_particles(np.zeros(12), np.full(12, 1.0))
    w = np.full(200, 1 / 200)
    meas = Measurements(("gps",), np.zeros(3), np.full(3, 0.05))
    X2, w2, mean, _, n_eff = pf.update(X.copy(), w, meas, 0)
    assert n_eff < 100
    assert np.allclose(w2, 1 / 200)
    # survivors are the particles closest to the fix
    assert np.linalg.norm(X2[:, 0:3], axis=1).mean() < \
        np.linalg.norm(X[:, 0:3], axis=1).mean()
    assert np.linalg.norm(mean[0:3]) < 0.2


def test_student_t_likelihood_discounts_a_gps_jump():
    m = model()
    X = np.zeros((3, 12))
    X[1, 0] = 5.0
    X[2, 0] = 50.0
    meas = Measurements(("gps",), np.array([50.0, 0, 0]), np.full(3, 2.0))
    ll = {}
    for kind in ("gaussian", "student_t"):
        pf = dut.ParticleFilterCore(
            m, FusionParams().process_noise_std(),
            dut.ParticleFilterParams(particles=3, resample_threshold=1,
                                     gps_likelihood=kind))
        ll[kind] = pf.log_likelihood(X, meas)
    # a 50 m outlier costs far less log-likelihood under Student-t
    assert (ll["student_t"][2] - ll["student_t"][0]) < \
        0.1 * (ll["gaussian"][2] - ll["gaussian"][0])


def make_filter(pf_params):
    x0 = np.zeros(12)
    x0[2] = 3.0
    noise = sensor_noise()
    f = dut.ParticleFilter(model=model(), noise=noise, params=FusionParams(),
                           pf=pf_params, initial_state=x0)
    ctx = f.CreateDefaultContext()
    fix_hover_inputs(f, ctx)
    return f, ctx


def test_same_seed_same_estimate_and_nan_inputs_rejected():
    p = dut.ParticleFilterParams(seed=4)
    out = []
    for _ in range(2):
        f, ctx = make_filter(p)
        sim = Simulator(f, ctx)
        sim.AdvanceTo(1.0)
        out.append(f.GetOutputPort("estimated_state").Eval(ctx).copy())
    assert np.array_equal(out[0], out[1])
    f.GetInputPort("position_fix").FixValue(ctx, [math.nan] * 3)
    f.GetInputPort("optic_flow").FixValue(ctx, [math.nan, 0.0])
    f.GetInputPort("altitude").FixValue(ctx, [math.inf])
    var_before = f.GetOutputPort("covariance").Eval(ctx)[[0, 13, 26]]
    sim.AdvanceTo(3.0)
    x = f.GetOutputPort("estimated_state").Eval(ctx)
    assert np.all(np.isfinite(x))
    # without GPS, flow and range the cloud spreads (dead reckoning)
    var_after = f.GetOutputPort("covariance").Eval(ctx)[[0, 13, 26]]
    assert np.all(var_after > var_before)
    assert f.GetOutputPort("effective_sample_size").Eval(ctx)[0] >= 1.0


def test_translational_mode_holds_hover_where_full_mode_degenerates():
    """The documented reason for the default: with N_p = 100 the full
    12-state cloud collapses every tick on the IMU and loses altitude."""
    err, n_eff = {}, {}
    for state in ("translational", "full"):
        f, ctx = make_filter(dut.ParticleFilterParams(state=state,
                                                      preset="literal"))
        sim = Simulator(f, ctx)
        values = []
        for k in range(1, 31):
            sim.AdvanceTo(0.1 * k)
            values.append(
                f.GetOutputPort("effective_sample_size").Eval(ctx)[0])
        x = f.GetOutputPort("estimated_state").Eval(ctx)
        err[state] = abs(x[2] - 3.0)
        n_eff[state] = np.mean(values)
        if state == "translational":
            assert np.allclose(x[0:3], [0, 0, 3], atol=0.6)
            assert np.allclose(x[3:6], 0.0, atol=0.05)  # IMU attitude
    assert n_eff["full"] < n_eff["translational"]
    assert err["full"] > err["translational"]


def test_roughening_rejuvenates_duplicates():
    m = model()
    meas = Measurements(("gps",), np.zeros(3), np.full(3, 0.05))
    unique = {}
    for k_rough in (0.0, 0.2):
        p = dut.ParticleFilterParams(particles=200, resample_threshold=100,
                                     roughening=k_rough, preset="literal")
        pf = dut.ParticleFilterCore(m, FusionParams().process_noise_std(), p)
        X = pf.initial_particles(np.zeros(12), np.full(12, 1.0))
        X2, *_ = pf.update(X.copy(), np.full(200, 1 / 200), meas, 0)
        unique[k_rough] = len(np.unique(X2[:, 0]))
        assert np.abs(X2[:, 0:3]).max() < 4.0
    assert unique[0.0] < 100 and unique[0.2] == 200


# --- the honest PF: spread kept, covariance consistent ---------------------


def _hover_flow_run(params, steps=1500, seed=1):
    """Hover at 50 Hz on IMU attitude + optic flow only (position
    unobservable: pure dead reckoning); the position std at the end and the
    Kalman filter's for the same linear model."""
    from uavlab.systems.estimators.fusion_model import FusionModel
    fusion = FusionParams(rate_hz=50.0)
    m = FusionModel(1.38, G, (0.016, 0.016, 0.03), fusion.period)
    pf = dut.make_core(m, fusion.process_noise_std(), params)
    chi0 = np.zeros(12)
    chi0[2] = 3.0
    X = pf.initial_particles(chi0, 0.1 * fusion.initial_std())
    w = np.full(pf.n, 1.0 / pf.n)
    rng = np.random.default_rng(seed)
    for k in range(steps):
        meas = Measurements(("rpy", "rates", "flow"),
                            np.r_[np.zeros(6), 0.1 * rng.standard_normal(2)],
                            np.r_[[0.01] * 6, 0.1, 0.1])
        X, w, mean, cov, _ = pf.step(X, w, 1.38 * G, np.zeros(3), meas, k)
    dt = fusion.period
    q = fusion.process_noise_std() ** 2
    A = np.array([[1.0, dt], [0.0, 1.0]])
    P = np.diag([0.05 ** 2, 0.02 ** 2])
    for _ in range(steps):  # x axis: [xi, xi_dot], flow measures xi_dot
        P = A @ P @ A.T + np.diag([q[0], q[3]])
        S = P[1, 1] + 0.01
        K = P[:, 1] / S
        P = P - np.outer(K, P[1, :])
    return np.sqrt(np.diag(cov)[0:2]), math.sqrt(P[0, 0]), X


def test_honest_pf_keeps_the_dead_reckoning_spread_the_literal_loses():
    """After 1500 reweightings/resamplings on the flow, the honest PF's
    position std is the Kalman filter's (14 cm), never below the position
    process noise's own random walk; the literal thesis PF's collapses to
    centimetres (the failure this work fixes)."""
    fusion = FusionParams(rate_hz=50.0)
    walk = fusion.position_noise_std * math.sqrt(1500 * fusion.period)
    honest, kf, X = _hover_flow_run(dut.ParticleFilterParams())
    literal, _, _ = _hover_flow_run(
        dut.ParticleFilterParams(preset="literal"))
    assert np.all(honest > walk)
    assert np.allclose(honest, kf, rtol=0.2)
    assert np.all(literal < 0.3 * kf)
    # after resampling the cloud has no duplicates (the kernel separates)
    assert len(np.unique(X[:, 3])) == len(X)


def test_regularisation_keeps_mean_and_covariance_through_resampling():
    m = model()
    p = dut.ParticleFilterParams(particles=400, kernel_bandwidth=0.3)
    pf = dut.ParticleFilterCore(m, FusionParams().process_noise_std(), p)
    X = pf.initial_particles(np.zeros(12), np.full(12, 1.0))
    w = np.random.default_rng(2).random(400) ** 8  # N_eff << N / 2
    w /= w.sum()
    mu = w @ X[:, 0:6]
    C = ((X[:, 0:6] - mu).T * w) @ (X[:, 0:6] - mu)
    X2, w2, *_ = pf.update(X.copy(), w, Measurements((), np.zeros(0),
                                                      np.zeros(0)), 0)
    assert np.allclose(w2, 1 / 400)
    assert len(np.unique(X2[:, 0])) == 400
    C2 = np.cov(X2[:, 0:6].T, bias=True)
    assert np.allclose(np.diag(C2), np.diag(C), rtol=0.35)
    # without the kernel (literal): duplicates, the spread shrinks
    lit = dut.ParticleFilterCore(
        m, FusionParams().process_noise_std(),
        dut.ParticleFilterParams(particles=400, resample_threshold=200,
                                 preset="literal"))
    X3, *_ = lit.update(X.copy(), w, Measurements((), np.zeros(0),
                                                  np.zeros(0)), 0)
    assert len(np.unique(X3[:, 0])) < 200


def test_gps_bias_pf_separates_a_constant_gps_offset():
    """A hover with a 4 m GPS offset: the bias PF reads it as bias and
    stays at the take-off point, its std covering its error."""
    from uavlab.systems.sensors.gps import GpsNoise
    from uavlab.systems.estimators.fusion_model import FusionModel
    fusion = FusionParams(rate_hz=50.0, initial_position_std=0.05)
    m = FusionModel(1.38, G, (0.016, 0.016, 0.03), fusion.period)
    gps = GpsNoise(total_std=(4.0, 4.0, 8.0), white_std=(0.4, 0.4, 0.9),
                   bias_std=(4.0, 4.0, 8.0), bias_tau_s=60.0)
    out = {}
    for bias in (True,):
        pf = dut.make_core(m, fusion.process_noise_std(),
                           dut.ParticleFilterParams(gps_bias=bias), gps)
        chi0 = np.zeros(12)
        chi0[2] = 3.0
        X = pf.initial_particles(chi0, fusion.initial_std())
        w = np.full(pf.n, 1.0 / pf.n)
        rng = np.random.default_rng(0)
        std = gps.white_std if bias else gps.total_std
        for k in range(1000):
            blocks, z, s = ["rpy", "rates", "flow"], [0.0] * 6, [0.01] * 6
            z += list(0.1 * rng.standard_normal(2))
            s += [0.1, 0.1]
            if k % 10 == 0:
                blocks.append("gps")
                z += list(np.array([4.0, 0.0, 3.0])
                          + np.array(gps.white_std)
                          * rng.standard_normal(3))
                s += list(std)
            meas = Measurements(tuple(blocks), np.array(z), np.array(s))
            X, w, mean, cov, _ = pf.step(X, w, 1.38 * G, np.zeros(3), meas,
                                         k)
        out[bias] = (mean[0], math.sqrt(cov[0, 0]))
        if bias:
            assert abs(pf.bias_mean(X, w)[0] - 4.0) < 0.5
    assert abs(out[True][0]) < 3 * out[True][1] < 1.0


def test_gps_bias_pf_adapter_outputs_nis_and_bias():
    from uavlab.systems.sensors.gps import GpsNoise
    gps = GpsNoise(total_std=(4.0, 4.0, 8.0), white_std=(0.4, 0.4, 0.9),
                   bias_std=(4.0, 4.0, 8.0), bias_tau_s=60.0)
    x0 = np.zeros(12)
    x0[2] = 3.0
    f = dut.ParticleFilter(model=model(), noise=sensor_noise(gps.white_std),
                           params=FusionParams(),
                           pf=dut.ParticleFilterParams(gps_bias=True),
                           initial_state=x0, gps=gps)
    ctx = f.CreateDefaultContext()
    fix_hover_inputs(f, ctx, gps=(2.0, 0.0, 3.0))
    Simulator(f, ctx).AdvanceTo(2.0)
    nis, dof = f.GetOutputPort("nis").Eval(ctx)
    assert dof >= 2 and math.isfinite(nis)
    assert f.GetOutputPort("gps_bias").Eval(ctx)[0] > 0.5
    assert f.params.gps_between_fixes == "skip"


def test_pf_bias_is_built_by_name_and_keeps_the_contract():
    from pydrake.systems.framework import DiagramBuilder

    from uavlab.blocks.estimators import RigidBody, estimator_names, \
        make_fusion_estimator
    from uavlab.blocks.sensors import add_gps, add_inertial_sensors
    from uavlab.systems.estimators.contract import contract_problems
    from uavlab.systems.plants.quadrotor import QuadrotorParams, QuadrotorPlant

    x0 = np.array([0.0, 0.0, 2.0] + [0.0] * 9)
    b = DiagramBuilder()
    plant = b.AddSystem(QuadrotorPlant(QuadrotorParams(), initial_state=x0))
    state = plant.GetOutputPort("state")
    params = add_inertial_sensors(b, state, run_seed=0).merged(
        add_gps(b, state, run_seed=0)).params
    assert "pf_bias" in estimator_names()
    f = make_fusion_estimator(
        "pf_bias", body=RigidBody.of(QuadrotorParams()),
        sensor_params=params, fusion=FusionParams(),
        pf=dut.ParticleFilterParams(), initial_state=x0, run_seed=0)
    assert contract_problems(f) == []
    assert f.pf.gps_bias and f.pf.seed != dut.ParticleFilterParams().seed
    assert f.core.columns == 24
    for port in ("nis", "gps_bias", "effective_sample_size"):
        assert f.HasOutputPort(port)


def test_literal_pf_keeps_the_shared_process_noise():
    """The literal thesis PF samples with FusionParams' position and
    acceleration noise whatever the honest PF's own (0.025 m/sqrt(s),
    0.2 horizontal and 0.08 vertical m/s^2/sqrt(Hz)); the FusionParams
    Euler-rate noise never enters the translational cloud."""
    fusion = FusionParams(rate_hz=50.0)
    literal = dut.ParticleFilterParams(preset="literal")
    honest = dut.ParticleFilterParams()
    assert np.array_equal(literal.process_std(fusion),
                          fusion.process_noise_std())
    s = math.sqrt(fusion.period)
    assert honest.process_std(fusion)[0:6] == \
        pytest.approx(s * np.r_[0.025, 0.025, 0.025, 0.2, 0.2, 0.08])
    core = dut.make_core(model(), literal.process_std(fusion), literal)
    assert type(core) is dut.ParticleFilterCore
    assert np.array_equal(core.process_std,
                          fusion.process_noise_std()[0:6])


def test_honest_pf_vertical_acceleration_noise_is_its_own():
    """The honest PF's vertical-velocity noise is ``vertical_accel_noise_std``
    (None: the horizontal ``accel_noise_std``); negative values are
    rejected; the literal preset ignores both."""
    from uavlab.systems.validation import ConfigError

    fusion = FusionParams(rate_hz=50.0)
    s = math.sqrt(fusion.period)
    own = dut.ParticleFilterParams(accel_noise_std=0.2,
                                   vertical_accel_noise_std=0.05)
    assert own.process_std(fusion)[3:6] == \
        pytest.approx([0.2 * s, 0.2 * s, 0.05 * s])
    same = dut.ParticleFilterParams(accel_noise_std=0.2,
                                    vertical_accel_noise_std=None)
    assert same.process_std(fusion)[3:6] == pytest.approx([0.2 * s] * 3)
    shared = dut.ParticleFilterParams(accel_noise_std=None,
                                      vertical_accel_noise_std=None)
    assert shared.process_std(fusion)[3:6] == \
        pytest.approx([fusion.accel_noise_std * s] * 3)
    literal = dut.ParticleFilterParams(preset="literal",
                                       vertical_accel_noise_std=0.05)
    assert np.array_equal(literal.process_std(fusion),
                          fusion.process_noise_std())
    with pytest.raises(ConfigError, match="vertical_accel_noise_std"):
        dut.ParticleFilterParams(vertical_accel_noise_std=-0.01)
