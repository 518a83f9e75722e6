"""The live controls (Fig. 2-3, ``rqt_reconfigure``) and the manual
pilot: their specs, `LiveParameters` and their place on the page.

- `LiveSlider`, `LiveSelector`, `LiveButton`, `PilotParams`: what a
  station offers. Sliders (gains, reference offsets), selectors
  (operation mode, control law: integer sliders with a key each way) and
  buttons (take-off and landing set a selector, "switch control law"
  steps one).
- `LiveParameters`: the parameter-tuning tab and the command buttons,
  read from `inputs_of(meshcat)` (the live Meshcat's `ControlPanel`,
  which only the page's relay writes: nothing sent to Meshcat's
  websocket reaches them, whoever made the Meshcat), polled in a
  periodic event at the control rate, so a change reaches the output
  ports, and the controller, within one control period. Every change is
  logged with its simulated time: the run's log gets ``live/t``,
  ``live/parameter_index``, ``live/value`` (one row per change) and
  ``live/names`` (what an index means).
- Manual piloting, the joystick node's safety fallback: keyboard keys
  nudge four pilot sliders (A/D roll, W/S pitch, R/F climb rate, Q/E yaw
  rate, Space centres them, M toggles manual/auto); a browser gamepad
  (standard mapping, mode 2: left stick climb/yaw, right stick
  pitch/roll) overrides them and, when a stick leaves its dead zone,
  takes over (manual on). The gamepad is read by the ground station page
  (`uavlab.ground_station`: ``/api/gamepad``), and its changes are
  logged in ``live/*`` like the keys'.
- `register_live_parameters`: a `LiveParameters`' controls on the page.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from uavlab.config import ConfigError
from uavlab.systems.operators.control_panel import inputs_of


@dataclass(frozen=True)
class LiveSlider:
    """A tunable value: a slider (keys optional, e.g. 'KeyJ')."""

    name: str
    min: float
    max: float
    value: float
    step: float = 0.01
    decrement_key: str = ""
    increment_key: str = ""

    def __post_init__(self):
        if not self.max > self.min:
            raise ConfigError(f"live.{self.name}.max", "must be > min")
        if not self.min <= self.value <= self.max:
            raise ConfigError(f"live.{self.name}.value",
                              f"must be within [{self.min}, {self.max}]")
        if not self.step > 0:
            raise ConfigError(f"live.{self.name}.step", "must be > 0")


@dataclass(frozen=True)
class LiveSelector:
    """A choice among named options (operation mode, control law), shown
    as an integer slider; keys step it down/up."""

    name: str
    choices: tuple[str, ...]
    initial: int = 0
    decrement_key: str = ""
    increment_key: str = ""

    def __post_init__(self):
        if len(self.choices) < 1:
            raise ConfigError(f"live.{self.name}.choices", "needs >= 1")
        if not 0 <= self.initial < len(self.choices):
            raise ConfigError(f"live.{self.name}.initial",
                              f"must be within [0, {len(self.choices) - 1}]")

    @property
    def label(self) -> str:
        return f"{self.name} (" + ", ".join(
            f"{i} {c}" for i, c in enumerate(self.choices)) + ")"


@dataclass(frozen=True)
class LiveButton:
    """A command button; each click counts, sets the named sliders or
    selectors to the given values (take-off: ``(("flight", 1),)``) and
    steps the selector named by `cycles` to its next choice (control-law
    switch)."""

    name: str
    keycode: str = ""
    sets: tuple[tuple[str, float], ...] = ()
    cycles: str = ""


@dataclass(frozen=True)
class PilotParams:
    """Manual piloting limits: a full stick is the AR.Drone's limit
    (`uavlab.systems.plants.ardrone.ArDroneParams`, the ROS driver's defaults).

    max_tilt: roll/pitch command at full stick [rad] (0.21 rad, 12 deg).
    max_climb_rate: climb command at full stick [m/s] (0.7).
    max_yaw_rate: yaw-rate command at full stick [rad/s] (1.75, 100 deg/s).
    keyboard_steps: key presses from centre to a full stick.
    deadzone: gamepad stick dead zone (fraction of full stick).
    gamepad_takes_over: a stick out of its dead zone switches to manual.
    """

    max_tilt: float = 0.21
    max_climb_rate: float = 0.7
    max_yaw_rate: float = 1.75
    keyboard_steps: int = 5
    deadzone: float = 0.1
    gamepad_takes_over: bool = True

    def __post_init__(self):
        for name in ("max_tilt", "max_climb_rate", "max_yaw_rate"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"pilot.{name}", "must be > 0")
        if self.keyboard_steps < 1:
            raise ConfigError("pilot.keyboard_steps", "must be >= 1")
        if not 0 <= self.deadzone < 1:
            raise ConfigError("pilot.deadzone", "must be within [0, 1)")


PILOT_GAMEPAD_DOC = ("mode 2: left stick climb (up) and yaw, right stick "
                     "pitch (up: forward) and roll; a stick out of its dead "
                     "zone takes over (manual)")
PILOT_NAMES = ("pilot roll [rad]", "pilot pitch [rad]",
               "pilot climb rate [m/s]", "pilot yaw rate [rad/s]")
# (decrement, increment) keys of the four pilot sliders: A/D roll right,
# W/S pitch forward, R/F climb, Q/E yaw left (positive psi_dot).
PILOT_KEYS = (("KeyA", "KeyD"), ("KeyS", "KeyW"), ("KeyF", "KeyR"),
              ("KeyE", "KeyQ"))
MANUAL_BUTTON = "Manual / auto (M)"
CENTER_BUTTON = "Center sticks (Space)"


def gamepad_command(axes, pilot: PilotParams):
    """``(phi_d, theta_d, zdot_d, psidot_d)`` from standard-mapping gamepad
    axes (mode 2), or None when every stick is in its dead zone."""
    if len(axes) < 4:
        return None

    def dz(a):
        a = max(-1.0, min(1.0, float(a)))
        return 0.0 if abs(a) < pilot.deadzone else a

    lx, ly, rx, ry = (dz(a) for a in axes[:4])
    if lx == 0.0 and ly == 0.0 and rx == 0.0 and ry == 0.0:
        return None
    return (rx * pilot.max_tilt,  # right: roll right (phi > 0 flies -y)
            -ry * pilot.max_tilt,  # up: pitch forward (theta > 0)
            -ly * pilot.max_climb_rate,  # up: climb
            -lx * pilot.max_yaw_rate)  # right: yaw right (psi_dot < 0)


# ------------------------------------------------------ LiveParameters

class LiveParameters(LeafSystem):
    """Live controls polled at the control rate; every change logged.

    .. pydrake_system::
        name: LiveParameters
        output_ports:
        - values (one per slider, in order)
        - selections (one index per selector)
        - button_clicks (clicks per button; with a pilot, the manual and
          centre buttons last)
        - pilot_command (4: phi_d, theta_d, zdot_d, psidot_d)
        - manual (1: 1 while the pilot flies)

    The current values live in the discrete state (updated by a periodic
    unrestricted event every `period`); the log of changes, a tuple of
    ``(t, index, value)``, in an abstract state. `names` says what each
    index is: sliders, selectors, buttons, then the pilot's four axes and
    ``manual``.
    """

    def __init__(self, meshcat, *, sliders: Sequence[LiveSlider] = (),
                 selectors: Sequence[LiveSelector] = (),
                 buttons: Sequence[LiveButton] = (),
                 pilot: PilotParams | None = PilotParams(),
                 period: float = 0.01):
        super().__init__()
        if not period > 0:
            raise ConfigError("live.period", "must be > 0")
        # the controls' values: the Meshcat's `ControlPanel` (only the
        # page's relay writes it), never Meshcat's own controls
        self._inputs = inputs_of(meshcat)
        self.sliders = tuple(sliders)
        self.selectors = tuple(selectors)
        self.pilot = pilot
        buttons = tuple(buttons)
        if pilot is not None:
            buttons += (LiveButton(MANUAL_BUTTON, "KeyM"),
                        LiveButton(CENTER_BUTTON, "Space"))
        self.buttons = buttons
        names = ([s.name for s in self.sliders]
                 + [s.name for s in self.selectors]
                 + [b.name for b in self.buttons])
        if pilot is not None:
            names += list(PILOT_NAMES) + ["manual"]
        if len(set(names)) != len(names):
            raise ConfigError("live", "slider, selector and button names "
                              "must be unique")
        self.names = tuple(names)
        ns, nsel, nb = len(self.sliders), len(self.selectors), len(buttons)
        self._i_sel, self._i_btn = ns, ns + nsel
        self._i_pilot = ns + nsel + nb
        self._i_manual = self._i_pilot + 4
        self._index = {n: i for i, n in enumerate(self.names)}
        self._labels = ([s.name for s in self.sliders]
                        + [s.label for s in self.selectors])
        for button in buttons:
            for target, _ in button.sets:
                if target not in self._index or \
                        self._index[target] >= self._i_btn:
                    raise ConfigError(f"live.{button.name}.sets",
                                      f"'{target}' is no slider or selector")
            if button.cycles and not any(
                    s.name == button.cycles for s in self.selectors):
                raise ConfigError(f"live.{button.name}.cycles",
                                  f"'{button.cycles}' is no selector")
        initial = ([s.value for s in self.sliders]
                   + [float(s.initial) for s in self.selectors]
                   + [0.0] * nb)
        if pilot is not None:
            initial += [0.0] * 5
        self._initial = np.array(initial, float)
        self._add_controls()
        # State: current values (+ the pilot command last logged, 4).
        self.DeclareDiscreteState(np.concatenate(
            [self._initial, np.zeros(4 if pilot else 0)]))
        self.DeclareAbstractState(AbstractValue.Make(()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._poll)
        ticket = {self.xd_ticket()}
        for name, start, size in (
                ("values", 0, ns), ("selections", self._i_sel, nsel),
                ("button_clicks", self._i_btn, nb),
                ("pilot_command", self._i_pilot, 4 if pilot else 0),
                ("manual", self._i_manual, 1 if pilot else 0)):
            if name in ("pilot_command", "manual") and pilot is None:
                continue
            self.DeclareVectorOutputPort(
                name, size, self._slice_output(start, size),
                prerequisites_of_calc=ticket)

    # -- browser controls
    def _add_controls(self) -> None:
        mc = self._inputs
        for s in self.sliders:
            mc.DeleteSlider(s.name, strict=False)
            mc.AddSlider(s.name, s.min, s.max, s.step, s.value,
                         s.decrement_key, s.increment_key)
        for s in self.selectors:
            mc.DeleteSlider(s.label, strict=False)
            mc.AddSlider(s.label, 0.0, float(len(s.choices) - 1), 1.0,
                         float(s.initial), s.decrement_key, s.increment_key)
        for b in self.buttons:
            mc.DeleteButton(b.name, strict=False)
            mc.AddButton(b.name, b.keycode)
        if self.pilot is not None:
            limits = (self.pilot.max_tilt, self.pilot.max_tilt,
                      self.pilot.max_climb_rate, self.pilot.max_yaw_rate)
            for name, lim, (dec, inc) in zip(PILOT_NAMES, limits,
                                             PILOT_KEYS):
                mc.DeleteSlider(name, strict=False)
                mc.AddSlider(name, -lim, lim, lim / self.pilot.keyboard_steps,
                             0.0, dec, inc)

    def _slice_output(self, start, size):
        def calc(context, output):
            output.SetFromVector(
                context.get_discrete_state_vector().value()[start:start
                                                            + size])
        return calc

    # -- the periodic poll
    def _poll(self, context, state):
        mc = self._inputs
        t = context.get_time()
        x = context.get_discrete_state_vector().value().copy()
        changes = []

        def change(i, v):
            if x[i] != v:
                x[i] = v
                changes.append((t, i, float(v)))

        for i, s in enumerate(self.sliders):
            change(i, mc.GetSliderValue(s.name))
        for j, s in enumerate(self.selectors):
            v = mc.GetSliderValue(s.label)
            change(self._i_sel + j,
                   float(min(len(s.choices) - 1, max(0, round(v)))))
        for k, b in enumerate(self.buttons):
            clicks = mc.GetButtonClicks(b.name)
            i = self._i_btn + k
            if clicks == x[i]:
                continue
            change(i, float(clicks))
            for target, value in b.sets:
                j = self._index[target]
                change(j, mc.SetSliderValue(self._labels[j], float(value)))
            if b.cycles:
                j = self._index[b.cycles]
                n = len(self.selectors[j - self._i_sel].choices)
                change(j, mc.SetSliderValue(self._labels[j],
                                            float((x[j] + 1) % n)))
            if b.name == MANUAL_BUTTON:
                change(self._i_manual, 1.0 - x[self._i_manual])
            elif b.name == CENTER_BUTTON:
                for name in PILOT_NAMES:
                    mc.SetSliderValue(name, 0.0)
        if self.pilot is not None:
            self._poll_pilot(mc, t, x, changes, change)
        state.get_mutable_discrete_state().get_mutable_vector(0) \
            .SetFromVector(x)
        if changes:
            log = context.get_abstract_state(0).get_value()
            state.get_mutable_abstract_state(0).set_value(
                log + tuple(changes))

    def _poll_pilot(self, mc, t, x, changes, change):
        p0, logged0 = self._i_pilot, len(self._initial)
        pad = mc.GetGamepad()
        command = (gamepad_command(pad.axes, self.pilot)
                   if pad.index is not None else None)
        if command is None:
            for a, name in enumerate(PILOT_NAMES):
                change(p0 + a, mc.GetSliderValue(name))
                x[logged0 + a] = x[p0 + a]
            return
        if self.pilot.gamepad_takes_over:
            change(self._i_manual, 1.0)
        limits = (self.pilot.max_tilt, self.pilot.max_tilt,
                  self.pilot.max_climb_rate, self.pilot.max_yaw_rate)
        for a, v in enumerate(command):
            x[p0 + a] = v
            # A stick moves continuously: log a change of > 2 % of full.
            if abs(v - x[logged0 + a]) > 0.02 * limits[a]:
                x[logged0 + a] = v
                changes.append((t, p0 + a, float(v)))

    # -- after the run
    def changes(self, root_context) -> tuple:
        """``((t, index, value), ...)`` of this run so far."""
        context = self.GetMyContextFromRoot(root_context)
        return context.get_abstract_state(0).get_value()

    def collect(self, root_context) -> dict:
        """The ``live/*`` log group (see the module docstring)."""
        rows = self.changes(root_context)
        return {
            "live/t": np.array([r[0] for r in rows], float),
            "live/parameter_index": np.array([r[1] for r in rows], int),
            "live/value": np.array([r[2] for r in rows], float),
            "live/names": np.array(self.names, dtype=str),
        }


def value_history(log: dict, name: str, initial: float):
    """``(t, value)`` of one live control from a run's log: its initial
    value at t = 0 and each logged change."""
    names = list(log["live/names"])
    i = names.index(name)
    mask = np.asarray(log["live/parameter_index"]) == i
    t = np.concatenate([[0.0], np.asarray(log["live/t"])[mask]])
    v = np.concatenate([[initial], np.asarray(log["live/value"])[mask]])
    return t, v



def register_live_parameters(station, parameters, *,
                             groups: dict | None = None,
                             docs: dict | None = None) -> None:
    """Puts every control of a `LiveParameters` on the ground station page
    (`station`, a `uavlab.ground_station.GroundStationServer`):
    sliders (min, max, step, value, keys, unit from the name or `docs`),
    selectors (their choices), buttons (their keys); the pilot's sliders
    and buttons in a "manual piloting" group. `groups` maps a control name
    to its group, `docs` a name to ``(doc, unit)``."""
    from uavlab.ground_station import ControlSpec, unit_of

    groups, docs = groups or {}, docs or {}
    for s in parameters.sliders:
        doc, unit = docs.get(s.name, ("", unit_of(s.name)))
        station.add_control(ControlSpec(
            s.name, "slider", group=groups.get(s.name, "tuning"),
            min=s.min, max=s.max, step=s.step, value=s.value, unit=unit,
            doc=doc, keys=(s.decrement_key, s.increment_key)))
    for s in parameters.selectors:
        station.add_control(ControlSpec(
            s.name, "selector", input_name=s.label,
            group=groups.get(s.name, "modes"), min=0,
            max=len(s.choices) - 1, step=1, value=s.initial,
            choices=tuple(s.choices),
            keys=(s.decrement_key, s.increment_key)))
    for b in parameters.buttons:
        pilot_button = b.name in (MANUAL_BUTTON, CENTER_BUTTON)
        station.add_control(ControlSpec(
            b.name, "button",
            group="manual piloting" if pilot_button
            else groups.get(b.name, "commands"), keys=(b.keycode,)))
    if parameters.pilot is not None:
        p = parameters.pilot
        limits = (p.max_tilt, p.max_tilt, p.max_climb_rate, p.max_yaw_rate)
        for name, lim, keys in zip(PILOT_NAMES, limits, PILOT_KEYS):
            station.add_control(ControlSpec(
                name, "slider", group="manual piloting", min=-lim, max=lim,
                step=lim / p.keyboard_steps, value=0.0, unit=unit_of(name),
                doc="the pilot's command while manual (M)", keys=keys))
