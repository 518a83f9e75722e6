"""The native PD (pd_kernel.c) gives pd_position_command's bits exactly
(tolerance 0) on random states and references and holds on NaN; the Drake
system's update equals the reference with and without it."""

import ctypes

import numpy as np
import pytest

from uavlab.systems import native
from uavlab.systems.controllers.pd import (
    KERNEL,
    PDGains,
    PDPositionController,
    gains_array,
    pd_position_command,
)

LIB = native.load(KERNEL)


def _kernel(gains):
    x, r, g, out = np.zeros(12), np.zeros(9), gains_array(gains), np.zeros(4)
    call = native.bind(LIB, "pd_command", [x, r, g, out],
                       restype=ctypes.c_int)
    return x, r, out, call


@pytest.mark.skipif(LIB is None, reason="no C compiler")
@pytest.mark.parametrize("seed", range(3))
def test_kernel_equals_the_reference(seed):
    rng = np.random.default_rng(seed)
    gains = PDGains(k_dz=0.3, k_dpsi=0.2, psi_d=rng.uniform(-3, 3))
    x, r, out, call = _kernel(gains)
    for _ in range(500):
        x[:] = rng.normal(0, 2, 12)
        x[5] = rng.uniform(-20, 20)  # yaw far outside [-pi, pi): wrap
        r[:] = rng.normal(0, 2, 9)
        r[8] = rng.normal(-6, 6)  # T/m below g/2 sometimes (its floor)
        assert call() == 1
        assert out.tolist() == list(pd_position_command(x.tolist(),
                                                        r.tolist(), gains))


@pytest.mark.skipif(LIB is None, reason="no C compiler")
def test_nan_leaves_the_command_untouched():
    x, r, out, call = _kernel(PDGains())
    out[:] = 7.0
    x[4] = np.nan
    assert call() == 0
    x[4], r[2] = 0.0, np.nan
    assert call() == 0
    assert out.tolist() == [7.0] * 4


@pytest.mark.parametrize("use_native", ["1", "0"])
def test_system_update_is_the_reference(monkeypatch, use_native):
    monkeypatch.setattr(native, "_LOADED", {})
    monkeypatch.setenv("UAVLAB_NATIVE", use_native)
    pd = PDPositionController()
    assert (pd._native is None) == (use_native == "0" or LIB is None)
    context = pd.CreateDefaultContext()
    rng = np.random.default_rng(4)
    x, r = rng.normal(size=12), rng.normal(size=9)
    pd.GetInputPort("state").FixValue(context, x)
    pd.GetInputPort("reference").FixValue(context, r)
    state = pd.EvalUniquePeriodicDiscreteUpdate(context)
    assert state.get_vector().value().tolist() == list(
        pd_position_command(x.tolist(), r.tolist(), PDGains()))
    x[0] = np.nan  # held: the update keeps the current command
    pd.GetInputPort("state").FixValue(context, x)
    context.SetDiscreteState([1.0, 2.0, 3.0, 4.0])
    state = pd.EvalUniquePeriodicDiscreteUpdate(context)
    assert state.get_vector().value().tolist() == [1.0, 2.0, 3.0, 4.0]
