"""`Block`: what a block added to a diagram, by name."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass
class Block:
    """Systems by role and output ports by signal name.

    ``block["imu_rpy"]`` is the output port of that signal; ``block.system(
    "imu")`` the system playing that role; ``params`` the parameters the
    block used (after seeding), for the blocks downstream that need them
    (an estimator's noise model reads the sensors' declared noise).
    """

    systems: dict[str, Any] = field(default_factory=dict)
    outputs: dict[str, Any] = field(default_factory=dict)
    params: dict[str, Any] = field(default_factory=dict)

    def __getitem__(self, signal: str):
        try:
            return self.outputs[signal]
        except KeyError:
            raise KeyError(f"no signal '{signal}'; this block gives "
                           f"{', '.join(self.outputs) or 'none'}") from None

    def __contains__(self, signal: str) -> bool:
        return signal in self.outputs

    def system(self, role: str):
        try:
            return self.systems[role]
        except KeyError:
            raise KeyError(f"no system '{role}'; this block has "
                           f"{', '.join(self.systems) or 'none'}") from None

    def merged(self, *others: "Block") -> "Block":
        """One block holding this one's and ``others``' entries (later
        entries win on a name clash)."""
        out = Block(dict(self.systems), dict(self.outputs), dict(self.params))
        for b in others:
            out.systems.update(b.systems)
            out.outputs.update(b.outputs)
            out.params.update(b.params)
        return out


class Section:
    """Base of a block's config section (a frozen dataclass).

    A scenario's config derives from the sections of the blocks it uses,
    so it *is* each block's section (the block reads only its fields) and
    its YAML keys are the sections' fields. Each section checks its own
    fields in a ``check(self)`` method (not ``__post_init__``, so that a
    config made of several sections runs every check: a scenario's own
    ``__post_init__`` calls ``super().__post_init__()``).
    """

    def __post_init__(self):
        for cls in reversed(type(self).__mro__):
            check = cls.__dict__.get("check")
            if check is not None:
                check(self)


@dataclass(frozen=True)
class RunConfig(Section):
    """The run's own fields, first in every config made of sections (put
    it last among the bases: a dataclass lists the last base's fields
    first).

    duration: simulated seconds (a scenario sets its own default).
    seed: the run's seed; every noise source's by `uavlab.blocks.seeding`.
    """

    duration: float = 60.0
    seed: int = 0
