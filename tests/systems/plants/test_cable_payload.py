"""Cable-suspended payload models (6.1)-(6.4): planar and 3D MultibodyPlant."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

import uavlab.systems.plants.cable_payload as dut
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


# --------------------------------------------------------------------------
# Flexible cable: a chain of links on universal joints
# --------------------------------------------------------------------------


def _flexible(links, **kw):
    return dut.CablePayloadParams(cable="flexible", links=links, **kw)


def _chain_sim(params, thrust_torque, s0, angles, rates=None, accuracy=1e-9):
    diagram, h = _build_3d(thrust_torque, params)
    ctx = diagram.CreateDefaultContext()
    h.set_state(ctx, s0, angles, np.zeros(len(angles)) if rates is None
                else rates)
    sim = Simulator(diagram, ctx)
    # 5th-order error-controlled RK: the chain's 8-80 Hz bending modes make
    # the default 3rd-order one take ~30x more steps at these accuracies.
    ResetIntegratorFromFlags(sim, "runge_kutta5", 0.01)
    sim.get_mutable_integrator().set_target_accuracy(accuracy)
    return sim, h


def _mechanical(h, root_context):
    plant = h.plant
    ctx = plant.GetMyContextFromRoot(root_context)
    energy = plant.CalcKineticEnergy(ctx) + plant.CalcPotentialEnergy(ctx)
    momentum = plant.CalcSpatialMomentumInWorldAboutPoint(
        ctx, np.zeros(3)).translational()
    return energy, momentum


def test_flexible_ports_sizes_and_mass():
    p = _flexible(5)
    assert p.num_links == 5 and p.num_states == 32
    masses, load = p.link_masses()
    # Same total mass as the rigid rod: 10 % of the load rides on the cord.
    assert sum(masses) + load == pytest.approx(p.payload_mass + p.rod_mass)
    assert load == pytest.approx(0.9 * p.payload_mass)
    p2 = _flexible(4, rod_mass=0.02)
    masses, load = p2.link_masses()
    assert masses == pytest.approx((0.005,) * 4) and load == p2.payload_mass
    assert dut.CablePayloadParams(links=7).num_links == 1  # rigid: ignored
    diagram, h = _build_3d([p.total_mass * p.gravity, 0, 0, 0], p)
    assert h.state_output.size() == 12
    assert h.swing_output.size() == 2
    assert h.first_link_swing_output.size() == 2
    assert h.cable_points_output.size() == 18
    ctx = diagram.CreateDefaultContext()
    s0 = np.zeros(12)
    s0[2] = 1.0
    h.set_state(ctx, s0)
    # Hanging straight at hover thrust is an equilibrium.
    np.testing.assert_allclose(
        diagram.EvalTimeDerivatives(ctx).CopyToVector(), 0.0, atol=1e-9)
    ac = h.adapter.GetMyContextFromRoot(ctx)
    np.testing.assert_allclose(h.payload_position_output.Eval(ac),
                               [0, 0, 1.0 - p.rod_length], atol=1e-12)


def test_flexible_swing_is_the_line_to_the_load():
    """Bend the chain: "swing" is the drone->load line, "first_link_swing"
    the first link, and the chain keeps its link lengths."""
    p = _flexible(2)
    diagram, h = _build_3d([p.total_mass * p.gravity, 0, 0, 0], p)
    ctx = diagram.CreateDefaultContext()
    s0 = np.zeros(12)
    s0[2] = 1.0
    # First link 0.4 rad about body x (towards +y), second back by 0.8.
    h.set_state(ctx, s0, [0.4, 0.0, -0.8, 0.0])
    ac = h.adapter.GetMyContextFromRoot(ctx)
    np.testing.assert_allclose(h.first_link_swing_output.Eval(ac),
                               [0.0, 0.4], atol=1e-12)
    # Symmetric zig-zag: the load is straight below the attachment.
    np.testing.assert_allclose(h.swing_output.Eval(ac), [0.0, 0.0],
                               atol=1e-12)
    pts = h.cable_points_output.Eval(ac).reshape(-1, 3)
    np.testing.assert_allclose(np.linalg.norm(np.diff(pts, axis=0), axis=1),
                               p.rod_length / 2, atol=1e-12)
    np.testing.assert_allclose(pts[-1], h.payload_position_output.Eval(ac))
    np.testing.assert_allclose(pts[-1], [0, 0, 1.0 - 0.4 * math.cos(0.4)],
                               atol=1e-12)


def test_flexible_energy_conserved_without_damping():
    """Damping off, thrust = the total weight, no torque, drone level and at
    rest, the chain released bent and moving. The cable's force passes
    through the attachment at the centre of gravity and a universal joint
    passes no torque to a link of zero axial inertia, so the drone stays
    level and the thrust is a constant vertical force: T + V - T z and the
    horizontal momentum are conserved."""
    p = _flexible(3, cable_damping=0.0)
    thrust = p.total_mass * p.gravity
    s0 = np.zeros(12)
    s0[2] = 1.0
    rng = np.random.default_rng(5)
    angles = rng.uniform(-0.5, 0.5, 6)
    rates = rng.uniform(-0.5, 0.5, 6)
    sim, h = _chain_sim(p, [thrust, 0, 0, 0], s0, angles, rates,
                        accuracy=1e-9)
    e0, m0 = _mechanical(h, sim.get_context())
    ac = h.adapter.GetMyContextFromRoot(sim.get_context())
    h0 = e0 - thrust * 1.0
    swings = []
    for t in np.linspace(0.25, 2.5, 10):
        sim.AdvanceTo(t)
        e, mom = _mechanical(h, sim.get_context())
        s = h.state_output.Eval(ac)
        # |T + V| ~ 0.2 J of swing and bending; drift ~1e-8 J at 1e-9.
        assert e - thrust * s[2] == pytest.approx(h0, abs=1e-6)
        np.testing.assert_allclose(mom[:2], m0[:2], atol=1e-8)
        np.testing.assert_allclose(s[3:6], 0.0, atol=1e-7)  # stays level
        swings.append(h.first_link_swing_output.Eval(ac).copy())
    # Not a trivial trajectory: the chain moved a lot and the drone too.
    assert np.ptp(np.array(swings)[:, 0]) > 0.2
    assert abs(s[2] - 1.0) > 1e-3 or np.hypot(s[0], s[1]) > 1e-3


def test_flexible_one_link_is_the_rigid_rod():
    """links = 1 is today's rigid rod: same trajectory under tilted thrust
    and torques, with a massive rod and an offset attachment."""
    kw = dict(rod_mass=0.02, attachment=(0.02, -0.01, -0.03))
    rigid = dut.CablePayloadParams(**kw)
    flex = _flexible(1, **kw)
    u = [1.05 * rigid.total_mass * rigid.gravity, 2e-4, -3e-4, 1e-4]
    s0 = np.zeros(12)
    s0[[2, 3, 4, 6, 7, 9]] = [1.0, 0.1, -0.05, 0.3, -0.2, 0.2]
    runs = []
    for params in (rigid, flex):
        sim, h = _chain_sim(params, u, s0, [0.3, -0.4], [0.5, 0.2])
        ac = h.adapter.GetMyContextFromRoot(sim.get_context())
        out = []
        for t in (0.5, 1.0, 2.0):
            sim.AdvanceTo(t)
            out.append(np.concatenate([h.state_output.Eval(ac),
                                       h.swing_output.Eval(ac),
                                       h.first_link_swing_output.Eval(ac),
                                       h.payload_position_output.Eval(ac)]))
        runs.append(np.array(out))
    np.testing.assert_allclose(runs[1], runs[0], atol=1e-12)
    assert np.ptp(runs[0][:, 12]) > 0.1  # the rod really swung


@pytest.mark.parametrize("links", [2, 3, 5, 10])
def test_flexible_chain_does_not_diverge_and_dissipates(links):
    """Released bent at hover thrust: the state stays finite, the links keep
    their length, the load stays below the drone and the bending damping
    dissipates (T + V - T z ends lower; not monotone to the digit, since a
    damper torque about a tilted joint axis reaches the drone and tilts the
    thrust slightly)."""
    p = _flexible(links)
    thrust = p.total_mass * p.gravity
    s0 = np.zeros(12)
    s0[2] = 1.0
    rng = np.random.default_rng(links)
    angles = rng.uniform(-0.6, 0.6, 2 * links)
    sim, h = _chain_sim(p, [thrust, 0, 0, 0], s0, angles, accuracy=1e-7)
    ac = h.adapter.GetMyContextFromRoot(sim.get_context())
    e, _ = _mechanical(h, sim.get_context())
    start = e - thrust
    for t in np.linspace(0.1, 2.0, 20):
        sim.AdvanceTo(t)
        s = h.state_output.Eval(ac)
        assert np.all(np.isfinite(s))
        assert np.max(np.abs(s[3:6])) < math.radians(5)
        pts = h.cable_points_output.Eval(ac).reshape(-1, 3)
        np.testing.assert_allclose(
            np.linalg.norm(np.diff(pts, axis=0), axis=1),
            p.rod_length / links, rtol=1e-9)
        assert pts[-1, 2] < pts[0, 2]
    e, _ = _mechanical(h, sim.get_context())
    assert e - thrust * s[2] < start - 1e-4


def test_flexible_params_validation():
    with pytest.raises(ConfigError, match="cable"):
        dut.CablePayloadParams(cable="rope")
    with pytest.raises(ConfigError, match="links"):
        dut.CablePayloadParams(cable="flexible", links=0)
    with pytest.raises(ConfigError, match="cable_damping"):
        dut.CablePayloadParams(cable_damping=-1.0)


def _hover_modes(params):
    """Frequencies [Hz] and damping ratios of the oscillatory modes of the
    plant at hover (numerical linearisation)."""
    diagram, h = _build_3d([params.total_mass * params.gravity, 0, 0, 0],
                           params)
    ctx = diagram.CreateDefaultContext()
    s0 = np.zeros(12)
    s0[2] = 1.0
    h.set_state(ctx, s0)
    x0 = ctx.get_continuous_state_vector().CopyToVector()

    def f(x):
        ctx.SetContinuousState(x)
        return diagram.EvalTimeDerivatives(ctx).CopyToVector()

    a = np.column_stack([(f(x0 + 1e-6 * e) - f(x0 - 1e-6 * e)) / 2e-6
                         for e in np.eye(x0.size)])
    ev = np.linalg.eigvals(a)
    ev = ev[ev.imag > 1e-6]
    order = np.argsort(np.abs(ev))
    return np.abs(ev[order]) / (2 * np.pi), -ev[order].real / np.abs(
        ev[order])


@pytest.mark.parametrize("links", [2, 5])
def test_flexible_pendulum_mode_is_the_rods(links):
    """The chain's slowest mode is the rigid rod's swing (same length, mass
    moved a little up the cord), almost undamped (it hardly bends the
    joints); its bending modes are far faster and damped (auto damping)."""
    f_rigid, _ = _hover_modes(dut.CablePayloadParams())
    freq, zeta = _hover_modes(_flexible(links))
    assert freq[0] == pytest.approx(f_rigid[0], rel=0.03)
    assert abs(zeta[0]) < 1e-3  # bends the joints only slightly
    bending = freq[2:]  # each mode appears in both planes
    assert np.min(bending) > 8 * f_rigid[0]
    assert np.all(zeta[2:] > 0)
    assert np.max(zeta) > 0.2  # the fastest bending is well damped
