"""Honest first samples (issue 12 item 5), over every scenario's log.

Two rules, checked on a short run of each scenario (the vision ones
shorter: they render):

1. **valid = 1 never comes with NaN.** A signal ``X_valid`` qualifies ``X``
   in its group; a signal ``valid`` qualifies every other signal of its
   group except the standard deviations (``*std*``), which the estimator
   contract leaves NaN where an entry is a sensor passed through. Where the
   flag is 1, the qualified signal's row is finite.
2. **No placeholder first sample.** A value not computed yet is NaN (with
   its flag 0), never a default. A column is flagged when its first sample
   is exactly 0, its second sample is finite and far from 0 relative to
   the signal's scale, ``|x1| > max(1e-6, 0.25 * max |x|)`` over the run's
   finite samples, and that first step is a jump the signal never makes
   again, ``|x1| > 10 * median |x[k+1] - x[k]|`` over the later samples.
   A signal that starts at rest (a position, a velocity) moves little in
   one sample and is not flagged; a thrust that is 0 at t = 0 and the
   hover thrust one sample later is. Flags (``valid``, ``*_valid``, and
   any column whose samples are all 0 or 1, e.g. ``tracker/acquired``) are
   exempt: 0 is their honest "not yet"; so is a NIS's ``dof`` of 0 beside
   a NaN NIS (`honest_zero`: nothing was measured at that sample), and an
   estimate whose truth makes the same first step (`follows_truth`: the
   known take-off state is 0 and the body really moves at once, e.g. the
   outdoor quadrotor sinking while its altitude loop takes the weight).

`KNOWN` lists what the rules find in systems outside this issue's files,
with the reason; the test fails on anything else.
"""

from __future__ import annotations

import numpy as np
import pytest

from uavlab.discovery import discover
from uavlab.runner import run_scenario

# seconds per scenario: enough for two samples of every group (GPS 5 Hz,
# camera 30 Hz); the rendered scenarios shortest; every scenario
# `uavlab list` finds is run (DEFAULT_SECONDS for one not named here)
SECONDS = {"tracking": 1.0, "takeoff-hover-land": 1.5, "gps-fusion": 1.5,
           "payload-transport": 1.0, "haptic-teleop": 1.0,
           "collision-free": 0.4, "face-follower": 0.4,
           # its 6 Hz detector gives 3 vision samples in 0.4 s, too few for
           # rule 2's "a jump the signal never makes again" (the t = 0
           # set-point circle and the hovering command at rest were flagged)
           "formation": 1.0}
DEFAULT_SECONDS = 0.4
SCENARIOS = [(name, SECONDS.get(name, DEFAULT_SECONDS))
             for name in sorted(discover())]


# signal -> why it is tolerated for now (its owner's fix)
KNOWN = {
    "vision/detections": "uavlab/systems/vision/face_detection.py: 0 detections "
                         "before its first frame (not NaN)",
    "vision/roi": "uavlab/systems/vision/face_detection.py: a zero ROI before its "
                  "first frame",
    "vision/timings_ms": "the vision chain's timings are 0 before its "
                         "first frame",
    "bias_ekf_bias/gps_bias": "the bias EKF's prior mean (0 m) until its "
                              "first GPS fix initialises the bias: an "
                              "estimate with a large std, not a "
                              "placeholder",
}


def honest_zero(log: dict, key: str) -> bool:
    """A 0 that states what is missing: ``<estimator>_nis/dof`` = 0 while
    ``<estimator>_nis/nis`` is NaN (no real measurement at that step)."""
    group, _, signal = key.partition("/")
    if group.endswith("_nis") and signal == "dof":
        nis = np.asarray(log.get(f"{group}/nis", [0.0]), float)
        return bool(nis.size and np.isnan(nis.reshape(len(nis), -1)[0, 0]))
    return False


def follows_truth(log: dict, key: str, j: int) -> bool:
    """``<group>/<signal>`` column ``j`` starts at 0 like ``truth/<signal>``
    and the truth's second sample moves the same way (same sign, at least
    a quarter as far): the estimate's first step is the body's own."""
    group, _, signal = key.partition("/")
    truth = log.get(f"truth/{signal}")
    if group == "truth" or truth is None or len(truth) < 2:
        return False
    truth = np.asarray(truth, float).reshape(len(truth), -1)
    x = np.asarray(log[key], float).reshape(len(log[key]), -1)
    if truth.shape[1] != x.shape[1]:
        return False
    t0, t1, x1 = truth[0, j], truth[1, j], x[1, j]
    return bool(t0 == 0.0 and t1 * x1 > 0 and abs(t1) >= 0.25 * abs(x1))


def _is_flag(key: str) -> bool:
    signal = key.partition("/")[2]
    return signal == "valid" or signal.endswith("_valid")


def valid_violations(log: dict) -> list[str]:
    """Rule 1: every (flag, signal, first bad time) where valid = 1 comes
    with a NaN."""
    found = []
    groups = {k.partition("/")[0] for k in log}
    for group in sorted(groups):
        signals = {k.partition("/")[2]: np.asarray(v) for k, v in log.items()
                   if k.partition("/")[0] == group and k != f"{group}/t"}
        t = np.asarray(log.get(f"{group}/t", []))
        for flag_name, flag in signals.items():
            if not (flag_name == "valid" or flag_name.endswith("_valid")):
                continue
            if flag_name == "valid":
                qualified = [n for n in signals
                             if n != "valid" and not n.endswith("_valid")
                             and "std" not in n]
            else:
                base = flag_name[:-len("_valid")]
                qualified = [base] if base in signals else []
            on = np.asarray(flag, float).reshape(len(flag), -1)[:, 0] > 0.5
            for name in qualified:
                x = np.asarray(signals[name], float).reshape(len(flag), -1)
                bad = on & ~np.all(np.isfinite(x), axis=1)
                if bad.any():
                    i = int(np.flatnonzero(bad)[0])
                    when = f"t = {t[i]:.3f} s" if len(t) > i else f"row {i}"
                    found.append(f"{group}/{flag_name} = 1 with NaN "
                                 f"{group}/{name} at {when}")
    return found


def placeholder_violations(log: dict) -> list[str]:
    """Rule 2: every column whose first sample is a 0 its second
    contradicts."""
    found = []
    for key, value in sorted(log.items()):
        if key.endswith("/t") or _is_flag(key) or honest_zero(log, key):
            continue
        x = np.asarray(value)
        if x.dtype.kind not in "fiu" or x.ndim == 0 or len(x) < 2:
            continue
        x = x.astype(float).reshape(len(x), -1)
        for j in range(x.shape[1]):
            col = x[:, j]
            finite = col[np.isfinite(col)]
            if finite.size == 0:
                continue
            if np.all((finite == 0.0) | (finite == 1.0)):
                continue  # a flag
            scale = float(np.max(np.abs(finite)))
            x0, x1 = col[0], col[1]
            later = np.abs(np.diff(col[1:]))
            later = later[np.isfinite(later)]
            step = float(np.median(later)) if later.size else 0.0
            if x0 == 0.0 and np.isfinite(x1) and abs(x1) > max(
                    1e-6, 0.25 * scale) and abs(x1) > 10.0 * step \
                    and not follows_truth(log, key, j):
                found.append(f"{key}[{j}]: first sample 0, second {x1:.4g} "
                             f"(scale {scale:.4g})")
    return found


def test_rules_catch_the_known_placeholders():
    log = {"gps/t": np.array([0.0, 0.2]),
           "gps/position": np.array([[np.nan] * 3, [1.0, 2.0, 3.0]]),
           "gps/valid": np.array([1.0, 1.0]),
           "thrust_torque/t": np.array([0.0, 0.01, 0.02]),
           "thrust_torque/thrust": np.array([0.0, 13.5, 13.6]),
           "truth/t": np.array([0.0, 0.01, 0.02]),
           "truth/position": np.array([[0.0, 0, 0], [1e-4, 0, 0],
                                       [3e-4, 0, 0.5]])}
    assert valid_violations(log) == [
        "gps/valid = 1 with NaN gps/position at t = 0.000 s"]
    assert placeholder_violations(log) == [
        "thrust_torque/thrust[0]: first sample 0, second 13.5 (scale 13.6)"]
    # an estimate that follows its truth's first step is not a placeholder;
    # the same estimate against a truth at rest is
    moving = {"truth/t": np.array([0.0, 0.05, 0.1, 0.15]),
              "truth/velocity": np.array([0.0, -0.10, -0.12, -0.15]),
              "ekf/t": np.array([0.0, 0.05, 0.1, 0.15]),
              "ekf/velocity": np.array([0.0, -0.16, -0.16, -0.16])}
    assert placeholder_violations(moving) == []
    moving["truth/velocity"] = np.zeros(4)
    assert placeholder_violations(moving) == [
        "ekf/velocity[0]: first sample 0, second -0.16 (scale 0.16)"]


@pytest.mark.parametrize("name, duration", SCENARIOS,
                         ids=[s for s, _ in SCENARIOS])
def test_first_samples_are_honest(tmp_path, name, duration):
    result = run_scenario(name, duration=duration, out=tmp_path / name,
                          plots=False, replay=False, quiet=True)
    assert result.status == "complete", result.reason
    problems = [p for p in valid_violations(result.log)
                + placeholder_violations(result.log)
                if p.partition("[")[0] not in KNOWN]
    assert not problems, "\n".join(problems)
