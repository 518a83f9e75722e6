"""The `takeoff-hover-land` diagram: the outdoor platform's embedded loops.

    FlightModeManager --setpoint--> AttitudeAltitudeController
          ^                                  | thrust_torque
          +------------- state ------ QuadrotorPlant

True state feedback (ch. 2.1: the DSP's PD attitude stabilisation and PD
altitude regulation with automatic take-off and landing routines): the
outdoor quadrotor block (`uavlab.blocks.vehicles.add_outdoor_quadrotor`, calm air
by default) and the mode manager.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from uavlab.blocks.block import RunConfig
from uavlab.blocks.vehicles import OutdoorQuadrotorConfig, add_outdoor_quadrotor
from uavlab.blocks.wiring import Builder
from uavlab.systems.controllers.attitude import AttitudeAltitudeController
from uavlab.systems.controllers.flight_modes import (
    FlightModeManager,
    FlightModeParams,
)
from uavlab.systems.plants.quadrotor import QuadrotorPlant
from uavlab.systems.plants.wind import WindParams


@dataclass(frozen=True)
class TakeoffDiagramConfig(OutdoorQuadrotorConfig, RunConfig):
    """The run's fields and the outdoor quadrotor's section, with

    plant_time_step: the plant's RK4 step [s] (300 Hz here).
    wind: none by default (the take-off of ch. 2.1 in calm air).
    flight_modes: take-off/landing schedule and ramps (system
        ``flight_modes``).
    """

    plant_time_step: float = 1.0 / 300.0
    wind: WindParams | None = None
    flight_modes: FlightModeParams = field(default_factory=FlightModeParams)


@dataclass
class TakeoffHandles:
    builder: Builder
    plant: QuadrotorPlant
    controller: AttitudeAltitudeController
    modes: FlightModeManager


def build_takeoff_hover_land(config: TakeoffDiagramConfig) -> TakeoffHandles:
    """The plant on the floor at the origin, its PD loops and mode manager."""
    b = Builder()
    vehicle = add_outdoor_quadrotor(b, config, initial_state=None,
                                    run_seed=config.seed)
    modes = b.AddNamedSystem("flight_modes",
                             FlightModeManager(config.flight_modes))
    b.Connect(vehicle["state"], modes.GetInputPort("state"))
    b.Connect(modes.GetOutputPort("setpoint"), vehicle.input("setpoint"))
    vehicle.fly_on(b)
    return TakeoffHandles(b, vehicle.system("plant"),
                          vehicle.system("attitude"), modes)
