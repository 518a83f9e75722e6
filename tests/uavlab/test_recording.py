"""SignalRecorder: the groups of one period share one sink, and each
group's samples are those of a sink of its own (same times, same values);
names and columns are checked when a group is added."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, Sine

from uavlab.recording import SignalRecorder


def _sine(b, n, f):
    return b.AddSystem(Sine(np.ones(n), np.full(n, f), np.arange(n) * 0.3,
                            n)).get_output_port(0)


def test_groups_of_a_period_share_a_sink_with_the_same_samples():
    b = DiagramBuilder()
    rec = SignalRecorder(b)
    ports = {"a": (_sine(b, 3, 1.0), 0.05), "b": (_sine(b, 2, 3.0), 0.05),
             "c": (_sine(b, 4, 2.0), 0.1), "d": (_sine(b, 1, 5.0), 0.0)}
    alone = {}
    for name, (port, period) in ports.items():
        rec.add(name, port, period=period)
        alone[name] = LogVectorOutput(port, b, publish_period=period)
    rec.add("a2", ports["a"][0], {"x": 0, "yz": slice(1, 3)}, period=0.05)
    d = b.Build()
    sinks = [s.get_name() for s in d.GetSystems()
             if type(s).__name__ == "VectorLogSink"
             and s.get_name().startswith("log_")]
    assert sorted(sinks) == ["log_every_0.05s", "log_every_0.1s",
                             "log_every_0s"]
    sim = Simulator(d)
    sim.AdvanceTo(1.0)
    root = sim.get_context()
    log = rec.collect(root)
    for name, sink in alone.items():
        ref = sink.FindLog(root)
        assert np.array_equal(log[f"{name}/t"], ref.sample_times())
        assert np.array_equal(log[f"{name}/value"], ref.data().T)
    ref = alone["a"].FindLog(root).data()
    assert np.array_equal(log["a2/x"], ref[0])
    assert np.array_equal(log["a2/yz"], ref[1:3].T)
    assert len(log["c/t"]) == 11 and len(log["a/t"]) == 21


def test_a_group_name_twice_or_columns_outside_the_port_are_refused():
    b = DiagramBuilder()
    rec = SignalRecorder(b)
    port = _sine(b, 2, 1.0)
    rec.add("g", port, period=0.1)
    with pytest.raises(ValueError, match="'g' is already recorded"):
        rec.add("g", port, period=0.1)
    with pytest.raises(ValueError, match="outside the port's 2 entries"):
        rec.add("h", port, {"x": 2}, period=0.1)
