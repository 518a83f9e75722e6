"""The textured room: deterministic feature-rich textures, geometry in the
right place, exact frontal distances."""

import math

import cv2
import numpy as np
import pytest
from pydrake.geometry import SceneGraph
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

import systems.plants.world as dut
from systems.plants.drone_geometry import add_drone_geometry
from systems.sensors.cameras import (
    FORWARD_CAMERA,
    add_color_camera,
    image_to_array,
)


def test_texture_is_deterministic_and_feature_rich():
    a = dut.make_texture(3, 400, 300)
    b = dut.make_texture(3, 400, 300)
    c = dut.make_texture(4, 400, 300)
    assert a.shape == (300, 400, 3) and a.dtype == np.uint8
    np.testing.assert_array_equal(a, b)
    assert np.mean(a != c) > 0.5
    corners = cv2.FastFeatureDetector_create(20).detect(
        cv2.cvtColor(a, cv2.COLOR_RGB2GRAY))
    assert len(corners) > 200


def test_texture_file_is_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("UAVLAB_CACHE", str(tmp_path))
    path = dut.texture_file("t", 1, 64, 32)
    assert path.startswith(str(tmp_path))
    img = cv2.imread(path)
    assert img.shape == (32, 64, 3)
    assert dut.texture_file("t", 1, 64, 32) == path


def test_wall_distance_and_frontal_distance():
    world = dut.World(dut.WorldParams(wall_distance=2.0, centre=(1.0, -0.5),
                                      wall_yaw=math.pi / 2, obstacles=()))
    np.testing.assert_allclose(world.wall_normal, [0, 1], atol=1e-12)
    p = np.array([1.3, 0.2, 1.0])
    assert world.wall_face_distance(p) == pytest.approx(1.3)
    assert world.frontal_distance(p, math.pi / 2) == pytest.approx(1.3)
    # Looking 30 deg off the normal the ray is longer by 1/cos.
    assert world.frontal_distance(p, math.pi / 2 + math.radians(30)) == (
        pytest.approx(1.3 / math.cos(math.radians(30))))
    # Looking back it hits the back wall.
    assert world.frontal_distance(p, -math.pi / 2) == pytest.approx(
        0.7 + world.params.back_distance)
    names = [name for name, _, _ in world.boxes()]
    assert {"front_wall", "back_wall", "left_wall", "right_wall",
            "floor"} <= set(names)


def test_obstacle_blocks_the_ray():
    world = dut.World(dut.WorldParams(
        wall_distance=3.0, obstacles=(dut.Obstacle(1.5, 0.0, (0.4, 0.4, 2)),)))
    assert world.frontal_distance([0, 0, 1], 0.0) == pytest.approx(1.3)
    assert world.frontal_distance([0, 1.0, 1], 0.0) == pytest.approx(3.0)


def test_rendered_wall_has_corners_and_moves_with_offset():
    """The forward camera 1.5 m from the wall sees a textured wall with
    hundreds of corners; the wall offset changes what is seen."""
    frames = []
    for wall_distance in (2.0, 3.0):
        builder = DiagramBuilder()
        scene_graph = builder.AddSystem(SceneGraph())
        dut.World(dut.WorldParams(wall_distance=wall_distance)).register(
            scene_graph)
        state = np.zeros(12)
        state[:3] = [0.5, 0.0, 1.0]
        source = builder.AddSystem(ConstantVectorSource(state))
        drone = add_drone_geometry(builder, scene_graph,
                                   source.get_output_port())
        camera = add_color_camera(builder, scene_graph, drone.frame_id,
                                  FORWARD_CAMERA)
        diagram = builder.Build()
        simulator = Simulator(diagram)
        simulator.AdvanceTo(1e-3)
        image = camera.GetOutputPort("color_image").Eval(
            camera.GetMyContextFromRoot(simulator.get_context()))
        frames.append(image_to_array(image))
    gray = cv2.cvtColor(frames[0], cv2.COLOR_RGB2GRAY)
    assert len(cv2.FastFeatureDetector_create(20).detect(gray)) > 200
    assert np.mean(np.abs(frames[0].astype(int) - frames[1])) > 10


def test_world_distance_system_holds_exact_distances():
    world = dut.World(dut.WorldParams(wall_distance=2.0, obstacles=()))
    system = dut.WorldDistance(world)
    context = system.CreateDefaultContext()
    state = np.zeros(12)
    state[:3] = [0.5, 0.3, 1.0]
    state[5] = 0.2
    system.GetInputPort("state").FixValue(context, state)
    context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context))
    assert system.GetOutputPort("distance").Eval(context)[0] == pytest.approx(
        1.5 / math.cos(0.2))
    assert system.GetOutputPort("wall_distance").Eval(context)[0] == (
        pytest.approx(1.5))
    assert system.GetOutputPort("valid").Eval(context)[0] == 1.0
    held = dut.WorldDistance(world, initial_state=state).CreateDefaultContext()
    assert held.get_discrete_state_vector().GetAtIndex(1) == pytest.approx(1.5)
