"""The native gusty-wind tick (wind_kernel.c) gives GustyWindModel.step's
bits exactly (tolerance 0) on random states, in and out of gusts, clipped
and not; the Drake system's ticks equal the reference with and without
it."""

import numpy as np
import pytest

from uavlab.systems import native
from uavlab.systems.plants.wind import (
    KERNEL,
    GustyWind,
    GustyWindModel,
    WindParams,
    kernel_coefficients,
)

LIB = native.load(KERNEL)


@pytest.mark.skipif(LIB is None, reason="no C compiler")
@pytest.mark.parametrize("seed", range(3))
def test_kernel_equals_the_reference(seed):
    rng = np.random.default_rng(seed)
    model = GustyWindModel(WindParams(seed=seed, gust_rate_hz=2.0,
                                      max_force=1.0 + seed))
    s, u, n, out = np.zeros(8), np.zeros(4), np.zeros(3), np.zeros(11)
    call = native.bind(LIB, "wind_step",
                       [s, u, n, kernel_coefficients(model), out])
    for _ in range(1000):
        k = int(rng.integers(0, 100000))
        s[0:3] = rng.normal(0, 1, 3)
        s[3] = rng.choice([-1.0, k * model.dt - rng.uniform(0, 8)])
        s[4], s[5:7], s[7] = rng.uniform(2, 6), rng.normal(0, 1, 2), k
        u[:], n[:] = model.uniforms.row(k), model.normals.row(k)
        force, new = model.step(s[0:7], k)
        call()
        want = np.array([*force, *new, k + 1.0])
        assert out.view(np.uint64).tolist() == \
            want.view(np.uint64).tolist()


def _ticks(use_native, monkeypatch, n=300):
    monkeypatch.setattr(native, "_LOADED", {})
    monkeypatch.setenv("UAVLAB_NATIVE", use_native)
    wind = GustyWind(WindParams(gust_rate_hz=1.0))
    assert (wind._native is not None) == (use_native == "1"
                                          and LIB is not None)
    ctx = wind.CreateDefaultContext()
    rows = []
    for _ in range(n):
        ds = wind.AllocateDiscreteVariables()
        ds.SetFrom(ctx.get_discrete_state())
        wind._update(ctx, ds)
        ctx.SetDiscreteState(ds)
        rows.append([ds.get_vector(i).CopyToVector().tolist()
                     for i in range(ds.num_groups())])
    return rows


def test_system_ticks_are_the_same_with_and_without_the_kernel(monkeypatch):
    assert _ticks("1", monkeypatch) == _ticks("0", monkeypatch)
