"""Tests of the Newton-Euler quadrotor (1.3)-(1.8)."""

import math

import numpy as np
import pytest
from pydrake.examples import QuadrotorPlant as DrakeQuadrotorPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import MatrixGain, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from uavlab.systems.plants import quadrotor as dut

FREE = dut.QuadrotorParams(ground=False)


def _fix(
    plant, context, thrust, torque=(0.0, 0.0, 0.0), force=None, ext_torque=None
):
    plant.GetInputPort("thrust_torque").FixValue(
        context, np.array([thrust, *torque])
    )
    if force is not None:
        plant.GetInputPort("external_force").FixValue(context, np.array(force))
    if ext_torque is not None:
        plant.GetInputPort("external_torque").FixValue(
            context, np.array(ext_torque)
        )


def _state(plant, context):
    return plant.GetOutputPort("state").Eval(context)


def test_ports():
    plant = dut.QuadrotorPlant()
    assert plant.GetInputPort("thrust_torque").size() == 4
    assert plant.GetInputPort("external_force").size() == 3
    assert plant.GetInputPort("external_torque").size() == 3
    assert plant.GetOutputPort("state").size() == 12
    # The state output must not depend on the inputs (closes loops).
    assert not plant.HasAnyDirectFeedthrough()
    assert not dut.QuadrotorPlant(time_step=0.01).HasAnyDirectFeedthrough()


@pytest.mark.parametrize("time_step", [0.0, 0.005])
def test_hover_equilibrium(time_step):
    p = dut.QuadrotorParams()
    plant = dut.QuadrotorPlant(p, time_step=time_step)
    ctx = plant.CreateDefaultContext()
    x0 = np.zeros(12)
    x0[:3] = [1.0, -2.0, 3.0]
    x0[5] = 0.7
    plant.set_initial_state(ctx, x0)
    _fix(plant, ctx, p.weight)
    sim = Simulator(plant, ctx)
    sim.AdvanceTo(2.0)
    np.testing.assert_allclose(_state(plant, ctx), x0, atol=1e-12)


@pytest.mark.parametrize("time_step", [0.0, 0.01])
def test_free_fall(time_step):
    plant = dut.QuadrotorPlant(FREE, time_step=time_step)
    ctx = plant.CreateDefaultContext()
    x0 = np.zeros(12)
    x0[2] = 50.0
    x0[6] = 1.5
    plant.set_initial_state(ctx, x0)
    _fix(plant, ctx, 0.0)
    sim = Simulator(plant, ctx)
    t = 1.0
    sim.AdvanceTo(t)
    x = _state(plant, ctx)
    assert x[2] == pytest.approx(50.0 - 0.5 * FREE.gravity * t * t, abs=1e-9)
    assert x[8] == pytest.approx(-FREE.gravity * t, abs=1e-9)
    assert x[0] == pytest.approx(1.5 * t, abs=1e-9)


@pytest.mark.parametrize("axis,inertia_index", [(0, 0), (1, 1), (2, 2)])
def test_torque_step_closed_form(axis, inertia_index):
    """A single-axis torque from rest: angle = tau t^2 / (2 I)."""
    plant = dut.QuadrotorPlant(FREE, time_step=0.0)
    ctx = plant.CreateDefaultContext()
    x0 = np.zeros(12)
    x0[2] = 10.0
    plant.set_initial_state(ctx, x0)
    tau = [0.0, 0.0, 0.0]
    tau[axis] = 0.01
    _fix(plant, ctx, FREE.weight, tau)
    sim = Simulator(plant, ctx)
    sim.get_mutable_integrator().set_target_accuracy(1e-10)
    t = 0.5
    sim.AdvanceTo(t)
    x = _state(plant, ctx)
    inertia = FREE.inertia[inertia_index]
    assert x[3 + axis] == pytest.approx(0.01 * t * t / (2 * inertia), rel=1e-7)
    assert x[9 + axis] == pytest.approx(0.01 * t / inertia, rel=1e-7)
    others = [i for i in range(3) if i != axis]
    assert np.all(np.abs(x[[3 + i for i in others]]) < 1e-9)


def test_positive_pitch_accelerates_forward_positive_roll_to_minus_y():
    """R = Rz Ry Rx (1.5): theta > 0 tilts thrust to +x, phi > 0 to -y."""
    p = FREE
    x = [0.0] * 12
    x[4] = 0.1
    d = dut.quadrotor_derivatives(
        x, p.weight, (0, 0, 0), (0, 0, 0), (0, 0, 0), p
    )
    assert d[6] == pytest.approx(p.gravity * math.sin(0.1))
    x = [0.0] * 12
    x[3] = 0.1
    d = dut.quadrotor_derivatives(
        x, p.weight, (0, 0, 0), (0, 0, 0), (0, 0, 0), p
    )
    assert d[7] == pytest.approx(-p.gravity * math.sin(0.1))


def test_external_force_and_torque():
    p = FREE
    plant = dut.QuadrotorPlant(p)
    ctx = plant.CreateDefaultContext()
    _fix(
        plant,
        ctx,
        p.weight,
        force=[0.69, -1.38, 0.0],
        ext_torque=[0.0, 0.0, 0.03],
    )
    d = plant.EvalTimeDerivatives(ctx).CopyToVector()
    np.testing.assert_allclose(d[6:9], [0.5, -1.0, 0.0], atol=1e-12)
    assert d[11] == pytest.approx(0.03 / p.inertia[2])


def test_ground_rest_and_takeoff():
    p = dut.QuadrotorParams()
    for time_step in (0.0, 0.005):
        plant = dut.QuadrotorPlant(p, time_step=time_step)
        ctx = plant.CreateDefaultContext()
        _fix(plant, ctx, 0.8 * p.weight)
        sim = Simulator(plant, ctx)
        sim.AdvanceTo(1.0)
        x = _state(plant, ctx)
        assert x[2] == 0.0 and x[8] == 0.0
        # Thrust above the weight lifts off: (0.2 g) t^2 / 2 after 1 s.
        _fix(plant, ctx, 1.2 * p.weight)
        sim.AdvanceTo(2.0)
        x = _state(plant, ctx)
        assert x[2] == pytest.approx(0.1 * p.gravity, rel=1e-3)


def test_ground_no_penetration_on_drop():
    p = dut.QuadrotorParams()
    for time_step, max_depth in ((0.005, 0.0), (0.0, 0.01)):
        plant = dut.QuadrotorPlant(p, time_step=time_step)
        ctx = plant.CreateDefaultContext()
        x0 = np.zeros(12)
        x0[2] = 0.05
        x0[8] = -1.0
        x0[6] = 0.5
        plant.set_initial_state(ctx, x0)
        _fix(plant, ctx, 0.0)
        sim = Simulator(plant, ctx)
        zmin = 1.0
        for k in range(1, 101):
            sim.AdvanceTo(0.01 * k)
            zmin = min(zmin, _state(plant, ctx)[2])
        x = _state(plant, ctx)
        assert zmin >= -max_depth
        assert abs(x[2]) < 1e-3 and abs(x[8]) < 1e-3
        assert abs(x[6]) < 1e-3  # friction stopped the skid


def test_rotor_model_and_mixer():
    p = dut.QuadrotorParams()
    assert dut.rotor_thrust(800.0, p.k_m) == pytest.approx(p.k_m * 640000.0)
    mixer = dut.RotorMixer(p)
    ctx = mixer.CreateDefaultContext()
    f = np.array([1.0, 2.0, 3.0, 4.5])
    mixer.GetInputPort("rotor_forces").FixValue(ctx, f)
    out = mixer.GetOutputPort("thrust_torque").Eval(ctx)
    arm, b = p.arm_length, p.b
    M = np.array(
        [
            [1, 1, 1, 1],
            [arm, -arm, arm, -arm],
            [arm, -arm, -arm, arm],
            [b, b, -b, -b],
        ]
    )
    np.testing.assert_allclose(out, M @ f)


def test_matches_drake_quadrotor_plant():
    """Same m, I and inputs as pydrake.examples.QuadrotorPlant, to 1e-6."""
    m, L, kF, kM = 0.775, 0.15, 1.0, 0.0245
    inertia = np.diag([0.0015, 0.0025, 0.0035])
    drake_plant_params = (m, L, inertia, kF, kM)
    params = dut.QuadrotorParams(
        mass=m, inertia=(0.0015, 0.0025, 0.0035), gravity=9.81, ground=False
    )
    builder = DiagramBuilder()
    ref = builder.AddSystem(DrakeQuadrotorPlant(*drake_plant_params))
    ours = builder.AddSystem(dut.QuadrotorPlant(params, time_step=0.0))
    # Drake's rotor inputs u_i (thrust kF u_i): hover plus smooth wiggles.
    times = np.linspace(0.0, 5.0, 26)
    rng = np.random.default_rng(0)
    hover = m * 9.81 / 4
    u = hover + 0.004 * rng.standard_normal((4, times.size))
    source = builder.AddSystem(
        TrajectorySource(PiecewisePolynomial.CubicShapePreserving(times, u))
    )
    # Drake's own mixing (quadrotor_plant.cc): '+' layout.
    mix = np.array(
        [
            [kF, kF, kF, kF],
            [0.0, L * kF, 0.0, -L * kF],
            [-L * kF, 0.0, L * kF, 0.0],
            [kM, -kM, kM, -kM],
        ]
    )
    gain = builder.AddSystem(MatrixGain(mix))
    builder.Connect(source.get_output_port(), ref.get_input_port(0))
    builder.Connect(source.get_output_port(), gain.get_input_port())
    builder.Connect(gain.get_output_port(), ours.GetInputPort("thrust_torque"))
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    x0 = np.zeros(12)
    x0[2] = 1.0
    x0[3:6] = [0.1, -0.2, 0.3]
    x0[9:12] = [0.2, 0.1, -0.3]
    ref.GetMyMutableContextFromRoot(ctx).SetContinuousState(x0)
    ours.GetMyMutableContextFromRoot(ctx).SetContinuousState(x0)
    sim = Simulator(diagram, ctx)
    integrator = sim.get_mutable_integrator()
    integrator.set_target_accuracy(1e-10)
    max_diff, max_motion = 0.0, 0.0
    for t in np.linspace(0.1, 5.0, 50):
        sim.AdvanceTo(t)
        a = ref.get_output_port(0).Eval(ref.GetMyContextFromRoot(ctx))
        b = ours.GetOutputPort("state").Eval(ours.GetMyContextFromRoot(ctx))
        max_diff = max(max_diff, float(np.max(np.abs(a - b))))
        max_motion = max(max_motion, float(np.max(np.abs(b - x0))))
    print(f"max |drake - ours| = {max_diff:.2e}, motion {max_motion:.2f}")
    assert max_diff < 1e-6
    assert max_motion > 0.5  # the comparison covers a real manoeuvre


def test_discrete_rk4_agrees_with_continuous():
    """The fixed-step RK4 plant (5 ms) follows the continuous one closely."""
    x0 = np.zeros(12)
    x0[2] = 5.0
    x0[3:6] = [0.05, -0.05, 0.2]
    x0[9:12] = [0.3, -0.2, 0.1]
    states = []
    for time_step in (0.0, 0.005):
        plant = dut.QuadrotorPlant(FREE, time_step=time_step, initial_state=x0)
        ctx = plant.CreateDefaultContext()
        _fix(plant, ctx, 1.02 * FREE.weight, (0.001, -0.0005, 0.002))
        sim = Simulator(plant, ctx)
        if time_step == 0.0:
            sim.get_mutable_integrator().set_target_accuracy(1e-10)
        sim.AdvanceTo(2.0)
        states.append(_state(plant, ctx).copy())
    assert np.max(np.abs(states[0] - states[1])) < 1e-6
    assert np.max(np.abs(states[0] - x0)) > 0.1
