"""The C kernels of one PF tick (particle_filter_kernels.c) against their
numpy references (the same core built with ``use_native=False``): the
honest translational PF (`MarginalParticleFilterCore`, with and without
the GPS bias) and the literal translational PF (`ParticleFilterCore`,
Gaussian and Student-t GPS likelihood).

The kernels sum in another order than numpy (sequential loops, not
pairwise / BLAS), so one step agrees to round-off: every output within
1e-12 of the reference, relative to the output array's largest magnitude
(a few 1e-14 measured). Resampling selects the same rows wherever the
weights are not at a tie (the seeds here have none: a different
selection would move a row by the cloud's spread, far above 1e-12)."""

import itertools
import math

import numpy as np
import pytest

from uavlab.systems import native
from uavlab.systems.estimators import particle_filter as dut
from uavlab.systems.estimators.fusion_system import FusionParams, Measurements
from uavlab.systems.sensors.gps import GpsNoise
from tests.systems.estimators.fusion_helpers import model

RTOL = 1e-12
GPS = GpsNoise(total_std=(4.0, 4.0, 8.0), white_std=(0.4, 0.4, 0.9),
               bias_std=(4.0, 4.0, 8.0), bias_tau_s=60.0)
BLOCKS = ("flow", "range", "baro", "gps")
# every subset of the blocks, in the adapter's order, the GPS block a fix
# or the (3.15) pseudo-fix
COMBINATIONS = [(blocks, pseudo)
                for r in range(len(BLOCKS) + 1)
                for blocks in itertools.combinations(BLOCKS, r)
                for pseudo in ((False, True) if "gps" in blocks else
                               (False,))]

if native.load(dut.KERNELS) is None:  # no compiler, or UAVLAB_NATIVE=0
    pytest.skip("the native kernel is unavailable", allow_module_level=True)


KINDS = {
    "marginal": dict(),
    "marginal_bias": dict(gps_bias=True),
    "literal": dict(preset="literal"),
    "literal_student": dict(preset="literal", gps_likelihood="student_t"),
}


def cores(kind, **pf):
    params = dut.ParticleFilterParams(**KINDS[kind], **pf)
    std = params.process_std(FusionParams())

    def make(use_native):
        return dut.make_core(model(), std, params, GPS) if use_native \
            else type(dut.make_core(model(), std, params, GPS))(
                model(), std, params, GPS, use_native=False)

    c, ref = make(True), make(False)
    assert c._native_step is not None and ref._native_step is None
    return c, ref


def random_tick(rng, core, blocks, pseudo, concentrated):
    """Random particles (spread positions, velocities, biases, shared
    Kalman covariances), weights and measurements of ``blocks``."""
    n = core.n
    X = core.initial_particles(
        np.r_[rng.normal(size=3), 0.5 * rng.normal(size=3),
              0.1 * rng.normal(size=6)], FusionParams().initial_std())
    X[:, 0:3] += 0.3 * rng.normal(size=(n, 3))
    if X.shape[1] == 24:  # the Kalman part of the marginal PF
        X[:, 12:15] += 0.5 * rng.normal(size=(n, 3))
        pxx, pbb = 0.1 * np.abs(rng.normal(size=(2, 3)))
        X[:, 15:18], X[:, 21:24] = pxx, pbb  # positive definite
        X[:, 18:21] = rng.uniform(-0.9, 0.9, 3) * np.sqrt(pxx * pbb)
        if not core.gps_bias:  # the 12-state PF has no bias states
            X[:, 12:15] = 0.0
            X[:, 18:24] = 0.0
    # concentrated: N_eff under the threshold before the update
    spread = 4.0 if core.threshold < 0.2 * n else 1.2
    w = np.exp((spread if concentrated else 0.3) * rng.normal(size=n))
    w /= w.sum()
    z = [0.1 * rng.normal(size=6)]
    std = [np.full(6, 0.01)]
    for b in blocks:
        m = dut.BLOCK_SIZE[b]
        z.append(rng.normal(size=m))
        std.append(0.1 + rng.random(m))
    meas = Measurements(("rpy", "rates") + blocks, np.concatenate(z),
                        np.concatenate(std), pseudo)
    return X, w, meas, int(rng.integers(0, 10**6))


def assert_close(got, ref):
    got, ref = np.asarray(got, float), np.asarray(ref, float)
    scale = max(float(np.max(np.abs(ref))), 1e-300)
    np.testing.assert_allclose(got, ref, rtol=RTOL, atol=RTOL * scale)


@pytest.mark.parametrize("kind", list(KINDS))
@pytest.mark.parametrize("concentrated", [False, True])
def test_one_step_matches_the_numpy_reference_for_every_block_set(
        kind, concentrated):
    c, ref = cores(kind)
    rng = np.random.default_rng([list(KINDS).index(kind), concentrated])
    resampled = 0
    for blocks, pseudo in COMBINATIONS:
        for _ in range(3):
            X, w, meas, k = random_tick(rng, ref, blocks, pseudo,
                                        concentrated)
            got = c.step(X.copy(), w.copy(), 13.5, np.zeros(3), meas, k)
            want = ref.step(X.copy(), w.copy(), 13.5, np.zeros(3), meas, k)
            for g, r in zip(got, want):  # X, w, mean, cov, n_eff
                assert_close(g, r)
            assert c.last_nis[1] == ref.last_nis[1]
            if ref.last_nis[1]:
                assert_close(c.last_nis[0], ref.last_nis[0])
            else:
                assert math.isnan(c.last_nis[0])
            resampled += bool(np.all(want[1] == 1.0 / ref.n))
    # the concentrated weights resample (nearly always), the flat ones
    # mostly not: both branches are compared
    total = 3 * len(COMBINATIONS)
    if concentrated:
        assert resampled >= 0.9 * total
    else:
        assert resampled < total


@pytest.mark.parametrize("kind", ["marginal", "literal"])
def test_resampling_without_kernel_selects_the_same_rows(kind):
    """No kernel (kernel_bandwidth = 0; the literal PF has none): the
    resampled rows are copies, so the same selection gives the
    reference's rows to round-off of the update."""
    c, ref = cores(kind, **({"kernel_bandwidth": 0.0}
                            if kind == "marginal" else {}))
    rng = np.random.default_rng(5)
    for blocks, pseudo in COMBINATIONS:
        X, w, meas, k = random_tick(rng, ref, blocks, pseudo, True)
        got = c.step(X.copy(), w.copy(), 13.5, np.zeros(3), meas, k)
        want = ref.step(X.copy(), w.copy(), 13.5, np.zeros(3), meas, k)
        assert np.all(want[1] == 1.0 / ref.n)
        np.testing.assert_array_equal(got[1], want[1])
        assert_close(got[0], want[0])


def test_a_hover_run_stays_with_the_reference():
    """300 ticks (flow every tick, range, GPS fixes and pseudo-fixes):
    the round-off does not change a selection, the estimates agree."""
    for kind in KINDS:
        c, ref = cores(kind)
        bias = c.gps_bias
        rng = np.random.default_rng(7)
        X0 = ref.initial_particles(np.r_[0, 0, 3.0, np.zeros(9)],
                                   FusionParams().initial_std())
        state = {id(c): (X0.copy(), np.full(ref.n, 1.0 / ref.n)),
                 id(ref): (X0.copy(), np.full(ref.n, 1.0 / ref.n))}
        for k in range(300):
            blocks = ("flow", "range") + (("gps",) if k % 10 == 0 or
                                          not bias else ())
            z = np.r_[0.01 * rng.normal(size=6), 0.05 * rng.normal(size=2),
                      3.0 + 0.05 * rng.normal(),
                      [0, 0, 3.0] + rng.normal(size=3)][:6 + 3 + 3 * (
                          "gps" in blocks)]
            std = np.r_[np.full(6, 0.01), 0.1, 0.1, 0.05, 0.5, 0.5, 1.0][
                :len(z)]
            meas = Measurements(("rpy", "rates") + blocks, z, std,
                                "gps" in blocks and k % 10 != 0)
            out = {}
            for core in (c, ref):
                X, w = state[id(core)]
                out[id(core)] = core.step(X, w, 13.54, np.zeros(3), meas, k)
                state[id(core)] = out[id(core)][0:2]
            got, want = out[id(c)], out[id(ref)]
            np.testing.assert_allclose(got[2], want[2], rtol=1e-9,
                                       atol=1e-9)


def test_other_inputs_run_the_reference():
    """No IMU sample (attitude unknown) or blocks out of the adapter's
    order: the numpy reference runs, bit for bit."""
    c, ref = cores("marginal")
    rng = np.random.default_rng(3)
    X, w, meas, k = random_tick(rng, ref, ("flow", "gps"), False, False)
    swapped = Measurements(("rpy", "rates", "gps", "flow"),
                           np.r_[meas.z[0:6], meas.z[8:11], meas.z[6:8]],
                           np.r_[meas.std[0:6], meas.std[8:11],
                                 meas.std[6:8]])
    no_imu = Measurements(("flow", "gps"), meas.z[6:], meas.std[6:])
    for m in (swapped, no_imu):
        got = c.step(X.copy(), w.copy(), 13.5, np.zeros(3), m, k)
        want = ref.step(X.copy(), w.copy(), 13.5, np.zeros(3), m, k)
        for g, r in zip(got, want):
            np.testing.assert_array_equal(g, r)


@pytest.mark.parametrize("pf", [dict(preset="literal", roughening=0.5),
                                dict(preset="literal", state="full"),
                                dict(state="full")])
def test_configurations_without_a_kernel_run_the_reference(pf):
    params = dut.ParticleFilterParams(**pf)
    core = dut.make_core(model(), params.process_std(FusionParams()),
                         params)
    assert core._native_step is None
