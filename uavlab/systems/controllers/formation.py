"""Leader-follower formation on the face chain of ch. 5 (future work 7.4).

Three small systems put the ch. 5 face follower into a formation; the
control law stays the PD (5.13)-(5.15) of
:class:`uavlab.systems.controllers.face_following.FaceFollowingController`, the
repulsion the saturated field (4.23)-(4.25) of
:mod:`uavlab.systems.controllers.potential_field` (its `repulsion_vector` and
`repulsion_offsets`, reused).

`FormationSlot` -- where a follower sits and what it does when it loses
its leader. The PD regulates the face to (x_w, y_w, z_w) = (0, distance,
0); a slot beside the path (a V) wants the face at (lateral, distance,
vertical), so the slot hands the PD the shifted measurement

    r_PD = r - (lateral, 0, vertical)                   (shifts (5.12))

While the tracker holds no face (its ``face_valid`` 0: I_lost > n of
(5.2), chi_init) the slot hands the PD the set-point itself, (0, distance,
0): the position errors of (5.13) and (5.15) are zero and the PD's
damping terms brake the drone on its optic flow and hold its altitude
(zdot_d = -k_dz zdot), the yaw loop (5.14) holds the heading: the
follower hovers, bounded by the PD's tilt limit, until the tracker's
full-frame search finds the face again.

`FormationSeparations` -- every drone's estimated position relative to
every other, from the vision chain only. Follower i's face estimate r_i
(thesis camera axes) of the drone it follows, t(i), is the offset, in the
world, from i's centre to t(i)'s:

    w_i = R_WB(rpy_i) (p_BC + R_BC p_C(r_i)) - R_z(psi_i) p_BF     (5.5)-(5.6)

with rpy_i the follower's IMU attitude, p_C(r) = (x_w, -z_w, y_w) the
camera-frame point, p_BC / R_BC the camera mount and p_BF the face plate
on the target (taken with the follower's heading: the formation flies one
heading). Chaining the tree, the leader (drone 0) at the origin,
p_i = p_t(i) - w_i, so any pair (a, b) has the estimate p_b - p_a, valid
when every link on both paths is. A link whose face is lost keeps its last
valid w_i for ``hold_time`` (the follower hovers, so its last sight of
the drone ahead is the best it knows), then is dropped.

`SeparationRepulsion` -- the field on one drone: for every other drone at
estimated offset s (distance d = |s|, direction u = s / d)

    F = sum_k -min(|F_rep(d_k)|, max_command) u_k         (4.23) in 3-D

saturated again in norm at ``max_command``, mapped like (4.24)-(4.25) on
roll, pitch and climb rate in the drone's heading frame and added to its
command. Each drone of a pair is pushed away from the other, so a pair
separates even when only one of them sees the other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RollPitchYaw
from pydrake.systems.framework import LeafSystem

from uavlab.systems.controllers.potential_field import (
    PotentialFieldParams,
    repulsion_offsets,
    repulsion_vector,
)
from uavlab.systems.validation import require


# --------------------------------------------------------------------------
# The slot: set-point shift and hover while lost
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class SlotParams:
    """A follower's place relative to the face it follows, in the thesis's
    camera axes: ``distance`` y_w (the PD's set-point), ``lateral`` x_w
    (the face this far to the image's right: the follower sits to the
    leader's left), ``vertical`` z_w [m]."""

    distance: float = 1.5
    lateral: float = 0.0
    vertical: float = 0.0

    def __post_init__(self):
        require(self.distance > 0, "distance", "must be > 0 m")
        require(math.isfinite(self.lateral), "lateral", "must be finite")
        require(math.isfinite(self.vertical), "vertical", "must be finite")

    @property
    def set_point(self) -> np.ndarray:
        """(x_w, y_w, z_w) the slot regulates the face to [m]."""
        return np.array([self.lateral, self.distance, self.vertical])


def slot_relative_position(relative_position, face_valid: bool,
                           params: SlotParams) -> np.ndarray:
    """What the PD (5.13)-(5.15) reads: the measurement shifted by the
    slot's offset while the face is tracked, the PD's own set-point (0,
    distance, 0) -- zero error: brake and hold altitude -- while lost or
    not finite."""
    x, y, z = np.asarray(relative_position, dtype=float).reshape(3).tolist()
    if not (face_valid and math.isfinite(x) and math.isfinite(y)
            and math.isfinite(z)):
        return np.array([0.0, params.distance, 0.0])
    return np.array([x - params.lateral, y - 0.0, z - params.vertical])


class FormationSlot(LeafSystem):
    """A follower's slot: shifts the face estimate for the PD, hovers
    while the leader is lost.

    .. pydrake_system::
        name: FormationSlot
        input_ports:
        - relative_position
        - face_valid
        output_ports:
        - relative_position
        - hovering

    ``relative_position`` in (3): the vision chain's (x_w, y_w, z_w) [m];
    ``face_valid`` (1): the tracker's (1 tracked, 0 on chi_init);
    ``relative_position`` out (3): for the ``FaceFollowingController``
    (whose ``distance`` must be the slot's); ``hovering`` (1): 1 while
    lost. Stateless, direct feedthrough.
    """

    def __init__(self, params: SlotParams = SlotParams()):
        super().__init__()
        self._params = params
        self._relative = self.DeclareVectorInputPort("relative_position", 3)
        self._valid = self.DeclareVectorInputPort("face_valid", 1)
        self.DeclareVectorOutputPort("relative_position", 3, self._calc)
        self.DeclareVectorOutputPort(
            "hovering", 1, lambda c, o: o.SetAtIndex(
                0, 0.0 if self._is_valid(c) else 1.0))

    @property
    def params(self) -> SlotParams:
        return self._params

    def _is_valid(self, context) -> bool:
        return bool(self._valid.Eval(context)[0] > 0.5)

    def _calc(self, context, output):
        output.SetFromVector(slot_relative_position(
            self._relative.Eval(context), self._is_valid(context),
            self._params))


# --------------------------------------------------------------------------
# Estimated separations from the vision tree
# --------------------------------------------------------------------------


def link_offset(relative_position, rpy, X_BC, p_BF) -> np.ndarray:
    """w (3, world): from a follower's centre to its target's centre, from
    the face estimate (thesis axes) and the follower's attitude; the
    target's plate p_BF turned by the follower's yaw."""
    x_w, y_w, z_w = np.asarray(relative_position, dtype=float).tolist()
    p_B = X_BC.multiply(np.array([x_w, -z_w, y_w]))  # camera -> body
    roll, pitch, yaw = np.asarray(rpy, dtype=float).tolist()
    R = RollPitchYaw(roll, pitch, yaw).ToRotationMatrix().matrix()
    c, s = math.cos(yaw), math.sin(yaw)
    px, py, pz = float(p_BF[0]), float(p_BF[1]), float(p_BF[2])
    return R @ p_B - np.array([c * px - s * py, s * px + c * py, pz])


def tree_positions(targets, offsets, valid):
    """Every drone's position relative to the leader (drone 0): p_i =
    p_t(i) - w_i with t(i) = ``targets[i-1]`` < i. Returns (positions
    (N+1, 3), valid (N+1,): every link to the leader valid)."""
    n = len(targets) + 1
    p = np.zeros((n, 3))
    ok = np.ones(n, dtype=bool)
    for i in range(1, n):
        t = targets[i - 1]
        p[i] = p[t] - np.asarray(offsets[i - 1], dtype=float)
        ok[i] = ok[t] and bool(valid[i - 1])
    return p, ok


def neighbour_offsets(positions, valid, k: int):
    """Offsets (N, 3) of every other drone from drone k, and their valid
    flags (N,), in drone order without k."""
    p = np.asarray(positions, dtype=float).tolist()
    ok = [bool(f) for f in valid]
    (xk, yk, zk), rows, flags = p[k], [], []
    for j, (x, y, z) in enumerate(p):
        if j == k:
            continue
        if ok[j] and ok[k]:
            rows.append((x - xk, y - yk, z - zk))
            flags.append(1.0)
        else:
            rows.append((math.nan, math.nan, math.nan))
            flags.append(0.0)
    return np.array(rows, dtype=float).reshape(-1, 3), np.array(flags)


@dataclass(frozen=True)
class SeparationsParams:
    """targets[i-1]: the drone follower i sees (0 the leader); p_BF: the
    face plate on every carrier [m]; hold_time: a lost link's last
    estimate is kept this long [s]; period: update period [s]."""

    targets: tuple[int, ...] = (0, 1)
    p_BF: tuple[float, float, float] = (-0.25, 0.0, 0.0)
    hold_time: float = 2.0
    period: float = 0.01

    def __post_init__(self):
        require(len(self.targets) >= 1, "targets", "needs >= 1 follower")
        for i, t in enumerate(self.targets, start=1):
            require(0 <= t < i, "targets", f"follower {i} must follow a "
                    f"drone ahead of it (0..{i - 1}), got {t}")
        require(self.hold_time >= 0, "hold_time", "must be >= 0 s")
        require(self.period > 0, "period", "must be > 0 s")


class FormationSeparations(LeafSystem):
    """Every pair's estimated offset from the followers' vision chains.

    .. pydrake_system::
        name: FormationSeparations
        input_ports:
        - relative_position_1
        - face_valid_1
        - imu_rpy_1
        - ...
        output_ports:
        - neighbours_0
        - neighbours_valid_0
        - ...
        - separations

    Per follower i = 1..N: ``relative_position_i`` (3, the vision chain's),
    ``face_valid_i`` (1), ``imu_rpy_i`` (3). Per drone k = 0..N:
    ``neighbours_k`` (3N: the other drones' offsets from k, world, drone
    order; NaN when unknown) and ``neighbours_valid_k`` (N). ``separations``
    (N(N+1)/2): |p_b - p_a| for a < b in lexicographic order, NaN when
    unknown. Discrete state: per link, its held w_i and the time it was
    last valid, and per drone its neighbours (the outputs), updated every
    ``period`` (a lost link is dropped at the first update past
    ``hold_time``).
    """

    def __init__(self, camera, params: SeparationsParams = SeparationsParams()):
        super().__init__()
        self._params = params
        self._X_BC = camera.X_BC
        n = len(params.targets)
        self._n = n
        self._rel, self._valid, self._rpy = [], [], []
        for i in range(1, n + 1):
            self._rel.append(self.DeclareVectorInputPort(
                f"relative_position_{i}", 3))
            self._valid.append(self.DeclareVectorInputPort(
                f"face_valid_{i}", 1))
            self._rpy.append(self.DeclareVectorInputPort(f"imu_rpy_{i}", 3))
        # per link: w (3), last valid time (1); -inf: never valid.
        x0 = np.tile([np.nan, np.nan, np.nan, -np.inf], n)
        self._state = self.DeclareDiscreteState(x0)
        self.DeclarePeriodicDiscreteUpdateEvent(params.period, 0.0,
                                                self._update)
        # Each drone's neighbours (offsets, valid flags) are computed in the
        # update, from the updated links at the update's time, and held in
        # discrete state: the outputs the repulsion reads at 100 Hz per drone
        # are plain state outputs (no Python per evaluation).
        self._neighbour_states = []
        for k in range(n + 1):
            offsets = self.DeclareDiscreteState(np.full(3 * n, np.nan))
            flags = self.DeclareDiscreteState(np.zeros(n))
            self._neighbour_states.append((offsets, flags))
            self.DeclareStateOutputPort(f"neighbours_{k}", offsets)
            self.DeclareStateOutputPort(f"neighbours_valid_{k}", flags)
        self.DeclareVectorOutputPort(
            "separations", n * (n + 1) // 2, self._calc_separations,
            prerequisites_of_calc={self.time_ticket(),
                                   self.discrete_state_ticket(self._state)})

    @property
    def params(self) -> SeparationsParams:
        return self._params

    def _update(self, context, discrete_state):
        x = np.array(context.get_discrete_state(self._state).value())
        t = context.get_time()
        for i in range(self._n):
            r = self._rel[i].Eval(context)
            if self._valid[i].Eval(context)[0] > 0.5 and all(
                    math.isfinite(v) for v in r.tolist()):
                x[4 * i:4 * i + 3] = link_offset(
                    r, self._rpy[i].Eval(context), self._X_BC,
                    self._params.p_BF)
                x[4 * i + 3] = t
        discrete_state.get_mutable_vector(self._state).SetFromVector(x)
        tree = self._tree(x, t)
        for k, (offsets, flags) in enumerate(self._neighbour_states):
            s, v = neighbour_offsets(*tree, k)
            discrete_state.get_mutable_vector(offsets).SetFromVector(
                s.reshape(-1))
            discrete_state.get_mutable_vector(flags).SetFromVector(v)

    def _tree(self, x, t: float):
        links = np.asarray(x).reshape(self._n, 4)
        valid = t - links[:, 3] <= self._params.hold_time + 1e-9
        return tree_positions(self._params.targets, links[:, :3], valid)

    def _calc_separations(self, context, output):
        p, ok = self._tree(context.get_discrete_state(self._state).value(),
                           context.get_time())
        out = [float(np.linalg.norm(p[b] - p[a])) if ok[a] and ok[b]
               else math.nan
               for a in range(len(p)) for b in range(a + 1, len(p))]
        output.SetFromVector(out)


# --------------------------------------------------------------------------
# Repulsion among the drones
# --------------------------------------------------------------------------


def _default_field() -> PotentialFieldParams:
    # Between drones 1.6-2 m apart in formation: zero beyond d_s = 1.2 m,
    # 0.1 unit (0.02 rad) at 0.9 m, 0.7 unit (0.15 rad) at 0.6 m, full
    # scale at 0.5 m; saturated at 1.5 units like the wall's field.
    return PotentialFieldParams(k_rep=0.3, safe_distance=1.2)


@dataclass(frozen=True)
class SeparationRepulsionParams:
    """field: the (4.23) gains and saturation (``safe_distance`` d_s
    centre to centre); climb_unit: [m/s per unit of F]."""

    field: PotentialFieldParams = field(default_factory=_default_field)
    climb_unit: float = 0.5

    def __post_init__(self):
        require(self.climb_unit >= 0, "climb_unit", "must be >= 0 m/s")


def separation_repulsion(neighbours, valid, yaw: float,
                         params: SeparationRepulsionParams) -> np.ndarray:
    """(d phi_d, d theta_d, d zdot_d) of (4.23)-(4.25) for the drones at
    offsets ``neighbours`` (N, 3, world) with ``valid`` (N,)."""
    f = separation_vector(neighbours, valid, params)
    if not f.any() or not math.isfinite(yaw):
        return np.zeros(3)
    return repulsion_offsets(f, yaw, params.field.command_unit,
                             params.climb_unit)


def separation_vector(neighbours, valid,
                      params: SeparationRepulsionParams) -> np.ndarray:
    """F (3, world, normalised): the sum of (4.23) over the valid drones,
    saturated in norm at ``max_command``; zero when none is within d_s."""
    f = np.zeros(3)
    reach = params.field.safe_distance
    # A drone clearly beyond d_s (its squared distance, summed in any
    # order, above d_s^2 by far more than rounding) is skipped before the
    # exact test below.
    beyond = reach * reach * (1.0 + 1e-9)
    rows = np.asarray(neighbours, float).reshape(-1, 3)
    for k, ((x, y, z), v) in enumerate(zip(rows.tolist(),
                                           np.asarray(valid).tolist())):
        if not (v > 0.5 and math.isfinite(x) and math.isfinite(y)
                and math.isfinite(z)) or x * x + y * y + z * z > beyond:
            continue
        s = rows[k]
        d = math.sqrt(float(s @ s))
        if d < reach:  # (4.23) is zero from d_s on
            f += repulsion_vector(d, s, params.field)
    if not f.any():
        return f
    n = float(np.linalg.norm(f))
    if n > params.field.max_command:
        f *= params.field.max_command / n
    return f


class SeparationRepulsion(LeafSystem):
    """The drones' mutual repulsion (4.23)-(4.25) added to one drone's
    command.

    .. pydrake_system::
        name: SeparationRepulsion
        input_ports:
        - command
        - imu_rpy
        - neighbours
        - neighbours_valid
        output_ports:
        - command
        - repulsion

    ``command`` in/out (4): ``[phi_d, theta_d, zdot_d, psidot_d]``;
    ``imu_rpy`` (3): the drone's attitude (its yaw sets the heading frame);
    ``neighbours`` (3N) / ``neighbours_valid`` (N): from
    `FormationSeparations`; ``repulsion`` (3): the offsets added.
    """

    def __init__(self, n_neighbours: int,
                 params: SeparationRepulsionParams =
                 SeparationRepulsionParams()):
        super().__init__()
        self._params = params
        self._command = self.DeclareVectorInputPort("command", 4)
        self._rpy = self.DeclareVectorInputPort("imu_rpy", 3)
        self._neighbours = self.DeclareVectorInputPort("neighbours",
                                                       3 * n_neighbours)
        self._nvalid = self.DeclareVectorInputPort("neighbours_valid",
                                                   n_neighbours)
        self.DeclareVectorOutputPort("command", 4, self._calc_command)
        self.DeclareVectorOutputPort(
            "repulsion", 3, lambda c, o: o.SetFromVector(self._offsets(c)))

    def _offsets(self, context) -> np.ndarray:
        f = separation_vector(self._neighbours.Eval(context),
                              self._nvalid.Eval(context), self._params)
        if not f.any():  # nobody within d_s: the attitude is not needed
            return np.zeros(3)
        yaw = float(self._rpy.Eval(context)[2])
        if not math.isfinite(yaw):
            return np.zeros(3)
        return repulsion_offsets(f, yaw, self._params.field.command_unit,
                                 self._params.climb_unit)

    def _calc_command(self, context, output):
        u = np.array(self._command.Eval(context), float)
        u[:3] += self._offsets(context)
        output.SetFromVector(u)
