"""Motion capture: rate, noise, latency, volume, occlusions, seed, NaN."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Sine, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from uavlab.config import ConfigError
from uavlab.systems.sensors import mocap as dut

PORTS = ("position", "rpy", "valid")


def pose_state(x=0.5, y=-0.3, z=1.2, rpy=(0.1, -0.05, 0.7)):
    s = np.zeros(12)
    s[0:3] = (x, y, z)
    s[3:6] = rpy
    return s


def run_ticks(system, states):
    """Feeds states[k] at tick k; returns the outputs just after each tick."""
    context = system.CreateDefaultContext()
    port = system.GetInputPort("state")
    sim = Simulator(system, context)
    dt = system.params.period
    out = {p: [] for p in PORTS}
    for k, x in enumerate(states):
        port.FixValue(context, x)
        sim.AdvanceTo((k + 0.5) * dt)
        for p in PORTS:
            out[p].append(system.GetOutputPort(p).Eval(context).copy())
    return {p: np.array(v) for p, v in out.items()}, context


def test_ports_and_defaults():
    s = dut.Mocap()
    assert s.GetInputPort("state").size() == 12
    assert s.GetOutputPort("position").size() == 3
    assert s.GetOutputPort("rpy").size() == 3
    assert s.GetOutputPort("valid").size() == 1
    p = dut.MocapParams()
    assert p.rate_hz == 120.0  # VRPN stream, section 2.3
    assert p.position_noise_std <= 1e-3  # "within millimeters"


def test_output_changes_only_every_sample_period():
    """A moving body, probed off-grid: one value per 1/120 s interval."""
    p = dut.MocapParams()
    builder = DiagramBuilder()
    amplitude = np.r_[np.full(6, 0.5), np.zeros(6)]
    source = builder.AddSystem(
        Sine(amplitude, np.full(12, 2 * math.pi), np.zeros(12))
    )
    mocap = builder.AddSystem(dut.Mocap(p))
    builder.Connect(source.get_output_port(0), mocap.GetInputPort("state"))
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = mocap.GetMyContextFromRoot(sim.get_mutable_context())
    dt = p.period
    values = {}
    for j in range(1, 400):
        t = j * 0.00127
        if abs(t / dt - round(t / dt)) * dt < 5e-5:
            continue  # too close to a tick to say which side it is on
        sim.AdvanceTo(t)
        tick = math.floor(t / dt)
        values.setdefault(tick, []).append(
            mocap.GetOutputPort("position").Eval(ctx)[0]
        )
    ticks = sorted(values)[p.latency_samples :]  # before: nothing yet
    assert ticks == list(range(ticks[0], ticks[-1] + 1))
    for k in ticks:  # constant between ticks
        assert np.ptp(values[k]) == 0.0
    # and a new value at every tick (the body moves, noise is fresh)
    firsts = [values[k][0] for k in ticks]
    assert np.all(np.diff(firsts) != 0.0)


def test_noise_statistics_match_declared():
    p = dut.MocapParams(seed=5, latency_samples=0)
    x = pose_state()
    out, _ = run_ticks(dut.Mocap(p), [x] * 3000)
    assert np.all(out["valid"] == 1.0)
    pos_err = out["position"] - x[0:3]
    rpy_err = out["rpy"] - x[3:6]
    assert np.allclose(pos_err.std(axis=0), p.position_noise_std, rtol=0.2)
    assert np.allclose(rpy_err.std(axis=0), p.rpy_noise_std, rtol=0.2)
    # zero-mean white noise: mean within 4 standard errors
    se = 4.0 / math.sqrt(3000)
    assert np.all(np.abs(pos_err.mean(axis=0)) < se * p.position_noise_std)
    assert np.all(np.abs(rpy_err.mean(axis=0)) < se * p.rpy_noise_std)
    # independent samples: lag-1 correlation near zero
    e = pos_err[:, 0] - pos_err[:, 0].mean()
    assert abs(np.dot(e[1:], e[:-1]) / np.dot(e, e)) < 0.1


@pytest.mark.parametrize("latency_samples", [0, 1, 3])
def test_step_appears_exactly_latency_later(latency_samples):
    p = dut.MocapParams(latency_samples=latency_samples)
    dt = p.period
    t_step = 0.1003  # between ticks 12 and 13
    before, after = pose_state(x=0.0), pose_state(x=1.0)
    traj = PiecewisePolynomial.ZeroOrderHold(
        [0.0, t_step, 1.0], np.column_stack([before, after, after])
    )
    builder = DiagramBuilder()
    source = builder.AddSystem(TrajectorySource(traj))
    mocap = builder.AddSystem(dut.Mocap(p))
    builder.Connect(source.get_output_port(), mocap.GetInputPort("state"))
    sim = Simulator(builder.Build())
    ctx = mocap.GetMyContextFromRoot(sim.get_mutable_context())
    first_seen = None
    for k in range(40):
        sim.AdvanceTo((k + 0.5) * dt)
        if mocap.GetOutputPort("position").Eval(ctx)[0] > 0.5:
            first_seen = k
            break
    first_sample = math.ceil(t_step / dt)  # the first tick that sees it
    assert first_seen == first_sample + latency_samples
    assert first_seen * dt - first_sample * dt == pytest.approx(p.latency_s)


def test_outside_volume_is_invalid_and_holds_last_value():
    p = dut.MocapParams(latency_samples=1)
    inside = [pose_state(x=3.0 + 0.1 * k) for k in range(10)]  # 3.0..3.9
    outside = [pose_state(x=4.5), pose_state(z=3.5), pose_state(y=-5.0)]
    back = [pose_state(x=1.0)] * 3
    out, _ = run_ticks(dut.Mocap(p), inside + outside + back)
    valid = out["valid"][:, 0]
    # one sample late: tick 0 delivers nothing yet (NaN, invalid)
    assert valid[0] == 0.0 and np.all(np.isnan(out["position"][0]))
    assert np.all(valid[1:11] == 1.0)
    assert np.all(valid[11:14] == 0.0)
    assert np.all(valid[14:] == 1.0)
    held = out["position"][10]
    assert held[0] == pytest.approx(3.9, abs=5e-3)
    for k in range(11, 14):  # the last valid pose, not zero, not NaN
        assert np.array_equal(out["position"][k], held)
        assert np.array_equal(out["rpy"][k], out["rpy"][10])
    assert out["position"][14][0] == pytest.approx(1.0, abs=5e-3)


def test_occlusion_fraction_and_length_match_config():
    # a large fraction (0.4) tells r * L from the naive r L / (1 + r L)
    p = dut.MocapParams(dropout_rate_hz=4.0, dropout_mean_s=0.1, seed=4)
    model = dut.MocapModel(p)
    output, buffer, occluded = model.initial_output(), \
        model.initial_buffer(), False
    pose = pose_state()[0:6].tolist()
    n = int(300 * p.rate_hz)  # 300 s
    valid = np.empty(n)
    for k in range(n):
        output, buffer, occluded = model.step(pose, output, buffer,
                                              occluded, k)
        valid[k] = output[6]
    valid = valid[p.latency_samples:]
    invalid = valid == 0.0
    # ~1200 occlusions: the estimates' relative std is ~3 %
    assert invalid.mean() == pytest.approx(p.dropout_fraction(), rel=0.1)
    starts = np.flatnonzero(np.diff(invalid.astype(int)) == 1)
    assert len(starts) / 300.0 == pytest.approx(p.dropout_rate_hz, rel=0.1)
    mean_len = invalid.sum() / len(starts) * p.period
    assert mean_len == pytest.approx(p.dropout_mean_s, rel=0.1)


def test_occlusions_in_the_system_hold_the_pose():
    p = dut.MocapParams(dropout_rate_hz=3.0, dropout_mean_s=0.1, seed=2)
    x = pose_state()
    out, _ = run_ticks(dut.Mocap(p), [x] * 600)
    valid = out["valid"][1:, 0]
    assert 0.1 < (valid == 0).mean() < 0.5
    pos = out["position"][1:]
    assert np.all(np.isfinite(pos))
    for k in np.flatnonzero(valid == 0):
        assert np.array_equal(pos[k], pos[k - 1])  # held, never zero


def test_same_seed_same_output_other_seed_differs():
    states = [pose_state(x=0.01 * k) for k in range(200)]

    def run(seed):
        p = dut.MocapParams(seed=seed, dropout_rate_hz=3.0)
        return run_ticks(dut.Mocap(p), states)[0]

    a, b, c = run(7), run(7), run(8)
    for port in PORTS:
        assert np.array_equal(a[port], b[port], equal_nan=True)
    assert not np.array_equal(a["position"][1:], c["position"][1:])


@pytest.mark.parametrize("latency_samples", [0, 2])
def test_nan_input_rejected_without_poisoning(latency_samples):
    p = dut.MocapParams(latency_samples=latency_samples)
    good = pose_state()
    bad_position, bad_angle = good.copy(), good.copy()
    bad_position[1] = np.nan
    bad_angle[5] = np.inf
    states = [good] * 5 + [bad_position, bad_angle] + [good] * 5
    system = dut.Mocap(p)
    out, context = run_ticks(system, states)
    d = latency_samples
    valid = out["valid"][:, 0]
    assert np.all(valid[d : 5 + d] == 1.0)
    assert np.all(valid[5 + d : 7 + d] == 0.0)
    assert np.all(valid[7 + d :] == 1.0)
    for k in (5 + d, 6 + d):
        assert np.array_equal(out["position"][k], out["position"][4 + d])
        assert np.array_equal(out["rpy"][k], out["rpy"][4 + d])
    assert np.all(np.isfinite(out["position"][d:]))
    xd = context.get_discrete_state()
    for i in range(xd.num_groups()):
        assert np.all(np.isfinite(xd.get_vector(i).value()))
    assert np.allclose(out["position"][-1], good[0:3], atol=5e-3)


@pytest.mark.parametrize(
    "field, value",
    [
        ("rate_hz", 0.0),
        ("position_noise_std", -1e-3),
        ("rpy_noise_std", math.nan),
        ("latency_samples", -1),
        ("latency_samples", 1.5),
        ("volume_min", (0.0, 0.0)),
        ("volume_max", (4.0, -5.0, 3.0)),
        ("dropout_rate_hz", -1.0),
        ("dropout_mean_s", 0.001),
        ("dropout_rate_hz", 30.0),
    ],
)
def test_bad_params_name_the_field(field, value):
    with pytest.raises(ConfigError) as e:
        dut.MocapParams(**{field: value})
    assert e.value.field == field
