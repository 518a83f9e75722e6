"""Diagram of the haptic teleoperation of 4.5.2 (Figs. 4-9 to 4-11).

::

    pilot (or Meshcat handle) --hand_force--> Novint Falcon --position-->
    haptic node (4.26)-(4.27) --command--> AR.Drone --state--> wall distance
        ^        |force_command                |state          |distance, valid
        |        +--------> Falcon             +--> pilot       +--> haptic node
        +---- handle_state (the hand holds the handle)

The wall is a `FrontalWall`; a penalty contact
(`uavlab.systems.plants.wall_contact.WallContact`) stops a drone that reaches it,
so that the run without feedback shows the crash. With the vision source
the distance is (4.22) on the sparse map of the visual chain
(`uavlab.blocks.visual`) fed by the inertial block (`uavlab.blocks.sensors`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Multiplexer

from uavlab.blocks import Block
from uavlab.blocks.seeding import seeded
from uavlab.blocks.sensors import add_inertial_sensors
from uavlab.blocks.vehicles import ArDroneConfig, add_ardrone
from uavlab.blocks.visual import (
    ForwardCameraParams,
    VisualLocalizationParams,
    add_visual_localization,
)
from uavlab.blocks.wiring import Builder
from uavlab.systems.controllers.haptic import (
    HapticTeleoperation,
    HapticTeleopParams,
)
from uavlab.systems.operators.haptic_device import FalconParams, NovintFalcon
from uavlab.systems.operators.pilot import HumanOperator, PilotParams
from uavlab.systems.plants.ardrone import ArDrone
from uavlab.systems.plants.wall_contact import WallContact, WallContactParams
from uavlab.systems.sensors.altimeter import UltrasonicParams
from uavlab.systems.sensors.imu import ImuParams
from uavlab.systems.sensors.optic_flow import OpticFlowParams
from uavlab.systems.sensors.wall_distance import (
    FrontalWall,
    WallDistance,
    WallDistanceParams,
)
from uavlab.systems.state import POSITION
from uavlab.systems.vision.obstacle_distance import (
    ObstacleDistance,
    ObstacleDistanceParams,
)

OBSTACLE_SOURCES = ("true", "vision")


@dataclass(frozen=True)
class VisionSourceParams:
    """The chapter-4 vision path of the frontal distance: the forward
    camera, the visual chain (`uavlab.blocks.visual`) on the inertial sensors, and
    the (4.22) window on its sparse map."""

    camera: ForwardCameraParams = ForwardCameraParams()
    visual: VisualLocalizationParams = VisualLocalizationParams()
    distance: ObstacleDistanceParams = ObstacleDistanceParams()
    imu: ImuParams = ImuParams()
    optic_flow: OpticFlowParams = OpticFlowParams()
    ultrasonic: UltrasonicParams = UltrasonicParams()


@dataclass
class VisionDistance:
    """The vision path: textured room, forward camera, monocular SLAM +
    visual EKF, and the sparse-map obstacle distance (4.22)."""

    world: Any  # uavlab.systems.plants.world.World
    scene_graph: Any
    inertial: Block  # IMU, optic flow, ultrasonic
    visual: Block  # camera, SLAM, visual EKF (uavlab.blocks.visual)
    obstacle: ObstacleDistance


def add_vision_distance(builder, plant, *, wall: FrontalWall,
                        initial_state, rate: float,
                        vision: VisionSourceParams,
                        seed: int) -> VisionDistance:
    """The frontal distance from the vision, as in the thesis's experiment:
    the room's front wall is ``wall``; the camera runs at ``rate`` [Hz]
    (as the distance is sampled); the visual EKF's estimate places the
    sparse map's points."""
    from pydrake.geometry import SceneGraph

    from uavlab.systems.plants.drone_geometry import add_drone_geometry
    from uavlab.systems.plants.world import World, WorldParams

    scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
    world = World(WorldParams(
        wall_distance=wall.face_x, centre=(0.0, wall.center_y), wall_yaw=0.0,
        wall_height=wall.height, wall_width=wall.width,
        wall_thickness=wall.thickness))
    world.register(scene_graph)
    state = plant.GetOutputPort("state")
    drone = add_drone_geometry(builder, scene_graph, state)
    inertial = add_inertial_sensors(
        builder, state, run_seed=seed, imu=vision.imu,
        optic_flow=vision.optic_flow, ultrasonic=vision.ultrasonic)
    visual = add_visual_localization(
        builder, scene_graph, drone_frame_id=drone.frame_id,
        inertial=inertial, initial_state=initial_state, run_seed=seed,
        camera=replace(vision.camera, rate=rate), visual=vision.visual)
    obstacle = builder.AddNamedSystem("obstacle_distance", ObstacleDistance(
        replace(vision.distance, rate=rate)))
    builder.Connect(visual["map_points_world"],
                    obstacle.GetInputPort("sparse_map"))
    builder.Connect(visual["estimated_state"],
                    obstacle.GetInputPort("estimated_state"))
    return VisionDistance(world=world, scene_graph=scene_graph,
                          inertial=inertial, visual=visual,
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


def build_haptic_teleop(*, start, feedback: bool, wall: FrontalWall,
                        contact: WallContactParams, device: FalconParams,
                        haptic: HapticTeleopParams, pilot: PilotParams,
                        obstacle_source: str, obstacle_rate: float,
                        vision: VisionSourceParams | None = None,
                        seed: int = 0, operator=None) -> HapticTeleopHandles:
    """Wires the teleoperation loop.

    ``start`` (3): the hovering start [m]; ``feedback``: the repulsive
    force (4.27) on (the PD centring stays); ``obstacle_source``: where d
    comes from (``true`` | ``vision``, with ``vision`` its parameters),
    sampled at ``obstacle_rate`` [Hz]; ``seed``: the vision's sensor noise.
    ``operator`` replaces the scripted pilot (live mode): a system with
    input ``handle_state`` (6) and output ``hand_force`` (3), and
    optionally an input ``drone_state`` (12).
    """
    if obstacle_source not in OBSTACLE_SOURCES:
        raise ValueError(f"obstacle.source must be one of "
                         f"{'|'.join(OBSTACLE_SOURCES)}, "
                         f"got {obstacle_source!r}")
    builder = Builder()
    vehicle = ArDroneConfig()
    drone_params = vehicle.ardrone
    x0 = np.zeros(12)
    x0[POSITION] = start
    plant = add_ardrone(builder, vehicle, initial_state=x0).system("plant")
    device = builder.AddNamedSystem("falcon", NovintFalcon(device))
    haptic_params = replace(
        haptic, repulsion=bool(feedback and haptic.repulsion),
        max_tilt=drone_params.euler_angle_max,
        max_climb_rate=drone_params.control_vz_max)
    controller = builder.AddNamedSystem(
        "haptic_node", HapticTeleoperation(haptic_params))
    true_distance = builder.AddNamedSystem(
        "wall_distance", WallDistance(wall, WallDistanceParams(
            rate=obstacle_rate)))
    vision_path = None
    if obstacle_source == "vision":
        vision_path = add_vision_distance(
            builder, plant, wall=wall, initial_state=x0, rate=obstacle_rate,
            vision=vision or VisionSourceParams(), seed=seed)
        obstacle = vision_path.obstacle
    else:
        obstacle = true_distance
    contact = builder.AddNamedSystem("wall_contact",
                                     WallContact(wall, contact))
    if operator is None:
        operator = HumanOperator(seeded(pilot, seed))  # --seed moves it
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
        obstacle_signals=obstacle_signals, vision=vision_path)
