"""uavlab.runner on a toy scenario: outputs, metrics, divergence stop."""

import json
from dataclasses import dataclass

import numpy as np
import pytest
import scipy.io
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from uavlab import runner as dut
from uavlab.recording import SignalRecorder
from uavlab.scenario import BuiltRun, Scenario
from uavlab.simulate import truth_check


class Climber(LeafSystem):
    """A 12-state whose z grows at `rate` and roll at `roll_rate`."""

    def __init__(self, rate, roll_rate):
        super().__init__()
        index = self.DeclareContinuousState(12)
        self.rate, self.roll_rate = rate, roll_rate
        self.DeclareStateOutputPort("state", index)

    def DoCalcTimeDerivatives(self, context, derivatives):
        d = np.zeros(12)
        d[2], d[3] = self.rate, self.roll_rate
        derivatives.get_mutable_vector().SetFromVector(d)


@dataclass(frozen=True)
class ToyConfig:
    duration: float = 2.0
    seed: int = 0
    rate: float = 1.0
    roll_rate: float = 0.0


def build(config, session):
    builder = DiagramBuilder()
    plant = builder.AddSystem(Climber(config.rate, config.roll_rate))
    rec = SignalRecorder(builder)
    rec.add("truth", plant.GetOutputPort("state"),
            {"position": slice(0, 3), "rpy": slice(3, 6),
             "velocity": slice(6, 9)}, period=0.1)
    return BuiltRun(builder.Build(), rec, check=truth_check(plant))


def metrics(config, log):
    return {"final_z": {"value": float(log["truth/position"][-1, 2]),
                        "thesis": None, "unit": "m"}}


TOY = Scenario("toy", "a climbing point", ToyConfig, build, metrics)


def test_run_writes_every_output(tmp_path):
    result = dut.run_scenario(TOY, overrides=["rate=0.5"], out=tmp_path,
                              quiet=True)
    assert result.diverged is None and result.out_dir == tmp_path
    for name in ("config.yaml", "log.npz", "log.mat", "metrics.json",
                 "replay.html"):
        assert (tmp_path / name).is_file(), name
    log = dut.load_log(tmp_path)
    assert log["truth/position"].shape == (len(log["truth/t"]), 3)
    np.testing.assert_allclose(log["truth/position"][:, 2],
                               0.5 * log["truth/t"], atol=1e-9)
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["final_z"]["value"] == pytest.approx(1.0)
    mat = scipy.io.loadmat(tmp_path / "log.mat")
    assert mat["truth"]["position"][0, 0].shape[1] == 3
    assert "rate: 0.5" in (tmp_path / "config.yaml").read_text()


def test_divergence_is_stopped_with_when_and_which(tmp_path):
    result = dut.run_scenario(TOY, overrides=["roll_rate=1.0",
                                              "duration=5"],
                              out=tmp_path, quiet=True, replay=False)
    assert result.diverged is not None
    assert "roll" in result.diverged and "90" in result.diverged
    # pi/2 rad at 1 rad/s: first logged sample past 90 deg is t = 1.6 s.
    assert "first at t = 1.600 s" in result.diverged
    assert (tmp_path / "diverged.txt").is_file()
    assert result.log["truth/t"][-1] < 5.0


def test_same_seed_same_log(tmp_path):
    a = dut.run_scenario(TOY, out=tmp_path / "a", quiet=True, replay=False,
                         plots=False)
    b = dut.run_scenario(TOY, out=tmp_path / "b", quiet=True, replay=False,
                         plots=False)
    for k in a.log:
        np.testing.assert_array_equal(a.log[k], b.log[k])
