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

import uavlab.systems.plants.world as dut
from uavlab.systems.plants.drone_geometry import add_drone_geometry
from uavlab.systems.sensors.cameras import (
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


# --------------------------------------------------------------------------
# Cluttered layout (3-D avoidance among many obstacles) and exact clearance
# --------------------------------------------------------------------------


def _path3(size=3.0, altitude=1.0):
    path = dut.lemniscate_room_path(size)
    return np.column_stack([path, np.full(len(path), altitude)])


def test_wall_layout_is_the_room_alone():
    w = dut.World(dut.WorldParams())
    assert w.clutter == ()
    assert [s.name for s in w.surfaces] == [
        "front_wall", "back_wall", "left_wall", "right_wall",
        "obstacle0", "obstacle1", "obstacle2", "obstacle3"]
    # Room obstacles stand on the floor, as before.
    for s, ob in zip(w.surfaces[4:], dut.default_obstacles()):
        assert s.X_WG.translation()[2] == pytest.approx(ob.size[2] / 2)


def test_lemniscate_room_path_matches_the_reference():
    """The collision-free lemniscate (uavlab.systems.references) seen in the room
    frame: x along the wall direction, y left."""
    from uavlab.systems.references import Lemniscate

    for rotation in (0.0, 0.7):
        ref = Lemniscate(center=(1.0, -2.0), rotation=rotation)
        yaw = math.pi / 2 + rotation
        fwd = np.array([math.cos(yaw), math.sin(yaw)])
        left = np.array([-math.sin(yaw), math.cos(yaw)])
        path = dut.lemniscate_room_path(3.0, 400)
        for t in (1.3, 4.0, 7.7, 12.0, 17.1):
            p = np.asarray(ref.evaluate(t)[0][:2]) - [1.0, -2.0]
            room = np.array([p @ fwd, p @ left])
            assert np.min(np.linalg.norm(path - room, axis=1)) < 0.03


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 7])
def test_cluttered_obstacles_cross_the_path_and_spare_the_start(seed):
    obs = dut.cluttered_obstacles(seed)
    assert obs == dut.cluttered_obstacles(seed)  # seeded
    assert len(obs) == 10
    path = _path3()
    kinds = set()
    crossing = 0
    for ob in obs:
        c, R, h = dut._obstacle_box(ob)
        d = float(np.min(dut.box_signed_distance(path, c, R, h)))
        if d < 0:
            crossing += 1
        else:
            assert d >= 0.4 - 1e-9  # the others leave room
        # Nothing at the start (the centre), at any height.
        r = math.hypot(ob.size[0], ob.size[1]) / 2
        assert math.hypot(ob.x, ob.y) - r >= 0.8 - 1e-9
        kinds.add(ob.kind)
    assert crossing == 3
    assert len(kinds) >= 2
    # Different heights: something off the floor or lower than the path.
    assert any(ob.base > 0 for ob in obs) or any(
        ob.base + ob.size[2] < 1.0 for ob in obs)
    assert dut.cluttered_obstacles(seed + 100) != obs
    # A crate under the path and a box over it, on it in plan.
    plan = dut.lemniscate_room_path(3.0)
    on_path = [ob for ob in obs[crossing:] if np.min(np.hypot(
        plan[:, 0] - ob.x, plan[:, 1] - ob.y)) < 0.02]
    assert any(ob.base == 0 and ob.size[2] <= 0.6 for ob in on_path)
    assert any(ob.base >= 1.4 for ob in on_path)


def test_cluttered_world_is_textured_and_measures_clearance():
    w = dut.World(dut.WorldParams(layout="cluttered", clutter_seed=2))
    assert len(w.clutter) == 10
    names = [s.name for s in w.surfaces]
    clutter = [s for s in w.surfaces if s.name.startswith("clutter")]
    assert len(clutter) == 10 and len(names) == 18
    for s in clutter:
        img = cv2.imread(s.texture)
        assert img is not None and img.std() > 10
    # Boxes float at their base.
    for s, ob in zip(clutter, w.clutter):
        assert s.X_WG.translation()[2] == pytest.approx(
            ob.base + ob.size[2] / 2)
    path = _path3()  # room frame = world frame here (centre 0, yaw 0)
    assert np.min(w.clearance(path)) < 0  # the path runs through some
    assert w.clearance([0.0, 0.0, 1.0])[0] >= 0.8 - 1e-9
    d, name = w.nearest_obstacle([0.0, 0.0, 1.0])
    assert d == pytest.approx(w.clearance([0.0, 0.0, 1.0])[0])
    assert name.startswith("clutter") or name.startswith("obstacle")
    # With the walls: the front wall's face is 2.5 m ahead.
    assert w.clearance([2.3, 0.0, 1.0], include_walls=True)[0] <= 0.2 + 1e-9


def test_box_signed_distance_closed_forms():
    R = dut.RotationMatrix.MakeZRotation(0.5).matrix()
    c = np.array([1.0, 2.0, 1.5])
    half = np.array([0.5, 0.2, 0.3])
    u = R @ np.array([1.0, 0.0, 0.0])  # box x axis in the world
    pts = np.array([c + 1.5 * u,  # 1.0 beyond the +x face
                    c + R @ np.array([0.8, 0.6, 0.7]),  # off a corner
                    c + R @ np.array([0.1, 0.05, 0.0]),  # inside
                    c + np.array([0.0, 0.0, -0.9])])  # below the bottom
    d = dut.box_signed_distance(pts, c, R, half)
    np.testing.assert_allclose(d, [1.0, math.sqrt(0.3**2 + 0.4**2 + 0.4**2),
                                   -0.15, 0.6], atol=1e-12)


def test_ray_distance_and_frontal_heights():
    ob = dut.Obstacle(1.5, 0.0, (0.4, 0.4, 0.4), 0.0, base=1.2,
                      kind="hanging")
    p = dut.WorldParams(obstacles=(ob,), wall_distance=3.0)
    w = dut.World(p)
    # Straight ahead at the box's height: its near face at x = 1.3.
    assert w.ray_distance([0, 0, 1.4], [1, 0, 0]) == pytest.approx(1.3)
    # Under it: the front wall at 3 m.
    assert w.ray_distance([0, 0, 1.0], [1, 0, 0]) == pytest.approx(3.0)
    # Climbing towards its bottom face (z = 1.2) from 1.0 m at 45 deg.
    d = w.ray_distance([1.3, 0, 1.0], [1, 0, 1])
    assert d == pytest.approx(0.2 * math.sqrt(2))
    # The room's own obstacles keep the old 2-D frontal distance (any
    # height); this one floats, but it is not clutter, so it counts too.
    assert w.frontal_distance([0, 0, 1.0], 0.0) == pytest.approx(1.3)


def test_world_clearance_system():
    w = dut.World(dut.WorldParams(layout="cluttered", clutter_seed=1))
    builder = DiagramBuilder()
    x = np.zeros(12)
    x[:3] = [0.0, 0.0, 1.0]
    x[6] = 0.5  # flying towards the front wall (+x)
    src = builder.AddSystem(ConstantVectorSource(x))
    sys_ = builder.AddSystem(dut.WorldClearance(w, rate=10.0))
    builder.Connect(src.get_output_port(), sys_.GetInputPort("state"))
    diagram = builder.Build()
    sim = Simulator(diagram)
    sim.AdvanceTo(0.15)
    ctx = sys_.GetMyContextFromRoot(sim.get_context())
    got = [sys_.GetOutputPort(n).Eval(ctx)[0] for n in
           ("clearance", "obstacle_clearance", "travel_distance")]
    assert got[1] == pytest.approx(w.clearance(x[:3])[0])
    assert got[0] == pytest.approx(w.clearance(x[:3], include_walls=True)[0])
    assert got[2] == pytest.approx(w.ray_distance(x[:3], x[6:9]))
    assert got[0] <= got[1]


def test_cluttered_params_validation():
    from uavlab.config import ConfigError

    with pytest.raises(ConfigError, match="layout"):
        dut.WorldParams(layout="forest")
    with pytest.raises(ConfigError, match="clutter_crossing"):
        dut.WorldParams(layout="cluttered", clutter_crossing=5)
