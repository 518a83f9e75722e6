"""Camera intrinsics and mounting: a known point projects where the pinhole
model says, in the rendered image."""

import math

import numpy as np
import pytest
from pydrake.geometry import (
    Box,
    GeometryInstance,
    PerceptionProperties,
    Rgba,
    SceneGraph,
)
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

import uavlab.systems.sensors.cameras as dut
from uavlab.systems.plants.drone_geometry import add_drone_geometry


def test_fov_from_diagonal_matches_spec():
    for cam, diag in ((dut.FORWARD_CAMERA, 92.0), (dut.DOWNWARD_CAMERA, 64.0)):
        f = cam.focal_length
        half_diag_px = 0.5 * math.hypot(cam.width, cam.height)
        assert math.degrees(2 * math.atan(half_diag_px / f)) == pytest.approx(
            diag, abs=1e-9)
    assert (dut.FORWARD_CAMERA.width, dut.FORWARD_CAMERA.height) == (640, 360)
    assert (dut.DOWNWARD_CAMERA.width, dut.DOWNWARD_CAMERA.height) == (320, 240)
    assert dut.FORWARD_CAMERA.rate == 30.0
    assert dut.DOWNWARD_CAMERA.rate == 60.0
    # The 16:9 forward lens: about 54 deg vertical, 84 deg horizontal.
    assert math.degrees(dut.FORWARD_CAMERA.fov_y) == pytest.approx(53.8,
                                                                 abs=0.2)


def test_intrinsic_matrix_matches_drake_camera_info():
    cam = dut.FORWARD_CAMERA
    K = cam.intrinsic_matrix()
    assert K[0, 0] == pytest.approx(cam.focal_length)
    assert K[1, 1] == pytest.approx(cam.focal_length)
    # Drake puts the principal point at (w/2 - 0.5, h/2 - 0.5).
    uv = dut.project(cam, [[0.0, 0.0, 2.0]])
    np.testing.assert_allclose(uv[0], [K[0, 2], K[1, 2]])
    p = dut.back_project(cam, [[100.0, 50.0]], 3.0)
    np.testing.assert_allclose(dut.project(cam, p)[0], [100.0, 50.0])


def test_mounts_point_along_body_axes():
    fwd = dut.FORWARD_CAMERA.X_BC.rotation().matrix()
    down = dut.DOWNWARD_CAMERA.X_BC.rotation().matrix()
    np.testing.assert_allclose(fwd[:, 2], [1, 0, 0], atol=1e-12)  # optical
    np.testing.assert_allclose(fwd[:, 1], [0, 0, -1], atol=1e-12)  # image down
    np.testing.assert_allclose(down[:, 2], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(down[:, 1], [-1, 0, 0], atol=1e-12)  # up = fwd


def _render_marker(cam, state, p_W_marker, color_only=False,
                   on_demand=False):
    """Renders a small red cube at p_W_marker seen by ``cam`` on a drone at
    ``state``; returns the rendered RGB image."""
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    dut.add_renderer(scene_graph)
    source = scene_graph.RegisterSource("marker")
    instance = GeometryInstance(RigidTransform(p_W_marker),
                                Box(0.04, 0.04, 0.04), "marker")
    props = PerceptionProperties()
    props.AddProperty("phong", "diffuse", Rgba(1, 0, 0, 1))
    instance.set_perception_properties(props)
    scene_graph.RegisterAnchoredGeometry(source, instance)
    state_source = builder.AddSystem(ConstantVectorSource(state))
    drone = add_drone_geometry(builder, scene_graph,
                               state_source.get_output_port())
    if color_only:
        camera = dut.add_color_camera(builder, scene_graph, drone.frame_id,
                                      cam, on_demand=on_demand)
        builder.ExportOutput(camera.GetOutputPort("color_image"), "color")
    else:
        camera = dut.add_camera(builder, scene_graph, drone.frame_id, cam)
        builder.ExportOutput(camera.color_image_output_port(), "color")
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    # The discrete sensor holds the image sampled at t=0 after an update.
    simulator = Simulator(diagram, context)
    simulator.AdvanceTo(1e-4)
    image = diagram.GetOutputPort("color").Eval(simulator.get_context())
    return dut.image_to_array(image)


@pytest.mark.parametrize("cam,color_only", [
    (dut.FORWARD_CAMERA, False), (dut.DOWNWARD_CAMERA, False),
    (dut.FORWARD_CAMERA, True), (dut.FORWARD_CAMERA, "on_demand")],
    ids=["forward", "downward", "color_only", "on_demand"])
def test_rendered_marker_lands_on_pinhole_projection(cam, color_only):
    state = np.zeros(12)
    state[:6] = [0.3, -0.2, 1.5, 0.05, -0.08, 0.4]  # tilted, yawed drone
    from uavlab.systems.plants.drone_geometry import pose_from_state

    X_WB = pose_from_state(state)
    # A point 2.5 m ahead along the optical axis, offset in the image.
    p_C = np.array([0.35, -0.2, 2.5]) if cam.name == "forward" else np.array(
        [0.2, 0.15, 1.2])
    X_WC = X_WB @ cam.X_BC
    p_W = X_WC.multiply(p_C)
    expected_uv = dut.project(cam, p_C)[0]
    np.testing.assert_allclose(dut.world_to_camera(X_WB, cam, p_W)[0], p_C,
                               atol=1e-12)
    rgb = _render_marker(cam, state, p_W, bool(color_only),
                         color_only == "on_demand")
    assert rgb.shape == (cam.height, cam.width, 3)
    red = (rgb[:, :, 0] > 150) & (rgb[:, :, 1] < 80) & (rgb[:, :, 2] < 80)
    assert red.sum() > 4, "the marker is not in the image"
    v, u = np.nonzero(red)
    assert u.mean() == pytest.approx(expected_uv[0], abs=1.5)
    assert v.mean() == pytest.approx(expected_uv[1], abs=1.5)


def test_snapshots_written_with_keypoints(tmp_path):
    from pydrake.common.value import AbstractValue
    from pydrake.systems.sensors import ImageRgba8U

    system = dut.ImageSnapshots(tmp_path, [0.5, 1.0], prefix="f")
    context = system.CreateDefaultContext()
    image = ImageRgba8U(64, 48)
    image.mutable_data[:] = 40
    system.GetInputPort("color_image").FixValue(context, image)
    system.GetInputPort("keypoints").FixValue(
        context, AbstractValue.Make(np.array([[10.0, 10.0], [30.0, 20.0]])))
    system.GetInputPort("keypoint_tracked").FixValue(
        context, AbstractValue.Make(np.array([True, False])))
    simulator = Simulator(system, context)
    simulator.AdvanceTo(1.2)
    files = sorted(p.name for p in tmp_path.glob("*.png"))
    assert files == ["f_000.50.png", "f_001.00.png"]
    import cv2

    bgr = cv2.imread(str(tmp_path / files[0]))
    patch = bgr[5:16, 5:16].astype(int)  # around the tracked keypoint
    assert (patch[:, :, 1] - patch[:, :, 2]).max() > 100  # green ring
    patch = bgr[15:26, 25:36].astype(int)  # the untracked one: yellow
    assert ((patch[:, :, 1] > 150) & (patch[:, :, 2] > 150)).any()


def test_drone_geometry_pose_follows_state():
    from pydrake.geometry import SceneGraph as SG

    from uavlab.systems.plants.drone_geometry import (
        DroneGeometrySystem,
        pose_from_state,
    )

    scene_graph = SG()
    system = DroneGeometrySystem(scene_graph, name="d1")
    context = system.CreateDefaultContext()
    state = np.array([1.0, 2.0, 0.5, 0.1, -0.2, 1.3] + [0.0] * 6)
    system.GetInputPort("state").FixValue(context, state)
    poses = system.GetOutputPort("geometry_pose").Eval(context)
    X = poses.value(system.frame_id)
    expected = pose_from_state(state)
    np.testing.assert_allclose(X.GetAsMatrix4(), expected.GetAsMatrix4(),
                               atol=1e-12)
    # R = Rz(psi) Ry(theta) Rx(phi), (1.5)
    c, s = math.cos, math.sin
    Rz = np.array([[c(1.3), -s(1.3), 0], [s(1.3), c(1.3), 0], [0, 0, 1]])
    Ry = np.array([[c(-0.2), 0, s(-0.2)], [0, 1, 0], [-s(-0.2), 0, c(-0.2)]])
    Rx = np.array([[1, 0, 0], [0, c(0.1), -s(0.1)], [0, s(0.1), c(0.1)]])
    np.testing.assert_allclose(X.rotation().matrix(), Rz @ Ry @ Rx,
                               atol=1e-12)
    inspector = scene_graph.model_inspector()
    assert inspector.NumGeometriesForFrame(system.frame_id) >= 7


def test_render_window_clips_and_contains_principal_point():
    cam = dut.FORWARD_CAMERA  # 640x360, c = (319.5, 179.5)
    assert dut.render_window(cam, None) == (0, 0, 640, 360)
    assert dut.render_window(cam, (250.2, 110.7, 390.1, 250.0)) == (
        250, 110, 391, 250)
    # Off-centre: widened to hold the principal point (Drake's CameraInfo).
    assert dut.render_window(cam, (500, 250, 700, 400)) == (319, 179, 640,
                                                            360)
    assert dut.render_window(cam, (10, 10, 60, 60)) == (10, 10, 320, 180)
    # Degenerate or NaN: the full frame.
    assert dut.render_window(cam, (100, 100, 104, 200)) == (0, 0, 640, 360)
    assert dut.render_window(cam, (math.nan, 0, 10, 10)) == (0, 0, 640, 360)


def _windowed_frames(cam, state, p_W_marker, windows):
    """(full frame, [(window, rendered window)]) of a red cube seen by a
    WindowedColorCamera fed each requested window in turn."""
    from pydrake.systems.framework import BasicVector  # noqa: F401

    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    dut.add_renderer(scene_graph)
    source = scene_graph.RegisterSource("marker")
    instance = GeometryInstance(RigidTransform(p_W_marker),
                                Box(0.3, 0.3, 0.3), "marker")
    props = PerceptionProperties()
    props.AddProperty("phong", "diffuse", Rgba(1, 0, 0, 1))
    instance.set_perception_properties(props)
    scene_graph.RegisterAnchoredGeometry(source, instance)
    state_source = builder.AddSystem(ConstantVectorSource(state))
    drone = add_drone_geometry(builder, scene_graph,
                               state_source.get_output_port())
    camera = dut.add_windowed_color_camera(builder, scene_graph,
                                           drone.frame_id, cam)
    request = builder.AddSystem(ConstantVectorSource(np.zeros(5)))
    builder.Connect(request.get_output_port(), camera.GetInputPort("window"))
    diagram = builder.Build()
    out = []
    for w in [None] + list(windows):
        context = diagram.CreateDefaultContext()
        value = np.zeros(5) if w is None else np.r_[w, 1.0]
        request.get_mutable_source_value(
            request.GetMyMutableContextFromRoot(context)).SetFromVector(value)
        simulator = Simulator(diagram, context)
        simulator.AdvanceTo(1e-4)
        c = camera.GetMyContextFromRoot(simulator.get_context())
        image = camera.GetOutputPort("color_image").Eval(c)
        where = tuple(int(v) for v in
                      camera.GetOutputPort("image_window").Eval(c))
        out.append((where, np.asarray(image.data)[:, :, :3].astype(int)))
    return out[0][1], out[1:]


def test_windowed_camera_renders_the_full_frame_pixels_of_its_window():
    cam = dut.FORWARD_CAMERA
    state = np.zeros(12)
    state[:6] = [0.0, 0.0, 1.0, 0.03, -0.05, 0.2]
    p_W = (pose_from_state_for_test(state) @ cam.X_BC).multiply(
        [0.3, -0.1, 2.0])
    full, windows = _windowed_frames(
        cam, state, p_W, [(300, 100, 460, 260), (20, 20, 100, 100)])
    assert full.shape == (360, 640, 3)
    assert windows[0][0] == (300, 100, 460, 260)
    assert windows[1][0] == (20, 20, 320, 180)  # holds the principal point
    red = (full[:, :, 0] > 150) & (full[:, :, 1] < 80)
    assert red.sum() > 50, "the marker is not in the frame"
    for (x0, y0, x1, y1), image in windows:
        assert image.shape == (y1 - y0, x1 - x0, 3)
        assert np.max(np.abs(image - full[y0:y1, x0:x1])) <= 2
    # The marker is inside the first window, and really rendered there.
    assert ((windows[0][1][:, :, 0] > 150)
            & (windows[0][1][:, :, 1] < 80)).sum() == red.sum()


def pose_from_state_for_test(state):
    from uavlab.systems.plants.drone_geometry import pose_from_state

    return pose_from_state(state)


def test_read_period_is_every_nth_frame_of_the_stream():
    cam = dut.FORWARD_CAMERA
    assert dut.read_period(cam, 1) == cam.period
    # Frame k n of the stream: the same tick time, bit for bit (n = 2).
    period = dut.read_period(cam, 2)
    assert all(k * period == (2 * k) * cam.period for k in range(2000))
    for bad in (0, -1, 1.5, "2"):
        with pytest.raises(ValueError, match="read_every"):
            dut.read_period(cam, bad)


def test_color_camera_reading_every_other_frame_renders_those_frames():
    """With read_every=2 the image held between frames 2k and 2k+2 is frame
    2k's, pixel for pixel the one a camera rendering every frame holds
    then; frame 2k+1 is never rendered (the walker has moved by then)."""
    from uavlab.systems.plants.walker import (
        WalkerParams,
        add_walker,
        face_position,
    )

    walker = WalkerParams(pause=0.0, speed=2.0)
    state = np.zeros(12)
    face = face_position(0.0, walker)
    state[:3] = [face[0] - 1.5, face[1] + 0.3, face[2]]

    def images(read_every, times):
        builder = DiagramBuilder()
        scene_graph = builder.AddSystem(SceneGraph())
        dut.add_renderer(scene_graph)
        add_walker(builder, scene_graph, walker)
        source = builder.AddSystem(ConstantVectorSource(state))
        drone = add_drone_geometry(builder, scene_graph,
                                   source.get_output_port())
        camera = dut.add_color_camera(builder, scene_graph, drone.frame_id,
                                      dut.FORWARD_CAMERA,
                                      read_every=read_every)
        diagram = builder.Build()
        simulator = Simulator(diagram)
        out = []
        for t in times:
            simulator.AdvanceTo(t)
            out.append(np.array(camera.GetOutputPort("color_image").Eval(
                camera.GetMyContextFromRoot(simulator.get_context())).data))
        return out

    dt = dut.FORWARD_CAMERA.period
    every, other = images(1, [2 * dt + 1e-3, 3 * dt + 1e-3]), \
        images(2, [2 * dt + 1e-3, 3 * dt + 1e-3])
    assert np.array_equal(every[0], other[0])  # frame 2, both
    assert np.array_equal(other[1], other[0])  # frame 3 not rendered
    assert not np.array_equal(every[1], every[0])  # ... though it moved
