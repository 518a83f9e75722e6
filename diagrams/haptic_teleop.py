"""Diagram of the haptic teleoperation of 4.5.2 (Figs. 4-9 to 4-11).

::

    pilot (or Meshcat handle) --hand_force--> Novint Falcon --position-->
    haptic node (4.26)-(4.27) --command--> AR.Drone --state--> wall distance
        ^        |force_command                |state          |distance, valid
        |        +--------> Falcon             +--> pilot       +--> haptic node
        +---- handle_state (the hand holds the handle)

The wall is a `FrontalWall`; a penalty contact (`WallContact`) stops a drone
that reaches it, so that the run without feedback shows the crash.
"""

from __future__ import annotations

import types
from dataclasses import dataclass, replace
from typing import Any

from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Multiplexer

from systems.controllers.haptic import HapticTeleoperation
from systems.operators.haptic_device import NovintFalcon
from systems.operators.pilot import HumanOperator
from systems.plants.ardrone import ArDrone, ArDroneParams
from systems.sensors.wall_distance import (
    FrontalWall,
    WallDistance,
    WallDistanceParams,
)
from uavlab.config import require_nonnegative


@dataclass(frozen=True)
class WallContactParams:
    """Penalty contact between the drone's hull and the wall's face."""

    hull_radius: float = 0.265  # indoor hull, 53 cm long (ch. 2.2.1) [m]
    stiffness: float = 200.0  # [N/m]
    damping: float = 4.0  # on the approach velocity only [N s/m]

    def __post_init__(self):
        require_nonnegative(self, ("hull_radius", "stiffness", "damping"),
                            finite=True)


def wall_contact_force(x: float, vx: float, wall: FrontalWall,
                       params: WallContactParams) -> float:
    """World-x force of the wall on the drone [N] (<= 0, pushes it back)."""
    penetration = params.hull_radius - (wall.face_x - x)
    if penetration <= 0.0:
        return 0.0
    f = -params.stiffness * penetration - params.damping * max(vx, 0.0)
    return min(f, 0.0)


class WallContact(LeafSystem):
    """The wall pushing back on a drone whose hull reaches its face.

    Input ``state`` (12), output ``force`` (3, world N) for the plant's
    ``external_force``.
    """

    def __init__(self, wall: FrontalWall, params: WallContactParams):
        super().__init__()
        self._wall, self._params = wall, params
        self._state = self.DeclareVectorInputPort("state", 12)
        self.DeclareVectorOutputPort("force", 3, self._calc)

    def _calc(self, context, output: BasicVector):
        s = self._state.Eval(context)
        output.SetFromVector(
            [wall_contact_force(s[0], s[6], self._wall, self._params),
             0.0, 0.0])


@dataclass
class VisionDistance:
    """The chapter-4 vision path: textured room, forward camera, monocular
    SLAM + visual EKF, and the sparse-map obstacle distance (4.22)."""

    world: Any  # systems.plants.world.World
    scene_graph: Any
    slam: Any  # a namespace with slam, estimator, estimated_state,
    #            sparse_map_port (see diagrams.collision_free.add_slam)
    obstacle: Any  # systems.vision.obstacle_distance.ObstacleDistance


def add_vision_distance(builder, plant, config) -> VisionDistance:
    """Wires the frontal distance from the vision, as in the thesis's
    experiment: the room's front wall is `config.wall`; the pipeline is the
    collision-free scenario's (`diagrams.collision_free.add_slam`) with
    ``config.obstacle.slam`` and the (4.22) window ``config.obstacle
    .distance``, fed by the visual EKF's estimate."""
    import numpy as np
    from pydrake.geometry import SceneGraph

    from diagrams.collision_free import add_slam
    from systems.plants.drone_geometry import add_drone_geometry
    from systems.plants.world import World, WorldParams
    from systems.sensors.cameras import FORWARD_CAMERA, add_color_camera
    from systems.vision.obstacle_distance import ObstacleDistance

    wall = config.wall
    scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
    world = World(WorldParams(
        wall_distance=wall.face_x, centre=(0.0, wall.center_y), wall_yaw=0.0,
        wall_height=wall.height, wall_width=wall.width,
        wall_thickness=wall.thickness))
    world.register(scene_graph)
    state = plant.GetOutputPort("state")
    drone = add_drone_geometry(builder, scene_graph, state)
    camera_params = replace(FORWARD_CAMERA, rate=config.obstacle.rate)
    camera = add_color_camera(builder, scene_graph, drone.frame_id,
                              camera_params)
    x0 = np.zeros(12)
    x0[0:3] = config.start
    slam = types.SimpleNamespace(
        builder=builder, camera=camera, plant=plant, plant_initial_state=x0,
        slam=None, estimator=None, estimated_state=None,
        sparse_map_port=None)
    add_slam(slam, types.SimpleNamespace(slam=config.obstacle.slam,
                                         seed=config.seed), camera_params)
    obstacle = builder.AddNamedSystem("obstacle_distance", ObstacleDistance(
        replace(config.obstacle.distance, rate=config.obstacle.rate)))
    builder.Connect(slam.sparse_map_port, obstacle.GetInputPort("sparse_map"))
    builder.Connect(slam.estimated_state,
                    obstacle.GetInputPort("estimated_state"))
    return VisionDistance(world=world, scene_graph=scene_graph, slam=slam,
                          obstacle=obstacle)


@dataclass
class HapticTeleopHandles:
    """The systems of the teleoperation diagram, for logging and tests."""

    builder: DiagramBuilder
    plant: ArDrone
    device: NovintFalcon
    controller: HapticTeleoperation
    obstacle: LeafSystem  # "distance", "valid"
    true_distance: WallDistance
    contact: WallContact
    pilot: LeafSystem  # HumanOperator, or the live Meshcat handle
    haptic_signals: Multiplexer  # [position 3, force 3, rep 1, hand 3]
    obstacle_signals: Multiplexer  # [true d, estimate d, valid]
    vision: Any = None  # VisionDistance when obstacle.source == "vision"


def build_haptic_teleop(config, *, operator=None) -> HapticTeleopHandles:
    """Wires the teleoperation loop from a scenario config.

    `config` has ``start`` (3), ``feedback``, ``wall`` (`FrontalWall`),
    ``contact``, ``device``, ``haptic``, ``pilot`` and ``obstacle``
    (``source`` true|vision, ``rate``, ``slam``, ``distance``) as in
    `scenarios.haptic_teleop.HapticTeleopConfig`.
    `operator` replaces the scripted pilot (live mode): a system with input
    ``handle_state`` (6) and output ``hand_force`` (3), and optionally an
    input ``drone_state`` (12).
    """
    builder = DiagramBuilder()
    drone_params = ArDroneParams()
    x0 = [0.0] * 12
    x0[0:3] = list(config.start)
    plant = builder.AddNamedSystem("ardrone", ArDrone(drone_params, x0))
    device = builder.AddNamedSystem("falcon", NovintFalcon(config.device))
    haptic_params = replace(
        config.haptic,
        repulsion=bool(config.feedback and config.haptic.repulsion),
        max_tilt=drone_params.euler_angle_max,
        max_climb_rate=drone_params.control_vz_max)
    controller = builder.AddNamedSystem(
        "haptic_node", HapticTeleoperation(haptic_params))
    sensor_params = WallDistanceParams(rate=config.obstacle.rate)
    true_distance = builder.AddNamedSystem(
        "wall_distance", WallDistance(config.wall, sensor_params))
    vision = None
    if config.obstacle.source == "vision":
        vision = add_vision_distance(builder, plant, config)
        obstacle = vision.obstacle
    else:
        obstacle = true_distance
    contact = builder.AddNamedSystem(
        "wall_contact", WallContact(config.wall, config.contact))
    if operator is None:
        operator = HumanOperator(config.pilot)
    pilot = builder.AddNamedSystem("pilot", operator)

    state = plant.GetOutputPort("state")
    builder.Connect(state, true_distance.GetInputPort("state"))
    builder.Connect(state, contact.GetInputPort("state"))
    builder.Connect(contact.GetOutputPort("force"),
                    plant.GetInputPort("external_force"))
    builder.Connect(controller.GetOutputPort("command"),
                    plant.GetInputPort("command"))
    builder.Connect(device.GetOutputPort("position"),
                    controller.GetInputPort("handle_position"))
    builder.Connect(controller.GetOutputPort("force_command"),
                    device.GetInputPort("force_command"))
    builder.Connect(obstacle.GetOutputPort("distance"),
                    controller.GetInputPort("distance"))
    builder.Connect(obstacle.GetOutputPort("valid"),
                    controller.GetInputPort("valid"))
    builder.Connect(device.GetOutputPort("handle_state"),
                    pilot.GetInputPort("handle_state"))
    builder.Connect(pilot.GetOutputPort("hand_force"),
                    device.GetInputPort("hand_force"))
    if pilot.HasInputPort("drone_state"):
        builder.Connect(state, pilot.GetInputPort("drone_state"))

    haptic_signals = builder.AddNamedSystem(
        "haptic_signals", Multiplexer([3, 3, 1, 3]))
    builder.Connect(device.GetOutputPort("position"),
                    haptic_signals.get_input_port(0))
    builder.Connect(device.GetOutputPort("force"),
                    haptic_signals.get_input_port(1))
    builder.Connect(controller.GetOutputPort("repulsive_force"),
                    haptic_signals.get_input_port(2))
    builder.Connect(pilot.GetOutputPort("hand_force"),
                    haptic_signals.get_input_port(3))
    obstacle_signals = builder.AddNamedSystem(
        "obstacle_signals", Multiplexer([1, 1, 1]))
    builder.Connect(true_distance.GetOutputPort("distance"),
                    obstacle_signals.get_input_port(0))
    builder.Connect(obstacle.GetOutputPort("distance"),
                    obstacle_signals.get_input_port(1))
    builder.Connect(obstacle.GetOutputPort("valid"),
                    obstacle_signals.get_input_port(2))
    return HapticTeleopHandles(
        builder=builder, plant=plant, device=device, controller=controller,
        obstacle=obstacle, true_distance=true_distance, contact=contact,
        pilot=pilot, haptic_signals=haptic_signals,
        obstacle_signals=obstacle_signals, vision=vision)
