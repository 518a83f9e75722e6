"""FormationSlot, FormationSeparations, SeparationRepulsion (7.4)."""

import math

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from uavlab.systems.controllers.face_following import (
    FaceFollowingParams,
    face_following_command,
)
from uavlab.systems.controllers.formation import (
    FormationSeparations,
    FormationSlot,
    SeparationRepulsion,
    SeparationRepulsionParams,
    SeparationsParams,
    SlotParams,
    link_offset,
    neighbour_offsets,
    separation_repulsion,
    slot_relative_position,
    tree_positions,
)
from uavlab.systems.sensors.cameras import FORWARD_CAMERA
from uavlab.systems.validation import ConfigError

P_BF = (-0.25, 0.0, 0.0)


def test_slot_shifts_the_set_point_and_hovers_when_lost():
    slot = SlotParams(distance=1.5, lateral=0.8, vertical=0.1)
    r = slot_relative_position([0.8, 1.5, 0.1], True, slot)
    np.testing.assert_allclose(r, [0.0, 1.5, 0.0])  # at the slot: no error
    for lost in ([0.3, 2.0, -0.2], [math.nan] * 3):
        np.testing.assert_allclose(slot_relative_position(
            lost, False, slot), [0.0, 1.5, 0.0])
    np.testing.assert_allclose(slot_relative_position(
        [math.nan, 1.0, 0.0], True, slot), [0.0, 1.5, 0.0])


def test_lost_slot_commands_a_bounded_brake_and_altitude_hold():
    """The PD on the lost slot's output: no position error, so it only
    damps the drone's own speed (hover), within the tilt limit."""
    params = FaceFollowingParams(distance=1.5)
    r = slot_relative_position([1.2, 2.5, 0.4], False, SlotParams(1.5, 0.8))
    for v in ([0.0, 0.0], [2.0, -1.5], [-3.0, 3.0]):
        phi, theta, zd, psid = face_following_command(
            r, v, 0.3, 0.0, 0.0, params)
        assert abs(phi) <= params.pd.max_tilt + 1e-12
        assert abs(theta) <= params.pd.max_tilt + 1e-12
        assert zd == pytest.approx(-params.pd.k_dz * 0.3)  # holds altitude
        if v == [0.0, 0.0]:
            assert phi == pytest.approx(0) and theta == pytest.approx(0)
        else:  # brakes: pitch against forward speed, roll against left
            assert np.sign(theta) == -np.sign(v[0])


def test_slot_system_ports():
    b = DiagramBuilder()
    rel = b.AddSystem(ConstantVectorSource([0.5, 1.6, 0.0]))
    valid = b.AddSystem(ConstantVectorSource([0.0]))
    slot = b.AddSystem(FormationSlot(SlotParams(1.5, 0.5)))
    b.Connect(rel.get_output_port(), slot.GetInputPort("relative_position"))
    b.Connect(valid.get_output_port(), slot.GetInputPort("face_valid"))
    d = b.Build()
    ctx = d.CreateDefaultContext()
    sc = slot.GetMyContextFromRoot(ctx)
    np.testing.assert_allclose(slot.GetOutputPort("relative_position").Eval(
        sc), [0.0, 1.5, 0.0])
    assert slot.GetOutputPort("hovering").Eval(sc)[0] == 1.0


def test_slot_rejects_bad_distance():
    with pytest.raises(ConfigError, match="distance"):
        SlotParams(distance=0.0)


def test_link_offset_level_and_yawed():
    """A face straight ahead at depth 1.5: the target's centre is
    1.5 + camera 0.20 + plate 0.25 m ahead, along the follower's heading."""
    X_BC = FORWARD_CAMERA.X_BC
    w = link_offset([0.0, 1.5, 0.0], [0, 0, 0], X_BC, P_BF)
    np.testing.assert_allclose(w, [1.95, 0.0, 0.0], atol=1e-12)
    # Face to the image's right (x_w > 0) = towards body -y; face up = +z.
    w = link_offset([0.4, 1.5, 0.1], [0, 0, 0], X_BC, P_BF)
    np.testing.assert_allclose(w, [1.95, -0.4, 0.1], atol=1e-12)
    w = link_offset([0.0, 1.5, 0.0], [0, 0, math.pi / 2], X_BC, P_BF)
    np.testing.assert_allclose(w, [0.0, 1.95, 0.0], atol=1e-12)


def test_tree_and_neighbours_chain_and_v():
    # Chain 0 <- 1 <- 2, each 2 m behind the one ahead.
    w = np.array([[2.0, 0, 0], [2.0, 0, 0]])
    p, ok = tree_positions((0, 1), w, [True, True])
    np.testing.assert_allclose(p, [[0, 0, 0], [-2, 0, 0], [-4, 0, 0]])
    s, v = neighbour_offsets(p, ok, 1)
    np.testing.assert_allclose(s, [[2, 0, 0], [-2, 0, 0]])
    np.testing.assert_allclose(v, [1, 1])
    # Link 1 lost: drone 2 hangs on it, unknown too.
    p, ok = tree_positions((0, 1), w, [False, True])
    assert list(ok) == [True, False, False]
    s, v = neighbour_offsets(p, ok, 0)
    assert list(v) == [0, 0] and np.all(np.isnan(s))
    # V: both see the leader; their own offset is the difference.
    w = np.array([[2.0, -0.8, 0], [2.0, 0.8, 0]])
    p, ok = tree_positions((0, 0), w, [True, True])
    s, v = neighbour_offsets(p, ok, 1)
    np.testing.assert_allclose(s[1], [0.0, -1.6, 0.0])


def test_separations_params_need_a_tree():
    with pytest.raises(ConfigError, match="targets"):
        SeparationsParams(targets=(0, 2))


def test_repulsion_zero_outside_and_pushes_away_inside():
    params = SeparationRepulsionParams()
    far = separation_repulsion([[1.95, 0, 0]], [1], 0.0, params)
    np.testing.assert_allclose(far, 0.0)
    # Neighbour 0.6 m ahead: pitch back (negative theta), no roll, no climb.
    d_phi, d_theta, d_zd = separation_repulsion([[0.6, 0, 0]], [1], 0.0,
                                                params)
    assert d_theta < -0.1 and abs(d_phi) < 1e-12 and abs(d_zd) < 1e-12
    # Behind: pitch forward; on the left (+y): roll towards -y (phi > 0).
    assert separation_repulsion([[-0.6, 0, 0]], [1], 0.0, params)[1] > 0.1
    assert separation_repulsion([[0, 0.6, 0]], [1], 0.0, params)[0] > 0.1
    # Invalid or NaN neighbours are ignored; the sum is saturated.
    np.testing.assert_allclose(separation_repulsion(
        [[0.3, 0, 0]], [0], 0.0, params), 0.0)
    np.testing.assert_allclose(separation_repulsion(
        [[math.nan] * 3], [1], 0.0, params), 0.0)
    both = separation_repulsion([[0.1, 0, 0], [0.1, 0.01, 0]], [1, 1], 0.0,
                                params)
    field = params.field
    assert np.linalg.norm(both[:2]) <= field.command_unit \
        * field.max_command + 1e-9


def test_separations_hold_a_lost_link_then_drop_it():
    """Follower 1 sees the leader until its face is lost: the last estimate
    is kept hold_time, then every pair with it is unknown."""
    b = DiagramBuilder()
    seps = b.AddSystem(FormationSeparations(FORWARD_CAMERA, SeparationsParams(
        targets=(0,), hold_time=0.5)))
    rel = b.AddSystem(ConstantVectorSource([0.0, 1.5, 0.0]))
    valid = b.AddSystem(ConstantVectorSource([1.0]))
    rpy = b.AddSystem(ConstantVectorSource([0.0, 0.0, 0.0]))
    b.Connect(rel.get_output_port(), seps.GetInputPort("relative_position_1"))
    b.Connect(valid.get_output_port(), seps.GetInputPort("face_valid_1"))
    b.Connect(rpy.get_output_port(), seps.GetInputPort("imu_rpy_1"))
    rep = b.AddSystem(SeparationRepulsion(1))
    cmd = b.AddSystem(ConstantVectorSource([0.0, 0.0, 0.0, 0.0]))
    b.Connect(cmd.get_output_port(), rep.GetInputPort("command"))
    b.Connect(rpy.get_output_port(), rep.GetInputPort("imu_rpy"))
    b.Connect(seps.GetOutputPort("neighbours_0"),
              rep.GetInputPort("neighbours"))
    b.Connect(seps.GetOutputPort("neighbours_valid_0"),
              rep.GetInputPort("neighbours_valid"))
    d = b.Build()
    from pydrake.systems.analysis import Simulator

    sim = Simulator(d)
    ctx = sim.get_mutable_context()
    sim.AdvanceTo(0.1)
    sc = seps.GetMyContextFromRoot(ctx)
    np.testing.assert_allclose(seps.GetOutputPort("separations").Eval(sc),
                               [1.95])
    np.testing.assert_allclose(seps.GetOutputPort("neighbours_0").Eval(sc),
                               [-1.95, 0, 0], atol=1e-12)
    np.testing.assert_allclose(rep.GetOutputPort("command").Eval(
        rep.GetMyContextFromRoot(ctx)), 0.0)  # 1.95 m: beyond d_s
    valid.get_mutable_source_value(valid.GetMyContextFromRoot(ctx)) \
        .SetFromVector([0.0])
    rel.get_mutable_source_value(rel.GetMyContextFromRoot(ctx)) \
        .SetFromVector([0.0, 0.1, 0.0])  # ignored while lost
    sim.AdvanceTo(0.5)
    np.testing.assert_allclose(seps.GetOutputPort("separations").Eval(sc),
                               [1.95])
    sim.AdvanceTo(0.7)
    assert np.isnan(seps.GetOutputPort("separations").Eval(sc)[0])
    assert seps.GetOutputPort("neighbours_valid_1").Eval(sc)[0] == 0.0


# The formulas before the per-step overheads were cut (one Python float
# pass, a cheap out-of-reach bound): the kernels must give the same bits.

def _link_offset_before(relative_position, rpy, X_BC, p_BF):
    from pydrake.math import RollPitchYaw

    x_w, y_w, z_w = (float(v) for v in np.asarray(relative_position))
    p_B = X_BC.multiply(np.array([x_w, -z_w, y_w]))
    R = RollPitchYaw(*(float(v) for v in rpy)).ToRotationMatrix().matrix()
    c, s = math.cos(float(rpy[2])), math.sin(float(rpy[2]))
    px, py, pz = (float(v) for v in p_BF)
    return R @ p_B - np.array([c * px - s * py, s * px + c * py, pz])


def _neighbour_offsets_before(positions, valid, k):
    others = [j for j in range(len(positions)) if j != k]
    s = positions[others] - positions[k]
    v = np.array([bool(valid[j] and valid[k]) for j in others], dtype=float)
    s[v < 0.5] = np.nan
    return s, v


def _separation_vector_before(neighbours, valid, params):
    from uavlab.systems.controllers.potential_field import repulsion_vector

    f = np.zeros(3)
    for s, v in zip(np.asarray(neighbours, float).reshape(-1, 3), valid):
        if v > 0.5 and np.all(np.isfinite(s)):
            d = math.sqrt(float(s @ s))
            if d < params.field.safe_distance:
                f += repulsion_vector(d, s, params.field)
    if not f.any():
        return f
    n = float(np.linalg.norm(f))
    if n > params.field.max_command:
        f *= params.field.max_command / n
    return f


def _slot_before(relative_position, face_valid, params):
    r = np.asarray(relative_position, dtype=float).reshape(3)
    if not face_valid or not np.all(np.isfinite(r)):
        return np.array([0.0, params.distance, 0.0])
    return r - np.array([params.lateral, 0.0, params.vertical])


def test_kernels_give_the_bits_of_their_reference_formulas():
    from uavlab.systems.controllers.formation import separation_vector

    rng = np.random.default_rng(7)
    repulsion = SeparationRepulsionParams()
    reach = repulsion.field.safe_distance
    for it in range(2000):
        r, rpy = rng.normal(0, 1, 3), rng.normal(0, 0.3, 3)
        np.testing.assert_array_equal(
            link_offset(r, rpy, FORWARD_CAMERA.X_BC, P_BF),
            _link_offset_before(r, rpy, FORWARD_CAMERA.X_BC, P_BF))
        positions, valid = rng.normal(0, 1, (3, 3)), rng.random(3) > 0.3
        for k in range(3):
            got, want = (neighbour_offsets(positions, valid, k),
                         _neighbour_offsets_before(positions, valid, k))
            np.testing.assert_array_equal(got[0], want[0])
            np.testing.assert_array_equal(got[1], want[1])
        s = rng.normal(0, 0.9, (2, 3))
        s[rng.random(2) < 0.1] = np.nan
        if it % 5 == 0:  # exactly at d_s: the exact test decides
            s[0] *= reach / np.linalg.norm(s[0])
        v = (rng.random(2) > 0.2).astype(float)
        np.testing.assert_array_equal(
            separation_vector(s, v, repulsion),
            _separation_vector_before(s, v, repulsion))
        slot = SlotParams(lateral=rng.normal(), vertical=rng.normal())
        r[it % 3] = (math.nan, -0.0, r[0])[it % 3]
        for tracked in (True, False):
            got, want = (slot_relative_position(r, tracked, slot),
                         _slot_before(r, tracked, slot))
            np.testing.assert_array_equal(got, want)
            assert np.array_equal(np.signbit(got), np.signbit(want))
