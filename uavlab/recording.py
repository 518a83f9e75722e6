"""Logging diagram signals into the run's `log.npz` groups.

`SignalRecorder` logs every output port added to it with Drake's
`VectorLogSink` (C++, cheap) and, after the simulation, splits the sinks'
columns into named signals: ``{"truth/t": (N,), "truth/position": (N, 3),
...}``. A group is one port sampled at one period; its ``<group>/t`` holds
the sample times. The groups of one period share one sink behind one C++
`Multiplexer` (named ``log_every_<period>s``): a sink costs the simulator
work at every step, whether it samples or not, so one per period instead
of one per group (gps-fusion logs 15 groups at 20 Hz). The samples are
the same: each group's port evaluated at the same times.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.primitives import LogVectorOutput, Multiplexer


@dataclass(frozen=True)
class _Group:
    period: float
    columns: slice  # the group's columns in its period's sink
    signals: dict  # name -> slice or int (of the group's port)


@dataclass
class _Sink:
    """The sink of one period and the ports behind its multiplexer."""

    ports: list
    sink: object = None
    mux: object = None


class SignalRecorder:
    """Collects named vector signals of a diagram under construction."""

    def __init__(self, builder):
        self._builder = builder
        self._groups: dict[str, _Group] = {}
        self._sinks: dict[float, _Sink] = {}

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
        period = float(period)
        entry = self._sinks.setdefault(period, _Sink([]))
        start = sum(p.size() for p in entry.ports)
        entry.ports.append(port)
        self._rewire(period, entry)
        self._groups[group] = _Group(period, slice(start, start + size),
                                     dict(signals))

    def _rewire(self, period: float, entry: _Sink) -> None:
        """(Re)builds the period's multiplexer and sink over its ports (a
        Multiplexer's inputs are fixed when it is made)."""
        b = self._builder
        for system in (entry.sink, entry.mux):
            if system is not None:
                b.RemoveSystem(system)
        name = f"log_every_{period:g}s"
        mux = b.AddSystem(Multiplexer([p.size() for p in entry.ports]))
        mux.set_name(f"{name}_mux")
        for i, p in enumerate(entry.ports):
            b.Connect(p, mux.get_input_port(i))
        entry.mux = mux
        entry.sink = LogVectorOutput(mux.get_output_port(), b,
                                     publish_period=period)
        entry.sink.set_name(name)

    def collect(self, root_context) -> dict[str, np.ndarray]:
        """The logged data as ``{"group/t": ..., "group/signal": ...}``."""
        logs = {}
        for period, entry in self._sinks.items():
            log = entry.sink.FindLog(root_context)
            logs[period] = (np.array(log.sample_times()),
                            np.array(log.data()))  # (size, N)
        out: dict[str, np.ndarray] = {}
        for group, g in self._groups.items():
            times, data = logs[g.period]
            times, data = _drop_repeated_times(times, data[g.columns])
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
