"""Optic-flow horizontal velocity (sections 2.2.1, 3.2.2, Fig. 3-2).

The AR.Drone's downward camera gives the body-frame horizontal velocity; the
thesis modelled it as the true velocity plus white noise (Fig. 3-2). Here
``velocity_body`` = first two components of R^T v_W, (1.5), plus white noise
whose std may grow with the height above ground (the flow is scaled by the
altimeter's range): std = ``noise_std`` + ``noise_std_per_m`` * max(z, 0).
"""

from __future__ import annotations

from dataclasses import dataclass

from pydrake.systems.framework import LeafSystem

from systems.sensors.kinematics import rotation_matrix
from systems.sensors.noise import CounterNoise, nonnegative, positive


@dataclass(frozen=True)
class OpticFlowParams:
    """Downward-camera velocity sensor; noise 1-sigma per axis [m/s]."""

    rate_hz: float = 60.0  # AR.Drone downward camera, DESIGN.md
    noise_std: float = 0.1  # white noise of Fig. 3-2
    noise_std_per_m: float = 0.0  # extra std per metre of height
    seed: int = 4

    def __post_init__(self):
        positive("rate_hz", self.rate_hz)
        nonnegative("noise_std", self.noise_std)
        nonnegative("noise_std_per_m", self.noise_std_per_m)

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz

    def std_at(self, height: float) -> float:
        """The declared noise std at ``height`` [m] above the ground."""
        return self.noise_std + self.noise_std_per_m * max(height, 0.0)


def optic_flow_measurement(x, noise2, params: OpticFlowParams):
    """Body-frame (vx, vy) of the 12-state ``x`` plus ``std * noise2``."""
    R = rotation_matrix(float(x[3]), float(x[4]), float(x[5]))
    v_B = R.T @ x[6:9]
    std = params.std_at(float(x[2]))
    return (v_B[0] + std * noise2[0], v_B[1] + std * noise2[1])


class OpticFlow(LeafSystem):
    """Optic-flow velocity sensor at 60 Hz.

    .. pydrake_system::
        name: OpticFlow
        input_ports:
        - state
        output_ports:
        - velocity_body
    """

    def __init__(self, params: OpticFlowParams = OpticFlowParams()):
        super().__init__()
        self.params = params
        self.noise = CounterNoise(params.seed, 401, 2)
        self._state = self.DeclareVectorInputPort("state", 12)
        self._out = self.DeclareDiscreteState(2)
        self._tick = self.DeclareDiscreteState(1)
        self.DeclareStateOutputPort("velocity_body", self._out)
        self.DeclarePeriodicDiscreteUpdateEvent(
            params.period, 0.0, self._update
        )

    def _update(self, context, discrete_state):
        k = int(context.get_discrete_state(self._tick).GetAtIndex(0))
        x = self._state.Eval(context)
        discrete_state.set_value(
            self._out,
            optic_flow_measurement(x, self.noise.row(k), self.params),
        )
        discrete_state.set_value(self._tick, [k + 1])
