"""Cable-suspended payload models (6.1)-(6.4): planar and 3D MultibodyPlant."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

import systems.plants.cable_payload as dut
from uavlab.config import ConfigError

PARAMS = dut.CablePayloadParams()


def _planar_sim(x0, thrust, torque, params=PARAMS, plane="longitudinal"):
    builder = DiagramBuilder()
    plant = builder.AddSystem(
        dut.CablePayloadPlanar(params, initial_state=x0, plane=plane))
    f = builder.AddSystem(ConstantVectorSource([thrust]))
    tau = builder.AddSystem(ConstantVectorSource([torque]))
    builder.Connect(f.get_output_port(), plant.GetInputPort("thrust"))
    builder.Connect(tau.get_output_port(), plant.GetInputPort("torque"))
    sim = Simulator(builder.Build())
    sim.get_mutable_integrator().set_target_accuracy(1e-9)
    return sim, plant


def test_planar_ports():
    plant = dut.CablePayloadPlanar()
    assert plant.GetInputPort("thrust").size() == 1
    assert plant.GetInputPort("torque").size() == 1
    assert plant.GetOutputPort("state").size() == 8


def test_planar_energy_conserved_with_zero_input():
    x0 = [0.0, 2.0, 0.2, 0.6, 0.3, -0.1, 0.4, -1.5]
    sim, plant = _planar_sim(x0, 0.0, 0.0)
    e0 = dut.planar_energy(x0, PARAMS)
    energies = []
    for t in np.linspace(0.2, 2.0, 10):
        sim.AdvanceTo(t)
        x = plant.GetOutputPort("state").Eval(
            plant.GetMyContextFromRoot(sim.get_context()))
        energies.append(dut.planar_energy(x, PARAMS))
    # The swing really moved energy around (not a trivial trajectory) ...
    assert abs(x[3] - x0[3]) > 0.1
    # ... while the total stayed put.
    assert np.max(np.abs(np.array(energies) - e0)) < 1e-6 * max(1.0, abs(e0))


def test_planar_hover_is_equilibrium():
    xd = dut.planar_derivatives([0, 1, 0, 0, 0, 0, 0, 0],
                                PARAMS.total_mass * PARAMS.gravity, 0.0, PARAMS)
    np.testing.assert_allclose(xd, 0.0, atol=1e-12)


def test_planar_matches_mass_matrix_solve():
    """The closed-form elimination against the full Lagrangian mass matrix."""
    rng = np.random.default_rng(3)
    big_m, m, l, g = 0.42, 0.05, 0.4, 9.81
    i_t = PARAMS.inertia[1]
    for _ in range(20):
        x = rng.normal(size=8)
        f, tau = rng.uniform(0, 8), rng.normal(0, 0.01)
        _, _, th, a, _, _, _, ad = x
        mass = np.array([[big_m + m, 0, 0, m * l * math.cos(a)],
                         [0, big_m + m, 0, m * l * math.sin(a)],
                         [0, 0, i_t, 0],
                         [m * l * math.cos(a), m * l * math.sin(a), 0,
                          m * l * l]])
        rhs = np.array([
            f * math.sin(th) + m * l * ad**2 * math.sin(a),
            f * math.cos(th) - (big_m + m) * g - m * l * ad**2 * math.cos(a),
            tau,
            -m * g * l * math.sin(a)])
        qdd = np.linalg.solve(mass, rhs)
        np.testing.assert_allclose(
            dut.planar_derivatives(x, f, tau, PARAMS)[4:], qdd, atol=1e-10)


def _build_3d(thrust_torque, params=PARAMS):
    builder = DiagramBuilder()
    handles = dut.AddCablePayloadQuadrotor(builder, params)
    u = builder.AddSystem(ConstantVectorSource(list(thrust_torque)))
    builder.Connect(u.get_output_port(), handles.thrust_torque_input)
    return builder.Build(), handles


def test_3d_ports_and_hover_equilibrium():
    diagram, h = _build_3d([PARAMS.total_mass * PARAMS.gravity, 0, 0, 0])
    assert h.thrust_torque_input.size() == 4
    assert h.state_output.size() == 12
    assert h.swing_output.size() == 2
    ctx = diagram.CreateDefaultContext()
    s0 = np.zeros(12)
    s0[2] = 1.0
    h.set_state(ctx, s0)
    xdot = diagram.EvalTimeDerivatives(ctx).CopyToVector()
    np.testing.assert_allclose(xdot, 0.0, atol=1e-9)
    ac = h.adapter.GetMyContextFromRoot(ctx)
    np.testing.assert_allclose(h.payload_position_output.Eval(ac),
                               [0, 0, 1.0 - PARAMS.rod_length], atol=1e-12)


@pytest.mark.parametrize("plane", ["longitudinal", "transverse"])
def test_3d_restricted_to_a_plane_agrees_with_planar(plane):
    """Start the 3D machine in a vertical plane with in-plane inputs: it stays
    there and follows (6.1)-(6.4) (transverse: y, -phi, beta)."""
    th, a, thd, ad = 0.15, 0.4, 0.1, -0.6
    thrust, torque = 1.03 * PARAMS.total_mass * PARAMS.gravity, -4e-4
    x0 = [0.1, 1.0, th, a, 0.2, 0.1, thd, ad]

    sim_p, planar = _planar_sim(x0, thrust, torque, plane=plane)
    s0 = np.zeros(12)
    if plane == "longitudinal":
        diagram, h = _build_3d([thrust, 0, torque, 0])
        s0[[0, 2, 4, 6, 8, 10]] = [0.1, 1.0, th, 0.2, 0.1, thd]
        angles, rates = (0.0, -a - th), (0.0, -ad - thd)
    else:  # roll -phi plays theta; the same torque about -x.
        diagram, h = _build_3d([thrust, -torque, 0, 0])
        s0[[1, 2, 3, 7, 8, 9]] = [0.1, 1.0, -th, 0.2, 0.1, -thd]
        angles, rates = (a + th, 0.0), (ad + thd, 0.0)
    ctx = diagram.CreateDefaultContext()
    h.set_state(ctx, s0, angles, rates)
    sim = Simulator(diagram, ctx)
    sim.get_mutable_integrator().set_target_accuracy(1e-9)
    for t in (0.5, 1.0, 1.5):
        sim.AdvanceTo(t)
        sim_p.AdvanceTo(t)
        xp = planar.GetOutputPort("state").Eval(
            planar.GetMyContextFromRoot(sim_p.get_context()))
        ac = h.adapter.GetMyContextFromRoot(sim.get_context())
        s = h.state_output.Eval(ac)
        swing = h.swing_output.Eval(ac)
        if plane == "longitudinal":
            got = [s[0], s[2], s[4], swing[0]]
            out_of_plane = [s[1], s[3], s[5], swing[1]]
        else:
            got = [s[1], s[2], -s[3], swing[1]]
            out_of_plane = [s[0], s[4], s[5], swing[0]]
        np.testing.assert_allclose(got, xp[:4], atol=1e-5)
        np.testing.assert_allclose(out_of_plane, 0.0, atol=1e-9)
    assert abs(xp[3] - a) > 0.1  # the load really swung
    assert abs(xp[2] - th - 1.5 * thd) > 0.05  # and the torque acted



def test_swing_angles_of_rod_direction():
    # Level drone, rod tilted by u1 about body y: payload towards -x.
    d = dut.rod_direction(0.0, 0.0, 0.0, 0.0, 0.3)
    assert dut.swing_angles(*d) == pytest.approx((-0.3, 0.0))
    d = dut.rod_direction(0.0, 0.0, 0.0, 0.2, 0.0)
    assert dut.swing_angles(*d) == pytest.approx((0.0, 0.2))


def test_params_validation():
    with pytest.raises(ConfigError, match="payload_mass"):
        dut.CablePayloadParams(payload_mass=0.0)
    with pytest.raises(ConfigError, match="rod_length"):
        dut.CablePayloadParams(rod_length=-0.1)
