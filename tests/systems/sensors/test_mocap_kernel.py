"""The native motion-capture tick (mocap_kernel.c) gives MocapModel.step's
bits exactly (tolerance 0) on random poses (inside and outside the volume,
non-finite), occluded or not, for delays 0, 1 and 3; the Drake system's
ticks equal the reference with and without it."""

import ctypes
import math

import numpy as np
import pytest

from uavlab.systems import native
from uavlab.systems.sensors.mocap import (
    _SLOT,
    KERNEL,
    Mocap,
    MocapModel,
    MocapParams,
    kernel_coefficients,
)

LIB = native.load(KERNEL)


def _bits(values):
    return np.array(values, dtype=float).view(np.uint64).tolist()


@pytest.mark.skipif(LIB is None, reason="no C compiler")
@pytest.mark.parametrize("delay", [0, 1, 3])
@pytest.mark.parametrize("dropout", [0.0, 5.0])
def test_kernel_equals_the_reference(delay, dropout):
    rng = np.random.default_rng(delay + 7 * int(dropout))
    model = MocapModel(MocapParams(latency_samples=delay,
                                   dropout_rate_hz=dropout,
                                   seed=int(rng.integers(100))))
    pose, buf = np.zeros(6), np.zeros(max(6, _SLOT * delay))
    ctr, n, u = np.zeros(2), np.zeros(6), np.zeros(1)
    out = np.zeros(_SLOT * (delay + 1) + 2)
    call = native.bind(LIB, "mocap_step",
                       [pose, buf, ctr, n, u, kernel_coefficients(model),
                        out], [ctypes.c_int])
    for _ in range(2000):
        k = int(rng.integers(0, 100000))
        pose[:] = rng.uniform(-6.0, 6.0, 6)
        if rng.random() < 0.1:
            pose[int(rng.integers(6))] = rng.choice([math.nan, math.inf])
        buf[:] = rng.normal(0.0, 1.0, buf.size)
        if rng.random() < 0.2:
            buf[0:6] = math.nan  # nothing valid yet
        occluded = bool(rng.random() < 0.5)
        ctr[:] = (k, 1.0 if occluded else 0.0)
        n[:] = model.normals.row(k)
        if model.p_start > 0.0:
            u[0] = model.uniforms.row(k)[0]
        output = tuple(buf[0:6]) + (1.0,) if delay == 0 else ()
        buffer = buf[:_SLOT * delay].tolist()
        got, new_buffer, new_occluded = model.step(
            pose.tolist(), output, buffer, occluded, k)
        call(delay)
        want = [*got, *new_buffer, k + 1.0, 1.0 if new_occluded else 0.0]
        assert _bits(out) == _bits(want)


def _ticks(use_native, monkeypatch, params, n=400):
    monkeypatch.setattr(native, "_LOADED", {})
    monkeypatch.setenv("UAVLAB_NATIVE", use_native)
    mocap = Mocap(params)
    assert (mocap._native is not None) == (use_native == "1"
                                           and LIB is not None)
    ctx = mocap.CreateDefaultContext()
    rng = np.random.default_rng(5)
    rows = []
    for k in range(n):
        x = np.zeros(12)
        x[0:6] = rng.uniform(-5.0, 5.0, 6)  # in and out of the volume
        mocap.GetInputPort("state").FixValue(ctx, x)
        ds = mocap.AllocateDiscreteVariables()
        ds.SetFrom(ctx.get_discrete_state())
        mocap._update(ctx, ds)
        ctx.SetDiscreteState(ds)
        rows.append(_bits(np.concatenate(
            [ds.get_vector(i).CopyToVector()
             for i in range(ds.num_groups())])))
    return rows


@pytest.mark.parametrize("delay", [0, 2])
def test_system_ticks_are_the_same_with_and_without_the_kernel(
        monkeypatch, delay):
    params = MocapParams(latency_samples=delay, dropout_rate_hz=4.0)
    assert _ticks("1", monkeypatch, params) == _ticks("0", monkeypatch,
                                                      params)
