"""The native sliding-mode tick (sliding_mode_kernel.c) gives
sliding_mode_step's bits exactly (tolerance 0) on random estimates,
references and integrals, for both laws, both vertical modes and the
optional yaw-reference and angle-offset inputs; it holds on NaN. The Drake
system's update equals the reference with and without the kernel."""

import ctypes
import math

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from uavlab.systems import native
from uavlab.systems.controllers.sliding_mode import (
    KERNEL,
    SlidingModeController,
    SlidingModeParams,
    kernel_params,
    sliding_mode_step,
)

LIB = native.load(KERNEL)


def _kernel(params, max_thrust):
    x, r, i, opt = np.zeros(12), np.zeros(9), np.zeros(6), np.zeros(4)
    p, out = kernel_params(params, max_thrust), np.zeros(22)
    call = native.bind(LIB, "smc_step", [x, r, i, opt, p, out],
                       [ctypes.c_int], restype=ctypes.c_int)
    return x, r, i, opt, out, call


def _same_bits(got, want):
    """Bit for bit (the sign of a zero too); NaN where the other is."""
    got, want = np.asarray(got, float), np.asarray(want, float)
    nan = np.isnan(want)
    assert (np.isnan(got) == nan).all()
    assert (got[~nan].view(np.uint64) == want[~nan].view(np.uint64)).all()


CASES = [SlidingModeParams(),
         SlidingModeParams(law="super_twisting"),
         SlidingModeParams(vertical="external", yaw_d=0.4),
         SlidingModeParams(law="super_twisting", vertical="external")]


@pytest.mark.skipif(LIB is None, reason="no C compiler")
@pytest.mark.parametrize("case", range(len(CASES)))
def test_kernel_equals_the_reference(case):
    params = CASES[case]
    rng = np.random.default_rng(case)
    max_thrust = 2.0 * params.mass * params.gravity
    x, r, i, opt, out, call = _kernel(params, max_thrust)
    for n in range(600):
        x[:] = rng.normal(0, 2, 12)
        x[5] = rng.uniform(-20, 20)  # yaw far outside [-pi, pi)
        r[:] = rng.normal(0, 2, 9)
        r[8] = rng.normal(-8, 8)  # u_z <= 0 sometimes (level, no thrust)
        i[:] = rng.normal(0, 3, 6)  # past the integral limit sometimes
        opt[:] = rng.normal(0, 1, 4)
        flags = n % 4
        if n % 7 == 0:
            opt[rng.integers(0, 2)] = np.nan  # a lost yaw reference
        if n % 11 == 0:
            x[5] = np.nan  # yaw extracted at psi_d then
        if n % 13 == 0:
            x[0:2] = r[0:2] + rng.normal(0, 1e-12, 2)  # ~zero thrust x, y
        want = sliding_mode_step(
            x.tolist(), r.tolist(), i.tolist(),
            opt[0:2].tolist() if flags & 1 else None,
            opt[2:4].tolist() if flags & 2 else None, params, max_thrust)
        assert call(flags) == 1
        _same_bits(out, want)


@pytest.mark.skipif(LIB is None, reason="no C compiler")
def test_nan_feedback_leaves_the_output_untouched():
    x, r, i, opt, out, call = _kernel(SlidingModeParams(), 27.0)
    out[:] = 7.0
    x[7] = np.nan
    assert call(0) == 0
    x[7], r[1] = 0.0, math.inf
    assert call(0) == 0
    assert out.tolist() == [7.0] * 22
    assert sliding_mode_step(x.tolist(), r.tolist(), i.tolist(), None,
                             None, SlidingModeParams(), 27.0) is None


def _update(params, use_native, monkeypatch):
    monkeypatch.setattr(native, "_LOADED", {})
    monkeypatch.setenv("UAVLAB_NATIVE", use_native)
    b = DiagramBuilder()
    smc = b.AddSystem(SlidingModeController(params))
    rng = np.random.default_rng(4)
    for name, size in (("estimated_state", 12), ("reference", 9),
                       ("angle_offset", 2), ("yaw_reference", 2)):
        src = b.AddSystem(ConstantVectorSource(rng.normal(0, 1, size)))
        b.Connect(src.get_output_port(), smc.GetInputPort(name))
    d = b.Build()
    ctx = smc.GetMyContextFromRoot(d.CreateDefaultContext())
    ctx.get_mutable_discrete_state(0).SetFromVector(rng.normal(0, 1, 6))
    ds = smc.AllocateDiscreteVariables()
    ds.SetFrom(ctx.get_discrete_state())
    smc._update(ctx, ds)
    return [ds.get_vector(k).CopyToVector().tolist()
            for k in range(ds.num_groups())]


@pytest.mark.parametrize("law", ["twisting", "super_twisting"])
def test_system_update_is_the_same_with_and_without_the_kernel(
        monkeypatch, law):
    params = SlidingModeParams(law=law)
    assert _update(params, "1", monkeypatch) == _update(params, "0",
                                                        monkeypatch)
