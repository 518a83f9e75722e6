"""The fusion adapter's native path (fusion_kernel.c) against its Python
tick, bit for bit (tolerance 0): on random inputs (sensor values, NaN
samples, an invalid sonar or fix, missing optional ports), random memos
(new and old samples, a (3.15) anchor or none) and random filter states,
one update of each of the four filters writes the same numbers into every
state group with the native gather and outputs as with `gather` and the
Python bookkeeping (both with the filter's own kernel), and the gather
gives `gather`'s blocks, z, std and pseudo-fix flag."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from uavlab.blocks.estimators import RigidBody, estimator_names, \
    make_fusion_estimator
from uavlab.blocks.sensors import add_gps, add_inertial_sensors
from uavlab.systems import native
from uavlab.systems.estimators.ekf import BLOCK_CODE
from uavlab.systems.estimators.fusion_system import (
    KERNEL,
    READINGS_OPTIONAL,
    SENSOR_READINGS,
    FusionParams,
)
from uavlab.systems.estimators.particle_filter import ParticleFilterParams
from uavlab.systems.plants.quadrotor import QuadrotorParams, QuadrotorPlant

LIB = native.load(KERNEL)
X0 = np.array([0.0, 0.0, 2.0] + [0.0] * 9)
NAMES = {v: k for k, v in BLOCK_CODE.items()}


def _params():
    """The default sensors' declared noise (the blocks' params)."""
    b = DiagramBuilder()
    plant = b.AddSystem(QuadrotorPlant(QuadrotorParams(), initial_state=X0))
    state = plant.GetOutputPort("state")
    return add_inertial_sensors(b, state, run_seed=0).merged(
        add_gps(b, state, run_seed=0)).params


def _make(kind):
    return make_fusion_estimator(
        kind, body=RigidBody.of(QuadrotorParams()), sensor_params=_params(),
        fusion=FusionParams(rate_hz=50.0), pf=ParticleFilterParams(),
        initial_state=X0, run_seed=0)


def _filters():
    return {kind: _make(kind) for kind in estimator_names()}


FILTERS = _filters()
PORTS = {"thrust_torque": 4, "imu_rpy": 3, "imu_euler_rates": 3,
         "optic_flow": 2, "altitude": 1, "altitude_valid": 1,
         "barometer": 1, "position_fix": 3, "position_fix_valid": 1}
OPTIONAL = ("thrust_torque", "altitude_valid", "barometer")


def _random_case(f, rng):
    """A context of ``f`` with random inputs, time and state."""
    ctx = f.CreateDefaultContext()
    values = {"thrust_torque": [13.5 + rng.normal(0, 1)]
              + list(rng.normal(0, 0.05, 3)),
              "imu_rpy": rng.normal(0, 0.1, 3),
              "imu_euler_rates": rng.normal(0, 0.2, 3),
              "optic_flow": rng.normal(0, 0.5, 2),
              "altitude": [rng.uniform(-0.5, 7.0)],
              "altitude_valid": [float(rng.random() < 0.8)],
              "barometer": [rng.normal(2.0, 1.0)],
              "position_fix": rng.normal(0, 5, 3),
              "position_fix_valid": [float(rng.random() < 0.8)]}
    fixed = {}
    for name, size in PORTS.items():
        v = np.array(values[name], float)
        if rng.random() < 0.1:
            v[rng.integers(0, size)] = rng.choice([np.nan, np.inf])
        if name in OPTIONAL and rng.random() < 0.2:
            continue  # unconnected
        f.GetInputPort(name).FixValue(ctx, v)
        fixed[name] = v
    if "thrust_torque" in fixed and rng.random() < 0.5:
        # the muxed copy of the same inputs (uavlab.blocks.estimators): a missing
        # optional source reads NaN, its flag 0
        f.GetInputPort("sensor_readings").FixValue(ctx, np.concatenate(
            [fixed.get(n, np.full(size, np.nan))
             for n, size in SENSOR_READINGS.items()]
            + [[float(n in fixed) for n in READINGS_OPTIONAL]]))
    t = rng.integers(0, 3000) / 50.0 + 0.0025
    ctx.SetTime(t)
    memo = ctx.get_mutable_discrete_state(f._memo).get_mutable_value()
    for i, p in enumerate(f._periods):
        memo[i] = math.floor(t / p + 1e-9) - rng.integers(0, 2)  # new/old
    memo[4:7] = (rng.normal(0, 3, 3) if rng.random() < 0.7
                 else [np.nan] * 3)
    est = ctx.get_mutable_discrete_state(f._est).get_mutable_value()
    est[:] = X0 + rng.normal(0, 0.5, 12)
    est[2] = rng.uniform(-1.0, 5.0)  # below ground sometimes (flow std)
    ctx.get_mutable_discrete_state(f._tick).get_mutable_value()[0] = \
        rng.integers(0, 5000)
    return ctx


def _update(f, ctx, use_native):
    saved = f._native_gather
    if not use_native:
        f._native_gather = None
    try:
        ds = f.AllocateDiscreteVariables()
        ds.SetFrom(ctx.get_discrete_state())
        f._update(ctx, ds)
    finally:
        f._native_gather = saved
    return [ds.get_vector(i).CopyToVector() for i in range(ds.num_groups())]


def _same_bits(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape
    nan = np.isnan(a)
    assert (np.isnan(b) == nan).all()
    assert (a[~nan].view(np.uint64) == b[~nan].view(np.uint64)).all()


@pytest.mark.skipif(LIB is None, reason="no C compiler")
@pytest.mark.parametrize("kind", estimator_names())
def test_native_gather_is_the_python_gather(kind):
    f = FILTERS[kind]
    assert f._native_gather is not None
    rng = np.random.default_rng(estimator_names().index(kind))
    for _ in range(300):
        ctx = _random_case(f, rng)
        ds = f.AllocateDiscreteVariables()
        ds.SetFrom(ctx.get_discrete_state())
        meas = f.gather(ctx, ds)
        f._gather_native(ctx, ctx.get_discrete_state())
        nb, m, pseudo = (int(v) for v in f._info)
        assert tuple(NAMES[int(c)] for c in f._codes[:nb]) == meas.blocks
        _same_bits(f._z[:m], meas.z)
        _same_bits(f._zstd[:m], meas.std)
        assert bool(pseudo) == meas.pseudo_fix
        _same_bits(f._new_memo, ds.get_vector(f._memo).CopyToVector())


@pytest.mark.skipif(LIB is None, reason="no C compiler")
@pytest.mark.parametrize("kind", estimator_names())
def test_native_tick_writes_the_python_ticks_state(kind):
    f = FILTERS[kind]
    rng = np.random.default_rng(7 + len(kind))
    for _ in range(150):
        ctx = _random_case(f, rng)
        for got, want in zip(_update(f, ctx, True), _update(f, ctx, False)):
            _same_bits(got, want)


@pytest.mark.skipif(LIB is None, reason="no C compiler")
@pytest.mark.parametrize("kind", ["ekf", "pf"])
def test_native_path_in_a_diagram_matches_the_python_one(kind):
    """The same 2 s of a filter fed by constant sources, both paths."""

    def run(use_native):
        b = DiagramBuilder()
        f = b.AddSystem(_make(kind))
        if not use_native:
            f._native_gather = None
        rng = np.random.default_rng(3)
        for name, size in PORTS.items():
            src = b.AddSystem(ConstantVectorSource(
                np.abs(rng.normal(1, 0.1, size))))
            b.Connect(src.get_output_port(), f.GetInputPort(name))
        d = b.Build()
        sim = Simulator(d)
        sim.AdvanceTo(2.0)
        ctx = f.GetMyContextFromRoot(sim.get_context())
        return [ctx.get_discrete_state().get_vector(i).CopyToVector()
                for i in range(ctx.num_discrete_state_groups())]

    for got, want in zip(run(True), run(False)):
        _same_bits(got, want)
