"""The reference governor: the pace factors and the chain rule."""

import math

import numpy as np
import pytest

import uavlab.systems.references.governor as dut
from uavlab.systems.references import Lemniscate, TimeShifted
from uavlab.systems.validation import ConfigError


def test_factors():
    p = dut.GovernorParams()
    assert dut.pace_factors(p, map_ready=True, view_angle=0.0,
                            distance=None) == (1.0, 1.0, 1.0, 1.0)
    f_map, f_view, f_obs, f_lag = dut.pace_factors(
        p, map_ready=False, view_angle=math.radians(90), distance=0.1)
    assert f_map == p.no_map_factor
    assert f_view == p.view_min_factor
    assert f_obs == p.obstacle_min_factor
    mid = 0.5 * (p.go_distance + p.stop_distance)
    assert dut.pace_factors(p, map_ready=True, view_angle=None,
                            distance=mid)[2] == pytest.approx(
        0.5 * (1 + p.obstacle_min_factor))
    lagging = dut.GovernorParams(lag_min_factor=0.2)
    assert dut.pace_factors(lagging, map_ready=True, view_angle=None,
                            distance=None, lag=1.0)[3] == pytest.approx(0.6)
    assert dut.pace_factors(lagging, map_ready=True, view_angle=None,
                            distance=None, lag=9.0)[3] == pytest.approx(0.2)
    assert dut.pace_factors(p, map_ready=True, view_angle=None,
                            distance=None, lag=9.0)[3] == 1.0  # off
    with pytest.raises(ConfigError, match="lag_full_error"):
        dut.GovernorParams(lag_full_error=2.0)
    with pytest.raises(ConfigError, match="stop_distance"):
        dut.GovernorParams(stop_distance=3.0)
    with pytest.raises(ConfigError, match="no_map_factor"):
        dut.GovernorParams(no_map_factor=1.5)


def test_chain_rule_matches_a_numerical_derivative():
    lem = Lemniscate(size=3.0, period=20.0, ramp_time=3.0)
    s_of = lambda t: 4.0 + 0.6 * t + 0.1 * t * t  # noqa: E731
    t, h = 1.3, 1e-4
    sigma, sigma_dot = 0.6 + 0.2 * t, 0.2
    (p, v, a), _ = dut.governed(lem, s_of(t), sigma, sigma_dot)
    p_plus = np.asarray(lem.evaluate(s_of(t + h))[0])
    p_minus = np.asarray(lem.evaluate(s_of(t - h))[0])
    assert np.allclose(v, (p_plus - p_minus) / (2 * h), atol=1e-6)
    assert np.allclose(a, (p_plus - 2 * np.asarray(p) + p_minus) / h ** 2,
                       atol=1e-4)


def _run(inputs, duration=12.0, params=dut.GovernorParams()):
    from pydrake.systems.analysis import Simulator

    lem = TimeShifted(Lemniscate(size=3.0, period=20.0, ramp_time=3.0), 2.0)
    gov = dut.ReferenceGovernor(lem, params)
    ctx = gov.CreateDefaultContext()
    x = np.zeros(12)
    x[5] = inputs.pop("yaw", math.pi / 2)
    gov.GetInputPort("estimated_state").FixValue(ctx, x)
    for name, value in inputs.items():
        gov.GetInputPort(name).FixValue(ctx, [value])
    sim = Simulator(gov, ctx)
    sim.AdvanceTo(duration)
    return gov, ctx


def test_nominal_pace_when_nothing_is_in_the_way():
    """Camera along the path (the lemniscate starts along +y at pi/2 ...
    then turns, so the yaw is held at its start: only the first seconds
    are at the nominal pace)."""
    gov, ctx = _run({"yaw": math.radians(60)}, duration=4.0)
    s, sigma = gov.GetOutputPort("pace").Eval(ctx)[:2]
    assert sigma == pytest.approx(1.0)
    assert s == pytest.approx(4.0, abs=0.02)


def test_slow_without_a_map_and_near_an_obstacle():
    gov, ctx = _run({"yaw": math.radians(60), "map_tracking": 0.0,
                     "map_scale": math.nan}, duration=6.0)
    pace = gov.GetOutputPort("pace").Eval(ctx)
    assert pace[1] == pytest.approx(gov.params.no_map_factor, abs=1e-6)
    assert pace[3] == gov.params.no_map_factor
    gov, ctx = _run({"yaw": math.radians(60), "distance": 0.5,
                     "valid": 1.0}, duration=6.0)
    pace = gov.GetOutputPort("pace").Eval(ctx)
    assert pace[1] == pytest.approx(gov.params.obstacle_min_factor, abs=1e-6)
    # an invalid distance is nothing seen
    gov, ctx = _run({"yaw": math.radians(60), "distance": 0.5,
                     "valid": 0.0}, duration=3.0)
    assert gov.GetOutputPort("pace").Eval(ctx)[5] == 1.0


def test_stops_while_the_camera_looks_away_and_the_reference_is_consistent():
    gov, ctx = _run({"yaw": -math.pi / 2}, duration=8.0,  # looking back
                    params=dut.GovernorParams(view_min_factor=0.0))
    s, sigma, sigma_dot = gov.GetOutputPort("pace").Eval(ctx)[:3]
    assert sigma == pytest.approx(0.0, abs=1e-9) and s < 4.0
    ref = gov.GetOutputPort("reference").Eval(ctx)
    path = gov.GetOutputPort("path").Eval(ctx)
    assert np.allclose(ref[:3], path[:3])
    assert np.allclose(ref[3:6], 0.0)  # stopped
    assert np.linalg.norm(path[3:6]) > 0.01  # the path's direction is kept


def test_waits_for_a_drone_held_back():
    """The drone held at the path's start: with the lag factor the
    reference stops within lag_stop_error of it; without, it flies on."""
    from pydrake.systems.analysis import Simulator

    lem = TimeShifted(Lemniscate(size=3.0, period=20.0, ramp_time=3.0), 2.0)

    def run(params):
        gov = dut.ReferenceGovernor(lem, params)
        ctx = gov.CreateDefaultContext()
        x = np.zeros(12)
        x[0:3] = lem.evaluate(0.0)[0]
        x[5] = math.radians(60)
        gov.GetInputPort("estimated_state").FixValue(ctx, x)
        Simulator(gov, ctx).AdvanceTo(12.0)
        ref = gov.GetOutputPort("reference").Eval(ctx)
        return float(np.linalg.norm(ref[:3] - x[0:3])), \
            gov.GetOutputPort("pace").Eval(ctx)

    far, pace = run(dut.GovernorParams(lag_min_factor=0.0,
                                       view_min_factor=1.0))
    assert far <= 1.5 + 0.05 and pace[1] < 0.2 and pace[6] < 0.2
    assert pace[0] < 8.0  # 12 s flown at the nominal pace: s = 12
    _, pace = run(dut.GovernorParams(view_min_factor=1.0))
    assert pace[0] == pytest.approx(12.0, abs=0.02) and pace[6] == 1.0
