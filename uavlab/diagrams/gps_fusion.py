"""The `gps-fusion` diagram (ch. 3): spiral under wind, every estimator.

    reference --> SlidingMode --attitude_setpoint--> AttitudePD --> Quadrotor
                    ^  (estimator: ekf | bias_ekf | pf | ... | truth) |  ^
                    |                                                 |  wind
  every estimator <-- inertial block (IMU, flow, sonar, baro) <-+
                         <-- GPS block (receiver -> dropout) <---------+

Built from `blocks`, each block reading its own section of
`GpsFusionDiagramConfig`: every registered estimator (`uavlab.blocks.estimators`,
or those named by ``estimators``) reads the same sensor outputs, so they
are compared on identical data; the one named by ``estimator`` closes
the sliding-mode loop. A second, open-loop ("shadow") sliding-mode
controller with the other law reads the same estimate, so the chattering of
twisting and super-twisting is measured on the same input. The embedded
attitude/altitude PD runs on the sensors (`OnboardState`: attitude and
rates from the IMU, position and velocity from the feedback estimate, whose
altitude holds the ultrasonic and barometer); only ``estimator="truth"``
gives it the true state.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from uavlab.blocks import Block
from uavlab.blocks.block import RunConfig
from uavlab.blocks.control import add_reference, add_sliding_mode
from uavlab.blocks.estimators import (
    RigidBody,
    estimator_choice,
    estimator_names,
)
from uavlab.blocks.fusion import FusionConfig, apply_fusion_estimators
from uavlab.blocks.sensors import GpsConfig, InertialSensorsConfig, apply_gps
from uavlab.blocks.vehicles import (
    OutdoorQuadrotorConfig,
    add_outdoor_quadrotor,
    outdoor_sliding_mode,
)
from uavlab.blocks.wiring import Builder
from uavlab.systems.controllers.sliding_mode import (
    SlidingModeController,
    SlidingModeParams,
)
from uavlab.systems.estimators.fusion_system import FusionParams
from uavlab.systems.references import ReferenceConfig, ReferenceSource
from uavlab.systems.sensors.altimeter import BarometerParams
from uavlab.systems.validation import require

# the estimate closing the loop: truth or any registered estimator
EstimatorChoice = estimator_choice("truth")


def _spiral() -> ReferenceConfig:
    """Ch. 3.2.2: a spiral in the XY plane at a constant altitude of 3 m."""
    return ReferenceConfig(shape="spiral", altitude=3.0, radius=1.0,
                           period=30.0, spiral_growth=0.5, ramp_time=5.0)


def _fusion() -> FusionParams:
    """The filters at 50 Hz (the library's 100 Hz serves the indoor loops,
    `FusionParams`): a quarter of the IMU's rate, each tick using the
    latest IMU sample. (The thesis gives no rate; 100 Hz changes the RMSEs
    by a few per cent and costs ~40 % more time, see the report.) The
    take-off point known to 5 cm is the library's default."""
    return FusionParams(rate_hz=50.0)


@dataclass(frozen=True)
class GpsFusionLoopConfig(RunConfig):
    """The loop's own section.

    estimator: the estimate closing the sliding-mode loop: ``truth`` or a
        registered estimator.
    reference: the spiral (ch. 3.2.2).
    controller: sliding-mode law and gains (``controller.law``);
        `uavlab.blocks.vehicles.outdoor_sliding_mode` (k2 = 3, the altitude held
        by the embedded PD: ``vertical = "external"``).
    """

    estimator: EstimatorChoice = "ekf"
    reference: ReferenceConfig = field(default_factory=_spiral)
    controller: SlidingModeParams = field(
        default_factory=outdoor_sliding_mode)

    def check(self):
        allowed = ("truth",) + estimator_names()
        require(self.estimator in allowed, "estimator",
                f"must be one of {'|'.join(allowed)}")


@dataclass(frozen=True)
class GpsFusionDiagramConfig(FusionConfig, GpsConfig, InertialSensorsConfig,
                             OutdoorQuadrotorConfig, GpsFusionLoopConfig):
    """What the diagram reads: the run's and the loop's fields, then the
    vehicle's, the sensors' and the estimators' sections (`blocks`), with

    barometer: the outdoor platform's barometric altimeter.
    fusion: the filters at 50 Hz from a prior of 5 cm (`_fusion`).
    """

    barometer: BarometerParams | None = field(
        default_factory=BarometerParams)
    fusion: FusionParams = field(default_factory=_fusion)


@dataclass
class GpsFusionHandles:
    builder: Builder
    plant: object  # QuadrotorPlant
    reference: ReferenceSource
    controller: SlidingModeController
    shadow: SlidingModeController
    attitude: object  # AttitudeAltitudeController
    wind: object  # GustyWind
    sensors: Block  # the vehicle's signals + the GPS chain's
    estimators: dict  # name -> estimator Block


def build_gps_fusion(config: GpsFusionDiagramConfig,
                     estimators=None) -> GpsFusionHandles:
    """Adds and wires every system; every noise source seeded from
    ``config.seed``.

    ``config.estimator``: the one closing the loop (a registered name or
    ``truth``); ``estimators``: those run side by side (default: every
    registered one; the feedback estimator is always among them)."""
    c, b = config, Builder()
    names = estimator_names() if estimators is None else tuple(estimators)
    if c.estimator != "truth" and c.estimator not in names:
        names += (c.estimator,)
    ref = add_reference(b, c.reference, yaw=c.controller.yaw_d)
    x0 = ref.params["initial_state"]
    vehicle = add_outdoor_quadrotor(b, c, initial_state=x0, run_seed=c.seed,
                                    sensors=c)
    sensors = vehicle.merged(apply_gps(b, c, vehicle["state"],
                                       run_seed=c.seed))
    ests = apply_fusion_estimators(
        b, c, names, sensors,
        body=RigidBody.of(c.quadrotor), initial_state=x0, run_seed=c.seed)
    fb = (None if c.estimator == "truth"
          else ests[c.estimator]["estimated_state"])
    other = "super_twisting" if c.controller.law == "twisting" else "twisting"
    smc, shadow = (add_sliding_mode(
        b, p, feedback=vehicle["state"] if fb is None else fb,
        reference=ref["reference"], name=name) for name, p in (
        ("sliding_mode", c.controller),
        ("shadow_sliding_mode", dataclasses.replace(c.controller, law=other))))
    b.Connect(smc["attitude_setpoint"], vehicle.input("setpoint"))
    vehicle.fly_on(b, fb)
    return GpsFusionHandles(b, vehicle.system("plant"),
                            ref.system("reference"),
                            smc.system("controller"),
                            shadow.system("controller"),
                            vehicle.system("attitude"),
                            vehicle.system("wind"), sensors, ests)
