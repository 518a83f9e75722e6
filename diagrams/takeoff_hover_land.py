"""The `takeoff-hover-land` diagram: the outdoor platform's embedded loops.

    FlightModeManager --setpoint--> AttitudeAltitudeController
          ^                                  | thrust_torque
          +------------- state ------ QuadrotorPlant

True state feedback (ch. 2.1: the DSP's PD attitude stabilisation and PD
altitude regulation with automatic take-off and landing routines).
"""

from __future__ import annotations

from dataclasses import dataclass

from pydrake.systems.framework import DiagramBuilder

from systems.controllers.attitude import (
    AttitudeAltitudeController,
    AttitudeGains,
)
from systems.controllers.flight_modes import FlightModeManager, FlightModeParams
from systems.plants.quadrotor import QuadrotorParams, QuadrotorPlant


@dataclass
class TakeoffHandles:
    builder: DiagramBuilder
    plant: QuadrotorPlant
    controller: AttitudeAltitudeController
    modes: FlightModeManager


def build_takeoff_hover_land(*, quadrotor: QuadrotorParams,
                             attitude: AttitudeGains,
                             flight_modes: FlightModeParams,
                             physics_step: float) -> TakeoffHandles:
    """The plant on the floor at the origin, its PD loops and mode manager."""
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem(
        "quadrotor", QuadrotorPlant(quadrotor, time_step=physics_step))
    controller = builder.AddNamedSystem(
        "attitude_altitude_pd", AttitudeAltitudeController(attitude, quadrotor))
    modes = builder.AddNamedSystem("flight_modes",
                                   FlightModeManager(flight_modes))
    builder.Connect(plant.GetOutputPort("state"), modes.GetInputPort("state"))
    builder.Connect(plant.GetOutputPort("state"),
                    controller.GetInputPort("state"))
    builder.Connect(modes.GetOutputPort("setpoint"),
                    controller.GetInputPort("setpoint"))
    builder.Connect(controller.GetOutputPort("thrust_torque"),
                    plant.GetInputPort("thrust_torque"))
    return TakeoffHandles(builder, plant, controller, modes)
