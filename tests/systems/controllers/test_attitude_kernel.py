"""The native attitude/altitude PD (attitude_kernel.c) gives
attitude_altitude_pd's bits exactly (tolerance 0) on random states and
set-points, tilted past the compensation cap and saturating both ways;
it holds on NaN; the Drake system's update equals the reference with and
without it."""

import ctypes

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from uavlab.systems import native
from uavlab.systems.controllers.attitude import (
    KERNEL,
    AttitudeAltitudeController,
    AttitudeGains,
    attitude_altitude_pd,
    gains_array,
)
from uavlab.systems.plants.quadrotor import QuadrotorParams

LIB = native.load(KERNEL)


@pytest.mark.skipif(LIB is None, reason="no C compiler")
@pytest.mark.parametrize("seed", range(3))
def test_kernel_equals_the_reference(seed):
    rng = np.random.default_rng(seed)
    gains = AttitudeGains(k_p_z=rng.uniform(1, 6), k_d_psi=0.2 + seed)
    params = QuadrotorParams()
    x, sp, out = np.zeros(12), np.zeros(5), np.zeros(4)
    call = native.bind(LIB, "attitude_pd",
                       [x, sp, gains_array(gains, params), out],
                       restype=ctypes.c_int)
    for _ in range(1000):
        x[:] = rng.normal(0, 1.2, 12)  # tilts past the cap sometimes
        x[5] = rng.uniform(-20, 20)
        sp[:] = rng.normal(0, 3, 5)  # thrust below 0 and above the max
        want = attitude_altitude_pd(x.tolist(), sp.tolist(), gains,
                                    params.mass, params.gravity)
        assert call() == 1
        assert out.view(np.uint64).tolist() == \
            np.array(want).view(np.uint64).tolist()


@pytest.mark.skipif(LIB is None, reason="no C compiler")
def test_nan_leaves_the_output_untouched():
    x, sp, out = np.zeros(12), np.zeros(5), np.full(4, 7.0)
    call = native.bind(LIB, "attitude_pd", [
        x, sp, gains_array(AttitudeGains(), QuadrotorParams()), out],
        restype=ctypes.c_int)
    x[10] = np.nan
    assert call() == 0
    x[10], sp[4] = 0.0, np.nan
    assert call() == 0
    assert out.tolist() == [7.0] * 4


@pytest.mark.parametrize("use_native", ["1", "0"])
def test_system_update_is_the_reference(monkeypatch, use_native):
    monkeypatch.setattr(native, "_LOADED", {})
    monkeypatch.setenv("UAVLAB_NATIVE", use_native)
    rng = np.random.default_rng(5)
    x, sp = rng.normal(0, 0.5, 12), rng.normal(0, 1, 5)
    b = DiagramBuilder()
    att = b.AddSystem(AttitudeAltitudeController())
    for name, v in (("state", x), ("setpoint", sp)):
        src = b.AddSystem(ConstantVectorSource(v))
        b.Connect(src.get_output_port(), att.GetInputPort(name))
    d = b.Build()
    ctx = att.GetMyContextFromRoot(d.CreateDefaultContext())
    ds = att.AllocateDiscreteVariables()
    att._update(ctx, ds)
    want = attitude_altitude_pd(x.tolist(), sp.tolist(), AttitudeGains(),
                                QuadrotorParams().mass,
                                QuadrotorParams().gravity)
    assert ds.get_vector(0).CopyToVector().tolist() == list(want)
