"""Sensor profiles: 'thesis' is the identity, 'realistic' turns every
error model on, user-set values and seeds are kept."""

import dataclasses

import pytest

from uavlab.config import ConfigError
from uavlab.systems.sensors import profiles as dut
from uavlab.systems.sensors.altimeter import BarometerParams, UltrasonicParams
from uavlab.systems.sensors.gps import GpsParams
from uavlab.systems.sensors.gps_dropout import GpsDropoutParams
from uavlab.systems.sensors.imu import ImuParams
from uavlab.systems.sensors.optic_flow import OpticFlowParams


def test_defaults_are_the_thesis_models():
    for cls in (ImuParams, OpticFlowParams, UltrasonicParams):
        assert not cls().realistic
    assert BarometerParams().drift_rw_std == 0
    g = GpsParams()
    assert g.satellites_std == 0 and not g.hdop_scales_error
    assert g.reported_uere == 0


@pytest.mark.parametrize("kind", list(dut.KINDS))
def test_thesis_is_identity_and_realistic_sets_every_field(kind):
    cls = dut.KINDS[kind]
    p = cls(seed=7)
    assert dut.profile_params("thesis", kind, p) is p
    r = dut.profile_params("realistic", kind, p)
    assert r.seed == 7
    assert r != p  # it changes something
    for name, value in dut.REALISTIC[kind].items():
        assert getattr(r, name) == value
    # nothing else moves
    for f in dataclasses.fields(cls):
        if f.name not in dut.REALISTIC[kind]:
            assert getattr(r, f.name) == getattr(p, f.name)
    if hasattr(r, "realistic"):
        assert r.realistic


def test_user_values_win_and_kind_is_inferred():
    p = ImuParams(gyro_bias_rw_std=1e-3, gyro_noise_std=0.02)
    r = dut.profile_params("realistic", params=p)
    assert r.gyro_bias_rw_std == 1e-3 and r.gyro_noise_std == 0.02
    assert r.accel_bias_rw_std == dut.REALISTIC["imu"]["accel_bias_rw_std"]
    out = dut.realistic(altimeter=UltrasonicParams(rate_hz=75.0),
                        dropout=GpsDropoutParams(), barometer=None)
    assert out["altimeter"].rate_hz == 75.0
    assert out["altimeter"].spike_prob == 0.01
    assert out["dropout"] == GpsDropoutParams()
    assert out["barometer"] is None
    assert dut.profile_params("realistic", "gps").hdop_scales_error


def test_unknown_profile_names_the_field():
    with pytest.raises(ConfigError, match="sensors.profile"):
        dut.profile_params("flight", "imu", ImuParams())
    with pytest.raises(ConfigError, match="sensors.profile"):
        dut.apply_profile("flight", imu=ImuParams())
