"""The live ground station (ch. 2.1.2 and 2.2.2, Figs. 2-3 and 2-4).

``uavlab run <scenario> --live`` paces the simulation at real time and
serves the ground station page (`uavlab.ground_station`: Meshcat's 3-D
view, Plotly live plots, every control below, a map for GPS runs; the
runner makes the `Meshcat` and hands it to the scenario as
``session.meshcat``). This module gives a scenario what the
thesis's Qt ground station and ROS nodes gave, as Drake systems it wires
when ``session.live`` is true:

- `LiveParameters`: the parameter-tuning tab (Fig. 2-3, ``rqt_reconfigure``)
  and the command buttons. Sliders (gains, reference offsets), selectors
  (operation mode, control law: integer sliders with a key each way) and
  buttons (take-off and landing set a selector, "switch control law"
  steps one), read from `inputs_of(meshcat)` (the live Meshcat's
  `ControlPanel`, which only the page's relay writes: nothing sent to
  Meshcat's websocket reaches them, whoever made the Meshcat), are polled in a periodic event at the control rate, so a
  change reaches the output ports, and the controller, within one control
  period. Every change is logged with its simulated time: the run's log
  gets ``live/t``, ``live/parameter_index``, ``live/value`` (one row per
  change) and ``live/names`` (what an index means).
- Manual piloting, the joystick node's safety fallback: keyboard keys nudge
  four pilot sliders (A/D roll, W/S pitch, R/F climb rate, Q/E yaw rate,
  Space centres them, M toggles manual/auto); a browser gamepad (standard
  mapping, mode 2: left stick climb/yaw, right stick pitch/roll) overrides
  them and, when a stick leaves its dead zone, takes over (manual on). The
  gamepad is read by the ground station page (`uavlab.ground_station`:
  ``/api/gamepad``), and its changes are logged in ``live/*`` like the
  keys'.
  `CommandSwitch` passes the pilot's command to the drone while manual.
- `LivePlot`: plots inside the 3-D scene, for a Meshcat without the page
  (``add_tracking_ground_station(..., station=False)``); the page's Plotly
  plots (`tracking_plots`) replace them in ``--live``. Meshcat has
  no plot widget, so a rolling window of chosen signals is drawn as 3-D
  polylines on a vertical panel beside the flight area (time along world x,
  value along world z, auto-scaled; grey grid lines at the scale's nice
  ticks), redrawn at 10 Hz, and each signal's current value is shown in a
  read-out slider in the control panel (named "plot <title>: <signal>",
  with the signal's colour in its name).
- `LiveReference`, `TunableLaw`: a reference shifted by live offsets and
  grounded while landed; a pure control law ``law(state, reference,
  gains)`` whose dataclass gains are overridden by live values, with a
  control-law index to switch laws on the fly.
- `add_tracking_ground_station`: all of the above wired around an AR.Drone
  trajectory-tracking loop (PD (5.13)-(5.15)); the ``tracking`` scenario's
  live mode is one call to it.
- `add_gps_ground_station`: the same flight controls (`flight_controls`,
  `add_flight_loop`, `open_flight_page`, shared with tracking's) around
  gps-fusion's sliding-mode loop (`TunableSlidingMode`: the twisting
  gains and the law live), every estimator's error beside the GPS fix's,
  and the map (Fig. 2-5) of the reference, true, GPS-measured and
  estimated tracks; ``gps-fusion --live`` is one call to it.
- `add_haptic_ground_station`: haptic-teleop's handle keys, gamepad and
  plots (Figs. 4-9 to 4-11).
- `frame_live_view`, `fit_camera`: a live 3-D view framed on the flown
  area as a replay is, the drone enlarged when it would be a speck.
- `LiveDrone` (from `systems.operators.meshcat_drawing`, re-exported):
  the drone drawn at its state for scenes without a SceneGraph.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Box, Rgba
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from systems.controllers.sliding_mode import SlidingModeController
from systems.operators.control_panel import inputs_of
from systems.operators.meshcat_drawing import LiveDrone  # noqa: F401
from uavlab.config import ConfigError

# ------------------------------------------------------------------ specs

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
    (`systems.plants.ardrone.ArDroneParams`, the ROS driver's defaults).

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


# ------------------------------------------------------ small adapters

class CommandSwitch(LeafSystem):
    """The safety fallback: the pilot's command while ``manual`` > 0.5,
    else the autonomous one.

    .. pydrake_system::
        name: CommandSwitch
        input_ports:
        - auto_command
        - pilot_command
        - manual
        output_ports:
        - command
    """

    def __init__(self, size: int = 4):
        super().__init__()
        self._auto = self.DeclareVectorInputPort("auto_command", size)
        self._pilot = self.DeclareVectorInputPort("pilot_command", size)
        self._manual = self.DeclareVectorInputPort("manual", 1)
        self.DeclareVectorOutputPort("command", size, self._calc)

    def _calc(self, context, output):
        manual = self._manual.Eval(context)[0] > 0.5
        port = self._pilot if manual else self._auto
        output.SetFromVector(port.Eval(context))


class LiveReference(LeafSystem):
    """A 9-reference shifted by a live position offset; while ``flying``
    is < 0.5 (landed) its altitude is `ground` and its vertical velocity
    and acceleration zero, so take-off and landing are a step of the
    altitude reference (the AR.Drone's own routines climb/sink at its
    vertical-speed limit).

    .. pydrake_system::
        name: LiveReference
        input_ports:
        - reference (9)
        - offset (3)
        - flying (1)
        output_ports:
        - reference (9)
    """

    def __init__(self, ground: float = 0.0):
        super().__init__()
        self.ground = float(ground)
        self._reference = self.DeclareVectorInputPort("reference", 9)
        self._offset = self.DeclareVectorInputPort("offset", 3)
        self._flying = self.DeclareVectorInputPort("flying", 1)
        self.DeclareVectorOutputPort("reference", 9, self._calc)

    def _calc(self, context, output):
        r = self._reference.Eval(context).copy()
        r[0:3] += self._offset.Eval(context)
        if self._flying.Eval(context)[0] < 0.5:
            r[2] = self.ground
            r[5] = r[8] = 0.0
        output.SetFromVector(r)


@dataclass(frozen=True)
class ControlLaw:
    """A pure law ``law(state, reference, gains) -> command`` (floats) and
    its gains dataclass, e.g. ``pd_position_command`` and `PDGains`."""

    name: str
    law: Callable
    gains: object


class TunableLaw(LeafSystem):
    """Pure control laws with live gains, switched by a law index.

    Every `period` (the control rate) the chosen law is evaluated on the
    sampled state and reference with its gains dataclass's `tunable`
    fields replaced by the ``gains`` input (the live sliders); the command
    is held in discrete state, like the laws' own LeafSystems. A NaN state
    or reference holds the previous command.

    .. pydrake_system::
        name: TunableLaw
        input_ports:
        - state (12)
        - reference (9)
        - gains (one per tunable field)
        - law (1: index into `laws`)
        output_ports:
        - command
    """

    def __init__(self, laws: Sequence[ControlLaw], tunable: Sequence[str],
                 *, command_size: int = 4, period: float = 0.01):
        super().__init__()
        self.laws = tuple(laws)
        self.tunable = tuple(tunable)
        if not self.laws:
            raise ConfigError("live.laws", "needs at least one control law")
        for law in self.laws:
            missing = [f for f in self.tunable
                       if not hasattr(law.gains, f)]
            if missing:
                raise ConfigError(f"live.{law.name}",
                                  f"gains have no field {missing[0]}")
        self._state = self.DeclareVectorInputPort("state", 12)
        self._reference = self.DeclareVectorInputPort("reference", 9)
        self._gains = self.DeclareVectorInputPort("gains", len(self.tunable))
        self._law = self.DeclareVectorInputPort("law", 1)
        self.DeclareDiscreteState(command_size)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareVectorOutputPort(
            "command", command_size, self._copy,
            prerequisites_of_calc={self.xd_ticket()})

    def _update(self, context, discrete_state):
        x = self._state.Eval(context)
        r = self._reference.Eval(context)
        if np.isnan(x).any() or np.isnan(r).any():
            return
        index = int(round(self._law.Eval(context)[0]))
        law = self.laws[min(len(self.laws) - 1, max(0, index))]
        values = self._gains.Eval(context)
        gains = dataclasses.replace(
            law.gains, **{f: float(v) for f, v in zip(self.tunable, values)})
        discrete_state.set_value(np.array(law.law(x.tolist(), r.tolist(),
                                                  gains), float))

    def _copy(self, context, output):
        output.SetFromVector(context.get_discrete_state_vector().value())


# ------------------------------------------------------------ LivePlot

PLOT_COLORS = ((0.85, 0.15, 0.10), (0.10, 0.45, 0.85), (0.10, 0.65, 0.20),
               (0.95, 0.55, 0.10), (0.55, 0.25, 0.75), (0.10, 0.70, 0.75))
COLOR_NAMES = ("red", "blue", "green", "orange", "purple", "cyan")


def nice_ticks(lo: float, hi: float, count: int = 4) -> list[float]:
    """Round tick values (1, 2, 5 x 10^k apart) covering [lo, hi]."""
    span = hi - lo
    if not span > 0:
        return [lo]
    raw = span / count
    k = 10 ** math.floor(math.log10(raw))
    step = min((m * k for m in (1, 2, 5, 10) if m * k >= raw),
               default=10 * k)
    first = math.ceil(lo / step) * step
    return [first + i * step for i in range(int((hi - first) / step) + 1)]


def plot_polyline(times, values, t_now, *, window, lo, hi, width, height):
    """Panel coordinates (u along time, v along value) of one signal."""
    u = (np.asarray(times) - (t_now - window)) / window * width
    v = (np.asarray(values) - lo) / (hi - lo) * height
    return u, v


class LivePlot(LeafSystem):
    """A rolling plot of chosen entries of a vector signal, in the scene.

    Samples every `sample_period` into a window held in discrete state
    (times, then values row by row); redraws every `draw_period` in a
    publish event: one Meshcat polyline per signal on a panel whose
    lower-left corner is at `origin` (time along world x over `width`,
    value along world z over `height`, auto-scaled to the window's range),
    plus read-out sliders with the current values.

    .. pydrake_system::
        name: LivePlot
        input_ports:
        - signal
    """

    def __init__(self, meshcat, *, title: str, size: int,
                 signals: dict[str, int], window: float = 10.0,
                 sample_period: float = 0.05, draw_period: float = 0.1,
                 origin=(-2.0, 3.0, 0.5), width: float = 4.0,
                 height: float = 2.0, readouts: bool = True,
                 readout_range: float = 1e3):
        super().__init__()
        if not signals:
            raise ConfigError("live.plot.signals", "needs >= 1 signal")
        bad = [n for n, i in signals.items() if not 0 <= i < size]
        if bad:
            raise ConfigError(f"live.plot.{bad[0]}",
                              f"index outside the signal's {size} entries")
        self._meshcat = meshcat
        self.title = title
        self.labels = tuple(signals)
        self._columns = np.array(list(signals.values()), int)
        self.samples = int(round(window / sample_period)) + 1
        self.window = window
        self.width, self.height = float(width), float(height)
        self.path = f"/live_plots/{title}"
        self._origin = np.asarray(origin, float)
        self.readout_names = tuple(
            f"plot {title}: {label} ({COLOR_NAMES[i % len(COLOR_NAMES)]})"
            for i, label in enumerate(self.labels)) if readouts else ()
        self._readout_range = float(readout_range)
        self._signal = self.DeclareVectorInputPort("signal", size)
        n, k = self.samples, len(self.labels)
        initial = np.full(n + n * k, np.nan)
        self.DeclareDiscreteState(initial)
        self.DeclarePeriodicDiscreteUpdateEvent(sample_period, 0.0,
                                                self._sample)
        self.DeclarePeriodicPublishEvent(draw_period, 0.0, self._draw)
        self._draw_panel()

    def _draw_panel(self) -> None:
        mc = self._meshcat
        mc.Delete(self.path)
        mc.SetObject(f"{self.path}/panel",
                     Box(self.width, 0.01, self.height),
                     Rgba(1.0, 1.0, 1.0, 0.85))
        mc.SetTransform(f"{self.path}/panel", RigidTransform(
            self._origin + [self.width / 2, 0.02, self.height / 2]))
        corners = np.array([[0, 0], [self.width, 0],
                            [self.width, self.height], [0, self.height],
                            [0, 0]], float)
        mc.SetLine(f"{self.path}/frame", self._to_world(corners[:, 0],
                                                        corners[:, 1]),
                   2.0, Rgba(0.2, 0.2, 0.2, 1.0))
        for name in self.readout_names:
            mc.DeleteSlider(name, strict=False)
            mc.AddSlider(name, -self._readout_range, self._readout_range,
                         1e-3, 0.0)

    def _to_world(self, u, v) -> np.ndarray:
        """3 x N world points of panel coordinates, just in front of it."""
        u, v = np.asarray(u, float), np.asarray(v, float)
        return np.vstack([self._origin[0] + u,
                          np.full(u.shape, self._origin[1] - 0.01),
                          self._origin[2] + v])

    def _sample(self, context, discrete_state):
        n, k = self.samples, len(self.labels)
        x = context.get_discrete_state_vector().value()
        values = self._signal.Eval(context)[self._columns]
        new = np.empty_like(x)
        new[:n - 1] = x[1:n]
        new[n - 1] = context.get_time()
        rows = x[n:].reshape(n, k)
        new_rows = new[n:].reshape(n, k)
        new_rows[:n - 1] = rows[1:]
        new_rows[n - 1] = values
        discrete_state.set_value(new)

    def window_data(self, context):
        """(times (M,), values (M, k)) of the samples held so far."""
        n, k = self.samples, len(self.labels)
        x = context.get_discrete_state_vector().value()
        keep = np.isfinite(x[:n])
        return x[:n][keep], x[n:].reshape(n, k)[keep]

    def _draw(self, context):
        times, values = self.window_data(context)
        if times.size < 2:
            return
        mc = self._meshcat
        finite = values[np.isfinite(values)]
        lo, hi = ((float(finite.min()), float(finite.max()))
                  if finite.size else (-1.0, 1.0))
        if hi - lo < 1e-6:
            lo, hi = lo - 0.5, hi + 0.5
        pad = 0.08 * (hi - lo)
        lo, hi = lo - pad, hi + pad
        t_now = float(times[-1])
        for i, label in enumerate(self.labels):
            u, v = plot_polyline(times, values[:, i], t_now,
                                 window=self.window, lo=lo, hi=hi,
                                 width=self.width, height=self.height)
            ok = np.isfinite(v)
            if ok.sum() >= 2:
                r, g, b = PLOT_COLORS[i % len(PLOT_COLORS)]
                mc.SetLine(f"{self.path}/signal{i}",
                           self._to_world(u[ok], v[ok]), 3.0,
                           Rgba(r, g, b, 1.0))
        ticks = nice_ticks(lo, hi)
        starts = self._to_world([0.0] * len(ticks),
                                [(y - lo) / (hi - lo) * self.height
                                 for y in ticks])
        ends = starts.copy()
        ends[0] += self.width
        mc.SetLineSegments(f"{self.path}/grid", starts, ends, 1.0,
                           Rgba(0.6, 0.6, 0.6, 1.0))
        for name, value in zip(self.readout_names, values[-1]):
            if math.isfinite(value):
                mc.SetSliderValue(name, float(value))


# ------------------------------------------- the tracking ground station

TRACKING_GAINS = ("k_px", "k_dx", "k_py", "k_dy", "k_pz", "k_ppsi")


def regulation_only(law: Callable) -> Callable:
    """The law with the reference's velocity and acceleration zeroed: the
    thesis's set-point PD (5.13) instead of tracking with feed-forward."""
    def regulate(state, reference, gains):
        return law(state, list(reference[:3]) + [0.0] * 6, gains)
    return regulate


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


def _gain_docs(gains, tunable) -> dict:
    """``{gain: (doc, unit)}`` from the gains dataclass's docstring."""
    try:
        from uavlab.config_doc import fields

        found = {f.key: f for f in fields(type(gains))}
        return {name: (found[name].doc, found[name].unit)
                for name in tunable if name in found}
    except Exception:  # noqa: BLE001 - docs are a courtesy
        return {}


def _same_port(a, b) -> bool:
    return (a.get_system() is b.get_system()
            and int(a.get_index()) == int(b.get_index()))


def _flag(names):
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
    relay_status = {"flight": (loop.flying, _flag(FLIGHT_CHOICES)),
                    "control law": (loop.law, _flag(tuple(law_names)))}
    if parameters.pilot is not None:
        relay_status["piloting"] = (parameters.GetOutputPort("manual"),
                                    _flag(("autonomous", "MANUAL (pilot)")))
    relay_status.update(status or {})
    gs.add_relay(builder, meshcat, page, status=relay_status)
    if parameters.pilot is not None:
        page.accept_gamepad(PILOT_GAMEPAD_DOC)
    return page


# Meshcat's camera: a 75 deg vertical field of view; the page's 3-D view
# is about 1.2 times as wide as it is high above a map, 0.7 without one
# (it then fills the left column; a 1600 x 1000 window).
VIEW_FOV_DEG, VIEW_ASPECT, VIEW_ASPECT_NO_MAP = 75.0, 1.2, 0.7


def fit_camera(lower, upper, direction, *, margin: float = 1.1,
               fov_deg: float = VIEW_FOV_DEG, aspect: float = VIEW_ASPECT):
    """(eye, target): looking at the centre of the box [lower, upper]
    from `direction` (target toward eye), at the least distance from
    which every corner of the box is inside the view (times `margin`)."""
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    target = 0.5 * (lower + upper)
    back = np.asarray(direction, float)
    back = back / np.linalg.norm(back)
    forward = -back
    right = np.cross(forward, [0.0, 0.0, 1.0])
    if np.linalg.norm(right) < 1e-9:  # looking straight down
        right = np.array([1.0, 0.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    tan_v = math.tan(math.radians(fov_deg) / 2)
    tan_h = tan_v * aspect
    need = 0.5
    for corner in np.array(np.meshgrid(*zip(lower, upper))).T.reshape(-1, 3):
        c = corner - target
        depth = float(c @ forward)  # beyond the target: positive
        need = max(need, abs(float(c @ right)) / tan_h - depth,
                   abs(float(c @ up)) / tan_v - depth)
    return target + margin * need * back, target


def frame_live_view(meshcat, lower, upper, *, arm_length: float,
                    direction=None, aspect: float = VIEW_ASPECT) -> float:
    """Points `meshcat`'s camera at the box [lower, upper] as a replay is
    framed (its centre, from the south-west above as
    `uavlab.replay.framing_camera`, or from `direction`, a vector from the
    target toward the eye), as close as the whole box allows
    (`fit_camera`), and returns the scale that makes a drone of
    `arm_length` visible in it (`uavlab.replay.visible_scale`)."""
    from uavlab.replay import framing_camera, visible_scale

    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    if direction is None:
        eye, target = framing_camera(lower, upper)
        direction = eye - target
    eye, target = fit_camera(lower, upper, direction, aspect=aspect)
    meshcat.SetCameraPose(eye, target)
    # the view's width at the target, as a scene's span: the drone's
    # two arms at least 1/15 of it (the page's view is ~500 px wide)
    width = (2.0 * float(np.linalg.norm(eye - target)) * aspect
             * math.tan(math.radians(VIEW_FOV_DEG) / 2))
    return visible_scale(width, arm_length, fraction=1 / 15)


def position_plot(T: int, R: int, estimates=(), *,
                  title: str = "Position and reference (Figs. 4-5, 4-6)",
                  min_spans=(0.1, 0.1, 0.2), note: str = ""):
    """x, y, z rows: the truth at `T`, each ``(label, index)`` of
    `estimates` dotted, the reference at `R` dashed."""
    from uavlab.ground_station import PlotRow, PlotSpec, Trace

    rows = []
    for i, axis in enumerate("xyz"):
        traces = [Trace(f"{axis} true", T + i, color="#ff7f0e")]
        for k, (label, index) in enumerate(estimates):
            traces.append(Trace(f"{axis} {label}", index + i, dash="dot",
                                color=("#2ca02c", "#d62728", "#9467bd",
                                       "#8c564b")[k % 4]))
        traces.append(Trace(f"{axis} reference", R + i, dash="dash",
                            color="#1f77b4"))
        rows.append(PlotRow(f"{axis} [m]", traces, min_span=min_spans[i]))
    return PlotSpec("position", title, rows, note=note)


def tracking_error_plot(T: int, R: int, *, title: str, min_span=0.05):
    from uavlab.ground_station import PlotRow, PlotSpec, Trace

    return PlotSpec("tracking_error", title, [PlotRow("error [m]", [
        Trace(f"e_{a}", ((T + i, 1.0), (R + i, -1.0)))
        for i, a in enumerate("xyz")], min_span=min_span)])


def attitude_plot(T: int, phi_d: int, theta_d: int, psi_d=None, *,
                  title: str = "Attitude and its commands"):
    from uavlab.ground_station import PlotRow, PlotSpec, Trace

    deg = 180.0 / math.pi
    yaw = [Trace("ψ", T + 5, deg, color="#2ca02c")]
    if psi_d is not None:
        yaw.append(Trace("ψ_d", psi_d, deg, "dash", "#7f7f7f"))
    return PlotSpec("attitude", title, [
        PlotRow("roll φ [deg]", [Trace("φ", T + 3, deg, color="#d62728"),
                                 Trace("φ_d", phi_d, deg, "dash",
                                       "#7f7f7f")], min_span=2.0),
        PlotRow("pitch θ [deg]", [Trace("θ", T + 4, deg, color="#1f77b4"),
                                  Trace("θ_d", theta_d, deg, "dash",
                                        "#7f7f7f")], min_span=2.0),
        PlotRow("yaw ψ [deg]", yaw, min_span=2.0)])


def tracking_plots(estimated: bool):
    """The page's plots of a tracking ground station (on the 37-vector
    [truth (12), feedback (12), reference (9), command (4)])."""
    from uavlab.ground_station import PlotRow, PlotSpec, Trace

    T, F, R, C = 0, 12, 24, 33
    deg = 180.0 / math.pi
    position = position_plot(
        T, R, [("estimated", F)] if estimated else (),
        note="z axis spans >= 0.2 m: millimetre offsets are not magnified.")
    attitude = attitude_plot(T, C + 0, C + 1)
    commands = PlotSpec("commands", "Autopilot commands (Fig. 4-8)", [
        PlotRow("tilt [deg]", [Trace("φ_d roll", C + 0, deg),
                               Trace("θ_d pitch", C + 1, deg)],
                min_span=2.0),
        PlotRow("ż_d [m/s]", [Trace("ż_d climb rate", C + 2,
                                    color="#2ca02c")], min_span=0.1),
        PlotRow("ψ̇_d [deg/s]", [Trace("ψ̇_d yaw rate", C + 3, deg,
                                      color="#9467bd")], min_span=5.0)])
    error = tracking_error_plot(
        T, R, title="Tracking error, true - reference (Fig. 4-7)")
    plots = [position, error, attitude, commands]
    if estimated:
        plots.insert(2, PlotSpec(
            "estimator_error", "Estimator error, estimate - true", [
                PlotRow("error [m]", [
                    Trace(f"{a} error", ((F + i, 1.0), (T + i, -1.0)))
                    for i, a in enumerate("xyz")], min_span=0.02)]))
    return plots


def add_tracking_ground_station(builder, meshcat, *, state_port,
                                reference_port, command_port, gains,
                                tunable: Sequence[str] = TRACKING_GAINS,
                                pilot: PilotParams = PilotParams(),
                                replaces=None,
                                show_drone: bool = True,
                                truth_port=None, station=True,
                                title: str = "tracking",
                                duration: float | None = None,
                                thesis: str = "") -> GroundStation:
    """The live ground station around an AR.Drone tracking loop.

    Adds sliders for the PD gains (5.13)-(5.15) in `tunable` (each from 0
    to 4x its configured value) and x/y/z reference offsets (+-2 m), a
    control-law selector (0: PD with feed-forward, 1: set-point PD (5.13))
    and a Switch control law (C) button stepping it, a flight selector
    driven by Take off (T) / Land (L) buttons, the manual-piloting
    fallback, and the plots. Connects `state_port` (12, what the
    controller reads) and `reference_port` (9) to it and its command to
    `command_port` (the drone's 4-input); `replaces`, the output port of
    the scenario's own controller already connected to `command_port`, is
    disconnected from it first.

    `station`: True (default) puts every control and the plots (position
    and reference, tracking error, estimator error when `truth_port`, the
    true state, differs from `state_port`, attitude, commands) on the
    ground station page of `meshcat` (`uavlab.ground_station`); a
    `GroundStationServer` uses that one; False draws the two in-scene
    `LivePlot` panels of Meshcat instead (no page).
    """
    from pydrake.systems.primitives import Multiplexer

    from systems.controllers.pd import pd_position_command

    if replaces is not None:
        builder.Disconnect(replaces, command_port)
    period = getattr(gains, "period", 0.01)
    gain_sliders = []
    for name in tunable:
        v = float(getattr(gains, name))
        top = max(4.0 * v, 1.0)
        gain_sliders.append(LiveSlider(name, 0.0, top, v, step=top / 400))
    law_names = ("PD + feed-forward", "set-point PD (5.13)")
    sliders, selectors, buttons = flight_controls(gain_sliders, law_names)
    loop = add_flight_loop(builder, meshcat, reference_port,
                           sliders=sliders, selectors=selectors,
                           buttons=buttons, n_gains=len(tunable),
                           pilot=pilot, period=period)
    parameters, reference = loop.parameters, loop.reference

    controller = builder.AddSystem(TunableLaw(
        [ControlLaw("PD + feed-forward", pd_position_command, gains),
         ControlLaw("set-point PD (5.13)",
                    regulation_only(pd_position_command), gains)],
        tunable, period=period))
    controller.set_name("live_controller")
    builder.Connect(state_port, controller.GetInputPort("state"))
    builder.Connect(reference.GetOutputPort("reference"),
                    controller.GetInputPort("reference"))
    builder.Connect(loop.gains, controller.GetInputPort("gains"))
    builder.Connect(loop.law, controller.GetInputPort("law"))

    switch = builder.AddSystem(CommandSwitch(4))
    switch.set_name("live_command_switch")
    builder.Connect(controller.GetOutputPort("command"),
                    switch.GetInputPort("auto_command"))
    builder.Connect(parameters.GetOutputPort("pilot_command"),
                    switch.GetInputPort("pilot_command"))
    builder.Connect(parameters.GetOutputPort("manual"),
                    switch.GetInputPort("manual"))
    builder.Connect(switch.GetOutputPort("command"), command_port)

    plots = []
    page = None
    if station is not False:
        from uavlab import ground_station as gs

        page = open_flight_page(
            builder, meshcat, loop, station, title=title, duration=duration,
            thesis=thesis, law_names=law_names,
            gain_group="gains (5.13)-(5.15)",
            docs=_gain_docs(gains, tunable))
        truth = truth_port if truth_port is not None else state_port
        estimated = not _same_port(truth, state_port)
        mux = builder.AddSystem(Multiplexer([12, 12, 9, 4]))
        mux.set_name("station_signals")
        for i, port in enumerate((truth, state_port,
                                  reference.GetOutputPort("reference"),
                                  switch.GetOutputPort("command"))):
            builder.Connect(port, mux.get_input_port(i))
        for plot in tracking_plots(estimated):
            plots.append(gs.add_plot(builder, page, mux.get_output_port(0),
                                     plot))
        meshcat.SetCameraPose(np.array([-2.2, -3.2, 2.4]),
                              np.array([0.0, 0.0, 1.0]))
    else:
        mux = builder.AddSystem(Multiplexer([12, 9]))
        builder.Connect(state_port, mux.get_input_port(0))
        builder.Connect(reference.GetOutputPort("reference"),
                        mux.get_input_port(1))
        position_plot_ = builder.AddSystem(LivePlot(
            meshcat, title="position", size=21,
            signals={"x": 0, "x_ref": 12, "z": 2, "z_ref": 14, "y": 1,
                     "y_ref": 13},
            origin=(-2.0, 3.0, 0.3)))
        builder.Connect(mux.get_output_port(0),
                        position_plot_.GetInputPort("signal"))
        command_plot = builder.AddSystem(LivePlot(
            meshcat, title="command", size=4,
            signals={"phi_d": 0, "theta_d": 1, "zdot_d": 2, "psidot_d": 3},
            origin=(-2.0, 3.0, 2.6)))
        builder.Connect(switch.GetOutputPort("command"),
                        command_plot.GetInputPort("signal"))
        plots = [position_plot_, command_plot]
        # Look at the flight area and, behind it, the two plot panels.
        meshcat.SetCameraPose(np.array([0.0, -6.0, 3.0]),
                              np.array([0.0, 1.5, 1.4]))
    drone = None
    if show_drone:
        drone = builder.AddSystem(LiveDrone(meshcat))
        builder.Connect(truth_port if truth_port is not None
                        else state_port, drone.GetInputPort("state"))
    return GroundStation(parameters, reference, controller, switch,
                         plots, drone, page)


# ----------------------------------------- the gps-fusion ground station

# The twisting gains of (4.4)-(4.6), (4.28) on the page; k1 and k2 act on
# x and y (with the embedded altitude PD, ``vertical="external"``, the z
# channel is feed-forward only and its gains unused).
SLIDING_GAINS = ("k1 (x, y) [1/s]", "k2 (x, y) [1/s]", "r1 [m/s^2]",
                 "r2 [m/s^2]", "epsilon [m]")
SLIDING_GAIN_DOCS = {
    SLIDING_GAINS[0]: ("sigma = e + k1 int(e), (4.4) (Table 4.1)", "1/s"),
    SLIDING_GAINS[1]: ("damping of sigma_dot, (4.6)", "1/s"),
    SLIDING_GAINS[2]: ("gain of sat(sigma/epsilon), > r2 + a (4.17)",
                       "m/s^2"),
    SLIDING_GAINS[3]: ("gain of sat(sigma_dot/epsilon), > a (4.13)",
                       "m/s^2"),
    SLIDING_GAINS[4]: ("saturation width replacing sgn, (4.28)", "m"),
}
SLIDING_LAWS = ("twisting", "super_twisting")
ESTIMATOR_LABELS = {"ekf": "EKF", "pf": "PF", "bias_ekf": "bias EKF",
                    "pf_bias": "bias PF"}
# the gps-fusion figures' colours (tab: palette), on the page and the map
ESTIMATOR_COLORS = {"ekf": "#d62728", "pf": "#2ca02c",
                    "bias_ekf": "#9467bd", "pf_bias": "#8c564b"}


class TunableSlidingMode(SlidingModeController):
    """`SlidingModeController` (4.4)-(4.21) whose twisting gains and
    law come from input ports (the live sliders and selector).

    Every control period the configured `SlidingModeParams` are
    replaced by the inputs (``gains``: k1 and k2 of x and y, r1, r2,
    epsilon; ``law``: 0 twisting, 1 super-twisting, with its
    configured gains) and the law of the parent runs on them, so the
    command is a function of the inputs and the controller's own
    state only. Switching law keeps int(e); super-twisting's integral
    v starts where it was.

    .. pydrake_system::
        name: TunableSlidingMode
        input_ports:
        - estimated_state
        - reference
        - angle_offset (optional)
        - gains (5)
        - law (1)
        output_ports:
        - attitude_command
        - attitude_setpoint
        - ardrone_command
        - virtual_control
    """

    def __init__(self, params):
        super().__init__(params)
        self.configured = params
        self._gains_in = self.DeclareVectorInputPort(
            "gains", len(SLIDING_GAINS))
        self._law_in = self.DeclareVectorInputPort("law", 1)
        self._key = None

    def params_for(self, gains, law_index):
        """The `SlidingModeParams` of these input values."""
        base = self.configured
        k1, k2, r1, r2, eps = (float(g) for g in gains)
        tw = base.twisting
        law = SLIDING_LAWS[min(len(SLIDING_LAWS) - 1,
                               max(0, int(round(float(law_index)))))]
        return dataclasses.replace(
            base, law=law, twisting=dataclasses.replace(
                tw, k1=(k1, k1, tw.k1[2]), k2=(k2, k2, tw.k2[2]),
                r1=max(0.0, r1), r2=max(0.0, r2),
                epsilon=max(eps, 1e-3)))

    def _update(self, context, discrete_state):
        key = (tuple(self._gains_in.Eval(context)),
               float(self._law_in.Eval(context)[0]))
        if key != self._key:  # rebuilt (and validated) on a change only
            self._key, self.params = key, self.params_for(*key)
        super()._update(context, discrete_state)


def gps_plots(estimators: Sequence[str], feedback: str, *, hover: float):
    """The page's plots of the gps-fusion ground station, on the vector
    [truth (12), feedback (12), reference (9), set-point (5),
    thrust-torque (4), each estimator's state (12), GPS error (3), GPS
    valid (1)]."""
    from uavlab.ground_station import PlotRow, PlotSpec, Trace

    T, F, R, C, U, E = 0, 12, 24, 33, 38, 42
    G = E + 12 * len(estimators)
    V = G + 3
    deg = 180.0 / math.pi
    fb = ESTIMATOR_LABELS.get(feedback, feedback)
    position = position_plot(
        T, R, [] if feedback == "truth" else [(f"{fb} (feedback)", F)],
        title=f"Position, reference and the {fb} feedback "
              "(Figs. 3-6, 3-10)", min_spans=(0.5, 0.5, 0.5))
    rows = []
    for i, axis in enumerate("xyz"):
        traces = [Trace(f"{axis} {ESTIMATOR_LABELS.get(n, n)}",
                        ((E + 12 * k + i, 1.0), (T + i, -1.0)),
                        color=ESTIMATOR_COLORS.get(n, ""))
                  for k, n in enumerate(estimators)]
        traces.append(Trace(f"{axis} GPS fix", G + i, dash="dot",
                            color="#999999"))
        rows.append(PlotRow(f"{axis} error [m]", traces, min_span=0.5))
    rows.append(PlotRow("GPS fix (1 valid, 0 lost)",
                        [Trace("GPS valid", V, color="#1d232b")],
                        min_span=1.0))
    estimator_error = PlotSpec(
        "estimator_error", "Estimator position error, estimate - true "
        "(Figs. 3-4, 3-11), and the GPS fix's error", rows,
        note="All estimators run on the same measurements; the feedback "
             f"one ({fb}) closes the loop.")
    error = tracking_error_plot(
        T, R, title="Tracking error, true - reference (Fig. 3-7)",
        min_span=0.2)
    attitude = attitude_plot(T, C + 0, C + 1, C + 2,
                             title="Orientation and its set-point "
                                   "(Fig. 3-5)")
    commands = PlotSpec("commands", "Sliding-mode set-point (4.18)-(4.21) "
                        "and the embedded PD's thrust", [
                            PlotRow("tilt [deg]", [
                                Trace("φ_d roll", C + 0, deg),
                                Trace("θ_d pitch", C + 1, deg)],
                                min_span=2.0),
                            PlotRow("thrust T [N]", [
                                Trace("T", U + 0, color="#2ca02c"),
                                Trace("hover m g", (), offset=hover,
                                      dash="dot", color="#7f7f7f")],
                                min_span=1.0)])
    return [position, estimator_error, error, attitude, commands]


def add_gps_ground_station(builder, meshcat, handles, *, config,
                           station=True) -> GroundStation:
    """The live ground station of ``gps-fusion`` (ch. 3, 4.3.1).

    `handles`: `diagrams.gps_fusion.GpsFusionHandles`; `config`: the
    scenario's `GpsFusionConfig` (``controller``, ``estimator``,
    ``reference``, ``quadrotor``, ``duration``, ``map_origin``).

    The scenario's sliding-mode controller is removed and a
    `TunableSlidingMode` on the same feedback takes its place (the
    handles' ``controller`` is stale afterwards: use the returned
    ``controller``), on a `LiveReference` that the shadow controller
    reads too. The page has the twisting gains, reference offsets (+-5 m),
    the law selector and switch, take-off and landing (a landed
    reference holds z = 0: the embedded altitude PD sets it down) —
    no manual piloting: the outdoor platform's set-point is an attitude
    and an altitude, not the AR.Drone's stick command; the plots of
    `gps_plots`; the map (Fig. 2-5) with the reference, true, GPS-measured
    and every estimator's track on geodetic axes around
    ``config.map_origin``; the status of the flight, the law and the GPS
    fix. The 3-D view shows the drone (enlarged to be seen) and the
    planned path, framed like a replay."""
    from pydrake.systems.primitives import Multiplexer

    from systems.references import make_reference
    from uavlab import ground_station as gs

    c, h = config, handles
    smc = c.controller
    law = SLIDING_LAWS.index(smc.law) if smc.law in SLIDING_LAWS else 0
    gain_values = (smc.twisting.k1[0], smc.twisting.k2[0], smc.twisting.r1,
                   smc.twisting.r2, smc.twisting.epsilon)
    gain_sliders = []
    for name, v in zip(SLIDING_GAINS, gain_values):
        low = 0.05 if name.startswith("epsilon") else 0.0
        top = max(4.0 * float(v), 1.0)
        gain_sliders.append(LiveSlider(name, low, top, float(v),
                                       step=top / 400))
    sliders, selectors, buttons = flight_controls(
        gain_sliders, SLIDING_LAWS, law=law, offset_range=5.0,
        offset_step=0.1)
    source = h.reference.GetOutputPort("reference")
    loop = add_flight_loop(builder, meshcat, source, sliders=sliders,
                           selectors=selectors, buttons=buttons,
                           n_gains=len(SLIDING_GAINS), pilot=None,
                           period=smc.period)
    flown = loop.reference.GetOutputPort("reference")

    state = h.plant.GetOutputPort("state")
    feedback = (state if c.estimator == "truth"
                else h.estimators[c.estimator]["estimated_state"])
    builder.RemoveSystem(h.controller)
    controller = builder.AddSystem(TunableSlidingMode(smc))
    controller.set_name("live_sliding_mode")
    builder.Connect(feedback, controller.GetInputPort("estimated_state"))
    builder.Connect(flown, controller.GetInputPort("reference"))
    builder.Connect(loop.gains, controller.GetInputPort("gains"))
    builder.Connect(loop.law, controller.GetInputPort("law"))
    builder.Connect(controller.GetOutputPort("attitude_setpoint"),
                    h.attitude.GetInputPort("setpoint"))
    builder.Disconnect(source, h.shadow.GetInputPort("reference"))
    builder.Connect(flown, h.shadow.GetInputPort("reference"))

    result = GroundStation(loop.parameters, loop.reference, controller,
                           None, command_output="attitude_setpoint")
    if station is False:
        return result
    s = h.sensors
    fb = ESTIMATOR_LABELS.get(c.estimator, c.estimator)
    page = open_flight_page(
        builder, meshcat, loop, station,
        title=f"gps-fusion: {smc.law} on {fb} feedback",
        duration=c.duration,
        thesis="ch. 3, 4.3.1: EKF/PF on GPS, sliding mode (4.4)-(4.21)",
        law_names=SLIDING_LAWS,
        gain_group="twisting gains (4.4)-(4.6), (4.28)",
        docs=SLIDING_GAIN_DOCS,
        status={"GPS": (s["position_fix_valid"], _flag(("lost", "fix")))})
    page.add_note("Super-twisting runs its configured gains; the sliders "
                  "tune the twisting law. Land sets the reference to the "
                  "ground; Take off climbs back to it.")
    names = tuple(h.estimators)
    sizes = [12, 12, 9, 5, 4] + [12] * len(names) + [3, 1]
    mux = builder.AddSystem(Multiplexer(sizes))
    mux.set_name("station_signals")
    ports = ([state, feedback, flown,
              controller.GetOutputPort("attitude_setpoint"),
              h.attitude.GetOutputPort("thrust_torque")]
             + [h.estimators[n]["estimated_state"] for n in names]
             + [s["gps_error"], s["position_fix_valid"]])
    for i, port in enumerate(ports):
        builder.Connect(port, mux.get_input_port(i))
    hover = c.quadrotor.mass * c.quadrotor.gravity
    result.plots = [gs.add_plot(builder, page, mux.get_output_port(0), plot)
                    for plot in gps_plots(names, c.estimator, hover=hover)]

    # The map (Fig. 2-5): the GPS fix with its valid flag (4 entries).
    tracks = [gs.MapTrack("reference", "reference", color="#1f77b4"),
              gs.MapTrack("true", "true", color="#ff7f0e"),
              gs.MapTrack("GPS fixes", "measured", color="#7f7f7f",
                          mode="markers")]
    tracks += [gs.MapTrack(ESTIMATOR_LABELS.get(n, n), "estimated",
                           color=ESTIMATOR_COLORS.get(n, ""))
               for n in names]
    page.add_map(c.map_origin, tracks)
    fix = builder.AddSystem(Multiplexer([3, 1]))
    fix.set_name("station_gps_fix")
    builder.Connect(s["position_fix"], fix.get_input_port(0))
    builder.Connect(s["position_fix_valid"], fix.get_input_port(1))
    track_ports = {"reference": flown, "true": state,
                   "GPS fixes": fix.get_output_port(0)}
    track_ports.update({ESTIMATOR_LABELS.get(n, n):
                        h.estimators[n]["estimated_state"] for n in names})
    probe = builder.AddSystem(gs.MapProbe(
        page, sizes={k: p.size() for k, p in track_ports.items()},
        period=0.2))
    probe.set_name("station_map")
    for name, port in track_ports.items():
        builder.Connect(port, gs.map_port(probe, name))
    result.plots.append(probe)
    result.station = page

    # The 3-D view: the planned path from the ground up, framed like a
    # replay, and the drone enlarged to be seen at that distance.
    ref = make_reference(c.reference)
    times = np.linspace(0.0, c.duration, 400)
    path = np.array([ref.evaluate(float(t))[0] for t in times], float)
    meshcat.SetLine("/reference", path.T, 2.0, Rgba(0.12, 0.47, 0.71, 1.0))
    lower, upper = path.min(axis=0), path.max(axis=0)
    lower[2] = max(0.0, lower[2] - 1.0)  # a little ground under the path
    arm = c.quadrotor.arm_length
    scale = frame_live_view(meshcat, lower, upper, arm_length=arm)
    result.drone = builder.AddSystem(LiveDrone(meshcat, arm_length=arm))
    result.drone.set_name("live_drone")
    builder.Connect(state, result.drone.GetInputPort("state"))
    if scale > 1.0:
        result.drone.set_scale(scale)
        page.add_note(f"3-D view: the drone is drawn x{scale:.2g} to be "
                      "seen.")
    return result


# ------------------------------------------- the haptic ground station

HAPTIC_DRONE_ARM = 0.18  # `LiveDrone`'s default arm, the AR.Drone's [m]

def add_haptic_ground_station(builder, meshcat, handles, live_handle, *,
                              config, title: str = "haptic-teleop"):
    """The page of ``haptic-teleop --live`` (4.5.2): the Falcon's handle
    keys (`systems.operators.meshcat_handle.KEYS`) as buttons, and plots
    of the drone's position toward the wall (Fig. 4-9), the feedback
    force (Fig. 4-10), the wall distance and the commands (Fig. 4-11).
    `handles`: `diagrams.haptic_teleop.HapticTeleopHandles`; `live_handle`
    the `LiveHandle` (its `handle` the person's MeshcatHandle)."""
    from pydrake.systems.primitives import Multiplexer

    from systems.operators import meshcat_handle as mh
    from uavlab import ground_station as gs

    page = gs.open_station(meshcat, title, duration=config.duration,
                           thesis="ch. 4.4, 4.5.2: force feedback (4.27)")
    for name, key, axis, sign in mh.KEYS:
        page.add_control(gs.ControlSpec(
            name, "button", group="handle (Falcon) from the keyboard",
            keys=(key,), doc=f"moves the hand point "
            f"{1000 * live_handle.handle.params.step:g} mm"))
    page.add_control(gs.ControlSpec(
        mh.RELEASE[0], "button", group="handle (Falcon) from the keyboard",
        keys=(mh.RELEASE[1],), doc="hand point back to the centre"))
    page.add_note("Keys W/S A/D R/F move the hand point; the arm impedance "
                  "couples it to the handle, whose force feedback pushes "
                  "back near the wall.")
    reach = 100 * live_handle.handle.params.reach
    page.accept_gamepad(f"right stick: hand point forward/back (up: toward "
                        f"the wall) and left/right, left stick: up/down; a "
                        f"full stick is {reach:g} cm")
    gs.add_relay(builder, meshcat, page)
    mux = builder.AddSystem(Multiplexer([12, 10, 3, 4, 3]))
    mux.set_name("station_signals")
    for i, port in enumerate((
            handles.plant.GetOutputPort("state"),
            handles.haptic_signals.get_output_port(0),
            handles.obstacle_signals.get_output_port(0),
            handles.controller.GetOutputPort("command"),
            live_handle.handle.GetOutputPort("hand_point"))):
        builder.Connect(port, mux.get_input_port(i))
    S, H, O, C, P = 0, 12, 22, 25, 29
    Tr, Row, Plot = gs.Trace, gs.PlotRow, gs.PlotSpec
    deg = 180.0 / math.pi
    face = config.wall.face_x
    hull = config.contact.hull_radius
    f_max = config.device.max_force
    plots = [
        Plot("position", "Position toward the wall (Fig. 4-9)", [
            Row("x toward the wall [m]", [
                Tr("drone x", S + 0, color="#1f77b4"),
                Tr("wall face", (), offset=face, color="#1d232b"),
                Tr("hull touches the wall", (), offset=face - hull,
                   dash="dot", color="#d62728")], min_span=0.5),
            Row("y, z [m]", [Tr("y", S + 1, color="#ff7f0e"),
                             Tr("z", S + 2, color="#2ca02c")],
                min_span=0.5)]),
        Plot("force", f"Haptic feedback force (Fig. 4-10), limit "
             f"{f_max:g} N", [
                 Row("force [N]", [Tr("F_x (toward the wall)", H + 3),
                                   Tr("F_y", H + 4), Tr("F_z", H + 5),
                                   Tr("repulsive term", H + 6, scale=-1.0,
                                      dash="dash")], min_span=1.0)]),
        Plot("distance", "Wall distance d", [
            Row("d [m]", [Tr("true d", O + 0, color="#1d232b"),
                          Tr("d used", O + 1, dash="dash",
                             color="#1f77b4"),
                          Tr("safe distance d_s", (),
                             offset=config.haptic.safe_distance, dash="dot",
                             color="#2ca02c")], min_span=0.5)]),
        Plot("handle", "Handle and hand point", [
            Row("x [cm]", [Tr("handle x_h", H + 0, scale=100.0),
                           Tr("hand point", P + 0, scale=100.0,
                              dash="dash")], min_span=2.0)]),
        Plot("commands", "UAV control inputs (Fig. 4-11)", [
            Row("tilt [deg]", [Tr("θ_d (toward the wall)", C + 1, deg),
                               Tr("φ_d", C + 0, deg)], min_span=2.0),
            Row("ż_d [m/s]", [Tr("ż_d", C + 2, color="#2ca02c")],
                min_span=0.1)]),
    ]
    probes = [gs.add_plot(builder, page, mux.get_output_port(0), plot)
              for plot in plots]
    # The room, framed as a replay is (`frame_live_view`): along x from
    # the wall's back face to where the repulsive force holds a hands-off
    # drone (d = d_s) or the start, whichever is farther; the wall's width
    # and height; seen from behind the pilot's side, above, so that the
    # wall's face and the gap to it show.
    wall = config.wall
    back = min(config.start[0], face - config.haptic.safe_distance) - 0.3
    lower = [back, wall.center_y - 0.5 * wall.width, 0.0]
    upper = [face + wall.thickness, wall.center_y + 0.5 * wall.width,
             max(wall.height, config.start[2] + 0.5)]
    scale = frame_live_view(meshcat, lower, upper,
                            arm_length=HAPTIC_DRONE_ARM,
                            direction=(-1.0, -0.8, 0.7),
                            aspect=VIEW_ASPECT_NO_MAP)
    if scale > 1.0 and live_handle.drone is not None:
        live_handle.drone.set_scale(scale)
        page.add_note(f"3-D view: the drone is drawn x{scale:.2g} to be "
                      "seen.")
    return page, probes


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
