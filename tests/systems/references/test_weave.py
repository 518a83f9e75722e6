"""The weaving reference: across the path, consistent derivatives."""

import math

import numpy as np
import pytest

from uavlab.systems.references import Hold, Lemniscate
from uavlab.systems.references.weave import Weave, WeaveParams
from uavlab.systems.validation import ConfigError

LEM = Lemniscate(size=3.0, period=20.0, ramp_time=3.0)


def test_no_amplitude_is_the_path_itself():
    w = Weave(LEM, WeaveParams(amplitude=0.0))
    for t in (0.5, 4.0, 11.3):
        p, v, a = w.evaluate(t)
        p0, v0, a0 = LEM.evaluate(t)
        assert np.allclose(p, p0) and np.allclose(v, v0, atol=1e-5)
        assert np.allclose(a, a0, atol=1e-3)


def test_displacement_is_across_the_path_within_the_amplitude():
    params = WeaveParams(amplitude=0.12, period=2.0)
    w = Weave(LEM, params)
    peak = 0.0
    for t in np.linspace(3.0, 20.0, 171):
        p0, v0, _ = LEM.evaluate(t)
        d = w.position(t) - np.asarray(p0)
        assert abs(d[2]) < 1e-12
        assert abs(float(d[:2] @ np.asarray(v0)[:2])) < 1e-9  # across
        lateral = params.amplitude * math.sin(2 * math.pi * t / 2.0)
        assert np.linalg.norm(d) <= abs(lateral) + 1e-12
        peak = max(peak, float(np.linalg.norm(d)))
    assert peak > 0.11  # full amplitude once the path is fast enough


def test_velocity_and_acceleration_are_those_of_the_position():
    w = Weave(LEM, WeaveParams(amplitude=0.12, period=2.0))
    h = 0.01
    for t in (4.3, 7.9, 15.2):
        _, v, a = w.evaluate(t)
        before, now, after = (w.position(t - h), w.position(t),
                              w.position(t + h))
        assert np.allclose(v, (after - before) / (2 * h), atol=2e-3)
        assert np.allclose(a, (after - 2 * now + before) / h ** 2, atol=2e-2)


def test_at_rest_there_is_no_weave():
    w = Weave(Hold((1.0, 2.0, 1.0)), WeaveParams(amplitude=0.2))
    p, v, a = w.evaluate(3.7)
    assert np.allclose(p, [1.0, 2.0, 1.0]) and np.allclose(v, 0.0)


@pytest.mark.parametrize("key, value", [
    ("amplitude", -0.1), ("period", 0.0), ("full_speed", math.nan)])
def test_bad_weave_settings_name_the_field(key, value):
    with pytest.raises(ConfigError, match=f"'{key}'"):
        WeaveParams(**{key: value})
