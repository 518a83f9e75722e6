"""Parameter validation for the systems' dataclasses: one-line errors that
name the field.

`ConfigError` is raised by a parameter dataclass's ``__post_init__`` (via
`require`, `require_positive`, `require_nonnegative`); the framework
(`uavlab.config`) re-exports it and the CLI turns it into one line on
stderr and exit code 2.
"""

from __future__ import annotations

import math


class ConfigError(ValueError):
    """A bad configuration value: names the field and what is allowed."""

    def __init__(self, field: str, message: str):
        self.field = field
        self.message = message
        super().__init__(f"config field '{field}': {message}")


def require(condition: bool, field: str, message: str) -> None:
    """Raises ConfigError(field, message) unless `condition` holds."""
    if not condition:
        raise ConfigError(field, message)


def _require_each(obj, names, ok, message: str, finite: bool,
                  entries: bool) -> None:
    for name in names:
        value = getattr(obj, name)
        items = (((f"{name}[{i}]", v) for i, v in enumerate(value))
                 if entries else ((name, value),))
        for field, v in items:
            require((not finite or math.isfinite(v)) and ok(v), field,
                    f"{message}, got {v}")


def require_positive(obj, names, *, finite: bool = False,
                     entries: bool = False) -> None:
    """ConfigError(name, "must be > 0, got v") for the first attribute of
    `obj` named in `names` that is not > 0 (NaN never is; with `finite`,
    neither is inf). With `entries`, each attribute is a sequence checked
    entry by entry, the field named ``name[i]``."""
    _require_each(obj, names, lambda v: v > 0, "must be > 0", finite,
                  entries)


def require_nonnegative(obj, names, *, finite: bool = False,
                        entries: bool = False) -> None:
    """As :func:`require_positive` for ">= 0"."""
    _require_each(obj, names, lambda v: v >= 0, "must be >= 0", finite,
                  entries)
