"""Composition mistakes are one line: a taken system name names both
adders, a missing signal names its provider; through the runner they exit
2 with one ``uavlab: error:`` line and leave no folder."""

import textwrap

import numpy as np
import pytest
from pydrake.systems.primitives import ConstantVectorSource

from uavlab import cli
from uavlab.blocks.estimators import RigidBody
from uavlab.blocks.fusion import FusionConfig, apply_fusion_estimators
from uavlab.blocks.sensors import (
    InertialSensorsConfig,
    MocapConfig,
    apply_motion_capture,
)
from uavlab.blocks.vehicles import ArDroneConfig, add_ardrone
from uavlab.blocks.wiring import Builder, CompositionError, require_signals
from uavlab.config import ConfigError


def _drone(b, sensors=True):
    return add_ardrone(b, ArDroneConfig(), initial_state=np.zeros(12),
                       sensors=InertialSensorsConfig() if sensors else None)


def test_a_taken_name_names_both_adders():
    b = Builder()
    _drone(b)
    with pytest.raises(CompositionError) as e:
        _drone(b)
    text = str(e.value)
    assert "'ardrone' is taken" in text
    assert text.count("add_ardrone (") == 2 and "\n" not in text
    assert isinstance(e.value, ConfigError)  # exit 2, no folder


def test_a_removed_system_frees_its_name():
    b = Builder()
    first = b.AddNamedSystem("a", ConstantVectorSource([1.0]))
    b.RemoveSystem(first)
    b.AddNamedSystem("a", ConstantVectorSource([2.0]))
    assert [s.get_name() for s in b.Build().GetSystems()] == ["a"]


def test_a_name_set_by_another_route_is_caught_at_build():
    b = Builder()
    b.AddNamedSystem("a", ConstantVectorSource([1.0]))
    b.AddSystem(ConstantVectorSource([2.0])).set_name("a")
    with pytest.raises(CompositionError, match="'a' is used twice"):
        b.Build()


def test_no_position_source_names_the_signal_and_its_provider():
    b = Builder()
    drone = _drone(b)
    with pytest.raises(CompositionError) as e:
        apply_fusion_estimators(b, FusionConfig(), ("ekf",), drone,
                                body=RigidBody.of(ArDroneConfig().ardrone),
                                initial_state=np.zeros(12), run_seed=0)
    text = str(e.value)
    assert "estimator 'ekf' needs the signal 'position_fix'" in text
    assert "add_gps" in text and "add_motion_capture" in text


def test_thrust_torque_is_required_unless_hover_is_asked_for():
    b = Builder()
    drone = _drone(b)
    sources = drone.merged(apply_motion_capture(b, MocapConfig(),
                                                drone["state"], run_seed=0))
    del sources.outputs["thrust_torque"]
    kw = dict(body=RigidBody.of(ArDroneConfig().ardrone),
              initial_state=np.zeros(12), run_seed=0)
    with pytest.raises(CompositionError, match="'thrust_torque'.*vehicle"):
        apply_fusion_estimators(b, FusionConfig(), ("ekf",), sources, **kw)
    est = apply_fusion_estimators(b, FusionConfig(), ("ekf",), sources,
                                  assume_hover_thrust=True, **kw)
    assert not est["ekf"].system("estimator").GetInputPort(
        "thrust_torque").HasValue(
        est["ekf"].system("estimator").CreateDefaultContext())


def test_require_signals_accepts_a_mapping():
    require_signals({"state": 1}, ("state",), "x")
    with pytest.raises(CompositionError, match="x needs the signal 'imu_rpy'"
                       ".*add_inertial_sensors"):
        require_signals({"state": 1}, ("state", "imu_rpy"), "x")


SCENARIO_FILE = """
from dataclasses import dataclass
import numpy as np
from uavlab.blocks.vehicles import ArDroneConfig, add_ardrone
from uavlab.blocks.wiring import Builder
from uavlab.recording import SignalRecorder
from uavlab.scenario import BuiltRun, Scenario

@dataclass(frozen=True)
class Config(ArDroneConfig):
    duration: float = 1.0
    seed: int = 0

def build(config, session):
    b = Builder()
    add_ardrone(b, config, initial_state=np.zeros(12))
    add_ardrone(b, config, initial_state=np.zeros(12))
    return BuiltRun(b.Build(), SignalRecorder(b))

SCENARIO = Scenario("twice", "two drones under one name", Config, build,
                    lambda c, log: {}, thesis_reference="none")
"""


def test_through_the_runner_one_line_exit_2_and_no_folder(tmp_path, capsys):
    spec = tmp_path / "twice.py"
    spec.write_text(textwrap.dedent(SCENARIO_FILE))
    out = tmp_path / "runs" / "x"
    for _ in range(2):  # and nothing left behind to trip the next try
        code = cli.main(["run", str(spec), "--out", str(out), "--quiet"])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2
        assert len(err) == 1 and err[0].startswith("uavlab: error: ")
        assert "'ardrone' is taken" in err[0] and "add_ardrone" in err[0]
        assert not out.exists()
        runs = tmp_path / "runs"  # no hidden partial folder either
        assert not runs.exists() or not any(runs.iterdir())


PLAIN_BUILDER_FILE = SCENARIO_FILE.replace(
    "from uavlab.blocks.wiring import Builder",
    "from pydrake.systems.framework import DiagramBuilder as Builder")


def test_drakes_own_assertion_is_one_line_too(tmp_path, capsys):
    """A plain DiagramBuilder: Drake's NamesAreUniqueAndNonEmpty() ends
    the build in SystemExit; the runner makes it one line, exit 2, no
    folder (the adders are unknown)."""
    spec = tmp_path / "plain.py"
    spec.write_text(textwrap.dedent(PLAIN_BUILDER_FILE))
    out = tmp_path / "runs" / "x"
    code = cli.main(["run", str(spec), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert "NamesAreUniqueAndNonEmpty" in err[0]
    runs = tmp_path / "runs"
    assert not runs.exists() or not any(runs.iterdir())
