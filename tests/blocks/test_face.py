"""The face-tracking block: its signals on rendered frames, two drones'
chains in one diagram, seeding, and the one-line errors."""

import pytest
from pydrake.common.value import AbstractValue
from pydrake.geometry import SceneGraph
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantValueSource,
    ConstantVectorSource,
)
from pydrake.systems.sensors import ImageRgba8U

from uavlab.blocks.camera_rig import add_drone_camera, drone_state_facing
from uavlab.blocks.face import (
    add_altitude_rate_estimators,
    add_face_tracking,
    face_tracker_params,
    frames_read_every,
    set_point_circle,
)
from uavlab.systems.estimators.lowpass import ChebyshevParams
from uavlab.systems.estimators.luenberger import LuenbergerParams
from uavlab.systems.plants.walker import (
    WalkerParams,
    add_room_renderer,
    add_walker,
    face_position,
)
from uavlab.systems.sensors.cameras import FORWARD_CAMERA
from uavlab.systems.validation import ConfigError
from uavlab.systems.vision.face_detection import FaceDetectionParams

SIGNALS = {"detections", "detection_count", "searched_roi", "face_circle",
           "predicted_circle", "tracker_state", "tracker_status",
           "tracker_measurement", "face_valid", "relative_position"}


def _scene(drones, *, detection=FaceDetectionParams(), run_seed=0):
    """The walker's room with hovering drones: ``drones`` maps a prefix to
    (depth [m], height above the face [m]) in front of the face; one camera
    and one face chain per drone, instance = its index."""
    b = DiagramBuilder()
    scene_graph = b.AddSystem(SceneGraph())
    add_room_renderer(scene_graph)
    add_walker(b, scene_graph, WalkerParams())
    face = face_position(0.0, WalkerParams())
    blocks = {}
    for instance, (prefix, (depth, height)) in enumerate(drones.items()):
        state = drone_state_facing(face, depth)
        state[2] += height
        source = b.AddNamedSystem(f"{prefix}state", ConstantVectorSource(
            state))
        cam = add_drone_camera(b, scene_graph, source.get_output_port(),
                               prefix=prefix)
        blocks[prefix] = add_face_tracking(
            b, cam["color_image"], camera=FORWARD_CAMERA,
            detection=detection, run_seed=run_seed, prefix=prefix,
            instance=instance)
    return b, blocks


def _run(builder, seconds):
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(seconds)
    return diagram, simulator.get_context()


def test_signals_and_relative_position_on_the_rendered_face():
    b, blocks = _scene({"": (2.0, 0.0)})
    face = blocks[""]
    assert set(face.outputs) >= SIGNALS
    assert set(face.systems) >= {"detector", "tracker", "relative_position"}
    diagram, context = _run(b, 0.5)

    def value(signal):
        return face[signal].Eval(face[signal].get_system()
                                 .GetMyContextFromRoot(context))

    assert value("face_valid")[0] == 1.0
    assert value("tracker_status")[0] == 1.0
    assert value("detection_count")[0] >= 1
    # Level, centred, 2 m: (5.5)-(5.6) give (0, 2, 0) within a few cm.
    assert value("relative_position") == pytest.approx([0.0, 2.0, 0.0],
                                                       abs=0.12)
    # The tracked circle is the set-point circle chi_init.
    assert value("face_circle") == pytest.approx(
        set_point_circle(2.0, FORWARD_CAMERA), abs=3.0)
    assert value("predicted_circle")[3] == 1.0


def test_two_drones_with_prefixes_in_one_scene():
    # b/ behind and above a/: neither is in the other's view of the face.
    drones = {"a/": (2.0, 0.0), "b/": (2.4, 0.3)}
    b, blocks = _scene(drones)
    names = {s.get_name() for s in b.GetSystems()}
    for prefix in ("a/", "b/"):
        assert {f"{prefix}face_detection", f"{prefix}face_tracker",
                f"{prefix}relative_position", f"{prefix}drone_geometry",
                f"{prefix}forward_camera"} <= names
    # Two noise streams: one per instance.
    seeds = {p: blocks[p].params["detection"].seed for p in blocks}
    assert seeds == {"a/": 12, "b/": 112}
    diagram, context = _run(b, 0.5)
    for prefix, (depth, height) in drones.items():
        port = blocks[prefix]["relative_position"]
        rel = port.Eval(port.get_system().GetMyContextFromRoot(context))
        # Each chain sees its own camera's frames: the face depth ahead,
        # height below.
        assert rel == pytest.approx([0.0, depth, -height], abs=0.12), prefix


def _image_port(builder):
    """A blank frame source: enough for wiring and seeding checks."""
    source = builder.AddSystem(ConstantValueSource(AbstractValue.Make(
        ImageRgba8U(FORWARD_CAMERA.width, FORWARD_CAMERA.height))))
    return source.get_output_port()


@pytest.mark.parametrize("run_seed, instance, expected",
                         [(0, 0, 7), (1, 0, 1007), (2, 0, 2007),
                          (2, 1, 2107)])
def test_detection_seed_follows_the_run_seed(run_seed, instance, expected):
    b = DiagramBuilder()
    face = add_face_tracking(b, _image_port(b), camera=FORWARD_CAMERA,
                             detection=FaceDetectionParams(seed=7),
                             run_seed=run_seed, instance=instance)
    # 1000 run_seed + 100 instance + stream id (uavlab.blocks.seeding); the
    # detector runs on the seeded parameters.
    assert face.params["detection"].seed == expected
    assert face.system("detector")._params.seed == expected


def test_tracker_at_another_period_names_the_field():
    b = DiagramBuilder()
    tracker = face_tracker_params(FaceDetectionParams(rate=10.0),
                                  FORWARD_CAMERA, distance=2.0)
    with pytest.raises(ConfigError, match="tracker.period"):
        add_face_tracking(b, _image_port(b), camera=FORWARD_CAMERA,
                          detection=FaceDetectionParams(rate=15.0),
                          tracker=tracker, run_seed=0)


def test_frames_read_every_divides_the_camera_rate():
    assert frames_read_every(FORWARD_CAMERA, FaceDetectionParams()) == 2
    assert frames_read_every(FORWARD_CAMERA,
                             FaceDetectionParams(rate=6.0)) == 5
    assert frames_read_every(FORWARD_CAMERA,
                             FaceDetectionParams(rate=30.0)) == 1
    for rate in (7.0, 45.0):
        with pytest.raises(ConfigError, match="detection.rate"):
            frames_read_every(FORWARD_CAMERA, FaceDetectionParams(rate=rate))


def test_altitude_rate_block_selects_by_name():
    b = DiagramBuilder()
    altitude = b.AddSystem(ConstantVectorSource([1.5]))
    luenberger = LuenbergerParams.from_bandwidth(1 / 75, 8.0)
    chebyshev = ChebyshevParams(cutoff=8.0, ripple=0.5, rate=75.0)
    block = add_altitude_rate_estimators(
        b, altitude.get_output_port(), luenberger=luenberger,
        chebyshev=chebyshev, initial_altitude=1.5, select="chebyshev")
    assert block["altitude_rate"] is block["altitude_rate_chebyshev"]
    with pytest.raises(ConfigError, match="altitude_rate"):
        add_altitude_rate_estimators(
            DiagramBuilder(), altitude.get_output_port(),
            luenberger=luenberger, chebyshev=chebyshev,
            initial_altitude=1.5, select="euler")
