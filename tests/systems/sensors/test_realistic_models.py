"""The realistic sensor models added for issue 26 (each off by default).

IMU turn-on bias and misalignment, the GPS's Gauss-Markov discretisation
and glitches, optic-flow low-light spells, the sonar's second echo, the
motion capture's jitter and the Falcon's encoder noise.
"""

import math

import numpy as np
import pytest
import scipy.linalg

from uavlab.blocks.seeding import seeded
from uavlab.systems.operators.haptic_device import FalconParams, quantize
from uavlab.systems.sensors.altimeter import (
    UltrasonicParams,
    ultrasonic_reading,
)
from uavlab.systems.sensors.gps import GlitchModel, GpsErrorModel, GpsParams
from uavlab.systems.sensors.imu import ImuModel, ImuParams
from uavlab.systems.sensors.mocap import MocapModel, MocapParams
from uavlab.systems.sensors.noise import gauss_markov_coefficients
from uavlab.systems.sensors.optic_flow import OpticFlowModel, OpticFlowParams
from uavlab.systems.sensors.profiles import profile_params


def _simulate_gm(a, s, n, seed):
    rng = np.random.default_rng(seed)
    w = s * rng.standard_normal(n)
    x = np.empty(n)
    x[0] = 0.0
    for k in range(1, n):
        x[k] = a * x[k - 1] + w[k]
    return x


def _acf(x, lag):
    x = x - x.mean()
    return float(np.dot(x[:-lag], x[lag:]) / np.dot(x, x))


@pytest.mark.parametrize("dt", [0.2, 1.0])
def test_gauss_markov_stationary_std_and_lag_tau_correlation(dt):
    """x+ = phi x + w, phi = exp(-dt/tau), Var w = sigma^2 (1 - phi^2):
    stationary std sigma and correlation exp(-1) at lag tau, at any dt."""
    tau, sigma = 5.0, 1.5
    a, s = gauss_markov_coefficients(dt, tau, sigma)
    assert a == pytest.approx(math.exp(-dt / tau), rel=1e-15)
    assert s == pytest.approx(sigma * math.sqrt(1 - a * a), rel=1e-15)
    n = int(4000 * tau / dt)
    x = _simulate_gm(a, s, n, 3)[int(10 * tau / dt):]
    assert x.std() == pytest.approx(sigma, rel=0.03)
    assert _acf(x, round(tau / dt)) == pytest.approx(math.exp(-1), abs=0.03)


def test_the_common_wrong_discretisation_fails_the_same_check():
    """phi = 1 - dt/tau with noise sigma sqrt(dt) (not scaled to the
    stationary variance): its stationary std is not sigma and depends on
    dt, so the check above can fail."""
    tau, sigma = 5.0, 1.5
    stds = []
    for dt in (0.2, 1.0):
        a, s = 1.0 - dt / tau, sigma * math.sqrt(dt)
        stds.append(s / math.sqrt(1 - a * a))  # exact stationary std
    assert all(abs(v - sigma) / sigma > 0.5 for v in stds)
    assert abs(stds[1] - stds[0]) / stds[0] > 0.03


@pytest.mark.parametrize("rate_hz", [5.0, 1.0])
def test_gps_error_core_discretisation(rate_hz):
    """The GPS drift core's first-order Gauss-Markov velocity is the exact
    discretisation, and the core's stationary std (discrete Lyapunov) is
    ``drift_std`` within 1 % at 5 Hz and at 1 Hz."""
    p = GpsParams(rate_hz=rate_hz)
    m = GpsErrorModel(p)
    dt = p.period
    a, s = gauss_markov_coefficients(dt, p.drift_velocity_tau_s,
                                     m._core_velocity_std())
    assert (m.v_a, m.v_s) == (a, s)
    assert m.d_a == math.exp(-dt / p.drift_tau_s)
    A = np.array([[m.d_a, dt], [0.0, m.v_a]])
    P = scipy.linalg.solve_discrete_lyapunov(A, np.diag([0.0, m.v_s ** 2]))
    assert math.sqrt(P[0, 0]) == pytest.approx(p.drift_std, rel=0.01)


def test_gps_glitches_poisson_rate_length_and_size():
    p = GpsParams(glitch_rate_hz=1.0 / 20.0, glitch_std=5.0,
                  glitch_mean_fixes=3.0, seed=11)
    g = GlitchModel(p)
    state, active, counts, offsets = np.zeros(6), [], [], []
    n = 200_000  # 40 000 s at 5 Hz
    for k in range(n):
        off, state = g.step(state, k)
        active.append(state[5])
        counts.append(state[4])
        if state[5]:
            offsets.append(off.copy())
    count = state[4]
    active, counts = np.array(active), np.array(counts)
    new = np.diff(counts, prepend=0.0)
    assert set(np.unique(new)) <= {0.0, 1.0}
    assert np.all(active[new > 0] == 1.0)  # a glitch starts on its fix
    # arrivals only between glitches: rate over the time with none on
    free_s = np.sum(active < 0.5) * p.period
    expected = p.glitch_rate_hz * free_s
    assert abs(count - expected) < 4 * math.sqrt(expected)
    assert active.sum() / count == pytest.approx(3.0, rel=0.08)
    off = np.array(offsets)
    assert off[:, 0].std() == pytest.approx(5.0, rel=0.1)
    assert off[:, 2].std() == pytest.approx(5.0 * p.vertical_scale, rel=0.1)


def test_gps_glitches_off_by_default_and_seeded():
    assert not GlitchModel(GpsParams()).on
    a = GlitchModel(GpsParams(glitch_rate_hz=0.2, seed=2))
    b = GlitchModel(seeded(GpsParams(glitch_rate_hz=0.2, seed=2), 7))
    sa, sb, ta, tb = np.zeros(6), np.zeros(6), [], []
    for k in range(500):
        _, sa = a.step(sa, k)
        _, sb = b.step(sb, k)
        ta.append(sa[5])
        tb.append(sb[5])
    assert ta != tb  # --seed moves the glitches


def test_gps_system_logs_injected_glitches():
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from uavlab.systems.sensors.gps import Gps

    b = DiagramBuilder()
    gps = b.AddSystem(Gps(GpsParams(glitch_rate_hz=0.5, seed=5)))
    src = b.AddSystem(ConstantVectorSource(np.zeros(12)))
    b.Connect(src.get_output_port(), gps.GetInputPort("state"))
    sim = Simulator(b.Build())
    ctx = sim.get_mutable_context()
    gctx = gps.GetMyContextFromRoot(ctx)
    flags, counts, errors = [], [], []
    for i in range(1, 301):
        sim.AdvanceTo(i * 0.2)
        flags.append(gps.GetOutputPort("glitch").Eval(gctx)[0])
        counts.append(gps.GetOutputPort("glitch_count").Eval(gctx)[0])
        errors.append(gps.GetOutputPort("error").Eval(gctx).copy())
    f, c = np.array(flags), np.array(counts)
    assert c[-1] >= 5
    new = np.diff(c, prepend=0.0) > 0
    assert np.all(f[new] == 1.0)
    # the same receiver without glitches: the error differs exactly on
    # the glitch fixes
    b = DiagramBuilder()
    quiet = b.AddSystem(Gps(GpsParams(seed=5)))
    src = b.AddSystem(ConstantVectorSource(np.zeros(12)))
    b.Connect(src.get_output_port(), quiet.GetInputPort("state"))
    sim = Simulator(b.Build())
    qctx = quiet.GetMyContextFromRoot(sim.get_mutable_context())
    base = []
    for i in range(1, 301):
        sim.AdvanceTo(i * 0.2)
        base.append(quiet.GetOutputPort("error").Eval(qctx).copy())
    moved = np.any(np.array(errors) != np.array(base), axis=1)
    np.testing.assert_array_equal(moved, f > 0.5)


def test_imu_turn_on_bias_and_misalignment():
    p = ImuParams(rpy_noise_std=0, rpy_bias_std=0, gyro_noise_std=0,
                  gyro_bias_std=0, accel_noise_std=0, accel_bias_std=0,
                  gyro_turn_on_std=0.01, accel_turn_on_std=0.1,
                  gyro_misalignment_std=0.01, accel_misalignment_std=0.01)
    assert p.realistic
    m = ImuModel(p)
    off = ~np.eye(3, dtype=bool)
    assert np.all(np.diag(m.gyro_axes) == 0) and np.all(m.gyro_axes[off])
    x = np.zeros(12)
    x[9:12] = (0.3, -0.2, 0.5)  # Euler rates at level = body rates
    _, gyro, _, accel, _ = m.step(x, x[6:9], np.zeros(9), 0, np.zeros(6))
    w = np.array([0.3, -0.2, 0.5])
    expected = (np.eye(3) + m.gyro_axes) @ w + m.turn_on[0:3]
    np.testing.assert_allclose(gyro, expected, rtol=0, atol=1e-15)
    f = np.array([0.0, 0.0, p.gravity])
    np.testing.assert_allclose(
        accel, (np.eye(3) + m.accel_axes) @ f + m.turn_on[3:6], atol=1e-14)
    # the draws' spread is the stated std (many seeds)
    draws = np.array([ImuModel(ImuParams(gyro_turn_on_std=0.01,
                                         accel_misalignment_std=0.02,
                                         seed=s)).turn_on[0:3]
                      for s in range(400)])
    assert draws.std() == pytest.approx(0.01, rel=0.1)


def test_imu_thesis_model_has_no_turn_on_or_axes():
    m = ImuModel(ImuParams())
    assert not ImuParams().realistic
    assert not m.turn_on.any() and not m.gyro_axes.any()


def test_optic_flow_low_light_spells():
    p = OpticFlowParams(low_light_fraction=0.1, low_light_spell_s=2.0)
    m = OpticFlowModel(p)
    x = np.zeros(12)
    x[2] = 1.0
    ticks = np.arange(0, int(4000 * p.rate_hz), 7)
    dark = np.array([not m.valid(x, int(k)) for k in ticks])
    assert dark.mean() == pytest.approx(0.1, abs=0.02)
    # whole spells: a dark tick's spell is dark throughout
    k = int(ticks[np.argmax(dark)])
    spell = int(k * p.period // 2.0)
    first = int(math.ceil(spell * 2.0 * p.rate_hz))
    assert all(not m.valid(x, j) for j in range(first, first + 100))
    assert OpticFlowModel(OpticFlowParams(max_height=1e3)).valid(x, k)


def test_sonar_second_echo():
    p = UltrasonicParams(noise_std=0.0, multipath_prob=1.0)
    r, ok, lost = ultrasonic_reading(1.0, 0.0, 0.0, 0.0, (1.0, 0.0, 1.0),
                                     False, p, u_echo=0.0)
    assert ok and not lost and r == pytest.approx(2 * round(1 / 0.0254)
                                                  * 0.0254)
    r, ok, _ = ultrasonic_reading(1.0, 0.0, 0.0, 0.0, (1.0, 0.0, 1.0),
                                  False, p, u_echo=1.0)
    assert r == pytest.approx(round(1 / 0.0254) * 0.0254)
    r, ok, _ = ultrasonic_reading(4.0, 0.0, 0.0, 0.0, (1.0, 0.0, 1.0),
                                  False, p, u_echo=0.0)
    assert not ok and math.isnan(r)  # beyond max_range: lost


def test_mocap_jitter_fraction_and_profile():
    m = MocapModel(MocapParams(jitter_prob=0.05))
    late = np.mean([m.late(k) for k in range(40_000)])
    assert late == pytest.approx(0.05, abs=0.006)
    assert not any(MocapModel(MocapParams()).late(k) for k in range(100))
    r = profile_params("realistic", params=MocapParams())
    assert (r.latency_samples, r.jitter_prob) == (2, 0.05)
    assert profile_params("thesis", params=MocapParams()) == MocapParams()


def test_falcon_encoder_noise():
    from uavlab.systems.operators.haptic_device import NovintFalcon

    dev = NovintFalcon(FalconParams())
    quiet = dev.CreateDefaultContext()
    dev.get_input_port(0).FixValue(quiet, np.zeros(3))
    dev.get_input_port(1).FixValue(quiet, np.zeros(3))
    p = np.array([0.0123, -0.0071, 0.0302])
    quiet.SetDiscreteState(np.concatenate([p, np.zeros(6)]))
    res = FalconParams().resolution
    assert list(dev.GetOutputPort("position").Eval(quiet)) == quantize(p, res)
    noisy = NovintFalcon(profile_params("realistic",
                                        params=FalconParams()))
    ctx = noisy.CreateDefaultContext()
    ctx.SetDiscreteState(np.concatenate([p, np.zeros(6)]))
    reads = []
    for k in range(400):
        ctx.SetTime(k * 1e-3)
        reads.append(noisy.GetOutputPort("position").Eval(ctx).copy())
    reads = np.array(reads)
    counts = np.round(reads / res)
    assert np.allclose(counts * res, reads)  # still whole counts
    assert np.all(np.abs(reads - p) <= 3 * res)
    assert len(np.unique(counts[:, 0])) >= 2  # it flickers
    other = seeded(profile_params("realistic", params=FalconParams()), 3)
    assert other.seed != FalconParams().seed
