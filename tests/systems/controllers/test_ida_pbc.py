"""IDA-PBC (6.5)-(6.6): law, signs, gain design, closed-loop equilibrium."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

import uavlab.systems.controllers.ida_pbc as dut
from uavlab.systems.controllers.payload_baseline import (
    PayloadBaselineController,
)
from uavlab.systems.plants.cable_payload import (
    AddCablePayloadQuadrotor,
    CablePayloadParams,
)

PARAMS = dut.IdaPbcParams()
TARGET = np.array([0.5, -0.3, 0.8, 0, 0, 0, 0, 0, 0])


def _hover_at(p):
    s = np.zeros(12)
    s[:3] = p
    return s


def test_inputs_are_the_quadrotor_state_and_the_reference_only():
    for controller in (dut.IdaPbcController(), PayloadBaselineController()):
        names = {controller.get_input_port(i).get_name():
                 controller.get_input_port(i).size()
                 for i in range(controller.num_input_ports())}
        assert names == {"state": 12, "reference": 9}  # no swing input
        assert controller.GetOutputPort("thrust_torque").size() == 4


def test_hover_at_the_target_commands_the_loaded_weight():
    f, t_phi, t_theta, t_psi = dut.ida_pbc_command(
        _hover_at(TARGET[:3]), TARGET, PARAMS)
    assert f == pytest.approx(PARAMS.total_mass * PARAMS.gravity)
    assert (t_phi, t_theta, t_psi) == pytest.approx((0, 0, 0), abs=1e-15)


def test_signs_move_the_drone_towards_the_target():
    # Behind the target in x: pitch up torque is negative -> theta < 0 ->
    # thrust tilts to -x (R = Rz Ry Rx, (1.5)).
    _, _, t_theta, _ = dut.ida_pbc_command(
        _hover_at(TARGET[:3] + [0.2, 0, 0]), TARGET, PARAMS)
    assert t_theta < 0
    # Beyond it in y: positive roll pushes towards -y.
    _, t_phi, _, _ = dut.ida_pbc_command(
        _hover_at(TARGET[:3] + [0, 0.2, 0]), TARGET, PARAMS)
    assert t_phi > 0
    # The transverse plane is the same law about the roll inertia.
    assert abs(t_phi) == pytest.approx(
        abs(t_theta) * PARAMS.transverse_inertia_ratio)
    f, _, _, _ = dut.ida_pbc_command(
        _hover_at(TARGET[:3] + [0, 0, -0.1]), TARGET, PARAMS)
    assert f > PARAMS.total_mass * PARAMS.gravity


def test_designed_gains_are_the_defaults_and_damp_every_mode():
    plant = CablePayloadParams()
    g = dut.design_ida_pbc_gains(plant)
    d = dut.IdaPbcGains()
    for name in ("k_a", "k_f", "k_px", "k_ptheta", "k_pz", "k_d"):
        assert getattr(g, name) == pytest.approx(getattr(d, name), rel=2e-3)
    a = dut.planar_closed_loop((d.k_a + d.k_c, d.k_px, d.k_c + d.k_f,
                                d.k_ptheta), plant)
    ev, zeta = dut.damping_ratios(a)
    assert np.all(ev.real < -0.79)
    assert np.min(zeta) > 0.14  # the swing modes included
    # The load-blind cascade (autopilot 12 rad/s, PD (5.13)) in the same
    # linear form barely damps the swing.
    i_t, w, z, g0 = plant.inertia[1], 12.0, 0.9, plant.gravity
    cascade = (i_t * w * w * 2.5 / g0, i_t * w * w * 2.0 / g0,
               2 * z * w * i_t, i_t * w * w)
    _, zeta_c = dut.damping_ratios(dut.planar_closed_loop(cascade, plant))
    assert np.min(zeta_c) < 0.5 * np.min(zeta)


def _closed_loop(x0, joint_angles=(0.0, 0.0)):
    builder = DiagramBuilder()
    plant = AddCablePayloadQuadrotor(builder, CablePayloadParams(),
                                     visuals=False)
    ctrl = builder.AddSystem(dut.IdaPbcController(PARAMS))
    ref = builder.AddSystem(ConstantVectorSource(TARGET))
    builder.Connect(ref.get_output_port(), ctrl.GetInputPort("reference"))
    builder.Connect(plant.state_output, ctrl.GetInputPort("state"))
    builder.Connect(ctrl.GetOutputPort("thrust_torque"),
                    plant.thrust_torque_input)
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    plant.set_state(ctx, x0, joint_angles)
    return diagram, ctx, plant


def test_closed_loop_equilibrium_is_the_target_with_zero_swing():
    diagram, ctx, plant = _closed_loop(_hover_at(TARGET[:3]))
    sim = Simulator(diagram, ctx)
    sim.AdvanceTo(0.05)  # first command sampled
    xdot = plant.plant.EvalTimeDerivatives(
        plant.plant.GetMyContextFromRoot(ctx)).CopyToVector()
    np.testing.assert_allclose(xdot, 0.0, atol=1e-9)
    # From 0.6 m away with a 12 deg swing, it returns there, swing gone.
    diagram, ctx, plant = _closed_loop(
        _hover_at(TARGET[:3] + [-0.4, 0.4, 0.1]),
        joint_angles=(math.radians(12), math.radians(-8)))
    sim = Simulator(diagram, ctx)
    sim.AdvanceTo(12.0)
    ac = plant.adapter.GetMyContextFromRoot(ctx)
    s = plant.state_output.Eval(ac)
    np.testing.assert_allclose(s[:3], TARGET[:3], atol=0.02)
    assert np.max(np.abs(plant.swing_output.Eval(ac))) < math.radians(0.5)


def test_nan_state_holds_the_last_command():
    ctrl = dut.IdaPbcController(PARAMS)
    ctx = ctrl.CreateDefaultContext()
    s = _hover_at(TARGET[:3] + [0.3, 0, 0])
    ctrl.GetInputPort("state").FixValue(ctx, s)
    ctrl.GetInputPort("reference").FixValue(ctx, TARGET)
    first = ctrl.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector()
    ctx.SetDiscreteState(first.CopyToVector())
    s[4] = np.nan
    ctrl.GetInputPort("state").FixValue(ctx, s)
    held = ctrl.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector()
    np.testing.assert_array_equal(held.CopyToVector(), first.CopyToVector())
    assert np.all(np.isfinite(held.CopyToVector()))


def test_position_error_clip_bounds_the_far_set_point_torque():
    from dataclasses import replace

    clipped = replace(PARAMS, max_position_error=0.5)
    far = _hover_at(TARGET[:3] + [3.0, -3.0, 0])
    near = _hover_at(TARGET[:3] + [0.5, -0.5, 0])
    assert dut.ida_pbc_command(far, TARGET, clipped) == pytest.approx(
        dut.ida_pbc_command(near, TARGET, PARAMS))
    assert abs(dut.ida_pbc_command(far, TARGET, PARAMS)[2]) > 5 * abs(
        dut.ida_pbc_command(far, TARGET, clipped)[2])
