"""Logging diagram signals into the run's `log.npz` groups.

`SignalRecorder` wires one Drake `VectorLogSink` (C++, cheap) per output port
and, after the simulation, splits each sink's columns into named signals:
``{"truth/t": (N,), "truth/position": (N, 3), ...}``. A group is one port
sampled at one period; its ``<group>/t`` holds the sample times.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.primitives import LogVectorOutput


@dataclass(frozen=True)
class _Group:
    sink: object
    signals: dict  # name -> slice or int


class SignalRecorder:
    """Collects named vector signals of a diagram under construction."""

    def __init__(self, builder):
        self._builder = builder
        self._groups: dict[str, _Group] = {}

    def add(self, group: str, port, signals: dict | None = None, *,
            period: float = 0.0) -> None:
        """Logs `port` as `group` every `period` seconds (0: every step).

        `signals` maps a signal name to the port's columns (a slice or an
        int); without it the whole port is logged as ``<group>/value``.
        """
        if group in self._groups:
            raise ValueError(f"log group '{group}' is already recorded")
        size = port.size()
        if signals is None:
            signals = {"value": slice(0, size)}
        for name, cols in signals.items():
            idx = range(size)[cols] if isinstance(cols, slice) else [cols]
            if len(idx) == 0 or max(idx) >= size:
                raise ValueError(
                    f"log signal '{group}/{name}' columns {cols} outside the "
                    f"port's {size} entries")
        sink = LogVectorOutput(port, self._builder, publish_period=period)
        sink.set_name(f"log_{group}")
        self._groups[group] = _Group(sink, dict(signals))

    def collect(self, root_context) -> dict[str, np.ndarray]:
        """The logged data as ``{"group/t": ..., "group/signal": ...}``."""
        out: dict[str, np.ndarray] = {}
        for group, g in self._groups.items():
            log = g.sink.FindLog(root_context)
            times = np.array(log.sample_times())
            data = np.array(log.data())  # (size, N)
            times, data = _drop_repeated_times(times, data)
            out[f"{group}/t"] = times
            for name, cols in g.signals.items():
                if isinstance(cols, int):
                    out[f"{group}/{name}"] = data[cols, :].copy()
                else:
                    out[f"{group}/{name}"] = data[cols, :].T.copy()
        return out


def _drop_repeated_times(times, data):
    """Keeps the last sample of any repeated time (chunked simulation)."""
    if times.size < 2:
        return times, data
    keep = np.append(np.diff(times) > 0, True)
    return times[keep], data[:, keep]
