"""Vehicle blocks: the AR.Drone and the outdoor quadrotor in one call each.

``add_ardrone(builder, config, ...)`` adds the AR.Drone with its internal
autopilot (`uavlab.systems.plants.ardrone`); ``add_outdoor_quadrotor(builder,
config, ...)`` the outdoor platform of ch. 2.1: the rigid body, its
embedded attitude/altitude PD and the gusty wind (Fig. 3-3). Both add the
vehicle's own inertial sensors when given their section, every noise
source seeded by the project's rule (:mod:`uavlab.blocks.seeding`) from
``run_seed``, so ``--seed`` reaches the wind and the sensors without the
caller reseeding anything.

Each takes its config section (`ArDroneConfig`, `OutdoorQuadrotorConfig`;
a scenario's config derives from the sections it uses, so the YAML keys are
the section's fields) and returns a `Vehicle`: its systems by role, its
output signals by name (``state``, ``thrust_torque`` and the sensors'
signals of `uavlab.blocks.sensors`: plug it into an estimator as is) and its
inputs by name (``command`` for the AR.Drone: phi_d, theta_d, zdot_d,
psidot_d; ``setpoint`` for the outdoor quadrotor's PD: phi_d, theta_d,
psi_d, z_d, zdot_d, the sliding mode's ``attitude_setpoint``).

The outdoor PD needs a state to stabilise on: `Vehicle.fly_on` gives it the
true state (``None``) or the onboard view (`OnboardState`: attitude and
rates from the IMU, position and velocity from an estimate), added then.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from uavlab.systems.controllers.attitude import (
    AttitudeAltitudeController,
    AttitudeGains,
)
from uavlab.systems.controllers.sliding_mode import (
    SlidingModeParams,
    TwistingGains,
)
from uavlab.systems.estimators.onboard_state import OnboardState
from uavlab.systems.plants.ardrone import ArDrone, ArDroneParams
from uavlab.systems.plants.quadrotor import QuadrotorParams, QuadrotorPlant
from uavlab.systems.plants.wind import GustyWind, WindParams
from uavlab.systems.validation import require

from uavlab.blocks.block import Block, Section
from uavlab.blocks.seeding import seeded
from uavlab.blocks.sensors import InertialSensorsConfig, apply_inertial_sensors
from uavlab.blocks.wiring import CompositionError, require_signals


@dataclass(frozen=True)
class ArDroneConfig(Section):
    """The AR.Drone block's section.

    ardrone: the AR.Drone's body, firmware limits and autopilot (system
        ``ardrone``).
    """

    ardrone: ArDroneParams = field(default_factory=ArDroneParams)


@dataclass(frozen=True)
class OutdoorQuadrotorConfig(Section):
    """The outdoor quadrotor block's section (ch. 2.1).

    quadrotor: the 1.38 kg platform's rigid body (system ``quadrotor``).
    plant_time_step: its RK4 step [s]; the default is the DSP's 150 Hz, so
        the plant samples each new torque of the PD.
    attitude: the embedded attitude/altitude PD (system ``attitude``).
    wind: the gusty wind on the body (system ``wind``, Fig. 3-3); null:
        calm air.
    """

    quadrotor: QuadrotorParams = field(default_factory=QuadrotorParams)
    plant_time_step: float = 1.0 / 150.0
    attitude: AttitudeGains = field(default_factory=AttitudeGains)
    wind: WindParams | None = field(default_factory=WindParams)

    def check(self):
        require(0 < self.plant_time_step <= 0.01, "plant_time_step",
                "must be in (0, 0.01] s")


def outdoor_sliding_mode() -> SlidingModeParams:
    """The sliding mode (4.4)-(4.21) for the outdoor quadrotor: Table 4.1's
    k1 and epsilon, k2 lowered to 3, the z channel feed-forward only.

    Table 4.1's k2 = 25 (`TwistingGains`' default) belongs to the AR.Drone
    loop; on the outdoor quadrotor it puts the position loop (k2 +
    r2/epsilon ~ 28 rad/s) above its embedded attitude loop (~15 rad/s)
    and the time-scale separation of 4.3.1 fails (a +-17 deg attitude limit
    cycle, measured). k2 = 3 keeps the position poles under 5 rad/s. The
    embedded PD holds the altitude (ch. 2.1.1), so ``vertical =
    "external"``: the sliding mode's z channel only feeds the reference's
    acceleration forward.
    """
    return SlidingModeParams(twisting=TwistingGains(k2=(3.0, 3.0, 3.0)),
                             vertical="external")


@dataclass
class Vehicle(Block):
    """A vehicle block: `Block`'s systems, output signals and sensor
    params, plus its input ports by name (``vehicle.input("command")``)."""

    inputs: dict = field(default_factory=dict)

    def input(self, name: str):
        try:
            return self.inputs[name]
        except KeyError:
            raise KeyError(f"no input '{name}'; this vehicle takes "
                           f"{', '.join(self.inputs) or 'none'}") from None

    def fly_on(self, builder, estimate=None) -> None:
        """Closes the outdoor PD's loop: on the true state (``estimate``
        None) or on the onboard view of ``estimate`` (a 12-state port) and
        the IMU (system ``onboard_state``)."""
        pd_state = self.input("attitude_state")
        if estimate is None:
            builder.Connect(self["state"], pd_state)
            return
        require_signals(self, ("imu_rpy", "imu_euler_rates"),
                        "the onboard state view (Vehicle.fly_on)")
        onboard = builder.AddNamedSystem("onboard_state", OnboardState())
        builder.Connect(estimate, onboard.GetInputPort("estimated_state"))
        builder.Connect(self["imu_rpy"], onboard.GetInputPort("imu_rpy"))
        builder.Connect(self["imu_euler_rates"],
                        onboard.GetInputPort("imu_euler_rates"))
        builder.Connect(onboard.GetOutputPort("state"), pd_state)
        self.systems["onboard_state"] = onboard


def _with_sensors(builder, vehicle: Vehicle, sensors, run_seed: int,
                  prefix: str, instance: int) -> Vehicle:
    if sensors is not None:
        if not isinstance(sensors, InertialSensorsConfig):
            raise CompositionError(
                f"sensors must be an InertialSensorsConfig section (or "
                f"None), got {type(sensors).__name__}")
        s = apply_inertial_sensors(builder, sensors, vehicle["state"],
                                   run_seed=run_seed, prefix=prefix,
                                   instance=instance)
        vehicle.systems.update(s.systems)
        vehicle.outputs.update(s.outputs)
        vehicle.params.update(s.params)
    return vehicle


def add_ardrone(builder, config: ArDroneConfig, *, initial_state,
                run_seed: int = 0, sensors: InertialSensorsConfig | None =
                None, name: str = "ardrone", prefix: str = "",
                instance: int = 0) -> Vehicle:
    """The AR.Drone (system ``name``) at ``initial_state`` and, with
    ``sensors``, its inertial sensors (`apply_inertial_sensors`).

    Outputs: ``state`` (12, true), ``thrust_torque`` (4, what the
    autopilot applies: an estimator's prediction input) and the sensors'
    signals. Inputs: ``command`` (4), ``external_force`` (3, world).
    """
    plant = builder.AddNamedSystem(name, ArDrone(config.ardrone,
                                                 initial_state=initial_state))
    vehicle = Vehicle(
        systems={"plant": plant},
        outputs={"state": plant.GetOutputPort("state"),
                 "thrust_torque": plant.GetOutputPort("thrust_torque")},
        inputs={"command": plant.GetInputPort("command"),
                "external_force": plant.GetInputPort("external_force")})
    return _with_sensors(builder, vehicle, sensors, run_seed, prefix,
                         instance)


def add_outdoor_quadrotor(builder, config: OutdoorQuadrotorConfig, *,
                          initial_state, run_seed: int = 0,
                          sensors: InertialSensorsConfig | None = None,
                          prefix: str = "", instance: int = 0) -> Vehicle:
    """The outdoor quadrotor (system ``quadrotor``) at ``initial_state``,
    its embedded PD (``attitude``) driving it, the wind (``wind``, seeded
    from ``run_seed``) pushing it and, with ``sensors``, its inertial
    sensors. Close the PD's loop with `Vehicle.fly_on`.

    Outputs: ``state`` (12, true), ``thrust_torque`` (4, the PD's: an
    estimator's prediction input), ``wind_force`` (3, with wind) and the
    sensors' signals. Inputs: ``setpoint`` (5: phi_d, theta_d, psi_d, z_d,
    zdot_d, e.g. the sliding mode's ``attitude_setpoint``),
    ``attitude_state`` (12, the PD's state input: `Vehicle.fly_on`).
    """
    c = config
    plant = builder.AddNamedSystem(f"{prefix}quadrotor", QuadrotorPlant(
        c.quadrotor, time_step=c.plant_time_step,
        initial_state=initial_state))
    pd = builder.AddNamedSystem(f"{prefix}attitude",
                                AttitudeAltitudeController(c.attitude,
                                                           c.quadrotor))
    vehicle = Vehicle(
        systems={"plant": plant, "attitude": pd},
        outputs={"state": plant.GetOutputPort("state"),
                 "thrust_torque": pd.GetOutputPort("thrust_torque")},
        inputs={"setpoint": pd.GetInputPort("setpoint"),
                "attitude_state": pd.GetInputPort("state")})
    if c.wind is not None:
        wind = builder.AddNamedSystem(f"{prefix}wind", GustyWind(
            seeded(c.wind, run_seed, instance)))
        builder.Connect(wind.GetOutputPort("force"),
                        plant.GetInputPort("external_force"))
        vehicle.systems["wind"] = wind
        vehicle.outputs["wind_force"] = wind.GetOutputPort("force")
    else:
        vehicle.inputs["external_force"] = plant.GetInputPort(
            "external_force")
    builder.Connect(pd.GetOutputPort("thrust_torque"),
                    plant.GetInputPort("thrust_torque"))
    return _with_sensors(builder, vehicle, sensors, run_seed, prefix,
                         instance)
