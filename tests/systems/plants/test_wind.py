"""Gusty wind force (Fig. 3-3): bounded, seeded, gusty, mean as given."""

import numpy as np
from pydrake.systems.analysis import Simulator

from uavlab.systems.plants import wind as dut


def forces(params, n):
    m = dut.GustyWindModel(params)
    s = m.initial_state()
    out = []
    for k in range(n):
        f, s = m.step(s, k)
        out.append(f)
    return np.array(out)


def test_bounded_and_gusty():
    p = dut.WindParams(seed=3)
    f = forces(p, 30000)  # 300 s
    norm = np.linalg.norm(f, axis=1)
    assert norm.max() <= p.max_force + 1e-12
    assert norm.max() > 0.8 * p.max_force  # gusts reach the bound
    assert np.allclose(f.mean(axis=0)[:2], p.mean[:2], atol=0.4)
    # smooth: 10 ms increments are far smaller than the swing
    assert np.abs(np.diff(f, axis=0)).max() < 0.2 * np.ptp(f[:, 0])


def test_system_output_and_seed():
    s = dut.GustyWind(dut.WindParams(seed=1))
    assert s.GetOutputPort("force").size() == 3
    ctx = s.CreateDefaultContext()
    Simulator(s, ctx).AdvanceTo(1.0)
    f1 = s.GetOutputPort("force").Eval(ctx).copy()
    ctx2 = s.CreateDefaultContext()
    Simulator(s, ctx2).AdvanceTo(1.0)
    assert np.array_equal(f1, s.GetOutputPort("force").Eval(ctx2))
    g = forces(dut.WindParams(seed=2), 200)
    assert not np.allclose(forces(dut.WindParams(seed=1), 200), g)
