import math

import pytest
from pydrake.systems.analysis import Simulator

import uavlab.systems.sensors.wall_distance as dut
from uavlab.config import ConfigError

WALL = dut.FrontalWall(face_x=2.5, center_y=0.0, width=4.0, height=2.5)


def _sensor(x, y=0.0, z=1.0, params=dut.WallDistanceParams()):
    sensor = dut.WallDistance(WALL, params)
    context = sensor.CreateDefaultContext()
    state = [0.0] * 12
    state[0:3] = [x, y, z]
    sensor.GetInputPort("state").FixValue(context, state)
    return sensor, context


def _read(sensor, context):
    return (sensor.GetOutputPort("distance").Eval(context)[0],
            sensor.GetOutputPort("valid").Eval(context)[0])


def test_ports_match_the_vision_obstacle_distance():
    sensor = dut.WallDistance()
    assert sensor.GetInputPort("state").size() == 12
    assert sensor.GetOutputPort("distance").size() == 1
    assert sensor.GetOutputPort("valid").size() == 1


def test_distance_is_the_depth_to_the_face_when_in_view():
    sensor, context = _sensor(1.2, y=0.5)
    d, valid = _read(sensor, context)  # nothing before a sample: NaN, 0
    assert math.isnan(d) and valid == 0.0
    Simulator(sensor, context).AdvanceTo(0.01)
    assert _read(sensor, context) == (pytest.approx(1.3), 1.0)
    assert dut.wall_distance(3.0, WALL) == pytest.approx(-0.5)


@pytest.mark.parametrize("x, y, z", [(1.0, 2.5, 1.0),  # beside the wall
                                     (1.0, 0.0, 3.0),  # above it
                                     (-8.0, 0.0, 1.0)])  # beyond range
def test_not_valid_when_the_camera_would_not_see_the_wall(x, y, z):
    sensor, context = _sensor(x, y, z)
    Simulator(sensor, context).AdvanceTo(0.01)
    assert _read(sensor, context)[1] == 0.0


def test_sampled_at_the_camera_rate_and_nan_keeps_the_last_value():
    sensor, context = _sensor(1.0)
    simulator = Simulator(sensor, context)
    simulator.AdvanceTo(0.01)
    state = [0.0] * 12
    state[0], state[2] = 2.0, 1.0
    sensor.GetInputPort("state").FixValue(context, state)
    simulator.AdvanceTo(1 / 30 - 0.002)  # before the next 30 Hz sample
    assert _read(sensor, context)[0] == pytest.approx(1.5)
    simulator.AdvanceTo(1 / 30 + 0.002)
    assert _read(sensor, context)[0] == pytest.approx(0.5)
    state[0] = math.nan
    sensor.GetInputPort("state").FixValue(context, state)
    simulator.AdvanceTo(2 / 30 + 0.002)
    assert _read(sensor, context) == (pytest.approx(0.5), 0.0)


def test_bad_wall_is_named():
    with pytest.raises(ConfigError, match="width"):
        dut.FrontalWall(width=0.0)
    with pytest.raises(ConfigError, match="rate"):
        dut.WallDistanceParams(rate=-1.0)
    assert WALL.center == (2.6, 0.0, 1.25)
    assert WALL.size == (0.2, 4.0, 2.5)
