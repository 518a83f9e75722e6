"""The parts shared by the flying ground stations (tracking's and
gps-fusion's): `flight_controls` (gains, reference offsets, control law,
take-off and landing), `add_flight_loop` (their `LiveParameters` and the
`LiveReference` they shift and ground), `open_flight_page` (the page with
the relay and the flight status) and `GroundStation`, the systems a
station added."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

from pydrake.systems.framework import LeafSystem

from uavlab.live.adapters import CommandSwitch, LiveReference
from uavlab.live.controls import (
    PILOT_GAMEPAD_DOC,
    LiveButton,
    LiveParameters,
    LiveSelector,
    LiveSlider,
    PilotParams,
    register_live_parameters,
)
from uavlab.systems.operators.meshcat_drawing import LiveDrone


@dataclass
class GroundStation:
    """The systems `add_tracking_ground_station` (or
    `add_gps_ground_station`) added (handles)."""

    parameters: LiveParameters
    reference: LiveReference
    controller: LeafSystem  # TunableLaw (tracking), TunableSlidingMode
    switch: CommandSwitch | None  # None: no manual piloting
    plots: list = field(default_factory=list)
    drone: LiveDrone | None = None
    station: object = None  # the page's GroundStationServer, or None
    command_output: str = "command"  # the controller's, without a switch

    @property
    def reference_port(self):
        """The reference actually flown (offsets, landed): log this one."""
        return self.reference.GetOutputPort("reference")

    @property
    def command_port(self):
        """The command sent to the drone (autonomous or the pilot's)."""
        if self.switch is not None:
            return self.switch.GetOutputPort("command")
        return self.controller.GetOutputPort(self.command_output)

    def collect(self, root_context) -> dict:
        """The ``live/*`` log group, for `BuiltRun.collect`."""
        return self.parameters.collect(root_context)

    def initialize(self, root_context) -> None:
        """For `BuiltRun.initialize`: holds the start for the page
        (``$UAVLAB_GROUND_STATION_WAIT``); nothing without a page."""
        if self.station is not None:
            self.station.wait_for_page()



def flag(names):
    """A status formatter: the named choice of a 1-vector index."""
    def fmt(v):
        i = int(round(float(v[0])))
        return names[min(len(names) - 1, max(0, i))]
    return fmt


# ------------------------------ parts shared by the flying ground stations

OFFSET_KEYS = (("KeyJ", "KeyU"), ("KeyK", "KeyI"), ("KeyN", "KeyY"))
FLIGHT_CHOICES = ("landed", "flying")
TAKE_OFF, LAND, SWITCH_LAW = ("Take off (T)", "Land (L)",
                              "Switch control law (C)")


def flight_controls(gain_sliders: Sequence[LiveSlider],
                    law_names: Sequence[str], *, law: int = 0,
                    offset_range: float = 2.0, offset_step: float = 0.05):
    """``(sliders, selectors, buttons)`` of a flying ground station: the
    gains, x/y/z reference offsets (J/U, K/I, N/Y), a control-law selector
    and a Switch control law (C) button stepping it, a flight selector
    (landed/flying) set by Take off (T) / Land (L)."""
    sliders = list(gain_sliders)
    for axis, keys in zip("xyz", OFFSET_KEYS):
        sliders.append(LiveSlider(
            f"reference offset {axis} [m]", -offset_range, offset_range,
            0.0, step=offset_step, decrement_key=keys[0],
            increment_key=keys[1]))
    selectors = [LiveSelector("control law", tuple(law_names), initial=law),
                 LiveSelector("flight", FLIGHT_CHOICES, initial=1)]
    buttons = [LiveButton(TAKE_OFF, "KeyT", (("flight", 1.0),)),
               LiveButton(LAND, "KeyL", (("flight", 0.0),)),
               LiveButton(SWITCH_LAW, "KeyC", cycles="control law")]
    return sliders, selectors, buttons


@dataclass
class _FlightLoop:
    """`add_flight_loop`'s systems and ports."""

    parameters: LiveParameters
    reference: LiveReference
    gains: object  # output port: the gain sliders' values
    law: object  # output port (1): the control-law index
    flying: object  # output port (1): 1 flying, 0 landed


def add_flight_loop(builder, meshcat, reference_port, *, sliders,
                    selectors, buttons, n_gains: int,
                    pilot: PilotParams | None, period: float,
                    ground: float = 0.0) -> _FlightLoop:
    """The `LiveParameters` of `flight_controls` and the `LiveReference`
    they shift and ground, fed by `reference_port` (9)."""
    from pydrake.systems.primitives import Demultiplexer

    parameters = builder.AddSystem(LiveParameters(
        meshcat, sliders=sliders, selectors=selectors, buttons=buttons,
        pilot=pilot, period=period))
    parameters.set_name("live_parameters")
    split_values = builder.AddSystem(Demultiplexer([n_gains, 3]))
    builder.Connect(parameters.GetOutputPort("values"),
                    split_values.get_input_port(0))
    split_selections = builder.AddSystem(Demultiplexer([1, 1]))
    builder.Connect(parameters.GetOutputPort("selections"),
                    split_selections.get_input_port(0))
    reference = builder.AddSystem(LiveReference(ground))
    reference.set_name("live_reference")
    builder.Connect(reference_port, reference.GetInputPort("reference"))
    builder.Connect(split_values.get_output_port(1),
                    reference.GetInputPort("offset"))
    builder.Connect(split_selections.get_output_port(1),
                    reference.GetInputPort("flying"))
    return _FlightLoop(parameters, reference,
                       split_values.get_output_port(0),
                       split_selections.get_output_port(0),
                       split_selections.get_output_port(1))


def open_flight_page(builder, meshcat, loop: _FlightLoop, station, *,
                     title: str, duration, thesis: str, law_names,
                     gain_group: str, docs: dict | None = None,
                     status: dict | None = None):
    """The page of a flying ground station: every control of `loop`
    (gains in `gain_group`, offsets in "reference"), the relay with the
    flight, control-law (and piloting) status plus `status`. `station`: a
    `GroundStationServer` to use, or True (the one of `meshcat`)."""
    from uavlab import ground_station as gs

    page = (station if isinstance(station, gs.GroundStationServer)
            else gs.open_station(meshcat, title, duration=duration,
                                 thesis=thesis))
    parameters = loop.parameters
    groups = {}
    for s in parameters.sliders:
        groups[s.name] = ("reference" if s.name.startswith(
            "reference offset") else gain_group)
    register_live_parameters(page, parameters, groups=groups, docs=docs)
    relay_status = {"flight": (loop.flying, flag(FLIGHT_CHOICES)),
                    "control law": (loop.law, flag(tuple(law_names)))}
    if parameters.pilot is not None:
        relay_status["piloting"] = (parameters.GetOutputPort("manual"),
                                    flag(("autonomous", "MANUAL (pilot)")))
    relay_status.update(status or {})
    gs.add_relay(builder, meshcat, page, status=relay_status)
    if parameters.pilot is not None:
        page.accept_gamepad(PILOT_GAMEPAD_DOC)
    return page
