"""PTAM-like monocular SLAM (section 4.2; PTAM [46] via tum_ardrone [28, 29]).

Tracking and mapping on real (rendered) images, without Drake in the core:

- features: ORB keypoints (`uavlab.systems.vision.features`);
- map initialisation: two views with enough parallax; the essential matrix
  (5-point RANSAC) + `cv2.recoverPose`, or the homography decomposition when
  a plane explains the matches as well (PTAM's planar assumption; a wall
  ahead makes E ill-conditioned), triangulated inliers. With an orientation
  prior (IMU) the parallax is measured after removing the rotation and a
  solution whose rotation disagrees with the prior is refused. The map frame
  M is the first view's camera frame; the map unit follows PTAM's convention
  that the initial stereo baseline is `init_baseline` (0.1) map units;
- tracking: pose prediction (constant velocity, or the prior's rotation
  change + constant-velocity position), guided matching of the projected map
  points (only those near the scale and view angle they were seen at) in a
  coarse then a fine window, PnP-RANSAC and Levenberg-Marquardt refinement;
  one wider search before a frame is declared lost; a tracking-quality flag
  good / weak / lost from the number and fraction of points found (PTAM);
- keyframes (at most every `kf_min_interval_s`) when the camera is farther
  from every keyframe than `kf_distance_ratio` times the median scene depth
  (PTAM's criterion) or the overlap drops (fewer tracked points than
  `kf_overlap_ratio` of the last keyframe's); map growth by triangulating
  new ORB matches with the neighbouring keyframes (epipolar- and
  parallax-checked), then a local bundle adjustment of the newest keyframes
  and their points (`uavlab.systems.vision.bundle_adjustment`, PTAM's mapper);
- relocalisation when lost: global descriptor matching against the map +
  PnP-RANSAC; after `reinit_after_lost_s` seconds lost the map is dropped
  and a new one initialised (its `map_id` increments).

Camera convention: OpenCV (x right, y down, z forward). The pose of camera C in
the map M is returned as (R_MC, p_MC), p_MC up to the map's unknown scale.
The sparse map (N x 3, frame M) feeds the obstacle distance (4.22).

The mutable part is a `SlamState` (plain numpy arrays and small lists, cheap to
copy), so that a Drake system can hold it in its Context; `MonocularSlam`
holds only the configuration.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Literal

import numpy as np
from scipy.spatial import cKDTree

from uavlab.systems.validation import require
from uavlab.systems.vectors import row_norm
from uavlab.systems.vision.bundle_adjustment import bundle_adjust
from uavlab.systems.vision.features import (
    FeatureFrame,
    OrbExtractor,
    OrbParams,
    match_by_projection,
    match_descriptors,
    to_gray,
)


class Tracking(IntEnum):
    """Tracking quality, as PTAM's good / dodgy / lost."""

    LOST = 0  # no pose this frame (also: not initialised yet)
    WEAK = 1  # pose from few points; keyframes only with kf_weak_min_points
    GOOD = 2


@dataclass(frozen=True)
class MonocularSlamParams:
    """PTAM-like SLAM settings. Pixel values are for a 640x360 image."""

    orb: OrbParams = field(default_factory=OrbParams)
    # --- map initialisation (two views)
    init_min_matches: int = 80  # ORB matches with the reference view
    init_min_disparity_deg: float = 3.0  # median disparity (angle, after
    #                          removing the prior's rotation) before trying
    init_min_points: int = 50  # triangulated points to accept a map
    init_min_parallax_deg: float = 3.0  # median ray angle to accept a map
    init_baseline: float = 0.1  # PTAM: first baseline := 0.1 map units
    init_max_frames: int = 90  # the reference view is replaced after this
    essential_threshold_px: float = 1.0  # RANSAC threshold of E
    homography_ratio: float = 0.8  # H tried when its inliers >= this x E's
    init_max_rotation_error_deg: float = 2.0  # vs the orientation prior
    # --- tracking
    coarse_radius_px: float = 30.0  # search window around the prediction
    coarse_max_points: int = 300  # points searched in the coarse pass
    widen_factor: float = 2.5  # coarse window x this on a failed frame
    fine_radius_px: float = 5.0  # after the coarse pose
    fine_max_points: int = 1000  # points searched in the fine pass
    max_hamming: int = 64  # ORB distance for a match (of 256 bits)
    pnp_reprojection_px: float = 3.0  # RANSAC inlier threshold
    inlier_reprojection_px: float = 2.5  # final inlier threshold
    max_scale_change: float = 1.8  # a point is searched only within this
    #                                distance ratio to its first view ...
    max_view_angle_deg: float = 50.0  # ... and this change of view angle
    good_min_points: int = 40  # GOOD needs this many points found ...
    good_min_ratio: float = 0.3  # ... and this fraction of those visible
    weak_min_points: int = 15  # fewer found points -> LOST
    # --- keyframes and mapping
    kf_distance_ratio: float = 0.1  # PTAM: distance / median depth
    kf_overlap_ratio: float = 0.6  # tracked / tracked at last keyframe
    kf_min_interval_s: float = 0.5  # time between keyframes [s]
    kf_weak_min_points: int = 30  # keyframes also when WEAK with this many
    kf_neighbours: int = 2  # keyframes triangulated against
    # partners of a new keyframe: the last and the nearest others, or
    # "parallax": the last and, of the keyframes looking within
    # kf_pairing_angle_deg of the new one, those farthest from it
    kf_pairing: Literal["nearest", "parallax"] = "nearest"  # nearest|parallax
    kf_pairing_angle_deg: float = 30.0
    max_keyframes: int = 80  # oldest keyframe dropped beyond (points stay)
    triangulation_max_hamming: int = 50
    epipolar_threshold_px: float = 2.0
    min_parallax_deg: float = 2.0  # new map points need this ray angle
    ba_window: int = 5  # newest keyframes refined by local bundle adjustment
    ba_max_fixed: int = 8  # older keyframes held fixed in it (most recent)
    ba_iterations: int = 5  # Levenberg-Marquardt steps per keyframe
    ba_outlier_px: float = 4.0  # observations dropped after the adjustment
    cull_min_tries: int = 20  # cull a point tried this often ...
    cull_min_ratio: float = 0.15  # ... and found in fewer than this fraction
    map_min_found: int = 1  # map_points output: points found this often
    #                (1: from triangulation on; a wrong match is rarely found
    #                again)
    # --- relocalisation / reinitialisation
    reloc_min_inliers: int = 15
    reinit_after_lost_s: float = 2.0  # lost this long: a new map
    seed: int = 0  # OpenCV's RANSAC generator is reseeded every frame

    def __post_init__(self):
        positive = (
            "init_min_matches", "init_min_points", "init_baseline",
            "coarse_radius_px", "fine_radius_px", "pnp_reprojection_px",
            "good_min_points", "weak_min_points", "kf_min_interval_s",
            "max_keyframes", "reloc_min_inliers", "reinit_after_lost_s",
            "map_min_found",
        )
        for name in positive:
            require(getattr(self, name) > 0, name, "must be > 0")
        require(self.kf_pairing in ("nearest", "parallax"), "kf_pairing",
                f"must be nearest|parallax, got {self.kf_pairing!r}")
        require(0 < self.kf_pairing_angle_deg < 90, "kf_pairing_angle_deg",
                "must be in (0, 90) deg")
        require(self.weak_min_points <= self.good_min_points,
                "weak_min_points", "must be <= good_min_points")


@dataclass
class Keyframe:
    """A keyframe: its pose (x_C = R_CM x_M + t_CM), features, map links."""

    R_CM: np.ndarray
    t_CM: np.ndarray
    features: FeatureFrame
    point_ids: np.ndarray  # (N,) map point of each keypoint, -1 if none
    time: float

    def __setattr__(self, name, value):
        if name in ("R_CM", "t_CM"):  # a new pose: a new centre
            self.__dict__.pop("_center", None)
        object.__setattr__(self, name, value)

    @property
    def center(self) -> np.ndarray:
        """The camera centre -R_CM^T t_CM in M (kept until the pose is
        set again; the tracker asks for every keyframe's at every frame)."""
        c = self.__dict__.get("_center")
        if c is None:
            c = self.__dict__["_center"] = -self.R_CM.T @ self.t_CM
        return c

    def __deepcopy__(self, memo):
        # features never change after creation: shared, not copied; nor
        # the centre (replaced, never written, when the pose is set)
        new = Keyframe.__new__(Keyframe)
        d = new.__dict__
        d.update(self.__dict__)
        d["R_CM"], d["t_CM"] = self.R_CM.copy(), self.t_CM.copy()
        d["point_ids"] = self.point_ids.copy()
        return new


@dataclass
class SlamState:
    """Everything the SLAM changes from frame to frame (copyable)."""

    map_id: int = 0  # increments at every (re)initialisation
    initialized: bool = False
    tracking: int = int(Tracking.LOST)
    frame_index: int = 0
    lost_frames: int = 0  # consecutive lost frames (informative)
    lost_since: float = float("inf")  # time tracking was lost
    frames_since_kf: int = 0  # frames processed since the last keyframe
    last_kf_tracked: int = 0
    # two-view initialisation
    reference: FeatureFrame | None = None
    reference_time: float = float("nan")
    reference_age: int = 0
    reference_prior: np.ndarray | None = None  # orientation prior there
    map_origin_time: float = float("nan")  # time of the view defining M
    # map
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    point_descriptors: np.ndarray = field(
        default_factory=lambda: np.zeros((0, 32), np.uint8))
    point_found: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    point_tried: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    point_valid: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    point_ray: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    point_dist: np.ndarray = field(default_factory=lambda: np.zeros(0))
    keyframes: list = field(default_factory=list)
    # pose of the last tracked frame and the one before (motion model)
    R_CM: np.ndarray = field(default_factory=lambda: np.eye(3))
    t_CM: np.ndarray = field(default_factory=lambda: np.zeros(3))
    R_CM_prev: np.ndarray = field(default_factory=lambda: np.eye(3))
    t_CM_prev: np.ndarray = field(default_factory=lambda: np.zeros(3))
    R_WC_prior: np.ndarray | None = None  # orientation prior at R_CM
    # last frame, for drawing
    keypoints: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    keypoint_tracked: np.ndarray = field(
        default_factory=lambda: np.zeros(0, bool))
    observed_ids: np.ndarray = field(  # map points found in the last frame
        default_factory=lambda: np.zeros(0, int))

    timings_ms: dict = field(default_factory=dict)  # last frame's stages
    last_frame_time: float = float("nan")  # time of the last image

    def view_points(self, min_found: int = 1) -> np.ndarray:
        """The last frame's view in M, (1 + N, 3): the camera centre, then
        the valid map points found in that frame (and in at least
        ``min_found`` frames); (0, 3) while lost."""
        if self.tracking == Tracking.LOST or len(self.observed_ids) == 0:
            return np.zeros((0, 3))
        ids = self.observed_ids
        ids = ids[self.point_valid[ids] & (self.point_found[ids] >= min_found)]
        return np.vstack((-self.R_CM.T @ self.t_CM, self.points[ids]))

    def map_points(self, min_found: int = 1) -> np.ndarray:
        """The valid sparse map points found in at least ``min_found``
        frames (the keyframe that triangulated a point counts once), (N, 3)
        in the map frame M."""
        if min_found <= 1:
            return self.points[self.point_valid]
        return self.points[self.point_valid
                           & (self.point_found >= min_found)]

    def __deepcopy__(self, memo):
        """Fast copy (a Drake Context copies its abstract state twice per
        update): arrays copied, keyframes copied without their features,
        immutable feature frames shared."""
        new = SlamState.__new__(SlamState)
        for name, value in self.__dict__.items():
            if isinstance(value, np.ndarray):
                value = value.copy()
            elif name == "keyframes":
                value = [kf.__deepcopy__(memo) for kf in value]
            elif isinstance(value, dict):
                value = dict(value)
            new.__dict__[name] = value
        return new


@dataclass
class SlamResult:
    """What one processed frame yields."""

    tracking: Tracking
    R_MC: np.ndarray  # camera orientation in the map frame
    p_MC: np.ndarray  # camera position in the map frame (map units)
    map_id: int
    n_tracked: int  # map points found in this frame
    new_keyframe: bool
    timings_ms: dict  # "extract", "track", "map"


def _transform(R: np.ndarray, t: np.ndarray, X: np.ndarray) -> np.ndarray:
    """X @ R.T + t for (N, 3) X, column by column: avoids a multithreaded
    BLAS call, which costs more than it saves at this size on 2 cores."""
    x, y, z = X[:, 0], X[:, 1], X[:, 2]
    return np.column_stack((
        R[0, 0] * x + R[0, 1] * y + R[0, 2] * z + t[0],
        R[1, 0] * x + R[1, 1] * y + R[1, 2] * z + t[1],
        R[2, 0] * x + R[2, 1] * y + R[2, 2] * z + t[2],
    ))


def _rodrigues(R: np.ndarray) -> np.ndarray:
    import cv2

    return cv2.Rodrigues(np.ascontiguousarray(R))[0].ravel()


def _matrix(rvec: np.ndarray) -> np.ndarray:
    import cv2

    return cv2.Rodrigues(np.asarray(rvec, float).reshape(3, 1))[0]


class MonocularSlam:
    """PTAM-like tracker and mapper; see the module docstring.

    Args:
        K: 3x3 pinhole intrinsics of the (undistorted) camera.
        image_size: (width, height) in pixels.
        params: MonocularSlamParams.
    """

    def __init__(self, K, image_size, params: MonocularSlamParams = None):
        self.params = params if params is not None else MonocularSlamParams()
        self.K = np.asarray(K, dtype=np.float64).reshape(3, 3)
        self.K_inv = np.linalg.inv(self.K)
        self.width, self.height = int(image_size[0]), int(image_size[1])
        self.extractor = OrbExtractor(self.params.orb)
        self._fx, self._fy = self.K[0, 0], self.K[1, 1]
        self._cx, self._cy = self.K[0, 2], self.K[1, 2]
        self._cos_view = np.cos(np.radians(self.params.max_view_angle_deg))
        self._min_disparity_px = self._fx * np.tan(
            np.radians(self.params.init_min_disparity_deg))

    # ------------------------------------------------------------ public API
    def new_state(self) -> SlamState:
        return SlamState()

    def process(self, state: SlamState, image, t: float,
                R_WC_prior=None) -> SlamResult:
        """Run extraction, tracking and mapping on one frame (mutates state).

        ``R_WC_prior``: optional camera orientation in any fixed frame W
        (e.g. from the IMU attitude and the camera mount); its change since
        the last tracked frame predicts the rotation, as tum_ardrone feeds
        its filter's prediction to PTAM.
        """
        import cv2

        # cv2's RANSAC draws from a process-global generator: reseed it so
        # that the same frames give the same map, whatever ran before
        cv2.setRNGSeed(self.params.seed + state.frame_index)
        t0 = time.perf_counter()
        frame = self.extract(image)
        t1 = time.perf_counter()
        tracked = self.track(state, frame, t, R_WC_prior)
        t2 = time.perf_counter()
        new_kf = self.update_map(state, frame, tracked, t)
        t3 = time.perf_counter()
        state.frame_index += 1
        state.last_frame_time = float(t)
        state.timings_ms = {
            "extract": 1e3 * (t1 - t0),
            "track": 1e3 * (t2 - t1),
            "map": 1e3 * (t3 - t2),
        }
        R_MC = state.R_CM.T
        return SlamResult(
            tracking=Tracking(state.tracking),
            R_MC=R_MC,
            p_MC=-R_MC @ state.t_CM,
            map_id=state.map_id,
            n_tracked=0 if tracked is None else len(tracked[0]),
            new_keyframe=new_kf,
            timings_ms=dict(state.timings_ms),
        )

    def extract(self, image) -> FeatureFrame:
        """Stage 1: ORB keypoints of an RGBA/RGB/gray image."""
        return self.extractor.extract(to_gray(image))

    def track(self, state: SlamState, frame: FeatureFrame, t: float,
              R_WC_prior=None):
        """Stage 2: pose of this frame; sets state.tracking.

        Returns (point_ids, keypoint_ids) of the map points found, or None.
        """
        p = self.params
        state.keypoints = frame.xy
        state.keypoint_tracked = np.zeros(len(frame), bool)
        state.observed_ids = np.zeros(0, int)
        if not state.initialized:
            found = self._initialise(state, frame, t, R_WC_prior)
            if state.initialized:
                state.R_WC_prior = (None if R_WC_prior is None
                                    else np.asarray(R_WC_prior, float))
            return found
        if state.tracking == Tracking.LOST:
            guess = self._relocalise(state, frame)
        else:
            guess = self._predict(state, R_WC_prior)
        found = (None if guess is None
                 else self._track_from(state, frame, *guess))
        if (found is None and guess is not None
                and state.tracking != Tracking.LOST):
            # fast rotation/acceleration: one wider search before giving up
            found = self._track_from(state, frame, *guess, widen=True)
        if found is None:
            if state.tracking != Tracking.LOST:
                state.lost_since = float(t)
            state.tracking = int(Tracking.LOST)
            state.lost_frames += 1
            if t - state.lost_since >= p.reinit_after_lost_s:
                self._reset_map(state)
            return None
        R, t_vec, pid, kid, n_visible = found
        n = len(pid)
        if n >= p.good_min_points and n >= p.good_min_ratio * n_visible:
            state.tracking = int(Tracking.GOOD)
        else:
            state.tracking = int(Tracking.WEAK)
        state.lost_frames = 0
        state.R_CM_prev, state.t_CM_prev = state.R_CM, state.t_CM
        state.R_CM, state.t_CM = R, t_vec
        state.R_WC_prior = (None if R_WC_prior is None
                            else np.asarray(R_WC_prior, float))
        state.point_found[pid] += 1
        state.keypoint_tracked[kid] = True
        state.observed_ids = np.asarray(pid, int)
        return pid, kid

    def update_map(self, state: SlamState, frame: FeatureFrame, tracked,
                   t: float) -> bool:
        """Stage 3: keyframe decision, map growth and culling."""
        p = self.params
        state.frames_since_kf += 1
        if tracked is None or state.tracking == Tracking.LOST:
            return False
        if (state.tracking == Tracking.WEAK
                and len(tracked[0]) < p.kf_weak_min_points):
            return False
        if t - state.keyframes[-1].time < p.kf_min_interval_s - 1e-9:
            return False
        pid, kid = tracked
        center = -state.R_CM.T @ state.t_CM
        # |d| as np.linalg.norm computes it for a vector: sqrt(d . d)
        dists = [math.sqrt((d := center - kf.center).dot(d))
                 for kf in state.keyframes]
        depth = np.median(_transform(state.R_CM, state.t_CM,
                                     state.points[pid])[:, 2])
        far = min(dists) > p.kf_distance_ratio * depth
        low_overlap = len(pid) < p.kf_overlap_ratio * state.last_kf_tracked
        if not (far or low_overlap):
            return False
        self._add_keyframe(state, frame, pid, kid, t)
        self._cull(state)
        return True

    # ------------------------------------------------------ initialisation
    def _initialise(self, state: SlamState, frame: FeatureFrame, t: float,
                    R_WC_prior=None):
        p = self.params
        state.tracking = int(Tracking.LOST)
        if len(frame) < p.init_min_matches:
            return None
        if state.reference is None:
            self._set_reference(state, frame, t, R_WC_prior)
            return None
        state.reference_age += 1
        ref = state.reference
        ia, ib = match_descriptors(ref.descriptors, frame.descriptors,
                                   max_distance=p.triangulation_max_hamming)
        if len(ia) < p.init_min_matches:
            if state.reference_age > p.init_max_frames or len(ia) < 0.2 * len(
                    ref):
                self._set_reference(state, frame, t, R_WC_prior)
            return None
        x0, x1 = ref.xy[ia], frame.xy[ib]
        R_prior = None
        if R_WC_prior is not None and state.reference_prior is not None:
            # rotation ref -> now from the prior; the disparity that counts
            # is the one left after removing it (rotation gives no depth)
            R_prior = np.asarray(R_WC_prior, float).T @ state.reference_prior
            H_inf = self.K @ R_prior @ self.K_inv
            h0 = _transform(H_inf, np.zeros(3),
                            np.column_stack((x0, np.ones(len(x0)))))
            x0_rotated = h0[:, :2] / h0[:, 2:3]
        else:
            x0_rotated = x0
        if np.median(row_norm(x1 - x0_rotated)) < \
                self._min_disparity_px:
            return None
        found = self._two_view(x0, x1)
        if found is None:
            return None
        R, t_vec, inl, X, ok, parallax = found
        if R_prior is not None:
            cos = (np.trace(R_prior.T @ R) - 1.0) / 2.0
            if np.degrees(np.arccos(np.clip(cos, -1, 1))) > \
                    p.init_max_rotation_error_deg:
                return None  # a wrong two-view solution: wait for more motion
        if ok.sum() < p.init_min_points or np.median(
                parallax[ok]) < p.init_min_parallax_deg:
            if state.reference_age > p.init_max_frames:
                self._set_reference(state, frame, t, R_WC_prior)
            return None
        scale = p.init_baseline / np.linalg.norm(t_vec)
        X, t_vec = X[ok] * scale, t_vec * scale
        ka, kb = ia[inl[ok]], ib[inl[ok]]
        ids = self._add_points(state, X, frame.descriptors[kb],
                               -R.T @ t_vec)
        kf0 = Keyframe(np.eye(3), np.zeros(3), ref,
                       -np.ones(len(ref), np.int64), state.reference_time)
        kf1 = Keyframe(R, t_vec, frame, -np.ones(len(frame), np.int64), t)
        kf0.point_ids[ka] = ids
        kf1.point_ids[kb] = ids
        state.keyframes = [kf0, kf1]
        state.initialized = True
        state.map_id += 1
        state.map_origin_time = state.reference_time
        state.reference = None
        state.tracking = int(Tracking.GOOD)
        state.lost_frames = 0
        state.frames_since_kf = 0
        state.last_kf_tracked = len(ids)
        state.R_CM_prev, state.t_CM_prev = R, t_vec
        state.R_CM, state.t_CM = R, t_vec
        state.keypoint_tracked[kb] = True
        return ids, kb

    def _two_view(self, x0, x1):
        """Relative pose of two views: the essential matrix (5-point RANSAC)
        or, when a plane explains the matches as well (PTAM's assumption;
        the essential matrix is ill-conditioned there), the homography
        decomposition. The candidate with the most triangulated points in
        front of both views wins. Returns (R, t, inliers, X, ok, parallax)
        with |t| = 1, or None."""
        import cv2

        p = self.params
        candidates = []
        E, emask = cv2.findEssentialMat(x0, x1, self.K, cv2.RANSAC, 0.999,
                                        p.essential_threshold_px)
        n_e = 0
        if E is not None and E.shape[0] >= 3:
            _, R, t_vec, pmask = cv2.recoverPose(E[:3], x0, x1, self.K,
                                                 mask=emask.copy())
            n_e = int(emask.sum())
            candidates.append((R, t_vec.ravel(), np.flatnonzero(pmask.ravel())))
        H, hmask = cv2.findHomography(x0, x1, cv2.RANSAC,
                                      2.0 * p.essential_threshold_px)
        if H is not None and hmask.sum() >= p.homography_ratio * n_e:
            inl = np.flatnonzero(hmask.ravel())
            _, Rs, ts, _ = cv2.decomposeHomographyMat(H, self.K)
            for R, t_vec in zip(Rs, ts):
                t_vec = t_vec.ravel()
                if np.linalg.norm(t_vec) > 1e-9:
                    candidates.append((R, t_vec / np.linalg.norm(t_vec), inl))
        scored = []
        for R, t_vec, inl in candidates:
            if len(inl) < p.init_min_points:
                continue
            X, ok, parallax = self._triangulate(np.eye(3), np.zeros(3), R,
                                                t_vec, x0[inl], x1[inl])
            scored.append((int(ok.sum()), (R, t_vec, inl, X, ok, parallax)))
        if not scored:
            return None
        scored.sort(key=lambda c: -c[0])
        best_n, best = scored[0]
        for n, other in scored[1:]:
            # a rival is a clearly different motion: the E solution and the
            # homography's (or the homography's two when t is along the
            # plane normal, i.e. flying at a wall) nearly coincide
            cos_r = (np.trace(best[0].T @ other[0]) - 1.0) / 2.0
            cos_t = float(best[1] @ other[1])
            if cos_r > np.cos(np.radians(3.0)) and cos_t > np.cos(
                    np.radians(25.0)):
                continue
            if n > 0.8 * best_n:  # ambiguous: wait for more motion
                return None
            break
        return best

    def _set_reference(self, state, frame, t, R_WC_prior=None):
        state.reference = frame
        state.reference_time = float(t)
        state.reference_age = 0
        state.reference_prior = (None if R_WC_prior is None
                                 else np.asarray(R_WC_prior, float))

    def _reset_map(self, state: SlamState):
        """Drop the map; a new one is initialised (reinitialisation)."""
        fresh = SlamState()
        fresh.map_id = state.map_id
        fresh.frame_index = state.frame_index
        fresh.keypoints, fresh.keypoint_tracked = (state.keypoints,
                                                   state.keypoint_tracked)
        state.__dict__.update(fresh.__dict__)

    # ------------------------------------------------------------ tracking
    def _predict(self, state, R_WC_prior=None):
        """Constant-velocity motion model on SE(3); with an orientation
        prior, the rotation is the prior's change and the camera centre is
        extrapolated at constant velocity."""
        if R_WC_prior is not None and state.R_WC_prior is not None:
            R_rel = np.asarray(R_WC_prior, float).T @ state.R_WC_prior
            R = R_rel @ state.R_CM
            c = -state.R_CM.T @ state.t_CM
            c_prev = -state.R_CM_prev.T @ state.t_CM_prev
            return R, -R @ (2.0 * c - c_prev)
        R_d = state.R_CM @ state.R_CM_prev.T
        t_d = state.t_CM - R_d @ state.t_CM_prev
        return R_d @ state.R_CM, R_d @ state.t_CM + t_d

    def _project(self, state, R, t_vec, ids):
        Xc = _transform(R, t_vec, state.points[ids])
        z = Xc[:, 2]
        ok = z > 1e-6
        zs = np.where(ok, z, 1.0)
        uv = np.column_stack((self._fx * Xc[:, 0] / zs + self._cx,
                              self._fy * Xc[:, 1] / zs + self._cy))
        ok &= (uv[:, 0] >= 0) & (uv[:, 0] < self.width)
        ok &= (uv[:, 1] >= 0) & (uv[:, 1] < self.height)
        # PTAM/ORB-SLAM: search a point only near the scale and viewing
        # direction it was seen at (beyond, its descriptor does not match)
        ray = state.points[ids] + R.T @ t_vec  # X - camera centre
        dist = row_norm(ray)
        ratio = dist / np.maximum(state.point_dist[ids], 1e-12)
        p = self.params
        ok &= (ratio < p.max_scale_change) & (ratio > 1.0 / p.max_scale_change)
        ok &= (ray * state.point_ray[ids]).sum(1) > self._cos_view * dist
        return uv, ok

    def _track_from(self, state, frame, R, t_vec, widen: bool = False):
        """Guided matching around the guessed pose, PnP-RANSAC, LM refine."""
        import cv2

        p = self.params
        radius = p.coarse_radius_px * (p.widen_factor if widen else 1.0)
        if len(frame) < p.weak_min_points:
            return None
        valid = np.flatnonzero(state.point_valid)
        uv, vis = self._project(state, R, t_vec, valid)
        ids = valid[vis]
        if len(ids) < p.weak_min_points:
            return None
        tree = cKDTree(frame.xy)
        # coarse pass (PTAM: a few points in a wide window) on the points
        # found most reliably
        coarse = self._best(state, ids, p.coarse_max_points)
        pi, ki = match_by_projection(uv[vis][coarse],
                                     state.point_descriptors[ids[coarse]],
                                     frame, radius=radius,
                                     max_distance=p.max_hamming,
                                     max_candidates=16 if widen else 8,
                                     tree=tree)
        if len(pi) < p.weak_min_points:
            return None
        pi = coarse[pi]
        obj = state.points[ids[pi]]
        img = frame.xy[ki]
        ok, rvec, tvec, inliers = cv2.solvePnPRansac(
            obj, img, self.K, None, _rodrigues(R).reshape(3, 1),
            t_vec.reshape(3, 1).copy(), useExtrinsicGuess=True,
            iterationsCount=60, reprojectionError=p.pnp_reprojection_px,
            confidence=0.99, flags=cv2.SOLVEPNP_ITERATIVE)
        if not ok or inliers is None or len(inliers) < p.weak_min_points:
            return None
        R, t_vec = _matrix(rvec), tvec.ravel()
        # fine pass: re-project with the coarse pose, small window, refine
        uv, vis = self._project(state, R, t_vec, valid)
        ids = valid[vis]
        fine = self._best(state, ids, p.fine_max_points)
        ids, uv_vis = ids[fine], uv[vis][fine]
        state.point_tried[ids] += 1
        pi, ki = match_by_projection(uv_vis, state.point_descriptors[ids],
                                     frame, radius=p.fine_radius_px,
                                     max_distance=p.max_hamming,
                                     max_candidates=3, tree=tree)
        if len(pi) < p.weak_min_points:
            return None
        pid, kid = ids[pi], ki
        for _ in range(2):
            rvec, tvec = cv2.solvePnPRefineLM(
                state.points[pid], frame.xy[kid], self.K, None,
                rvec.copy(), tvec.copy())
            err = self._reprojection_error(state.points[pid], frame.xy[kid],
                                           _matrix(rvec), tvec.ravel())
            keep = err < p.inlier_reprojection_px
            if keep.sum() < p.weak_min_points:
                return None
            done = keep.all()
            pid, kid = pid[keep], kid[keep]
            if done:
                break
        return _matrix(rvec), tvec.ravel(), pid, kid, len(ids)

    @staticmethod
    def _best(state, ids, n):
        """Indices into ids of at most n points, the most often found first
        (found / tried), in their original order."""
        if len(ids) <= n:
            return np.arange(len(ids))
        ratio = state.point_found[ids] / np.maximum(state.point_tried[ids], 1)
        return np.sort(np.argsort(-ratio, kind="stable")[:n])

    def _reprojection_error(self, X, xy, R, t_vec):
        Xc = _transform(R, t_vec, X)
        z = np.maximum(Xc[:, 2], 1e-9)
        u = self._fx * Xc[:, 0] / z + self._cx
        v = self._fy * Xc[:, 1] / z + self._cy
        e = np.hypot(u - xy[:, 0], v - xy[:, 1])
        return np.where(Xc[:, 2] > 0, e, np.inf)

    def _relocalise(self, state, frame):
        """Global matching against the map + PnP-RANSAC: a pose or None."""
        import cv2

        p = self.params
        valid = np.flatnonzero(state.point_valid)
        if len(frame) < p.reloc_min_inliers or len(valid) < p.reloc_min_inliers:
            return None
        ia, ib = match_descriptors(frame.descriptors,
                                   state.point_descriptors[valid],
                                   max_distance=p.max_hamming, ratio=0.85)
        if len(ia) < p.reloc_min_inliers:
            return None
        ok, rvec, tvec, inliers = cv2.solvePnPRansac(
            state.points[valid[ib]], frame.xy[ia], self.K, None,
            iterationsCount=300, reprojectionError=4.0, confidence=0.999,
            flags=cv2.SOLVEPNP_AP3P)
        if not ok or inliers is None or len(inliers) < p.reloc_min_inliers:
            return None
        R, t_vec = _matrix(rvec), tvec.ravel()
        # start the motion model from rest at the relocalised pose
        state.R_CM, state.t_CM = R, t_vec
        state.R_CM_prev, state.t_CM_prev = R, t_vec
        return R, t_vec

    # ------------------------------------------------------------- mapping
    def _add_points(self, state, X, descriptors, center) -> np.ndarray:
        n0 = len(state.points)
        n = len(X)
        ray = X - center
        dist = row_norm(ray)
        state.point_ray = np.vstack((state.point_ray,
                                     ray / np.maximum(dist, 1e-12)[:, None]))
        state.point_dist = np.concatenate((state.point_dist, dist))
        state.points = np.vstack((state.points, X))
        state.point_descriptors = np.vstack((state.point_descriptors,
                                             descriptors))
        state.point_found = np.concatenate((state.point_found,
                                            np.ones(n, int)))
        state.point_tried = np.concatenate((state.point_tried,
                                            np.ones(n, int)))
        state.point_valid = np.concatenate((state.point_valid,
                                            np.ones(n, bool)))
        return np.arange(n0, n0 + n)

    def _triangulate(self, R0, t0, R1, t1, x0, x1):
        """Linear triangulation + cheirality, reprojection, parallax checks."""
        import cv2

        p = self.params
        P0 = self.K @ np.column_stack((R0, t0))
        P1 = self.K @ np.column_stack((R1, t1))
        Xh = cv2.triangulatePoints(P0, P1, x0.T.astype(np.float64),
                                   x1.T.astype(np.float64))
        w = Xh[3]
        w = np.where(np.abs(w) < 1e-12, 1e-12, w)
        X = (Xh[:3] / w).T
        e0 = self._reprojection_error(X, x0, R0, t0)
        e1 = self._reprojection_error(X, x1, R1, t1)
        c0, c1 = -R0.T @ t0, -R1.T @ t1
        r0, r1 = X - c0, X - c1
        cos = (r0 * r1).sum(1) / np.maximum(
            row_norm(r0) * row_norm(r1), 1e-12)
        parallax = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
        thr = 2.0 * p.epipolar_threshold_px
        ok = (e0 < thr) & (e1 < thr) & (parallax >= p.min_parallax_deg)
        return X, ok, parallax

    def _add_keyframe(self, state, frame, pid, kid, t):
        p = self.params
        kf = Keyframe(state.R_CM.copy(), state.t_CM.copy(), frame,
                      -np.ones(len(frame), np.int64), t)
        kf.point_ids[kid] = pid
        last = state.keyframes[-1]
        for old in [last] + self._pairs(state.keyframes[:-1], kf)[
                : p.kf_neighbours - 1]:
            self._triangulate_new(state, kf, old)
        state.keyframes.append(kf)
        if len(state.keyframes) > p.max_keyframes:
            state.keyframes.pop(0)
        self._local_bundle_adjustment(state)
        state.frames_since_kf = 0
        state.last_kf_tracked = int((kf.point_ids >= 0).sum())

    def _pairs(self, keyframes, new: Keyframe) -> list:
        """Keyframes to triangulate ``new`` against, best first: the nearest
        (PTAM), or ("parallax") those that look the same way (optical axes
        within kf_pairing_angle_deg) farthest away: while the camera turns,
        only recent keyframes see the part of the view that is new, and
        the nearest of them has the least parallax."""
        p = self.params
        center = new.center
        dist = [float(np.linalg.norm(k.center - center)) for k in keyframes]
        if p.kf_pairing == "nearest":
            return [keyframes[i] for i in np.argsort(dist, kind="stable")]
        cos_max = np.cos(np.radians(p.kf_pairing_angle_deg))
        axis = new.R_CM[2]
        same_way = [i for i, k in enumerate(keyframes)
                    if float(k.R_CM[2] @ axis) >= cos_max]
        return [keyframes[i] for i in sorted(same_way, key=lambda i: -dist[i])]

    def _triangulate_new(self, state, new: Keyframe, old: Keyframe):
        """New map points from unmatched keypoints of two keyframes."""
        p = self.params
        a = np.flatnonzero(new.point_ids < 0)
        b = np.flatnonzero(old.point_ids < 0)
        if len(a) < 8 or len(b) < 8:
            return
        ia, ib = match_descriptors(new.features.descriptors[a],
                                   old.features.descriptors[b],
                                   max_distance=p.triangulation_max_hamming)
        if len(ia) < 8:
            return
        ia, ib = a[ia], b[ib]
        x_new, x_old = new.features.xy[ia], old.features.xy[ib]
        # epipolar distance of the new keypoint to the old one's line
        R_rel = new.R_CM @ old.R_CM.T
        t_rel = new.t_CM - R_rel @ old.t_CM
        tx = np.array([[0, -t_rel[2], t_rel[1]], [t_rel[2], 0, -t_rel[0]],
                       [-t_rel[1], t_rel[0], 0]])
        F = self.K_inv.T @ tx @ R_rel @ self.K_inv
        h_old = np.column_stack((x_old, np.ones(len(x_old))))
        h_new = np.column_stack((x_new, np.ones(len(x_new))))
        lines = _transform(F, np.zeros(3), h_old)
        d = np.abs((lines * h_new).sum(1)) / np.maximum(
            np.hypot(lines[:, 0], lines[:, 1]), 1e-12)
        ep = d < p.epipolar_threshold_px
        if ep.sum() < 8:
            return
        ia, ib = ia[ep], ib[ep]
        X, ok, _ = self._triangulate(old.R_CM, old.t_CM, new.R_CM, new.t_CM,
                                     old.features.xy[ib], new.features.xy[ia])
        if ok.sum() == 0:
            return
        ids = self._add_points(state, X[ok], new.features.descriptors[ia[ok]],
                               new.center)
        new.point_ids[ia[ok]] = ids
        old.point_ids[ib[ok]] = ids

    def _local_bundle_adjustment(self, state: SlamState):
        """PTAM's local BA: the newest keyframes and the points they see,
        with older keyframes that see those points held fixed."""
        p = self.params
        kfs = state.keyframes
        window = list(range(max(0, len(kfs) - p.ba_window), len(kfs)))
        seen = np.unique(np.concatenate([
            kfs[i].point_ids[kfs[i].point_ids >= 0] for i in window]))
        seen = seen[state.point_valid[seen]]
        if len(seen) < 10:
            return
        in_ba = np.zeros(len(state.points), bool)
        in_ba[seen] = True
        fixed = [i for i in range(window[0] - 1, -1, -1)
                 if in_ba[kfs[i].point_ids[kfs[i].point_ids >= 0]].any()]
        fixed = sorted(fixed[: p.ba_max_fixed])
        anchor = None
        if len(fixed) < 2:
            if window[0] == 0:  # the map's first keyframe is the gauge
                window = window[1:]
                fixed = [0]
            c0, c1 = kfs[fixed[0]].center, kfs[window[0]].center
            anchor = (0, len(fixed), float(np.linalg.norm(c1 - c0)))
        cams = fixed + window
        cam, kp, pid = [], [], []
        for slot, i in enumerate(cams):
            ids = kfs[i].point_ids
            k = np.flatnonzero(ids >= 0)
            k = k[in_ba[ids[k]]]
            cam.append(np.full(len(k), slot))
            kp.append(k)
            pid.append(ids[k])
        cam = np.concatenate(cam)
        pid_all = np.concatenate(pid)
        # only points seen at least twice constrain anything
        seen_n = np.bincount(pid_all, minlength=len(state.points))
        multi = seen_n[pid_all] >= 2
        seen = seen[seen_n[seen] >= 2]
        if len(seen) < 10:
            return
        kp = [k[multi[o:o + len(k)]] for k, o in
              zip(kp, np.cumsum([0] + [len(k) for k in kp[:-1]]))]
        cam, pid_all = cam[multi], pid_all[multi]
        uv = np.concatenate([kfs[i].features.xy[k] for i, k in zip(cams, kp)])
        local = np.searchsorted(seen, pid_all)
        res = bundle_adjust(
            self.K,
            np.stack([kfs[i].R_CM for i in cams]),
            np.stack([kfs[i].t_CM for i in cams]),
            state.points[seen], cam, local, uv,
            np.arange(len(cams)) < len(fixed),
            iterations=p.ba_iterations, scale_anchor=anchor)
        if not res.final_cost < res.initial_cost:
            return
        state.points[seen] = res.points
        for slot, i in enumerate(cams):
            kfs[i].R_CM, kfs[i].t_CM = res.R[slot], res.t[slot]
        # drop outlier observations
        bad = res.residual_px > p.ba_outlier_px
        offset = 0
        for i, k in zip(cams, kp):
            b = bad[offset:offset + len(k)]
            kfs[i].point_ids[k[b]] = -1
            offset += len(k)
        # the current pose is the newest keyframe's: move the motion model too
        newest = kfs[-1]
        R_d = newest.R_CM @ state.R_CM.T
        t_d = newest.t_CM - R_d @ state.t_CM
        state.R_CM, state.t_CM = newest.R_CM.copy(), newest.t_CM.copy()
        state.R_CM_prev = R_d @ state.R_CM_prev
        state.t_CM_prev = R_d @ state.t_CM_prev + t_d

    def _cull(self, state):
        p = self.params
        bad = (state.point_tried >= p.cull_min_tries) & (
            state.point_found < p.cull_min_ratio * state.point_tried)
        state.point_valid &= ~bad


# --------------------------------------------------------------- Drake adapter
from pydrake.common.value import AbstractValue  # noqa: E402
from pydrake.math import RollPitchYaw, RotationMatrix  # noqa: E402
from pydrake.systems.framework import LeafSystem  # noqa: E402
from pydrake.systems.sensors import ImageRgba8U  # noqa: E402


class MonocularSlamSystem(LeafSystem):
    """The PTAM-like SLAM on a camera's colour image.

    .. pydrake_system::
        name: MonocularSlamSystem
        input_ports:
        - color_image
        - rpy (optional)
        output_ports:
        - pose_visual
        - tracking
        - tracking_quality
        - map_info
        - map_points
        - keypoints
        - keypoint_tracked
        - view_points
        - timings_ms

    ``color_image``: ImageRgba8U (RgbdSensor / ColorCamera ``color_image``).
    ``rpy`` (3, optional): the body attitude (Imu ``rpy``); with the camera
    mount ``rpy_BC`` it predicts each frame's rotation (tum_ardrone gives
    PTAM its filter's prediction). Unconnected: constant-velocity model.
    A periodic unrestricted update at ``rate_hz`` (offset ``offset_s``, just
    after the camera's tick so that it reads the frame of that tick) runs
    extraction, tracking and mapping; the `SlamState` lives in the Context.

    Outputs (held between frames):

    - ``pose_visual`` (6): camera position p_MC (map units) and roll, pitch,
      yaw of R_MC (R = Rz Ry Rx) in the map frame M (the camera frame of the
      map's first view: x right, y down, z forward);
    - ``tracking`` (1): 1 if the pose is usable (good or weak), 0 if lost or
      not initialised; ``tracking_quality`` (1): 0 lost, 1 weak, 2 good;
    - ``map_info`` (4): map_id (0 before the first map, +1 per
      (re)initialisation), map_origin_time (time of the view defining M),
      frame_time (time of the image processed last), number of map points;
    - ``map_points``: abstract ``np.ndarray`` (N, 3), the sparse map in M;
    - ``keypoints``: abstract (K, 2) pixels of the last frame's ORB corners,
      ``keypoint_tracked``: abstract bool (K,) (a map point was found there);
    - ``view_points``: abstract (1 + N, 3) in M, the last frame's camera
      centre and the map points found in it (found in at least
      ``map_min_found`` frames), (0, 3) while lost: its lines of sight,
      what `uavlab.systems.vision.free_space.FreeSpaceMap` carves;
    - ``timings_ms`` (3): extraction, tracking, mapping of the last frame.
    """

    def __init__(self, K, image_size, *, params: MonocularSlamParams = None,
                 rate_hz: float = 15.0, camera_rate_hz: float = 30.0,
                 offset_s: float = 1e-3,
                 rpy_BC=(-np.pi / 2, 0.0, -np.pi / 2)):
        super().__init__()
        require(rate_hz > 0, "rate_hz", "must be > 0 Hz")
        require(camera_rate_hz > 0, "camera_rate_hz", "must be > 0 Hz")
        require(0 <= offset_s < 1.0 / camera_rate_hz, "offset_s",
                "must be in [0, 1/camera_rate_hz) s")
        self.slam = MonocularSlam(K, image_size, params)
        self._camera_rate = float(camera_rate_hz)
        w, h = self.slam.width, self.slam.height
        self._image = self.DeclareAbstractInputPort(
            "color_image", AbstractValue.Make(ImageRgba8U(w, h)))
        self._rpy = self.DeclareVectorInputPort("rpy", 3)
        self._R_BC = RollPitchYaw(*rpy_BC).ToRotationMatrix().matrix()
        self._state = self.DeclareAbstractState(
            AbstractValue.Make(self.slam.new_state()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(1.0 / rate_hz, offset_s,
                                                    self._update)
        deps = {self.abstract_state_ticket(self._state)}
        self.DeclareVectorOutputPort("pose_visual", 6, self._calc_pose,
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("tracking", 1, self._calc_tracking,
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("tracking_quality", 1,
                                     self._calc_quality,
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("map_info", 4, self._calc_map_info,
                                     prerequisites_of_calc=deps)
        self.DeclareAbstractOutputPort(
            "map_points", lambda: AbstractValue.Make(np.zeros((0, 3))),
            self._calc_map_points, prerequisites_of_calc=deps)
        self.DeclareAbstractOutputPort(
            "keypoints", lambda: AbstractValue.Make(np.zeros((0, 2))),
            self._calc_keypoints, prerequisites_of_calc=deps)
        self.DeclareAbstractOutputPort(
            "keypoint_tracked", lambda: AbstractValue.Make(np.zeros(0, bool)),
            self._calc_keypoint_tracked, prerequisites_of_calc=deps)
        self.DeclareAbstractOutputPort(
            "view_points", lambda: AbstractValue.Make(np.zeros((0, 3))),
            lambda c, o: o.set_value(self.slam_state(c).view_points(
                self.slam.params.map_min_found)),
            prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("timings_ms", 3, self._calc_timings,
                                     prerequisites_of_calc=deps)

    @classmethod
    def from_camera(cls, camera_params, **kwargs) -> "MonocularSlamSystem":
        """From a `uavlab.systems.sensors.cameras.CameraParams` (K, size, rate)."""
        kwargs.setdefault("camera_rate_hz", camera_params.rate)
        kwargs.setdefault("rpy_BC", tuple(camera_params.rpy_BC))
        return cls(camera_params.intrinsic_matrix(),
                   (camera_params.width, camera_params.height), **kwargs)

    def slam_state(self, context) -> SlamState:
        return context.get_abstract_state(self._state).get_value()

    def _update(self, context, state):
        slam_state = state.get_mutable_abstract_state(self._state).get_value()
        t = context.get_time()
        frame_time = np.floor(t * self._camera_rate + 1e-6) / self._camera_rate
        image = self._image.Eval(context)
        prior = None
        if self._rpy.HasValue(context):
            rpy = self._rpy.Eval(context)
            if np.all(np.isfinite(rpy)):
                R_WB = RollPitchYaw(rpy).ToRotationMatrix().matrix()
                prior = R_WB @ self._R_BC
        self.slam.process(slam_state, np.asarray(image.data), frame_time,
                          prior)
        state.get_mutable_abstract_state(self._state).set_value(slam_state)

    def _calc_pose(self, context, output):
        s = self.slam_state(context)
        R_MC = s.R_CM.T
        p_MC = -R_MC @ s.t_CM
        rpy = RollPitchYaw(RotationMatrix(R_MC)).vector()
        output.SetFromVector(np.concatenate((p_MC, rpy)))

    def _calc_tracking(self, context, output):
        output.SetAtIndex(0, 0.0 if self.slam_state(context).tracking
                          == Tracking.LOST else 1.0)

    def _calc_quality(self, context, output):
        output.SetAtIndex(0, float(self.slam_state(context).tracking))

    def _calc_map_info(self, context, output):
        s = self.slam_state(context)
        output.SetFromVector([float(s.map_id), s.map_origin_time,
                              s.last_frame_time,
                              float(s.point_valid.sum())])

    def _calc_map_points(self, context, output):
        output.set_value(self.slam_state(context).map_points(
            self.slam.params.map_min_found))

    def _calc_keypoints(self, context, output):
        output.set_value(np.asarray(self.slam_state(context).keypoints))

    def _calc_keypoint_tracked(self, context, output):
        output.set_value(np.asarray(self.slam_state(context).keypoint_tracked))

    def _calc_timings(self, context, output):
        tm = self.slam_state(context).timings_ms
        output.SetFromVector([tm.get("extract", 0.0), tm.get("track", 0.0),
                              tm.get("map", 0.0)])
