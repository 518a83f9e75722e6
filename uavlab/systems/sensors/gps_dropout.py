"""GPS signal losses (section 3.2.2): scheduled and random outages.

The thesis zeroed the GPS every 100 s to represent signal losses (Fig. 3-1).
Here a loss is explicit: during an outage the system outputs ``valid = 0``
and a NaN position, never a fake zero, so a consumer that ignores the flag
fails loudly instead of flying to the origin. Outages are:

- scheduled: ``duration_s`` long, starting at ``first_s``, every ``period_s``;
- random: Poisson arrivals at ``random_rate_hz`` with exponentially
  distributed lengths of mean ``random_mean_s``, drawn once from the seed
  over ``horizon_s`` (a pure function of the seed).

The system is stateless: the outputs are a function of the time and the
input, so the flag switches at the outage's own instants. ``valid`` is 1
only with a finite fix (not before the receiver's first sample).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from uavlab.systems.sensors.noise import nonnegative, positive
from uavlab.systems.validation import require


@dataclass(frozen=True)
class GpsDropoutParams:
    """Outage schedule; ``period_s = 0`` disables the scheduled losses."""

    period_s: float = 100.0  # "zero values every 100 seconds", 3.2.2
    duration_s: float = 5.0
    first_s: float = 100.0
    random_rate_hz: float = 1.0 / 150.0
    random_mean_s: float = 3.0
    horizon_s: float = 7200.0
    seed: int = 3

    def __post_init__(self):
        for name in ("period_s", "duration_s", "first_s", "random_rate_hz"):
            nonnegative(name, getattr(self, name))
        positive("random_mean_s", self.random_mean_s)
        positive("horizon_s", self.horizon_s)
        require(
            self.period_s == 0 or self.duration_s < self.period_s,
            "duration_s",
            "must be shorter than period_s",
        )


def outage_intervals(params: GpsDropoutParams) -> list[tuple[float, float]]:
    """Sorted, merged [start, end) outages over ``[0, horizon_s]``."""
    spans = []
    if params.period_s > 0 and params.duration_s > 0:
        t = params.first_s
        while t < params.horizon_s:
            spans.append((t, t + params.duration_s))
            t += params.period_s
    if params.random_rate_hz > 0:
        rng = np.random.default_rng([params.seed, 301])
        t = 0.0
        while True:
            t += rng.exponential(1.0 / params.random_rate_hz)
            if t >= params.horizon_s:
                break
            spans.append((t, t + rng.exponential(params.random_mean_s)))
    spans.sort()
    merged: list[tuple[float, float]] = []
    for a, b in spans:
        if merged and a <= merged[-1][1]:
            merged[-1] = (merged[-1][0], max(merged[-1][1], b))
        else:
            merged.append((a, b))
    return merged


class OutageSchedule:
    """``valid(t)`` by bisection in the precomputed intervals."""

    def __init__(self, params: GpsDropoutParams):
        self.params = params
        self.intervals = outage_intervals(params)
        self._starts = [a for a, _ in self.intervals]

    def valid(self, t: float) -> bool:
        p = self.params
        if t >= p.horizon_s and p.period_s > 0 and p.duration_s > 0:
            # past the horizon only the periodic schedule continues
            phase = math.fmod(t - p.first_s, p.period_s)
            return not (t >= p.first_s and phase < p.duration_s)
        i = bisect.bisect_right(self._starts, t) - 1
        return not (i >= 0 and t < self.intervals[i][1])

    def outage_fraction(self, t0: float, t1: float) -> float:
        lost = sum(
            max(0.0, min(b, t1) - max(a, t0)) for a, b in self.intervals
        )
        return lost / max(t1 - t0, 1e-12)


class GpsDropout(LeafSystem):
    """Passes the GPS fix through, or NaN with ``valid = 0`` in an outage.

    .. pydrake_system::
        name: GpsDropout
        input_ports:
        - position
        output_ports:
        - position
        - valid
    """

    def __init__(self, params: GpsDropoutParams = GpsDropoutParams()):
        super().__init__()
        self.params = params
        self.schedule = OutageSchedule(params)
        self._in = self.DeclareVectorInputPort("position", 3)
        self._nan = np.full(3, np.nan)
        self.DeclareVectorOutputPort("position", 3, self._calc_position)
        self.DeclareVectorOutputPort(
            "valid", 1, self._calc_valid,
            prerequisites_of_calc={self.time_ticket(), self._in.ticket()},
        )

    def _calc_position(self, context, output: BasicVector):
        if self.schedule.valid(context.get_time()):
            output.SetFromVector(self._in.Eval(context))
        else:
            output.SetFromVector(self._nan)

    def _calc_valid(self, context, output: BasicVector):
        # valid only with a fix: not in an outage and a finite position
        # (the receiver's output is NaN before its first sample)
        ok = self.schedule.valid(context.get_time()) and bool(
            np.all(np.isfinite(self._in.Eval(context))))
        output.SetAtIndex(0, 1.0 if ok else 0.0)
