"""GPS dropout: the thesis's 100 s schedule, random outages, NaN + flag."""

import math

import numpy as np
import pytest

from uavlab.config import ConfigError
from uavlab.systems.sensors import gps_dropout as dut


def eval_at(system, context, t):
    context.SetTime(t)
    return (system.GetOutputPort("position").Eval(context).copy(),
            system.GetOutputPort("valid").Eval(context)[0])


def test_scheduled_losses_every_100_s():
    p = dut.GpsDropoutParams(random_rate_hz=0.0)
    s = dut.GpsDropout(p)
    context = s.CreateDefaultContext()
    s.GetInputPort("position").FixValue(context, [1.0, 2.0, 3.0])
    for t, expect in [(50.0, 1), (99.9, 1), (100.0, 0), (104.9, 0),
                      (105.0, 1), (202.0, 0), (250.0, 1), (301.0, 0)]:
        pos, valid = eval_at(s, context, t)
        assert valid == expect, t
        if expect:
            assert np.array_equal(pos, [1.0, 2.0, 3.0])
        else:
            assert np.all(np.isnan(pos))  # never a fake zero


def test_schedule_continues_past_horizon():
    p = dut.GpsDropoutParams(random_rate_hz=0.0, horizon_s=150.0)
    sched = dut.OutageSchedule(p)
    assert not sched.valid(402.0) and sched.valid(410.0)


def test_random_outages_rate_and_length():
    p = dut.GpsDropoutParams(period_s=0.0, random_rate_hz=0.05,
                             random_mean_s=2.0, horizon_s=20000.0, seed=4)
    iv = dut.outage_intervals(p)
    n = len(iv)
    assert abs(n - 0.05 * 20000) < 4 * math.sqrt(1000)
    lengths = np.array([b - a for a, b in iv])
    assert abs(lengths.mean() - 2.0) < 0.3
    frac = dut.OutageSchedule(p).outage_fraction(0, 20000)
    assert 0.05 < frac < 0.15
    # a different seed gives different outages, the same seed the same ones
    assert iv == dut.outage_intervals(p)
    q = dut.GpsDropoutParams(period_s=0.0, random_rate_hz=0.05,
                             random_mean_s=2.0, horizon_s=20000.0, seed=5)
    assert iv != dut.outage_intervals(q)


def test_long_outage_60_s():
    p = dut.GpsDropoutParams(period_s=1000.0, first_s=10.0, duration_s=60.0,
                             random_rate_hz=0.0)
    sched = dut.OutageSchedule(p)
    assert sched.valid(9.9)
    assert not any(sched.valid(t) for t in np.arange(10.0, 70.0, 0.2))
    assert sched.valid(70.0)


def test_bad_params():
    with pytest.raises(ConfigError, match="duration_s"):
        dut.GpsDropoutParams(period_s=10.0, duration_s=20.0)
    with pytest.raises(ConfigError, match="random_mean_s"):
        dut.GpsDropoutParams(random_mean_s=0.0)
