"""Composition mistakes as one-line errors: a name taken twice, a signal
no block provides.

`Builder` is Drake's `DiagramBuilder` that remembers who added each named
system, so a second system under a taken name is refused at once, naming
both adders (Drake itself ends the process in ``Build()`` on a
``NamesAreUniqueAndNonEmpty()`` assertion). `require_signals` refuses a
block whose required inputs no upstream block provides, naming the signal
and the block that would provide it. Both raise `CompositionError`, a
`ConfigError`: the runner prints it as one ``uavlab: error:`` line, exits 2
and leaves no folder.
"""

from __future__ import annotations

import inspect
import os

from pydrake.systems.framework import DiagramBuilder

from uavlab.systems.validation import ConfigError

# which block provides each signal a block may require
PROVIDERS = {
    "state": "a vehicle block (add_ardrone, add_outdoor_quadrotor)",
    "thrust_torque": "a vehicle block (add_ardrone, add_outdoor_quadrotor)",
    "imu_rpy": "add_inertial_sensors (uavlab.blocks.sensors)",
    "imu_euler_rates": "add_inertial_sensors (uavlab.blocks.sensors)",
    "imu_acceleration": "add_inertial_sensors (uavlab.blocks.sensors)",
    "optic_flow": "add_inertial_sensors (uavlab.blocks.sensors)",
    "altitude": "add_inertial_sensors (uavlab.blocks.sensors)",
    "position_fix": "a position source: add_gps or add_motion_capture "
                    "(uavlab.blocks.sensors), or the visual chain (uavlab.blocks.visual)",
    "position_fix_valid": "a position source: add_gps or add_motion_capture "
                          "(uavlab.blocks.sensors), or the visual chain",
    "estimated_state": "an estimator (uavlab.blocks.estimators)",
}


class CompositionError(ConfigError):
    """A diagram composed wrongly: one line naming what and who."""

    def __init__(self, message: str):
        self.field, self.message = "composition", message
        ValueError.__init__(self, message)


def _adder() -> str:
    """The function (and its file:line) that called into the builder."""
    here = os.path.abspath(__file__)
    for frame in inspect.stack(context=0)[2:]:
        if os.path.abspath(frame.filename) != here:
            where = os.path.relpath(frame.filename)
            if where.startswith(".."):
                where = os.path.basename(frame.filename)
            return f"{frame.function} ({where}:{frame.lineno})"
    return "?"


class Builder(DiagramBuilder):
    """A `DiagramBuilder` that refuses a taken system name at once.

    ``AddNamedSystem(name, system)`` raises `CompositionError` naming the
    function that added ``name`` first and the one adding it again;
    ``Build()`` checks the names given by any other route (``set_name``,
    C++ helpers) the same way.
    """

    def __init__(self):
        super().__init__()
        self._adders: dict[str, str] = {}

    def AddNamedSystem(self, name, system):  # noqa: N802 - Drake's name
        if name in self._adders or any(
                s.get_name() == name for s in self.GetSystems()):
            first = self._adders.get(name, "an earlier call")
            raise CompositionError(
                f"system name '{name}' is taken: added by {first}, again "
                f"by {_adder()}; give one of them another name")
        self._adders[name] = _adder()
        return super().AddNamedSystem(name, system)

    def RemoveSystem(self, system):  # noqa: N802 - Drake's name
        """Drake's, and the name is free again."""
        self._adders.pop(system.get_name(), None)
        return super().RemoveSystem(system)

    def Build(self):  # noqa: N802 - Drake's name
        seen: dict[str, int] = {}
        for s in self.GetSystems():
            name = s.get_name()
            seen[name] = seen.get(name, 0) + 1
            if not name:
                raise CompositionError(
                    f"a {type(s).__name__} has no name; add it with "
                    "AddNamedSystem")
            if seen[name] == 2:
                first = self._adders.get(name, "an unrecorded call")
                raise CompositionError(
                    f"system name '{name}' is used twice (first added by "
                    f"{first}); give one of them another name")
        return super().Build()


def require_signals(sources, needed, user: str) -> None:
    """`CompositionError` unless ``sources`` (a `Block` or a mapping of
    signal -> port) provides every signal in ``needed``; the message names
    ``user`` (the block that needs them), the first missing signal and the
    block that provides it (`PROVIDERS`)."""
    have = sources.outputs if hasattr(sources, "outputs") else sources
    for signal in needed:
        if signal not in have:
            who = PROVIDERS.get(signal, "no known block")
            raise CompositionError(
                f"{user} needs the signal '{signal}', which no block added "
                f"so far provides (it comes from {who}); given: "
                f"{', '.join(sorted(have)) or 'nothing'}")
