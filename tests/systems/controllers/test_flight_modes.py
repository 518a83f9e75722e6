"""Automatic take-off and landing with the outdoor platform (ch. 2.1)."""

import math
from itertools import pairwise

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, VectorLogSink

from uavlab.systems.controllers import flight_modes as dut
from uavlab.systems.controllers.attitude import AttitudeAltitudeController
from uavlab.systems.plants.quadrotor import QuadrotorPlant

PARAMS = dut.FlightModeParams(
    takeoff_time=1.0, land_time=10.0, hover_altitude=1.5
)


def _fly(params, duration, time_step=0.005, mission=None):
    builder = DiagramBuilder()
    plant = builder.AddSystem(QuadrotorPlant(time_step=time_step))
    ctrl = builder.AddSystem(AttitudeAltitudeController())
    modes = builder.AddSystem(dut.FlightModeManager(params))
    builder.Connect(plant.GetOutputPort("state"), ctrl.GetInputPort("state"))
    builder.Connect(plant.GetOutputPort("state"), modes.GetInputPort("state"))
    builder.Connect(
        modes.GetOutputPort("setpoint"), ctrl.GetInputPort("setpoint")
    )
    builder.Connect(
        ctrl.GetOutputPort("thrust_torque"), plant.GetInputPort("thrust_torque")
    )
    if mission is not None:
        src = builder.AddSystem(ConstantVectorSource(np.array(mission)))
        builder.Connect(
            src.get_output_port(), modes.GetInputPort("mission_setpoint")
        )
    state_log = builder.AddSystem(VectorLogSink(12, 0.01))
    mode_log = builder.AddSystem(VectorLogSink(1, 0.01))
    builder.Connect(plant.GetOutputPort("state"), state_log.get_input_port())
    builder.Connect(modes.GetOutputPort("mode"), mode_log.get_input_port())
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    Simulator(diagram, ctx).AdvanceTo(duration)
    log = state_log.FindLog(ctx)
    return (log.sample_times(), log.data(), mode_log.FindLog(ctx).data()[0])


@pytest.fixture(scope="module")
def flight():
    return _fly(PARAMS, 20.0)


def test_mode_sequence(flight):
    _, _, mode = flight
    changes = [int(mode[0])] + [int(m) for a, m in pairwise(mode) if m != a]
    assert changes == [
        dut.LANDED,
        dut.TAKEOFF,
        dut.MISSION,
        dut.LANDING,
        dut.LANDED,
    ]


def test_rests_on_the_floor_before_takeoff(flight):
    t, x, _ = flight
    before = t < PARAMS.takeoff_time
    assert np.all(x[2, before] == 0.0)


def test_takeoff_reaches_hover_altitude(flight):
    t, x, _ = flight
    climb = PARAMS.hover_altitude / PARAMS.climb_rate
    settled = (t > PARAMS.takeoff_time + climb + 3.0) & (t < PARAMS.land_time)
    assert np.all(np.abs(x[2, settled] - PARAMS.hover_altitude) < 0.01)
    assert x[2].max() < PARAMS.hover_altitude + 0.1  # small overshoot


def test_landing_touches_down_gently_and_stays(flight):
    t, x, mode = flight
    after = np.where((t > PARAMS.land_time) & (x[2] <= 0.0))[0]
    assert after.size > 0
    touchdown = after[0]
    speed = -x[8, touchdown - 1]  # last airborne sample
    assert 0.0 < speed < 0.25
    assert np.all(x[2, touchdown:] == 0.0)
    assert mode[-1] == dut.LANDED
    assert np.all(np.abs(x[3:5, touchdown:]) < 1e-3)


def test_continuous_plant_lands_without_sinking():
    _, x, mode = _fly(
        dut.FlightModeParams(
            takeoff_time=0.5, land_time=4.0, hover_altitude=0.6
        ),
        9.0,
        time_step=0.0,
    )
    assert x[2].max() > 0.55
    assert x[2].min() > -0.005
    assert mode[-1] == dut.LANDED


def test_mission_setpoint_drives_attitude_and_altitude():
    _, x, _ = _fly(
        dut.FlightModeParams(takeoff_time=0.5, land_time=30.0),
        8.0,
        mission=[0.0, 0.0, 0.4, 2.0],
    )
    assert x[2, -1] == pytest.approx(2.0, abs=0.02)
    assert x[5, -1] == pytest.approx(0.4, abs=0.01)


def test_step_function_ramps():
    p = PARAMS
    mode, z_d, rate = dut.flight_mode_step(
        dut.LANDED, p.landed_setpoint, 0.5, 0.0, 1.5, p
    )
    assert (mode, z_d) == (dut.LANDED, p.landed_setpoint)
    mode, z_d, rate = dut.flight_mode_step(
        dut.LANDED, p.landed_setpoint, 1.0, 0.0, 1.5, p
    )
    assert (mode, z_d, rate) == (dut.TAKEOFF, 0.0, 0.0)
    mode, z_d, rate = dut.flight_mode_step(dut.TAKEOFF, 0.2, 1.5, 0.2, 1.5, p)
    assert rate == p.climb_rate and z_d == pytest.approx(0.2 + 0.005)
    mode, z_d, rate = dut.flight_mode_step(dut.LANDING, 1.0, 12.0, 1.0, 1.5, p)
    assert rate == -p.descent_rate
    mode, z_d, rate = dut.flight_mode_step(dut.LANDING, 0.3, 12.0, 0.3, 1.5, p)
    assert rate == -p.flare_rate
    mode, z_d, rate = dut.flight_mode_step(
        dut.LANDING, 0.0, 12.0, 0.005, 1.5, p
    )
    assert mode == dut.LANDED


def test_bad_params():
    with pytest.raises(ValueError, match="takeoff_time"):
        dut.FlightModeParams(takeoff_time=5.0, land_time=2.0)
    with pytest.raises(ValueError, match="landed_setpoint"):
        dut.FlightModeParams(landed_setpoint=0.1)
    assert math.isinf(dut.FlightModeParams(land_time=math.inf).land_time)
