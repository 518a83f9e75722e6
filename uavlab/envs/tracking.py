"""``uavlab/Tracking-v0``: fly the AR.Drone along the tracking reference.

The diagram of ``uavlab/diagrams/tracking.py`` with ``estimator`` a registered one,
composed here from the same blocks, the policy in the PD's place::

    action (4, [-1, 1]) -> Gain (firmware limits) -> ArDrone -+-> inertial
    ReferenceSource --reference---------------------------+   | + mocap
                                                          |   v blocks
    observations (21) <- [estimated_state (12), reference (9)] <- estimator

Observation: the fusion estimator's ``estimated_state`` (position,
roll-pitch-yaw, velocity, Euler rates; plant order) and the reference
(position, velocity, acceleration): what the thesis's PD (5.13)-(5.15)
reads. Never the true state. Action and reward: `uavlab.envs.base` (the error is
true position minus reference position). The sensors and estimator are
those of ``uavlab run tracking --set estimator=<estimator>`` at their
defaults.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Gain, Multiplexer

from uavlab.blocks.estimators import (
    RigidBody,
    add_fusion_estimator,
    check_estimator,
)
from uavlab.blocks.sensors import add_inertial_sensors, add_motion_capture
from uavlab.diagrams.tracking import initial_state_at
from uavlab.envs.base import DroneGymEnv, command_limits
from uavlab.systems.estimators.fusion_system import FusionParams
from uavlab.systems.estimators.particle_filter import ParticleFilterParams
from uavlab.systems.plants.ardrone import ArDrone, ArDroneParams
from uavlab.systems.references import (
    ReferenceConfig,
    ReferenceSource,
    make_reference,
)
from uavlab.systems.sensors.altimeter import UltrasonicParams
from uavlab.systems.sensors.imu import ImuParams
from uavlab.systems.sensors.mocap import MocapParams
from uavlab.systems.sensors.optic_flow import OpticFlowParams
from uavlab.systems.state import POSITION, REF_POSITION, SIZE


def _lemniscate() -> ReferenceConfig:
    """The tracking scenario's path: the 3 m lemniscate of ch. 4.5.1."""
    return ReferenceConfig(shape="lemniscate", size=3.0, period=20.0,
                           altitude=1.0, radius=1.0, ramp_time=4.0)


@dataclass(frozen=True)
class TrackingEnvParams:
    """The tracking task.

    duration: episode length [s] (truncation).
    time_step: simulated seconds per ``step`` [s] (the 100 Hz command rate).
    estimator: the fusion estimator observed (a registered one,
        `uavlab.blocks.estimators.ESTIMATORS`: ekf | bias_ekf | pf | pf_bias).
    max_error: true position error that ends the episode [m].
    rate_penalty: weight of the squared action change in the reward.
    """

    duration: float = 20.0
    time_step: float = 0.01
    estimator: str = "ekf"
    max_error: float = 5.0
    rate_penalty: float = 0.01
    reference: ReferenceConfig = field(default_factory=_lemniscate)
    drone: ArDroneParams = field(default_factory=ArDroneParams)
    imu: ImuParams = field(default_factory=ImuParams)
    optic_flow: OpticFlowParams = field(default_factory=OpticFlowParams)
    ultrasonic: UltrasonicParams = field(default_factory=UltrasonicParams)
    mocap: MocapParams = field(default_factory=MocapParams)
    fusion: FusionParams = field(default_factory=FusionParams)
    pf: ParticleFilterParams = field(default_factory=ParticleFilterParams)

    def __post_init__(self):
        check_estimator(self.estimator)


def build_tracking_env_diagram(params: TrackingEnvParams, run_seed: int):
    """The diagram: input ``action``; outputs ``observations`` (21),
    ``truth_state`` (12), ``reference`` (9), ``command`` (4, physical)."""
    p = params
    b = DiagramBuilder()
    ref = make_reference(p.reference)
    x0 = initial_state_at(ref)
    source = b.AddNamedSystem("reference", ReferenceSource(ref))
    drone = b.AddNamedSystem("ardrone", ArDrone(p.drone, initial_state=x0))
    state = drone.GetOutputPort("state")
    sensors = add_inertial_sensors(
        b, state, run_seed=run_seed, imu=p.imu, optic_flow=p.optic_flow,
        ultrasonic=p.ultrasonic).merged(
        add_motion_capture(b, state, run_seed=run_seed, mocap=p.mocap))
    sensors.outputs["thrust_torque"] = drone.GetOutputPort("thrust_torque")
    estimator = add_fusion_estimator(
        b, p.estimator, sensors, body=RigidBody.of(p.drone),
        initial_state=x0, run_seed=run_seed, fusion=p.fusion, pf=p.pf)
    scale = b.AddNamedSystem("action_scale",
                             Gain(k=command_limits(p.drone)))
    b.Connect(scale.get_output_port(), drone.GetInputPort("command"))
    obs = b.AddNamedSystem("observations", Multiplexer([12, 9]))
    b.Connect(estimator["estimated_state"], obs.get_input_port(0))
    b.Connect(source.GetOutputPort("reference"), obs.get_input_port(1))
    b.ExportInput(scale.get_input_port(), "action")
    b.ExportOutput(obs.get_output_port(), "observations")
    b.ExportOutput(state, "truth_state")
    b.ExportOutput(source.GetOutputPort("reference"), "reference")
    b.ExportOutput(scale.get_output_port(), "command")
    diagram = b.Build()
    diagram.set_name("tracking_env")
    return diagram


class TrackingEnv(DroneGymEnv):
    """``uavlab/Tracking-v0`` (module docstring); ``params`` a
    `TrackingEnvParams`, or its fields as keywords
    (``gymnasium.make("uavlab/Tracking-v0", estimator="bias_ekf")``)."""

    observation_size = 21

    def __init__(self, params: TrackingEnvParams | None = None,
                 render_mode=None, **fields):
        if params is None:
            params = TrackingEnvParams(**fields)
        super().__init__(params, render_mode=render_mode,
                         render_fps=1.0 / params.time_step)

    def _build(self, run_seed: int):
        return build_tracking_env_diagram(self.params, run_seed)

    def _error(self, diagram, context, observation=None) -> np.ndarray:
        """True position minus the reference's (the observation's
        elements 12-14: the multiplexed ``reference`` port after the
        12-state, the same numbers)."""
        x = self._output(diagram, "truth_state").Eval(context)
        if observation is None:
            observation = self._output(diagram, "observations").Eval(context)
        return x[POSITION] - observation[SIZE:][REF_POSITION]
