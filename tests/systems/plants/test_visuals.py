"""Shared visuals: both roles of a GeometryInstance, atomic PNG writes."""

import cv2
import numpy as np
from pydrake.geometry import Box, RenderLabel, Rgba
from pydrake.math import RigidTransform

from uavlab.systems.plants import visuals as dut


def test_coloured_instance_has_both_roles():
    rgba = (0.1, 0.2, 0.3, 1.0)
    inst = dut.visual_instance(RigidTransform(), Box(1, 1, 1), "box",
                               label=7, rgba=rgba)
    perception = inst.perception_properties()
    assert perception.GetProperty("label", "id") == RenderLabel(7)
    assert perception.GetProperty("phong", "diffuse") == Rgba(*rgba)
    assert not perception.HasProperty("phong", "diffuse_map")
    assert inst.illustration_properties().GetProperty(
        "phong", "diffuse") == Rgba(*rgba)


def test_textured_instance_and_no_perception():
    inst = dut.visual_instance(RigidTransform(), Box(1, 1, 1), "wall",
                               label=RenderLabel(12), texture="/t.png",
                               illustration_rgba=(0.5, 0.5, 0.5, 1.0))
    perception = inst.perception_properties()
    assert perception.GetProperty("phong", "diffuse_map") == "/t.png"
    assert perception.GetProperty("phong", "diffuse") == Rgba(1, 1, 1, 1)
    assert perception.GetProperty("label", "id") == RenderLabel(12)
    assert inst.illustration_properties().GetProperty(
        "phong", "diffuse") == Rgba(0.5, 0.5, 0.5, 1.0)
    hidden = dut.visual_instance(RigidTransform(), Box(1, 1, 1), "h",
                                 label=1, rgba=(1, 0, 0, 1),
                                 perception=False)
    assert hidden.perception_properties() is None


def test_write_png_round_trips_rgb_and_leaves_no_temporary(tmp_path):
    rgb = np.random.default_rng(0).integers(0, 255, (8, 6, 3), np.uint8)
    path = tmp_path / "t.png"
    # a mirrored (non-contiguous) view, as the bystander face is
    assert dut.write_png(path, rgb[:, ::-1]) == str(path)
    back = cv2.imread(str(path))[:, :, ::-1]
    assert np.array_equal(back, rgb[:, ::-1])
    assert [p.name for p in tmp_path.iterdir()] == ["t.png"]
