"""ekf_kernel.c (EkfCore.tick) against its numpy reference (tick_reference).

The kernel sums in a fixed order where numpy calls BLAS and solves S by its
own Cholesky where the reference calls LAPACK dposv: the same result to
round-off, bounded here by RTOL relative (chi element-wise against
max(1, |chi|), P against its largest element, the NIS against max(1, NIS)).
Without a compiler (or UAVLAB_NATIVE=0) `tick` is the reference: the
comparisons then hold exactly.
"""

import itertools
import math

import numpy as np
import pytest

from uavlab.systems.estimators import ekf as dut
from uavlab.systems.estimators.fusion_model import BLOCK_SIZE, FusionModel
from uavlab.systems.estimators.fusion_system import Measurements

RTOL = 1e-12
NAMES = ("rpy", "rates", "flow", "range", "baro", "gps")
# every block set the adapter can deliver (its order), with and without
# the (3.15) pseudo-fix when the GPS is there
CASES = [(blocks, pseudo)
         for k in range(1, len(NAMES) + 1)
         for blocks in itertools.combinations(NAMES, k)
         for pseudo in ((False, True) if "gps" in blocks else (False,))]


def make_core(bias, **kwargs):
    model = FusionModel(1.38, 9.81, (0.016, 0.016, 0.03), 0.01,
                        bias_tau_s=60.0 if bias else None)
    q = np.random.default_rng(7).uniform(1e-6, 1e-2, model.n)
    return dut.EkfCore(model, q, **kwargs)


def random_tick(rng, n, blocks, pseudo=False):
    chi = rng.normal(0.0, 0.3, n)
    chi[2] = rng.uniform(0.2, 8.0)
    chi[6:8] = rng.uniform(-0.8, 0.8, 2)  # the range both in and out of beam
    chi[8] = rng.uniform(-3.5, 3.5)
    L = rng.normal(0.0, 0.3, (n, n))
    P = L @ L.T + 1e-3 * np.eye(n)
    m = sum(BLOCK_SIZE[b] for b in blocks)
    z = rng.normal(0.0, 1.0, m)
    if "rpy" in blocks:
        z[2] = rng.uniform(-7.0, 7.0)  # yaw residuals past +-pi
    std = rng.uniform(0.01, 1.0, m)
    return (chi, P, rng.uniform(0.0, 20.0), rng.normal(0.0, 1.0, 3),
            Measurements(blocks, z, std, pseudo))


def assert_close(a, b):
    chi_a, P_a, nis_a = a
    chi_b, P_b, nis_b = b
    assert np.all(np.abs(chi_a - chi_b)
                  <= RTOL * np.maximum(1.0, np.abs(chi_b)))
    assert np.max(np.abs(P_a - P_b)) <= RTOL * np.max(np.abs(P_b))
    assert nis_a[1] == nis_b[1]
    if nis_b[1] == 0:
        assert math.isnan(nis_a[0]) and math.isnan(nis_b[0])
    else:
        assert abs(nis_a[0] - nis_b[0]) <= RTOL * max(1.0, abs(nis_b[0]))


@pytest.mark.parametrize("bias", [False, True])
def test_kernel_matches_reference_on_every_block_set(bias):
    core = make_core(bias)
    rng = np.random.default_rng(3)
    used = [0, 0]  # range blocks kept, left out
    for blocks, pseudo in CASES:
        for _ in range(4):
            args = random_tick(rng, core.model.n, blocks, pseudo)
            a, b = core.tick(*args), core.tick_reference(*args)
            assert_close(a, b)
            valid = core.usable(core.predict(*args[:4])[0], args[4])
            if "range" in blocks:
                used[valid is not args[4]] += 1
            if valid.blocks:  # updated: symmetrised, yaw wrapped
                assert np.array_equal(a[1], a[1].T)
                assert -math.pi <= a[0][8] <= math.pi
    assert min(used) > 20  # the range both used and left out


def test_yaw_residual_and_estimate_are_wrapped():
    core = make_core(False)
    chi = np.zeros(12)
    chi[2] = 3.0
    chi[8] = math.pi - 0.01
    P = np.diag(np.full(12, 0.01))
    # a yaw reading just past -pi: the residual is +0.02, not -2 pi + 0.02
    meas = Measurements(("rpy",), np.array([0.0, 0.0, -math.pi + 0.01]),
                        np.full(3, 0.01))
    a = core.tick(chi, P, 13.5, np.zeros(3), meas)
    assert_close(a, core.tick_reference(chi, P, 13.5, np.zeros(3), meas))
    assert abs(abs(a[0][8]) - math.pi) < 0.01  # moved towards +-pi
    assert a[2][0] < 10.0  # the NIS saw a small residual too


def test_not_positive_definite_s_runs_the_reference(monkeypatch):
    core = make_core(False)
    calls = []
    reference = core.tick_reference
    monkeypatch.setattr(core, "tick_reference",
                        lambda *a: calls.append(1) or reference(*a))
    chi = np.zeros(12)
    chi[2] = 3.0
    P = -np.eye(12)  # an indefinite prior: S = H P H^T + R < 0
    meas = Measurements(("rpy", "gps"), np.zeros(6), np.full(6, 0.1))
    a = core.tick(chi, P, 13.5, np.zeros(3), meas)
    b = reference(chi, P, 13.5, np.zeros(3), meas)
    assert calls == [1]
    if core.native:  # the kernel declined (its buffers hold this tick)
        assert core._kernel(12, 2, 0) == -1
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert a[2] == b[2]


@pytest.mark.parametrize("where", ["chi", "P"])
def test_nan_gives_no_state_as_the_reference(where):
    core = make_core(True)
    rng = np.random.default_rng(5)
    chi, P, thrust, gamma, meas = random_tick(
        rng, 15, ("rpy", "rates", "flow", "gps"))
    if where == "chi":
        chi[4] = math.nan
    else:
        P[3, 3] = math.nan
    a = core.tick(chi, P, thrust, gamma, meas)
    b = core.tick_reference(chi, P, thrust, gamma, meas)
    assert a[0] is None and a[1] is None
    assert b[0] is None and b[1] is None
    assert a[2][1] == b[2][1] == 11.0
    assert math.isnan(a[2][0]) and math.isnan(b[2][0])


def test_no_usable_block_is_the_prior():
    core = make_core(False)
    chi = np.zeros(12)
    chi[2] = -1.0  # below the ground: the range is left out
    P = np.eye(12)
    meas = Measurements(("range",), np.array([2.0]), np.array([0.02]))
    a = core.tick(chi, P, 13.5, np.ones(3), meas)
    chi_p, P_p = core.predict(chi, P, 13.5, np.ones(3))
    assert np.allclose(a[0], chi_p, rtol=RTOL, atol=0)
    assert np.max(np.abs(a[1] - P_p)) <= RTOL * np.max(np.abs(P_p))
    assert math.isnan(a[2][0]) and a[2][1] == 0.0


def test_disabled_native_is_the_reference():
    core = make_core(False, use_native=False)
    assert not core.native
    args = random_tick(np.random.default_rng(9), 12,
                       ("rpy", "rates", "flow", "range", "gps"), True)
    a, b = core.tick(*args), core.tick_reference(*args)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert a[2] == b[2]


def test_a_model_past_the_kernels_fixed_sizes_runs_the_reference():
    from types import SimpleNamespace

    from uavlab.systems.estimators.ekf import KERNEL_MAX_STATES, EkfCore

    n = KERNEL_MAX_STATES + 1
    core = EkfCore(SimpleNamespace(n=n), np.ones(n))
    assert not core.native  # no C stack overflow: numpy does the tick
