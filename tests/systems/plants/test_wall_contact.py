"""WallContact: no force off the wall, a spring-damper push on contact."""

import numpy as np
import pytest

from uavlab.systems.plants.wall_contact import (
    WallContact,
    WallContactParams,
    wall_contact_force,
)
from uavlab.systems.sensors.wall_distance import FrontalWall
from uavlab.systems.validation import ConfigError

WALL = FrontalWall(face_x=2.0)
P = WallContactParams(hull_radius=0.25, stiffness=200.0, damping=4.0)


def test_no_force_while_the_hull_is_off_the_face():
    assert wall_contact_force(1.74, 3.0, WALL, P) == 0.0
    assert wall_contact_force(-5.0, 1.0, WALL, P) == 0.0


def test_spring_and_approach_damping_on_contact():
    # 5 cm into the face, approaching at 1 m/s
    f = wall_contact_force(1.80, 1.0, WALL, P)
    assert f == pytest.approx(-200.0 * 0.05 - 4.0 * 1.0)
    # moving away: the spring only, and the wall never pulls
    assert wall_contact_force(1.80, -1.0, WALL, P) == pytest.approx(-10.0)
    assert wall_contact_force(1.76, -5.0, WALL, P) <= 0.0


def test_leaf_system_ports():
    system = WallContact(WALL, P)
    context = system.CreateDefaultContext()
    x = np.zeros(12)
    x[0], x[6] = 1.80, 1.0
    system.GetInputPort("state").FixValue(context, x)
    np.testing.assert_allclose(
        system.GetOutputPort("force").Eval(context), [-14.0, 0.0, 0.0])


def test_params_validated():
    with pytest.raises(ConfigError, match="stiffness"):
        WallContactParams(stiffness=-1.0)
