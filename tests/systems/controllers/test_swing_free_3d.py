"""Coupled 3D controller: linearisation, observer of the unmeasured swing,
closed-loop regulation."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

import uavlab.systems.controllers.swing_free_3d as dut
from uavlab.systems.plants.cable_payload import (
    AddCablePayloadQuadrotor,
    CablePayloadParams,
)

PLANT = CablePayloadParams()


def test_inputs_exclude_the_swing():
    ctrl = dut.SwingFree3dController()
    names = {ctrl.get_input_port(i).get_name(): ctrl.get_input_port(i).size()
             for i in range(ctrl.num_input_ports())}
    assert names == {"state": 12, "reference": 9}


def test_linearisation_has_the_loaded_pendulum_frequency():
    a, b, u0 = dut.linearize_hover(PLANT)
    assert u0[0] == pytest.approx(PLANT.total_mass * PLANT.gravity)
    ev = np.linalg.eigvals(a)
    # Closed form from (6.1)-(6.4): alpha'' = -(g/l)(Mt/M)(alpha + theta),
    # with theta held: two planes, the same frequency.
    w = math.sqrt(PLANT.gravity * PLANT.total_mass
                  / (PLANT.quadrotor_mass * PLANT.rod_length))
    oscillatory = np.sort(np.abs(ev.imag[ev.imag > 1e-3]))
    np.testing.assert_allclose(oscillatory, [w, w], rtol=1e-5)
    np.testing.assert_allclose(ev.real, 0.0, atol=1e-6)
    # Thrust accelerates z by 1/(M+m); pitch torque by 1/Iyy.
    assert b[10, 0] == pytest.approx(1.0 / PLANT.total_mass, rel=1e-6)
    assert b[12, 2] == pytest.approx(1.0 / PLANT.inertia[1], rel=1e-6)


def test_design_is_stable_in_closed_loop():
    d = dut.design_swing_free_3d(dut.SwingFree3dParams(), PLANT)
    ctrl_ev = np.abs(np.linalg.eigvals(d.a[:16, :16] - d.b[:16] @ d.k))
    obs_ev = np.abs(np.linalg.eigvals(
        d.a - d.l @ np.eye(17)[dut._MEASURED] @ d.a))
    assert d.a.shape == (17, 17) and d.k.shape == (4, 16)
    assert np.max(ctrl_ev) < 1.0 and np.max(obs_ev) < 1.0


def _loop(flown, target):
    builder = DiagramBuilder()
    plant = AddCablePayloadQuadrotor(builder, flown, visuals=False)
    ctrl = builder.AddSystem(dut.SwingFree3dController(plant=PLANT))
    ref = builder.AddSystem(ConstantVectorSource(target))
    builder.Connect(ref.get_output_port(), ctrl.GetInputPort("reference"))
    builder.Connect(plant.state_output, ctrl.GetInputPort("state"))
    builder.Connect(ctrl.GetOutputPort("thrust_torque"),
                    plant.thrust_torque_input)
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    x0 = np.zeros(12)
    x0[2] = 0.8
    plant.set_state(ctx, x0, (math.radians(10), math.radians(-10)))
    return Simulator(diagram, ctx), ctx, plant, ctrl


def test_observer_reconstructs_and_controller_damps_an_initial_swing():
    target = np.array([0.0, 0.0, 0.8, 0, 0, 0, 0, 0, 0])
    sim, ctx, plant, ctrl = _loop(PLANT, target)
    errors = []
    for t in np.arange(0.25, 6.01, 0.25):
        sim.AdvanceTo(t)
        true = plant.swing_output.Eval(plant.adapter.GetMyContextFromRoot(ctx))
        est = ctrl.GetOutputPort("estimated_swing").Eval(
            ctrl.GetMyContextFromRoot(ctx))
        if t >= 2.5:  # the estimate starts at zero swing; 14 deg true
            errors.append(np.max(np.abs(true - est)))
    assert max(errors) < math.radians(0.5)  # tracked without measuring it
    assert np.max(np.abs(true)) < math.radians(0.5)  # and damped
    s = plant.state_output.Eval(plant.adapter.GetMyContextFromRoot(ctx))
    np.testing.assert_allclose(s[:3], target[:3], atol=0.05)


def test_robust_to_a_load_and_rod_it_was_not_designed_for():
    """Designed for 0.05 kg on 0.4 m, flying 0.12 kg on 0.6 m: still
    regulates (the thrust offset is estimated) and damps the swing."""
    target = np.array([0.3, -0.2, 0.8, 0, 0, 0, 0, 0, 0])
    flown = CablePayloadParams(payload_mass=0.12, rod_length=0.6)
    sim, ctx, plant, _ = _loop(flown, target)
    sim.AdvanceTo(12.0)
    ac = plant.adapter.GetMyContextFromRoot(ctx)
    np.testing.assert_allclose(plant.state_output.Eval(ac)[:3], target[:3],
                               atol=0.02)
    assert np.max(np.abs(plant.swing_output.Eval(ac))) < math.radians(0.5)
