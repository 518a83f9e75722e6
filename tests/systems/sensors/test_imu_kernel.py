"""The native IMU tick (imu_kernel.c) gives ImuModel.step's bits exactly
(tolerance 0) on random states, biases and noise rows, first tick and
later; the Drake system's update equals the reference with and without the
kernel; the realistic errors keep the Python model."""

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from uavlab.systems import native
from uavlab.systems.sensors.imu import (
    KERNEL,
    Imu,
    ImuModel,
    ImuParams,
    kernel_coefficients,
)

LIB = native.load(KERNEL)


@pytest.mark.skipif(LIB is None, reason="no C compiler")
@pytest.mark.parametrize("seed", range(3))
def test_kernel_equals_the_reference(seed):
    rng = np.random.default_rng(seed)
    model = ImuModel(ImuParams(seed=seed, rpy_bias_tau_s=np.inf,
                               gyro_noise_std=0.02 * (seed + 1)))
    x, internal, n = np.zeros(12), np.zeros(13), np.zeros(18)
    out = np.zeros(25)
    call = native.bind(LIB, "imu_step",
                       [x, internal, n, kernel_coefficients(model), out])
    for k in range(500):
        x[:] = rng.normal(0, 1.5, 12)
        x[5] = rng.uniform(-10, 10)
        internal[:] = rng.normal(0, 0.5, 13)
        internal[12] = 0.0 if k % 5 == 0 else float(k)  # first tick: no v
        n[:] = rng.standard_normal(18)
        k_tick = int(internal[12])
        prev_v = x[6:9].tolist() if k_tick == 0 else internal[9:12].tolist()
        model.noise.row = lambda _k, row=n.copy(): row  # this tick's draws
        rpy, gyro, eul, acc, bias = model.step(x, prev_v, internal[0:9],
                                               k_tick)
        want = [*rpy, *gyro, *eul, *acc, *bias, *x[6:9].tolist(),
                float(k_tick + 1)]
        call()
        got = out.tolist()
        assert np.array(got).view(np.uint64).tolist() == \
            np.array(want).view(np.uint64).tolist()


def _ticks(params, use_native, monkeypatch, n=40):
    monkeypatch.setattr(native, "_LOADED", {})
    monkeypatch.setenv("UAVLAB_NATIVE", use_native)
    b = DiagramBuilder()
    imu = b.AddSystem(Imu(params))
    src = b.AddSystem(ConstantVectorSource(
        np.random.default_rng(1).normal(0, 1, 12)))
    b.Connect(src.get_output_port(), imu.get_input_port(0))
    d = b.Build()
    ctx = imu.GetMyMutableContextFromRoot(d.CreateDefaultContext())
    assert (imu._native is not None) == (
        use_native == "1" and not params.realistic
        and native.load(KERNEL) is not None)
    rows = []
    for _ in range(n):
        ds = imu.AllocateDiscreteVariables()
        ds.SetFrom(ctx.get_discrete_state())
        imu._update(ctx, ds)
        ctx.SetDiscreteState(ds)
        rows.append([ds.get_vector(k).CopyToVector().tolist()
                     for k in range(ds.num_groups())])
    return rows


@pytest.mark.parametrize("params", [ImuParams(), ImuParams(
    gyro_bias_rw_std=2e-4, accel_scale_std=0.01)])
def test_system_ticks_are_the_same_with_and_without_the_kernel(
        monkeypatch, params):
    assert _ticks(params, "1", monkeypatch) == _ticks(params, "0",
                                                      monkeypatch)
