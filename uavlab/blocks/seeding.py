"""One seeding rule for every noise source of a run.

Each noise source's parameters carry a small ``seed`` (its stream id: the
IMU 1, the GPS 2, ...). A block replaces it by

    seed = 1000 * run_seed + 100 * instance + stream id

so that ``--seed`` moves every source at once, two sources never share a
stream in one run (stream ids < 100, distinct per sensor kind; ``instance``
numbers the copies of one sensor kind, e.g. one IMU per drone), and run
seed 0, instance 0 keeps the parameters' own seeds (a system built by hand
draws what the same system draws inside a scenario at seed 0).
"""

from __future__ import annotations

import dataclasses

MAX_STREAM = 100
MAX_INSTANCE = 10


def stream_seed(run_seed: int, stream: int, instance: int = 0) -> int:
    """The seed of stream ``stream`` of copy ``instance`` in run ``run_seed``."""
    run_seed, stream, instance = int(run_seed), int(stream), int(instance)
    if run_seed < 0:
        raise ValueError(f"seed must be >= 0, got {run_seed}")
    if not 0 <= stream < MAX_STREAM:
        raise ValueError(f"a noise stream id must be in [0, {MAX_STREAM}), "
                         f"got {stream}")
    if not 0 <= instance < MAX_INSTANCE:
        raise ValueError(f"instance must be in [0, {MAX_INSTANCE}), "
                         f"got {instance}")
    return 1000 * run_seed + 100 * instance + stream


def seeded(params, run_seed: int, instance: int = 0):
    """``params`` (a frozen dataclass with a ``seed`` field) reseeded by the
    rule above; ``None`` stays ``None``."""
    if params is None:
        return None
    return dataclasses.replace(
        params, seed=stream_seed(run_seed, params.seed, instance))
