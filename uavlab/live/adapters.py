"""Small live adapters: `CommandSwitch` passes the pilot's command to the
drone while manual; `LiveReference`, a reference shifted by live offsets
and grounded while landed; `TunableLaw`, pure control laws
``law(state, reference, gains)`` (`ControlLaw`) whose dataclass gains are
overridden by live values, with a control-law index to switch laws on
the fly."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
from pydrake.systems.framework import LeafSystem

from uavlab.config import ConfigError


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
