"""Baseline for ch. 6: the team's usual flight stack, blind to the load.

What one would fly without IDA-PBC: the PD position loop (5.13)-(5.15) with
the reference's feed-forward (``uavlab.systems.controllers.pd``) commanding the
AR.Drone's cascaded autopilot (roll/pitch PD at 12 rad/s, vertical-speed and
yaw-rate loops, firmware tilt limit; ``ArDroneModel.autopilot``), which turns
the commands into thrust and body torques. No energy shaping: the gains are
those of the bare drone, the load's swing neither modelled nor damped on
purpose; only the hover thrust counts the load's weight (the autopilot's
mass is M + m).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from uavlab.systems.controllers.ida_pbc import SampledThrustTorqueController
from uavlab.systems.controllers.pd import PDGains, pd_position_command
from uavlab.systems.plants.ardrone import (
    ArDroneModel,
    ArDroneParams,
    clip_command,
)
from uavlab.systems.validation import require


@dataclass(frozen=True)
class PayloadBaselineParams:
    """pd: (5.13)-(5.15) gains (the `tracking` scenario's defaults).
    autopilot: the AR.Drone's firmware loops and limits; ``mass`` is the
        hovering mass, M + m (0.42 + 0.05 kg).
    """

    pd: PDGains = field(default_factory=PDGains)
    autopilot: ArDroneParams = field(
        default_factory=lambda: ArDroneParams(mass=0.47))

    def __post_init__(self):
        require(self.pd.period > 0, "pd.period", "must be > 0 s")


def baseline_command(state, reference, model: ArDroneModel, gains: PDGains):
    """``(T, tau_phi, tau_theta, tau_psi)``: PD (5.13) then the autopilot."""
    command = clip_command(pd_position_command(state, reference, gains),
                           model.params)
    thrust, torque = model.autopilot(state, command)
    return thrust, torque[0], torque[1], torque[2]


class PayloadBaselineController(SampledThrustTorqueController):
    """PD (5.13) + AR.Drone autopilot as thrust/torques, 100 Hz. Inputs
    ``"state"`` (12), ``"reference"`` (9); output ``"thrust_torque"`` (4)."""

    def __init__(self, params: PayloadBaselineParams = PayloadBaselineParams()):
        self.params = params
        model = ArDroneModel(params.autopilot)
        a = params.autopilot
        super().__init__(
            lambda s, r: baseline_command(s, r, model, params.pd),
            params.pd.period, (a.mass * a.gravity, 0.0, 0.0, 0.0))
