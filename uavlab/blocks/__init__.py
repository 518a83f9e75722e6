"""Blocks: coherent subsystems added to a `DiagramBuilder` in one call.

A block takes its config section (a `Section` dataclass: ``add_ardrone(
builder, ArDroneConfig(...))``, ``apply_gps(builder, GpsConfig(...),
...)``) or typed parameter dataclasses, adds its systems with their names
(the section's field names: YAML key, system and log group agree), wires
them and returns a `Block`: its systems by role and its output ports by the
signal names of the estimator contract (:mod:`uavlab.systems.estimators.contract`),
so blocks plug into each other by name. A scenario's config derives from
the sections of the blocks it uses (`RunConfig` last), so it *is* each
block's section. Every noise source a block adds is seeded by one rule
from the run's seed (:mod:`uavlab.blocks.seeding`). Build on `uavlab.blocks.wiring.
Builder`: a taken system name or a signal no block provides is then one
line naming who (`CompositionError`, exit 2, no run folder).

============================ ==================================================
module                       adds
============================ ==================================================
`uavlab.blocks.vehicles`     the AR.Drone (autopilot inside) and the outdoor
                             quadrotor (embedded PD, onboard-state view, wind),
                             each with its inertial sensors: a `Vehicle`
`uavlab.blocks.control`      the reference, the sliding mode, the PD position
                             loop, wired by port name
`uavlab.blocks.fusion`       the fusion estimators from their section, their
                             inputs checked first (`thrust_torque` required)
`uavlab.blocks.wiring`       `Builder` (taken names refused), `require_signals`
`uavlab.blocks.sensors`      the inertial set (IMU, optic flow, ultrasonic,
                             barometer) and the GPS chain (receiver or replay
                             + dropout), motion capture
`uavlab.blocks.estimators`   a 12-state fusion estimator chosen by name
                             (``ekf``, ``bias_ekf``, ``pf``)
`uavlab.blocks.visual`       the visual localization chain (forward camera,
                             monocular SLAM, scale, visual EKF), the room
`uavlab.blocks.face`         the face-tracking chain on a camera's image
                             (Haar detection, Kalman tracker, relative
                             position) and the altitude-rate estimators
`uavlab.blocks.camera_rig`   a drone's geometry and forward camera in a
                             SceneGraph; the hand-posed camera rig
`uavlab.blocks.face_figures` the figures (Figs. 5-4, 5-6..5-12) and replay of
                             a run logged from the face chain
`uavlab.blocks.logs`         the standard log groups (truth, reference,
                             estimate, gps, command) and every controller's
                             command names
============================ ==================================================
"""

from uavlab.blocks.block import Block, RunConfig, Section
from uavlab.blocks.seeding import seeded

__all__ = ["Block", "RunConfig", "Section", "seeded"]
