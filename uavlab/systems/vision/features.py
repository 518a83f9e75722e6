"""Feature front-end of the PTAM-like SLAM: ORB keypoints and matching.

PTAM [46] tracks FAST corners with patch search; the thesis uses PTAM through
tum_ardrone [28, 29]. Here the corners are OpenCV ORB (oriented FAST + rotated
BRIEF), matched by Hamming distance either globally (map initialisation,
relocalisation, keyframe triangulation) or guided by the projection of the map
into the predicted camera pose (frame-to-map tracking).

Everything here is plain numpy / cv2 so it can be unit-tested and benchmarked
without a Drake diagram.
"""

from __future__ import annotations

import operator
from dataclasses import dataclass
from typing import Literal

import numpy as np

_RESPONSE = operator.attrgetter("response")  # of a cv2.KeyPoint


@dataclass(frozen=True)
class OrbParams:
    """ORB detector settings (OpenCV names); defaults tuned for 640x360."""

    n_features: int = 800  # keypoints kept per frame
    scale_factor: float = 1.2  # pyramid ratio between levels
    n_levels: int = 4  # pyramid levels (fewer is faster)
    fast_threshold: int = 12  # FAST intensity threshold (rendered textures)
    edge_threshold: int = 19  # border without features [px]
    min_contrast: float = 4.0  # std of gray levels below which a frame is
    #                            textureless and no extraction is attempted
    detection: Literal["response", "grid"] = "response"  # which keypoints
    #   are kept: the n_features strongest (OpenCV's ranking), or `grid`:
    #   the `per_cell` strongest of every cell, then the strongest others
    grid_cells: tuple[int, int] = (8, 5)  # grid columns x rows (grid only)
    per_cell: int = 20  # keypoints kept first in every cell (grid only)
    grid_fast_threshold: int = 7  # FAST threshold of the grid's candidates
    grid_candidates: int = 12000  # FAST candidates ranked per frame (grid)

    def __post_init__(self):
        from uavlab.systems.validation import require

        require(self.n_features >= 10, "n_features", "must be >= 10")
        require(self.detection in ("response", "grid"), "detection",
                f"must be response|grid, got {self.detection!r}")
        require(len(self.grid_cells) == 2
                and all(int(c) >= 1 for c in self.grid_cells),
                "grid_cells", "must be two integers >= 1 (columns, rows)")
        require(self.per_cell >= 1, "per_cell", "must be >= 1")
        require(0 < self.grid_fast_threshold < 255, "grid_fast_threshold",
                "must be in 1..254")
        require(self.grid_candidates >= self.n_features,
                "grid_candidates", "must be >= n_features")
        require(1.0 < self.scale_factor < 2.0, "scale_factor",
                "must be in (1, 2)")
        require(self.n_levels >= 1, "n_levels", "must be >= 1")


@dataclass
class FeatureFrame:
    """Keypoints of one image: pixel coordinates, pyramid level, descriptors."""

    xy: np.ndarray  # (N, 2) float64 pixel coordinates (u right, v down)
    octave: np.ndarray  # (N,) int pyramid level of each keypoint
    descriptors: np.ndarray  # (N, 32) uint8 ORB descriptors

    def __len__(self) -> int:
        return self.xy.shape[0]

    @staticmethod
    def empty() -> "FeatureFrame":
        return FeatureFrame(
            np.zeros((0, 2)),
            np.zeros(0, dtype=np.int32),
            np.zeros((0, 32), dtype=np.uint8),
        )


def to_gray(image: np.ndarray) -> np.ndarray:
    """uint8 gray image from gray, RGB or RGBA (Drake ImageRgba8U) arrays."""
    import cv2

    image = np.asarray(image)
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim == 2:
        gray = image
    elif image.shape[2] == 4:
        gray = cv2.cvtColor(image, cv2.COLOR_RGBA2GRAY)
    elif image.shape[2] == 3:
        gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    else:
        raise ValueError(
            f"image must be HxW, HxWx3 or HxWx4, got {image.shape}")
    if gray.dtype != np.uint8:
        gray = np.clip(gray, 0, 255).astype(np.uint8)
    return np.ascontiguousarray(gray)


def contrast_below(gray: np.ndarray, min_std: float) -> bool:
    """True when the standard deviation of a uint8 image's grey levels is
    below ``min_std`` (a textureless frame). Decided exactly in integers,
    N^2 var = N sum(x^2) - (sum x)^2 against (N min_std)^2, from OpenCV's
    two sums (~20x cheaper than ``np.std``): ``sumElems`` is exact and
    ``norm(NORM_L2SQR)`` (the square of a rounded root) comes back within
    1e-5 of the integer sum of squares, so it is rounded. ``np.std`` <
    ``min_std`` gives the same answer except where the exact deviation
    equals ``min_std`` (tested)."""
    import cv2
    from fractions import Fraction

    n = gray.size
    if n == 0:
        return True
    if not min_std > 0:
        return False
    if min_std == float("inf"):
        return True
    total = int(cv2.sumElems(gray)[0])
    squares = round(cv2.norm(gray, cv2.NORM_L2SQR))
    return n * squares - total * total < (Fraction(min_std) * n) ** 2


def grid_select(xy: np.ndarray, response: np.ndarray, image_size,
                cells: tuple[int, int], per_cell: int, total: int
                ) -> np.ndarray:
    """Indices of the keypoints kept by bucketing (ORB-SLAM's spread): every
    cell of a ``cells`` = (columns, rows) grid over ``image_size`` = (width,
    height) gives its strongest, then every cell its second strongest, ...
    up to ``per_cell`` rounds; then the strongest of the rest, up to
    ``total`` in all. A textured object in front of a sharper background
    keeps its corners, which a global ranking gives away."""
    n = len(response)
    if n <= total:
        return np.arange(n)
    cols, rows = int(cells[0]), int(cells[1])
    width, height = image_size
    cx = np.clip((xy[:, 0] * cols / width).astype(int), 0, cols - 1)
    cy = np.clip((xy[:, 1] * rows / height).astype(int), 0, rows - 1)
    cell = cy * cols + cx
    # one float sort (strongest first, ties by index); the two orderings
    # below are stable sorts of it by small integers (cell, round), i.e.
    # np.lexsort((-response, cell)) and np.lexsort((-response, round_))
    strongest = _strongest_first(response)
    order = strongest[np.argsort(_small(cell[strongest]), kind="stable")]
    counts = np.bincount(cell, minlength=cols * rows)
    rank = np.empty(n, dtype=np.int64)  # rank of each keypoint in its cell
    rank[order] = np.arange(n) - (np.cumsum(counts) - counts)[cell[order]]
    round_ = np.minimum(rank, per_cell)  # per_cell: "the rest"
    keep = strongest[np.argsort(_small(round_[strongest]),
                                kind="stable")][:total]
    return np.sort(keep)


def _strongest_first(values: np.ndarray) -> np.ndarray:
    """``np.argsort(-values, kind="stable")`` (largest first, ties by
    index), ~4x cheaper for values that are float32 numbers (ORB's
    responses): each becomes a unique 64-bit key, the float's bits as an
    order-preserving unsigned integer (negated) above its index, and one
    plain sort of the keys gives the permutation. Other values (NaN, not
    float32, 2^32 or more of them): the argsort."""
    n = len(values)
    single = values.astype(np.float32)
    if n >= 2 ** 32 or not np.array_equal(single, values):
        return np.argsort(-values, kind="stable")
    bits = (single + np.float32(0.0)).view(np.uint32)  # -0 as +0: a tie
    ascending = np.where(bits >> 31, ~bits, bits | np.uint32(0x80000000))
    key = (~ascending).astype(np.uint64) << np.uint64(32)
    key |= np.arange(n, dtype=np.uint64)
    return (np.sort(key) & np.uint64(0xFFFFFFFF)).astype(np.int64)


def _small(keys: np.ndarray) -> np.ndarray:
    """Non-negative integer sort keys as int16 when they fit (numpy's
    stable sort of 16-bit integers is a radix sort: linear time); other
    keys (floats, larger integers) unchanged."""
    if keys.dtype.kind not in "iu" or keys.max(initial=0) >= 2 ** 15 \
            or keys.min(initial=0) < 0:
        return keys
    return keys.astype(np.int16)


class OrbExtractor:
    """Wraps a cv2.ORB detector (configuration only, no state per frame)."""

    def __init__(self, params: OrbParams = OrbParams()):
        import cv2

        self.params = params
        grid = params.detection == "grid"
        self._orb = cv2.ORB_create(
            nfeatures=params.grid_candidates if grid else params.n_features,
            scaleFactor=params.scale_factor,
            nlevels=params.n_levels,
            edgeThreshold=params.edge_threshold,
            patchSize=max(params.edge_threshold, 11),
            fastThreshold=(params.grid_fast_threshold if grid
                           else params.fast_threshold),
        )
        self.level_scale = params.scale_factor ** np.arange(params.n_levels)

    def _keypoints(self, gray: np.ndarray):
        """cv2 keypoints and descriptors, ranked or bucketed (OrbParams)."""
        import cv2

        p = self.params
        if p.detection == "response":
            return self._orb.detectAndCompute(gray, None)
        keypoints = self._orb.detect(gray, None)
        if len(keypoints) == 0:
            return keypoints, None
        xy = cv2.KeyPoint_convert(keypoints).astype(np.float64)
        response = np.fromiter(map(_RESPONSE, keypoints), np.float64,
                               len(keypoints))
        keep = grid_select(xy, response, (gray.shape[1], gray.shape[0]),
                           p.grid_cells, p.per_cell, p.n_features)
        return self._orb.compute(gray, [keypoints[i] for i in keep])

    def extract(self, gray: np.ndarray) -> FeatureFrame:
        """ORB keypoints of a gray image; empty for a black/flat frame."""
        import cv2

        if contrast_below(gray, self.params.min_contrast):
            return FeatureFrame.empty()
        keypoints, descriptors = self._keypoints(gray)
        if descriptors is None or len(keypoints) == 0:
            return FeatureFrame.empty()
        xy = cv2.KeyPoint_convert(keypoints).astype(np.float64)
        octave = np.array([k.octave for k in keypoints], dtype=np.int32)
        return FeatureFrame(xy, octave, descriptors)


def hamming(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise Hamming distance between two (N, 32) uint8 descriptor arrays
    (the bits set in their XOR, counted 64 at a time)."""
    x = np.bitwise_xor(a, b)
    if x.ndim == 2 and x.shape[1] % 8 == 0:
        x = np.ascontiguousarray(x).view(np.uint64)
    return np.bitwise_count(x).sum(axis=1, dtype=np.int32)


def unique_best(
    query: np.ndarray, train: np.ndarray, dist: np.ndarray
) -> np.ndarray:
    """Indices of candidate pairs kept so each query and each train index is
    used once, keeping the smallest distance (greedy, vectorised)."""
    if dist.size == 0:
        return np.zeros(0, dtype=np.int64)
    # stable sorts of small non-negative integers (Hamming distances,
    # keypoint indices): as int16, radix sorts, the same permutations
    order = np.argsort(_small(dist), kind="stable")
    _, first_q = np.unique(_small(query[order]), return_index=True)
    keep = order[first_q]
    keep = keep[np.argsort(_small(dist[keep]), kind="stable")]
    _, first_t = np.unique(_small(train[keep]), return_index=True)
    return np.sort(keep[first_t])


def match_descriptors(
    desc_a: np.ndarray,
    desc_b: np.ndarray,
    *,
    max_distance: int = 64,
    ratio: float = 0.8,
) -> tuple[np.ndarray, np.ndarray]:
    """Global brute-force Hamming matching with Lowe's ratio test.

    Returns index arrays (ia, ib), one-to-one, distance <= max_distance.
    """
    import cv2

    if len(desc_a) < 2 or len(desc_b) < 2:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    matcher = cv2.BFMatcher(cv2.NORM_HAMMING)
    pairs = [p for p in matcher.knnMatch(desc_a, desc_b, k=2) if len(p) == 2]
    if not pairs:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    # (query, train, distance, second distance) of every pair
    m = np.array([(a.queryIdx, a.trainIdx, a.distance, b.distance)
                  for a, b in pairs])
    ok = (m[:, 2] <= max_distance) & (m[:, 2] < ratio * m[:, 3])
    ia = m[ok, 0].astype(np.int64)
    ib = m[ok, 1].astype(np.int64)
    keep = unique_best(ia, ib, m[ok, 2].astype(np.int64))  # Hamming: whole
    return ia[keep], ib[keep]


def match_by_projection(
    projected_xy: np.ndarray,
    point_descriptors: np.ndarray,
    frame: FeatureFrame,
    *,
    radius: float,
    max_distance: int = 64,
    max_candidates: int = 10,
    tree=None,
) -> tuple[np.ndarray, np.ndarray]:
    """Guided matching: each projected map point against the (at most
    `max_candidates` nearest) frame keypoints within `radius` pixels (PTAM's
    fixed-range search), keeping the best Hamming distance.

    ``tree``: a scipy cKDTree of ``frame.xy`` to reuse across passes.
    Returns (point_index, keypoint_index) one-to-one.
    """
    from scipy.spatial import cKDTree

    empty = np.zeros(0, dtype=np.int64)
    if len(frame) == 0 or len(projected_xy) == 0:
        return empty, empty
    k = int(min(max_candidates, len(frame)))
    tree = tree if tree is not None else cKDTree(frame.xy)
    dist_px, ti = tree.query(
        projected_xy, k=k, distance_upper_bound=radius)
    ti = np.asarray(ti).reshape(len(projected_xy), k)
    dist_px = np.asarray(dist_px).reshape(len(projected_xy), k)
    hit = np.isfinite(dist_px)
    if not hit.any():
        return empty, empty
    qi = np.nonzero(hit)[0]
    ti = ti[hit]
    dist = hamming(point_descriptors[qi], frame.descriptors[ti])
    ok = dist <= max_distance
    qi, ti, dist = qi[ok], ti[ok], dist[ok]
    keep = unique_best(qi, ti, dist)
    return qi[keep], ti[keep]
