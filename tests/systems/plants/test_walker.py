import numpy as np
import pytest

import uavlab.systems.plants.walker as dut
from uavlab.config import ConfigError


def test_path_walks_the_rectangle_at_constant_speed():
    p = dut.WalkerParams(speed=0.5, rectangle=(2.0, 1.5), start=(2.5, -1.0),
                         laps=1, pause=3.0)
    w, d = p.rectangle
    assert dut.face_position(0.0, p)[:2] == pytest.approx(p.start)
    corners = [(2.5, 1.0), (4.0, 1.0), (4.0, -1.0), (2.5, -1.0)]
    arcs = [w, w + d, 2 * w + d, 2 * w + 2 * d]
    for (x, y), arc in zip(corners, arcs):
        t = p.pause + arc / p.speed - 1e-9
        assert dut.face_position(t, p)[:2] == pytest.approx((x, y), abs=1e-6)
    ts = np.arange(p.pause + 0.05, p.pause + p.walk_duration - 0.05, 0.05)
    xy = np.array([dut.face_position(t, p)[:2] for t in ts])
    speed = np.linalg.norm(np.diff(xy, axis=0), axis=1) / 0.05
    assert np.median(speed) == pytest.approx(0.5, rel=1e-6)
    assert np.max(speed) <= 0.5 + 1e-9


def test_head_goes_down_and_up_after_the_laps():
    p = dut.WalkerParams(laps=1, dips=2, dip_depth=0.5, dip_period=6.0)
    t0 = 2 * p.pause + p.walk_duration
    z = [dut.face_position(t0 + s, p)[2] for s in np.arange(0, 12.01, 0.1)]
    assert min(z) == pytest.approx(p.face_height - 0.5, abs=1e-3)
    assert z[0] == pytest.approx(p.face_height)
    assert z[60] == pytest.approx(p.face_height, abs=1e-6)  # between dips
    assert dut.face_position(p.duration + 5, p)[2] == p.face_height


def test_system_outputs_follow_time():
    from pydrake.geometry import SceneGraph

    p = dut.WalkerParams()
    walker = dut.Walker(SceneGraph(), p)
    context = walker.CreateDefaultContext()
    context.SetTime(9.0)
    face = walker.GetOutputPort("face_position").Eval(context)
    assert face == pytest.approx(dut.face_position(9.0, p))
    poses = walker.GetOutputPort("geometry_pose").Eval(context)
    (frame_id,) = poses.ids()
    assert poses.value(frame_id).translation() == pytest.approx(face)
    assert walker.other_faces().shape == (4, 3)


def test_face_texture_is_a_face_of_the_documented_fraction():
    import cv2

    path = dut.face_texture("target")
    gray = cv2.cvtColor(cv2.imread(path), cv2.COLOR_BGR2GRAY)
    cascade = cv2.CascadeClassifier(
        cv2.data.haarcascades + "haarcascade_frontalface_alt2.xml")
    boxes = cascade.detectMultiScale(gray, 1.1, 3)
    assert len(boxes) == 1
    assert boxes[0][2] / gray.shape[1] == pytest.approx(
        dut.FACE_BOX_FRACTION, abs=0.05)
    with pytest.raises(ValueError, match="kind"):
        dut.face_texture("nobody")


def test_bad_params_name_the_field():
    with pytest.raises(ConfigError, match="speed"):
        dut.WalkerParams(speed=0.0)
    with pytest.raises(ConfigError, match="rectangle"):
        dut.WalkerParams(rectangle=(1.0, -1.0))
    with pytest.raises(ConfigError, match="dip_depth"):
        dut.WalkerParams(dip_depth=5.0)
