"""The formation diagram (future work 7.4), built from `blocks`.

``build_formation(...)`` puts every drone into one diagram and one
SceneGraph (each camera sees the others and the room)::

    reference ─> leader PD (5.13)-(5.15) on its true state ─┐
                                                            v
    ArDrone 0 (leader) ── geometry + face plate ─────> SeparationRepulsion ─┐
      ^                                                                     │
      └─────────────────────────────────────────────────────────────────────┘
    for each follower i = 1..N (prefix ``follower<i>_``, instance i):
    ArDrone i ─> drone camera block (forward ColorCamera) ─> face-tracking
      ^          block: Haar (Fig. 5-3), Kalman (5.1)-(5.3), (5.4)-(5.6)
      │                          │ relative_position, face_valid
      │          FormationSlot: set-point shift, hover while lost
      │                          │
      │  inertial block (IMU yaw, optic flow, ultrasonic ─> Luenberger /
      │  Chebyshev altitude rate) ─> FaceFollowingController (5.13)-(5.15)
      │                          │ command
      └── SeparationRepulsion (4.23)-(4.25) <── FormationSeparations (every
          pair's offset from the followers' vision chains and IMUs)

Follower i follows drone ``targets[i-1]`` (0: the leader) from its slot
(`SlotParams`); every drone some follower follows carries a face plate
(`uavlab.systems.plants.face_plate`). The followers see nothing but their own
camera, IMU, optic flow and ultrasonic. Every noise source is seeded from
``seed`` by :mod:`uavlab.blocks.seeding`, follower i on instance i (the leader's
IMU on instance 0). The builder takes typed parameters only.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.systems.framework import DiagramBuilder

from uavlab.blocks import Block
from uavlab.blocks.camera_rig import add_drone_camera, connect_window
from uavlab.blocks.face import (
    add_altitude_rate_estimators,
    add_face_tracking,
    add_true_relative_position,
)
from uavlab.blocks.sensors import InertialSensorsConfig, add_inertial_sensors
from uavlab.blocks.vehicles import ArDroneConfig, add_ardrone
from uavlab.blocks.visual import RoomParams, add_room
from uavlab.blocks.wiring import Builder
from uavlab.systems.controllers.face_following import (
    FaceFollowingController,
    FaceFollowingParams,
)
from uavlab.systems.controllers.formation import (
    FormationSeparations,
    FormationSlot,
    SeparationRepulsion,
    SeparationRepulsionParams,
    SeparationsParams,
    SlotParams,
    link_offset,
)
from uavlab.systems.controllers.pd import PDGains, PDPositionController
from uavlab.systems.estimators.kalman import FaceTrackerParams
from uavlab.systems.estimators.lowpass import ChebyshevParams
from uavlab.systems.estimators.luenberger import LuenbergerParams
from uavlab.systems.plants.ardrone import ArDrone
from uavlab.systems.plants.drone_geometry import add_drone_geometry
from uavlab.systems.plants.face_plate import FacePlateParams, add_face_plate
from uavlab.systems.plants.walker import add_room_renderer
from uavlab.systems.references import (
    ReferenceConfig,
    ReferenceSource,
    make_reference,
)
from uavlab.systems.sensors.cameras import CameraParams
from uavlab.systems.state import POSITION
from uavlab.systems.validation import ConfigError
from uavlab.systems.vision.face_detection import FaceDetectionParams
from uavlab.systems.vision.relative_position import (
    FaceVelocityEstimator,
    FaceVelocityParams,
)


@dataclass
class Follower:
    """One follower's handles."""

    name: str  # system prefix without the underscore: "follower1"
    target: int  # the drone it follows (0: the leader)
    slot: SlotParams
    plant: ArDrone
    camera: Block  # geometry, camera; color_image
    face: Block  # uavlab.blocks.face.add_face_tracking
    truth: Block  # relative_position_true (of the target's face)
    sensors: Block  # imu, optic flow, ultrasonic
    altitude: Block  # altitude_rate
    slot_system: FormationSlot
    controller: FaceFollowingController
    repulsion: SeparationRepulsion
    face_velocity: FaceVelocityEstimator | None = None  # the feed-forward


@dataclass
class FormationHandles:
    builder: DiagramBuilder
    scene_graph: SceneGraph
    reference: ReferenceSource
    leader: ArDrone
    leader_pd: PDPositionController
    leader_sensors: Block  # imu
    leader_repulsion: SeparationRepulsion
    plates: dict  # drone index -> FacePlate
    followers: list  # [Follower]
    separations: FormationSeparations
    room: object  # uavlab.systems.plants.world.World or None
    initial_states: list  # x0 of every drone, leader first

    @property
    def plants(self) -> list:
        """Every drone's plant, the leader first."""
        return [self.leader] + [f.plant for f in self.followers]


def formation_initial_states(reference: ReferenceConfig, slots, targets,
                             camera: CameraParams,
                             plate: FacePlateParams) -> list:
    """Hovering, level, heading 0: the leader at the reference's start,
    follower i at its slot behind drone ``targets[i-1]`` (the face at the
    slot's set-point in its camera)."""
    x0 = np.zeros(12)
    x0[POSITION] = make_reference(reference).evaluate(0.0)[0]
    states = [x0]
    for slot, t in zip(slots, targets):
        x = states[t].copy()
        x[POSITION] -= link_offset(slot.set_point, np.zeros(3), camera.X_BC,
                             plate.p_BF)
        x[6:] = 0.0
        states.append(x)
    return states


def build_formation(*, reference: ReferenceConfig, slots: tuple,
                    targets: tuple, plate: FacePlateParams,
                    room: RoomParams | None, lighting: float,
                    camera: CameraParams, detection: FaceDetectionParams,
                    tracker: FaceTrackerParams, face_diameter: float,
                    vehicle: ArDroneConfig, leader_gains: PDGains,
                    sensors: InertialSensorsConfig,
                    luenberger: LuenbergerParams, chebyshev: ChebyshevParams,
                    control: FaceFollowingParams, altitude_rate: str,
                    separations: SeparationsParams,
                    repulsion: SeparationRepulsionParams,
                    seed: int, windowed_camera: bool = True,
                    feedforward: FaceVelocityParams | None = None
                    ) -> FormationHandles:
    """The formation: a leader on ``reference`` and ``len(slots)``
    followers, follower i in ``slots[i-1]`` behind drone ``targets[i-1]``.
    ``control.distance`` is replaced per follower by its slot's distance;
    ``separations.targets`` and ``p_BF`` by ``targets`` and ``plate``'s.
    ``windowed_camera``: each follower's camera renders only the window its
    detector reads next (the ROI around the tracker's prediction, the full
    frame while no face is tracked: `WindowedColorCamera`), else the whole
    frame every tick. ``feedforward``: each follower's PD gets the face's
    velocity over the ground, estimated from its own tracker's circle rate,
    optic flow, altitude rate and yaw rate (`FaceVelocityEstimator`), as
    its reference velocity; None or gain 0: none (the PD alone).
    ``vehicle``, ``sensors``: every drone's AR.Drone and inertial-sensor
    sections (the leader reads only its IMU)."""
    if len(slots) != len(targets) or not slots:
        raise ConfigError("formation.followers",
                          "needs one slot and one target per follower (>= 1)")
    separations = replace(separations, targets=tuple(targets),
                          p_BF=plate.p_BF)
    b = Builder()
    scene_graph = b.AddSystem(SceneGraph())
    add_room_renderer(scene_graph, lighting=lighting)
    states = formation_initial_states(reference, slots, targets, camera,
                                      plate)
    world = None
    if room is not None:
        centre = np.mean([x[:2] for x in states], axis=0)
        world = add_room(scene_graph, room, centre=tuple(centre))
    carriers = set(targets)

    # --- the leader: the reference, its PD on its true state, its IMU ----
    ref = b.AddNamedSystem("reference", ReferenceSource(make_reference(
        reference)))
    leader = add_ardrone(b, vehicle, initial_state=states[0],
                         name="leader").system("plant")
    leader_state = leader.GetOutputPort("state")
    geometry = add_drone_geometry(b, scene_graph, leader_state,
                                  name="leader_drone")
    plates = {}
    if 0 in carriers:
        plates[0] = add_face_plate(b, scene_graph, geometry.system,
                                   leader_state, params=plate,
                                   name="leader_face_plate")
    pd = b.AddNamedSystem("leader_pd", PDPositionController(leader_gains))
    b.Connect(ref.GetOutputPort("reference"), pd.GetInputPort("reference"))
    b.Connect(leader_state, pd.GetInputPort("state"))
    leader_sensors = add_inertial_sensors(
        b, leader_state, run_seed=seed, imu=sensors.imu, optic_flow=None,
        ultrasonic=None, profile=sensors.sensors.profile, prefix="leader_",
        instance=0)

    seps = b.AddNamedSystem("separations", FormationSeparations(
        camera, separations))
    n = len(slots)
    leader_rep = b.AddNamedSystem("leader_repulsion", SeparationRepulsion(
        n, repulsion))
    _connect_repulsion(b, leader_rep, pd.GetOutputPort("command"),
                       leader_sensors["imu_rpy"], seps, 0,
                       leader.GetInputPort("command"))

    # --- the followers: the ch. 5 chain each, on its own sensors ---------
    followers = []
    for i, (slot, target) in enumerate(zip(slots, targets), start=1):
        name = f"follower{i}"
        followers.append(_add_follower(
            b, scene_graph, name, i, slot, target, states[i],
            plate=plate if i in carriers else None, plates=plates,
            camera=camera, detection=detection, tracker=tracker,
            face_diameter=face_diameter, vehicle=vehicle, sensors=sensors,
            luenberger=luenberger, chebyshev=chebyshev, control=control,
            altitude_rate=altitude_rate, seps=seps, repulsion=repulsion,
            n=n, seed=seed, windowed_camera=windowed_camera,
            feedforward=feedforward))
    return FormationHandles(
        builder=b, scene_graph=scene_graph, reference=ref, leader=leader,
        leader_pd=pd, leader_sensors=leader_sensors,
        leader_repulsion=leader_rep, plates=plates, followers=followers,
        separations=seps, room=world, initial_states=states)


def _connect_repulsion(b, repulsion, command_port, rpy_port, seps, k,
                       plant_command):
    b.Connect(command_port, repulsion.GetInputPort("command"))
    b.Connect(rpy_port, repulsion.GetInputPort("imu_rpy"))
    b.Connect(seps.GetOutputPort(f"neighbours_{k}"),
              repulsion.GetInputPort("neighbours"))
    b.Connect(seps.GetOutputPort(f"neighbours_valid_{k}"),
              repulsion.GetInputPort("neighbours_valid"))
    b.Connect(repulsion.GetOutputPort("command"), plant_command)


def _add_follower(b, scene_graph, name, i, slot, target, x0, *, plate,
                  plates, camera, detection, tracker, face_diameter, vehicle,
                  sensors, luenberger, chebyshev, control,
                  altitude_rate, seps, repulsion, n, seed,
                  windowed_camera, feedforward) -> Follower:
    prefix = f"{name}_"
    drone = add_ardrone(b, vehicle, initial_state=x0, run_seed=seed,
                        sensors=sensors, name=name, prefix=prefix,
                        instance=i)
    plant, state = drone.system("plant"), drone["state"]
    cam = add_drone_camera(b, scene_graph, state, camera=camera,
                           prefix=prefix, windowed=windowed_camera)
    if plate is not None:
        plates[i] = add_face_plate(b, scene_graph, cam.system("geometry"),
                                   state, params=plate,
                                   name=f"{prefix}face_plate")
    face = add_face_tracking(b, cam["color_image"], camera=camera,
                             detection=detection, tracker=tracker,
                             face_diameter=face_diameter, run_seed=seed,
                             prefix=prefix, instance=i,
                             image_window_port=cam["image_window"]
                             if windowed_camera else None)
    if windowed_camera:
        connect_window(b, cam, face["render_window"])
    # targets[i-1] < i: the target's plate is already in the diagram.
    truth = add_true_relative_position(
        b, state, plates[target].GetOutputPort("face_position"),
        camera=camera, prefix=prefix)
    sensors = drone
    altitude = add_altitude_rate_estimators(
        b, sensors["altitude"], luenberger=luenberger, chebyshev=chebyshev,
        initial_altitude=x0[2], select=altitude_rate, prefix=prefix)
    slot_system = b.AddNamedSystem(f"{prefix}slot", FormationSlot(slot))
    b.Connect(face["relative_position"],
              slot_system.GetInputPort("relative_position"))
    b.Connect(face["face_valid"], slot_system.GetInputPort("face_valid"))
    controller = b.AddNamedSystem(f"{prefix}controller", FaceFollowingController(
        replace(control, distance=slot.distance)))
    for port_name, port in (
            ("relative_position", slot_system.GetOutputPort(
                "relative_position")),
            ("velocity_body", sensors["optic_flow"]),
            ("altitude_rate", altitude["altitude_rate"]),
            ("imu_rpy", sensors["imu_rpy"]),
            ("imu_euler_rates", sensors["imu_euler_rates"])):
        b.Connect(port, controller.GetInputPort(port_name))
    velocity = None
    if feedforward is not None and feedforward.gain > 0:
        velocity = b.AddNamedSystem(f"{prefix}face_velocity",
                                    FaceVelocityEstimator(
                                        face.params["relative_position"],
                                        feedforward))
        for port_name, port in (
                ("tracker_state", face["tracker_state"]),
                ("face_valid", face["face_valid"]),
                ("velocity_body", sensors["optic_flow"]),
                ("altitude_rate", altitude["altitude_rate"]),
                ("imu_euler_rates", sensors["imu_euler_rates"])):
            b.Connect(port, velocity.GetInputPort(port_name))
        b.Connect(velocity.GetOutputPort("face_velocity"),
                  controller.GetInputPort("face_velocity"))
    b.Connect(face["relative_position"],
              seps.GetInputPort(f"relative_position_{i}"))
    b.Connect(face["face_valid"], seps.GetInputPort(f"face_valid_{i}"))
    b.Connect(sensors["imu_rpy"], seps.GetInputPort(f"imu_rpy_{i}"))
    rep = b.AddNamedSystem(f"{prefix}repulsion", SeparationRepulsion(
        n, repulsion))
    _connect_repulsion(b, rep, controller.GetOutputPort("command"),
                       sensors["imu_rpy"], seps, i,
                       plant.GetInputPort("command"))
    return Follower(name=name, target=target, slot=slot, plant=plant,
                    camera=cam, face=face, truth=truth, sensors=sensors,
                    altitude=altitude, slot_system=slot_system,
                    controller=controller, repulsion=rep,
                    face_velocity=velocity)
