"""The face plate on a drone: where its face is, and that a follower's
camera sees a face of d_f = face_diameter there (7.4)."""

import math

import numpy as np
import pytest
from pydrake.geometry import SceneGraph
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from uavlab.blocks.camera_rig import add_drone_camera
from uavlab.systems.plants.drone_geometry import add_drone_geometry
from uavlab.systems.plants.face_plate import (
    FacePlateParams,
    add_face_plate,
    face_plate_position,
)
from uavlab.systems.plants.walker import add_room_renderer
from uavlab.systems.sensors.cameras import FORWARD_CAMERA
from uavlab.systems.validation import ConfigError
from uavlab.systems.vision.face_detection import (
    FaceDetectionParams,
    detect_full_frame,
)
from uavlab.systems.vision.relative_position import (
    RelativePositionParams,
    relative_position,
)


def test_face_position_follows_the_carrier():
    x = np.zeros(12)
    x[:3] = (1.0, 2.0, 1.5)
    np.testing.assert_allclose(face_plate_position(x, (-0.25, 0, 0)),
                               [0.75, 2.0, 1.5])
    x[5] = math.pi / 2  # yawed left: the plate is behind, at -y
    np.testing.assert_allclose(face_plate_position(x, (-0.25, 0, 0)),
                               [1.0, 1.75, 1.5], atol=1e-12)


def test_bad_params_name_the_field():
    with pytest.raises(ConfigError, match="face_diameter"):
        FacePlateParams(face_diameter=0.0)
    with pytest.raises(ConfigError, match="texture"):
        FacePlateParams(texture="cat")


def test_follower_camera_detects_the_plate_at_its_depth():
    """A carrier at the origin, a follower 1.95 m behind (camera-to-face
    1.5 m): one Haar face, centred, whose (5.5) depth is 1.5 m +- 5 %."""
    b = DiagramBuilder()
    scene_graph = b.AddSystem(SceneGraph())
    add_room_renderer(scene_graph)
    leader = np.zeros(12)
    leader[2] = 1.2
    follower = leader.copy()
    follower[0] = -1.95
    src_l = b.AddSystem(ConstantVectorSource(leader))
    src_f = b.AddSystem(ConstantVectorSource(follower))
    geometry = add_drone_geometry(b, scene_graph, src_l.get_output_port(),
                                  name="leader")
    plate = add_face_plate(b, scene_graph, geometry.system,
                           src_l.get_output_port())
    rig = add_drone_camera(b, scene_graph, src_f.get_output_port(),
                           camera=FORWARD_CAMERA, prefix="f_")
    d = b.Build()
    ctx = d.CreateDefaultContext()
    cam = rig.system("camera").GetSubsystemByName("sensor")
    image = cam.color_image_output_port().Eval(cam.GetMyContextFromRoot(ctx))
    circles = detect_full_frame(np.array(image.data[:, :, :3]),
                                FaceDetectionParams())
    assert len(circles) == 1
    x_w, y_w, z_w = relative_position(*circles[0], RelativePositionParams())
    assert y_w == pytest.approx(1.5, rel=0.05)
    assert abs(x_w) < 0.03 and abs(z_w) < 0.03
    np.testing.assert_allclose(plate.GetOutputPort("face_position").Eval(
        plate.GetMyContextFromRoot(ctx)), [-0.25, 0.0, 1.2])
