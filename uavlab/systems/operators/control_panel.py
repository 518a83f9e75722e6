"""The live controls' values, kept out of reach of Meshcat's websocket.

Drake's Meshcat server takes a websocket from any page in the user's
browser (it checks no token, ``Host`` or ``Origin``), and every slider,
button and gamepad message on it changes what ``Meshcat.GetSliderValue``,
``GetButtonClicks`` and ``GetGamepad`` return. A `ControlPanel` has that
part of Meshcat's API (what the live systems read their inputs through:
`uavlab.live.controls.LiveParameters`, `uavlab.systems.operators.meshcat_handle`) but
keeps the values itself: only the program holding it changes them (in
``--live``, the ground station's relay, with what the token-checked page
posted), so nothing a browser sends to Meshcat reaches the run. Meshcat
stays the 3-D view.

A slider's value is clamped to its range, then rounded to its step
(``round(v / step) * step``, halves away from zero), as Meshcat does.

`inputs_of` is what a live system reads its inputs from: the panel
attached to its Meshcat, attached on the first call (`attach_panel`), so
no live system ever reads Meshcat's own controls, whoever made the
Meshcat (`uavlab.ground_station.live_meshcat`, a test, a notebook).
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Gamepad:
    """A gamepad state as ``Meshcat.GetGamepad`` returns it (index None:
    no gamepad)."""

    index: int | None = None
    button_values: list = field(default_factory=list)
    axes: list = field(default_factory=list)


@dataclass
class _Slider:
    min: float
    max: float
    step: float
    value: float


def _round_half_away(x: float) -> float:
    return math.copysign(math.floor(abs(x) + 0.5), x)


class ControlPanel:
    """Sliders, buttons and a gamepad, with Meshcat's method names."""

    def __init__(self):
        self._sliders: dict[str, _Slider] = {}
        self._clicks: dict[str, int] = {}
        self._gamepad = Gamepad()

    # -- sliders
    def AddSlider(self, name: str, min: float, max: float, step: float,
                  value: float, decrement_keycode: str = "",
                  increment_keycode: str = "") -> float:
        """Adds slider `name` (the keycodes are the page's, not used
        here); returns its value. Raises if `name` is a control."""
        if name in self._sliders or name in self._clicks:
            raise ValueError(f"control '{name}' already exists")
        if not (step > 0 and max >= min):
            raise ValueError(f"slider '{name}': needs step > 0, max >= min")
        self._sliders[name] = _Slider(float(min), float(max), float(step),
                                      float(min))
        return self.SetSliderValue(name, value)

    def SetSliderValue(self, name: str, value: float) -> float:
        """Sets slider `name` (clamped, rounded to its step); returns the
        value it now has."""
        s = self._slider(name)
        v = min(s.max, max(s.min, float(value)))
        s.value = _round_half_away(v / s.step) * s.step
        return s.value

    def GetSliderValue(self, name: str) -> float:
        return self._slider(name).value

    def DeleteSlider(self, name: str, strict: bool = True) -> None:
        if self._sliders.pop(name, None) is None and strict:
            raise ValueError(f"no slider '{name}'")

    def _slider(self, name: str) -> _Slider:
        try:
            return self._sliders[name]
        except KeyError:
            raise ValueError(f"no slider '{name}'") from None

    # -- buttons
    def AddButton(self, name: str, keycode: str = "") -> None:
        """Adds button `name`, or resets its clicks to 0 (as Meshcat)."""
        if name in self._sliders:
            raise ValueError(f"control '{name}' already exists")
        self._clicks[name] = 0

    def Click(self, name: str) -> None:
        """One click of button `name` (the page's, through the relay)."""
        if name not in self._clicks:
            raise ValueError(f"no button '{name}'")
        self._clicks[name] += 1

    def GetButtonClicks(self, name: str) -> int:
        try:
            return self._clicks[name]
        except KeyError:
            raise ValueError(f"no button '{name}'") from None

    def DeleteButton(self, name: str, strict: bool = True) -> None:
        if self._clicks.pop(name, None) is None and strict:
            raise ValueError(f"no button '{name}'")

    # -- the gamepad
    def SetGamepad(self, index: int | None, axes=(),
                   button_values=()) -> None:
        """The newest gamepad state (index None: the gamepad is gone)."""
        self._gamepad = Gamepad(
            None if index is None else int(index),
            [float(v) for v in button_values], [float(v) for v in axes])

    def GetGamepad(self) -> Gamepad:
        return self._gamepad


# id(meshcat) -> (a weak reference to it, its panel)
_PANELS: dict[int, tuple] = {}


def attach_panel(meshcat) -> ControlPanel:
    """The `ControlPanel` of `meshcat`: the one attached to it, else a new
    one, attached (idempotent; the panel lives as long as `meshcat`)."""
    entry = _PANELS.get(id(meshcat))
    if entry is not None and entry[0]() is meshcat:
        return entry[1]
    panel = ControlPanel()
    key = id(meshcat)

    def forget(ref):
        if _PANELS.get(key, (None,))[0] is ref:
            del _PANELS[key]

    _PANELS[key] = (weakref.ref(meshcat, forget), panel)
    return panel


def inputs_of(meshcat) -> ControlPanel:
    """What a live system reads its controls from: the `ControlPanel` of
    `meshcat` (`attach_panel`), never Meshcat's own controls."""
    return attach_panel(meshcat)
