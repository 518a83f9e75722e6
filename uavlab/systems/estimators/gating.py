"""Innovation gating of a GPS fix (issue 26, item 3), shared by the EKFs
and the particle filter.

A flight stack tests each measurement before it fuses it: PX4's EKF2
reports a *test ratio* = innovation^2 / (gate^2 x innovation variance)
and rejects the measurement when it exceeds 1 (EKF2_GPS_P_GATE, default
5 sigma). For the 3-vector GPS position the squared innovation over its
variance is the block's NIS = y^T S^-1 y (S = H P- H^T + R, or the
particle cloud's spread plus R), so the test ratio is NIS / gate^2.

Each filter holds, as state and output ``gps_gate`` (4): the last real
fix's test ratio, 1 if it was rejected, the rejections so far and the
rejections in a row (NaN, 0, 0, 0 until a fix is tested; the (3.15)
pseudo-fix is never tested).

A gate alone can lock a filter out: once its estimate has drifted past
the gate, every later fix fails and nothing brings it back (pf_bias
rejected 1118 of 1500 fixes of gps-fusion's realistic seed 707 that
way). As PX4's EKF2 stops rejecting GPS after a timeout
(EKF2_GPS_P_GATE's fallback: the position is reset to the GPS when it
has been rejected for longer than its "no aiding" time, 5 s by default),
a fix is fused whatever its ratio after `MAX_REJECTED_IN_A_ROW`
rejections in a row (1 s at 5 Hz, longer than a glitch: 3 fixes on
average): the filter takes the fix, not a reset.
"""

from __future__ import annotations

import math

import numpy as np

from uavlab.systems.estimators.fusion_model import block_rows, without_block

MAX_REJECTED_IN_A_ROW = 5


def test_ratio(y, S, gate_sigma: float) -> float:
    """NIS / gate^2 of innovation ``y`` with covariance ``S``; NaN when S
    is singular (the measurement is then kept)."""
    try:
        nis = float(y @ np.linalg.solve(S, y))
    except np.linalg.LinAlgError:
        return math.nan
    return nis / (gate_sigma * gate_sigma)


def gps_rows(meas) -> slice | None:
    """The rows of the real GPS fix in ``meas`` (None without one, or
    when the GPS block is the (3.15) pseudo-fix)."""
    if "gps" not in meas.blocks or meas.pseudo_fix:
        return None
    return block_rows(meas.blocks, "gps")


def without_gps(meas):
    """``meas`` with its GPS block left out."""
    return without_block(meas, "gps")


def gate_may_reject(state, index) -> bool:
    """Whether the gate may reject this tick's fix (fewer than
    `MAX_REJECTED_IN_A_ROW` rejections in a row so far)."""
    return state.value(index)[3] < MAX_REJECTED_IN_A_ROW


def declare_gps_gate(system):
    """The ``gps_gate`` state (4) and output port of ``system``."""
    index = system.DeclareDiscreteState(np.array([math.nan, 0.0, 0.0, 0.0]))
    system.DeclareStateOutputPort("gps_gate", index)
    return index


def next_gps_gate(old, ratio: float, rejected: float, out) -> None:
    """Fills ``out`` (4) with the gate's state after a tick: ``old`` (the
    tick's, with its count so far) kept when no fix was tested (``ratio``
    NaN). ``out`` may be a `native.GroupWriter` source."""
    if math.isnan(ratio):
        out[:] = old
        return
    _, _, count, row = old
    out[0], out[1] = ratio, rejected
    out[2], out[3] = count + rejected, row + 1.0 if rejected else 0.0


def write_gps_gate(discrete_state, state, index, ratio: float,
                   rejected: float) -> None:
    """The gate's state after a tick that tested a fix (``ratio`` not
    NaN); ``state`` the tick's discrete state (its count so far)."""
    if math.isnan(ratio):
        return
    new = np.empty(4)
    next_gps_gate(state.value(index), ratio, rejected, new)
    discrete_state.set_value(index, new)
