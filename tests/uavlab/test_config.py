"""uavlab.config: YAML + dotted overrides into typed frozen dataclasses."""

from dataclasses import dataclass, field
from typing import Literal

import pytest

from uavlab import config as dut


@dataclass(frozen=True)
class Inner:
    shape: Literal["circle", "lemniscate"] = "circle"
    radius: float = 1.0
    center: tuple[float, float, float] = (0.0, 0.0, 1.0)

    def __post_init__(self):
        dut.require(self.radius > 0, "radius", "must be > 0 m")


@dataclass(frozen=True)
class Outer:
    duration: float = 10.0
    seed: int = 0
    feedback: bool = True
    reference: Inner = field(default_factory=Inner)


def test_defaults_and_overrides():
    c = dut.load_config(Outer, overrides=["reference.shape=lemniscate",
                                          "reference.center=[1, 2, 3]",
                                          "feedback=false"], seed=7)
    assert c.reference.shape == "lemniscate"
    assert c.reference.center == (1.0, 2.0, 3.0)
    assert c.feedback is False and c.seed == 7 and c.duration == 10.0


def test_yaml_file_then_override(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text("duration: 3\nreference:\n  radius: 2.5\n")
    c = dut.load_config(Outer, f, ["reference.radius=4"])
    assert c.duration == 3.0 and c.reference.radius == 4.0
    assert c.reference.shape == "circle"


@pytest.mark.parametrize("override, field, words", [
    ("reference.shape=square", "reference.shape", "circle|lemniscate"),
    ("reference.radius=-1", "reference.radius", "must be > 0"),
    ("reference.radius=abc", "reference.radius", "expected a number"),
    ("reference.colour=red", "reference.colour", "unknown field"),
    ("seed=1.5", "seed", "integer"),
    ("feedback=maybe", "feedback", "true|false"),
    ("reference.center=[1,2]", "reference.center", "expected 3"),
])
def test_bad_values_name_the_field(override, field, words):
    with pytest.raises(dut.ConfigError) as e:
        dut.load_config(Outer, overrides=[override])
    assert e.value.field == field
    assert words in str(e.value)
    assert "\n" not in str(e.value)


def test_round_trip_to_dict():
    c = dut.load_config(Outer, overrides=["reference.radius=3"])
    assert dut.load_config(Outer, overrides=[]) != c
    again = dut._build(Outer, dut.to_dict(c))
    assert again == c


def test_missing_file_and_bad_yaml(tmp_path):
    with pytest.raises(dut.ConfigError, match="file not found"):
        dut.load_config(Outer, tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("duration: [1,\n")
    with pytest.raises(dut.ConfigError, match="not valid YAML"):
        dut.load_config(Outer, bad)


@dataclass(frozen=True)
class Gains:
    a: float = 1.0
    b: float = 0.0
    k: tuple[float, float] = (1.0, 2.0)


def test_require_positive_and_nonnegative_name_the_first_bad_field():
    dut.require_positive(Gains(), ("a",))
    dut.require_nonnegative(Gains(), ("a", "b"))
    dut.require_nonnegative(Gains(), ("k",), entries=True, finite=True)
    with pytest.raises(dut.ConfigError, match="'b'.*must be > 0, got 0.0"):
        dut.require_positive(Gains(), ("a", "b"))
    with pytest.raises(dut.ConfigError, match="'a'.*must be >= 0, got nan"):
        dut.require_nonnegative(Gains(a=float("nan")), ("a",))
    # inf passes unless finite is asked for
    dut.require_positive(Gains(a=float("inf")), ("a",))
    with pytest.raises(dut.ConfigError, match="'a'.*got inf"):
        dut.require_positive(Gains(a=float("inf")), ("a",), finite=True)
    with pytest.raises(dut.ConfigError, match=r"'k\[1\]'.*must be >= 0"):
        dut.require_nonnegative(Gains(k=(0.0, -1.0)), ("k",), entries=True)


def test_inf_only_where_a_field_documents_it():
    from uavlab.config import ConfigError
    from uavlab.systems.sensors.imu import ImuParams
    from uavlab.config import load_config

    c = load_config(ImuParams, overrides=["gyro_bias_tau_s=.inf"])
    assert c.gyro_bias_tau_s == float("inf")  # _ALLOW_INF: constant bias
    with pytest.raises(ConfigError, match="gyro_bias_tau_s.*NaN"):
        load_config(ImuParams, overrides=["gyro_bias_tau_s=.nan"])
    with pytest.raises(ConfigError, match="rate_hz.*finite"):
        load_config(ImuParams, overrides=["rate_hz=.inf"])

    @dataclass(frozen=True)
    class Outer:
        seed: int = 0
        imu: ImuParams = field(default_factory=ImuParams)

    with pytest.raises(ConfigError, match=r"imu.seed.*\[0, 100\)"):
        load_config(Outer, overrides=["imu.seed=100"])
    with pytest.raises(ConfigError, match=r"'seed'.*\[0, 2000000\]"):
        load_config(Outer, overrides=["seed=-1"])
