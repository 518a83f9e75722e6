import math

import numpy as np
import pytest

from uavlab.systems.references.follow import (
    FollowParams,
    FollowReference,
    follow_reference,
)
from uavlab.systems.validation import ConfigError


def _leader(yaw=0.0, yaw_rate=0.0):
    x = np.zeros(12)
    x[0:3] = (1.0, 2.0, 1.0)
    x[5], x[11] = yaw, yaw_rate
    x[6:9] = (0.3, 0.0, 0.1)
    return x


def test_world_offset_is_added_as_is():
    ref = follow_reference(_leader(yaw=1.0), FollowParams(
        offset=(-1.0, 0.5, 0.2), frame="world"))
    np.testing.assert_allclose(ref[:3], (0.0, 2.5, 1.2))
    np.testing.assert_allclose(ref[3:6], (0.3, 0.0, 0.1))
    np.testing.assert_allclose(ref[6:], 0.0)


def test_heading_offset_turns_with_the_leader():
    ref = follow_reference(_leader(yaw=math.pi / 2), FollowParams(
        offset=(-1.0, 0.0, 0.0)))
    np.testing.assert_allclose(ref[:3], (1.0, 1.0, 1.0), atol=1e-12)


def test_velocity_feedforward_is_the_derivative_of_the_reference():
    params = FollowParams(offset=(-1.5, 0.4, 0.0))
    x = _leader(yaw=0.3, yaw_rate=0.5)
    h = 1e-6
    x2 = x.copy()
    x2[0:3] += h * x[6:9]
    x2[5] += h * x[11]
    fd = (follow_reference(x2, params)[:3]
          - follow_reference(x, params)[:3]) / h
    np.testing.assert_allclose(follow_reference(x, params)[3:6], fd,
                               atol=1e-5)


def test_system_port_and_bad_offset():
    s = FollowReference()
    ctx = s.CreateDefaultContext()
    s.GetInputPort("leader_state").FixValue(ctx, _leader())
    assert s.GetOutputPort("reference").Eval(ctx).shape == (9,)
    with pytest.raises(ConfigError, match="offset"):
        FollowParams(offset=(0.0, math.inf, 0.0))
