"""The yaw reference toward the direction of travel."""

import math

import numpy as np
import pytest

import uavlab.systems.references.heading as dut
from uavlab.systems.references import Lemniscate, ReferenceSource
from uavlab.systems.validation import ConfigError


def test_target_is_the_heading_of_the_velocity_ahead():
    ref = [0, 0, 1, 0.0, 1.0, 0, 0, 0, 0]
    assert dut.travel_heading(ref, 0.5, 0.1) == pytest.approx(math.pi / 2)
    # accelerating along -x while moving along +y: the target leads left
    ref = [0, 0, 1, 0.0, 1.0, 0, -2.0, 0, 0]
    assert dut.travel_heading(ref, 0.5, 0.1) == pytest.approx(
        math.atan2(1.0, -1.0))
    assert dut.travel_heading([0] * 9, 0.5, 0.1) is None  # at rest: hold


def test_step_is_rate_and_acceleration_limited_and_wraps():
    p = dut.TravelHeadingParams(max_rate=0.5, max_acceleration=1.0,
                                time_constant=0.2)
    psi, rate = 0.0, 0.0
    rates = []
    for _ in range(700):
        psi, rate = dut.heading_step(psi, rate, math.pi * 0.9, 0.01, p)
        rates.append(rate)
    rates = np.array(rates)
    assert np.max(np.abs(rates)) <= 0.5 + 1e-12
    assert np.max(np.abs(np.diff(rates))) <= 0.01 + 1e-12
    assert abs(psi - math.pi * 0.9) < 0.05  # 2.8 rad at 0.5 rad/s: reached in 7 s
    # the short way round: from 170 deg to -170 deg turns +20 deg
    psi, rate = dut.heading_step(math.radians(170), 0.0, math.radians(-170),
                                 0.01, p)
    assert rate > 0
    # nothing to follow: the rate comes back to 0
    for _ in range(100):
        psi, rate = dut.heading_step(psi, rate, None, 0.01, p)
    assert rate == 0.0


def test_bad_params_name_the_field():
    with pytest.raises(ConfigError, match="max_rate"):
        dut.TravelHeadingParams(max_rate=0.0)
    with pytest.raises(ConfigError, match="lookahead"):
        dut.TravelHeadingParams(lookahead=-1.0)


def test_system_follows_the_lemniscate_heading():
    """On a 3 m lemniscate flown in 40 s (the governed pace) the
    reference's yaw stays within a few tens of degrees of the travel
    heading once moving, at a bounded rate."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import VectorLogSink

    lem = Lemniscate(size=3.0, period=40.0, ramp_time=3.0)
    b = DiagramBuilder()
    src = b.AddSystem(ReferenceSource(lem))
    params = dut.TravelHeadingParams()
    heading = b.AddSystem(dut.TravelHeading(params, initial_yaw=math.pi / 2))
    b.Connect(src.get_output_port(), heading.GetInputPort("reference"))
    log = b.AddSystem(VectorLogSink(2, publish_period=0.05))
    b.Connect(heading.GetOutputPort("yaw_reference"), log.get_input_port())
    d = b.Build()
    sim = Simulator(d)
    ctx = heading.GetMyContextFromRoot(sim.get_context())
    assert list(heading.GetOutputPort("yaw_reference").Eval(ctx)) == [
        pytest.approx(math.pi / 2), 0.0]
    sim.AdvanceTo(45.0)
    data = log.FindLog(sim.get_context())
    t, psi, rate = data.sample_times(), data.data()[0], data.data()[1]
    assert np.max(np.abs(rate)) <= params.max_rate + 1e-9
    target = np.array([math.atan2(v[1], v[0]) for v in
                       (lem.evaluate(tt)[1] for tt in t)])
    err = np.abs(np.remainder(psi - target + np.pi, 2 * np.pi) - np.pi)
    moving = t > 5.0
    assert np.percentile(np.degrees(err[moving]), 90) < 30.0


def test_turn_per_metre_turns_only_as_fast_as_the_drone_travels():
    p = dut.TravelHeadingParams(turn_per_metre=1.5)
    assert dut.rate_limit(p, None) == p.max_rate  # not connected
    assert dut.rate_limit(p, 0.1) == pytest.approx(0.15)
    assert dut.rate_limit(p, 2.0) == p.max_rate
    assert dut.rate_limit(dut.TravelHeadingParams(), 0.0) == p.max_rate

    # a drone at rest (estimated state connected, zero velocity) does not
    # turn toward a reference heading 90 deg away; moving at 0.2 m/s it
    # turns at no more than 0.3 rad/s
    heading = dut.TravelHeading(p, initial_yaw=0.0)
    ctx = heading.CreateDefaultContext()
    ref = np.zeros(9)
    ref[4] = 0.5  # reference velocity along +y: target +90 deg
    heading.GetInputPort("reference").FixValue(ctx, ref)
    x = np.zeros(12)
    for speed, most in ((0.0, 0.0), (0.2, 0.3)):
        x[6] = speed
        heading.GetInputPort("estimated_state").FixValue(ctx, x)
        ctx.SetDiscreteState(np.zeros(2))
        for _ in range(100):  # 1 s
            next_ = heading.EvalUniquePeriodicDiscreteUpdate(ctx)
            ctx.SetDiscreteState(next_.get_vector().CopyToVector())
        psi, rate = ctx.get_discrete_state_vector().CopyToVector()
        assert abs(rate) <= most + 1e-12
        assert (psi > 0.1) == (speed > 0)


def test_min_rate_floors_the_speed_scaled_limit():
    p = dut.TravelHeadingParams(turn_per_metre=1.5, min_rate=0.15)
    assert dut.rate_limit(p, 0.0) == pytest.approx(0.15)
    assert dut.rate_limit(p, 0.2) == pytest.approx(0.3)
    assert dut.rate_limit(p, 1.0) == pytest.approx(p.max_rate)
    assert dut.rate_limit(dut.TravelHeadingParams(turn_per_metre=1.5),
                          0.0) == 0.0


def test_chase_heading_toward_a_reference_left_behind():
    ref = np.array([2.0, 2.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert dut.chase_heading(ref, [0.0, 0.0, 1.0], 0.5) == \
        pytest.approx(math.pi / 4)
    assert dut.chase_heading(ref, [1.8, 2.0, 1.0], 0.5) is None  # near
    assert dut.chase_heading(ref, [0.0, 0.0, 1.0], 0.0) is None  # off
    assert dut.chase_heading(ref, [np.nan, 0.0, 1.0], 0.5) is None


def test_look_heading_toward_the_target_and_its_scan():
    p = dut.TravelHeadingParams(scan_amplitude=0.5, scan_period=4.0)
    at = [0.0, 0.0, 1.0]
    assert dut.look_heading([0.0, 2.0, 1.0, 1.0], at, 0.0, p) == \
        pytest.approx(math.pi / 2)
    # mode 2 sweeps about it: +A a quarter period in, -A at three
    assert dut.look_heading([0.0, 2.0, 1.0, 2.0], at, 1.0, p) == \
        pytest.approx(math.pi / 2 + 0.5)
    assert dut.look_heading([0.0, 2.0, 1.0, 2.0], at, 3.0, p) == \
        pytest.approx(math.pi / 2 - 0.5)
    assert dut.look_heading([0.0, 2.0, 1.0, 0.0], at, 0.0, p) is None
    assert dut.look_heading([0.1, 0.1, 1.0, 1.0], at, 0.0, p) is None  # near
    assert dut.look_heading([np.nan, 2.0, 1.0, 1.0], at, 0.0, p) is None


def test_a_held_drone_turns_toward_its_look_target():
    # turn_per_metre alone: a drone at rest does not turn; with a look
    # target 90 deg off it turns at look_min_rate toward it, and the
    # target overrides the reference's travel heading
    p = dut.TravelHeadingParams(turn_per_metre=1.5, look_min_rate=0.2)
    heading = dut.TravelHeading(p, initial_yaw=0.0)
    ctx = heading.CreateDefaultContext()
    ref = np.zeros(9)
    ref[3] = 0.5  # reference velocity along +x: travel target 0 rad
    heading.GetInputPort("reference").FixValue(ctx, ref)
    heading.GetInputPort("estimated_state").FixValue(ctx, np.zeros(12))
    heading.GetInputPort("look_target").FixValue(ctx, [0.0, 2.0, 1.0, 1.0])
    for _ in range(300):  # 3 s
        ctx.SetDiscreteState(heading.EvalUniquePeriodicDiscreteUpdate(ctx)
                             .get_vector().CopyToVector())
    psi, rate = ctx.get_discrete_state_vector().CopyToVector()
    assert 0.2 * 3.0 - 0.1 < psi <= 0.2 * 3.0 + 1e-9
    assert 0.0 < rate <= 0.2 + 1e-12
    heading.GetInputPort("look_target").FixValue(ctx, [0.0, 2.0, 1.0, 0.0])
    x = np.zeros(12)
    x[6] = 0.3  # moving: the speed-scaled limit lets it turn
    heading.GetInputPort("estimated_state").FixValue(ctx, x)
    for _ in range(300):  # mode 0: back toward the travel heading
        ctx.SetDiscreteState(heading.EvalUniquePeriodicDiscreteUpdate(ctx)
                             .get_vector().CopyToVector())
    assert ctx.get_discrete_state_vector()[0] < psi
