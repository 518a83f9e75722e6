"""The obstacle memory across SLAM map resets."""

import numpy as np
import pytest

from uavlab.systems.validation import ConfigError
from uavlab.systems.vision import map_memory as dut


def test_voxel_thin_keeps_one_point_per_cube_in_order():
    pts = np.array([[0.01, 0.01, 0.01], [0.02, 0.03, 0.04],  # one cube
                    [0.5, 0.0, 0.0], [np.nan, 0, 0], [-0.01, 0.0, 0.0]])
    out = dut.voxel_thin(pts, 0.05)
    np.testing.assert_allclose(out, pts[[0, 2, 4]])
    assert dut.voxel_thin(np.zeros((0, 3)), 0.05).shape == (0, 3)


def test_earlier_maps_survive_a_reset_and_only_metric_ones_count():
    memory = dut.SparseMapMemory(dut.MapMemoryParams(voxel=0.01))
    ctx = memory.CreateDefaultContext()
    a = np.array([[1.0, 0.0, 1.0], [1.0, 0.5, 1.0]])
    b = np.array([[-1.0, 0.0, 1.0]])

    def step(points, valid, map_id):
        memory.GetInputPort("sparse_map").FixValue(ctx, points)
        memory.GetInputPort("map_valid").FixValue(ctx, [valid])
        memory.GetInputPort("map_info").FixValue(ctx, [map_id, 0, 0, 0])
        after = memory.CreateDefaultContext()  # one update's result
        memory.CalcForcedUnrestrictedUpdate(ctx, after.get_mutable_state())
        ctx.SetAbstractState(0, after.get_abstract_state(0).get_value())
        return memory.GetOutputPort("sparse_map").Eval(ctx)

    np.testing.assert_allclose(step(a, 1.0, 1), a)  # map 1, metric
    # map 2 starts (not metric yet): map 1 is frozen, passed on with it
    np.testing.assert_allclose(step(b, 0.0, 2), np.vstack((a, b)))
    # map 3 starts: map 2 was never metric, so nothing more is frozen
    np.testing.assert_allclose(step(b, 1.0, 3), np.vstack((a, b)))
    assert len(memory.frozen(ctx)) == 2
    with pytest.raises(ConfigError, match="voxel"):
        dut.MapMemoryParams(voxel=0.0)
