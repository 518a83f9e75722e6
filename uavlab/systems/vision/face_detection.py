"""Face detection on the forward camera's frames, Fig. 5-3.

The pipeline of Fig. 5-3: colour -> grey scale -> blur (against white noise
and the false positives it causes) -> contrast normalisation -> the OpenCV
Haar cascade (Viola-Jones, [75]) -> every detection as a circle ``(x_im,
y_im, d)`` [px]: the centre of the cascade's square box and its side.

Choices, measured by ``bench/face.py`` on 80 frames rendered with the drone
1.2-3 m from the walker, offset +-0.5 m laterally, +-0.3 m vertically and
tilted up to 7 deg (640x360, f = 354.6 px, d_f = 0.16 m); "found" = a
detection within a quarter diameter of the true face circle:

=============================  =====  ===============  ============
variant                        found  others/frame     CPU per pass
=============================  =====  ===============  ============
full frame, none               0.45   1.0 (poster)     36 ms
full frame, equalize           0.35   1.0              31 ms
full frame, CLAHE              0.57   1.2              43 ms
ROI, none (default)            0.99   0.01             5.3 ms
ROI, equalize                  0.94   0.01             4.9 ms
ROI, CLAHE                     0.95   0.01             6.0 ms
ROI, none, noise 12            0.99   0.03             7.9 ms
ROI, none, no blur, noise 12   0.99   0.01             7.7 ms
ROI, none, light x 0.5         0.99   0.00             5.0 ms
ROI, none, bounds 0.6-1.6      1.00   0.01             7.3 ms
=============================  =====  ===============  ============

(CPU time of both OpenCV threads, so steady when other jobs share the
cores; the blur makes no measurable difference on this renderer's noise.)

* normalisation: ``none``. The thesis equalises the histogram, but on a
  frame that is mostly flat background equalisation stretches its few grey
  levels and the cascade misses the face (full frame 0.35 vs 0.45; at 2 m
  straight ahead it misses it altogether, see the tests); CLAHE finds more
  at full frame but also more false faces, and inside the ROI neither
  helps. ``equalize`` and ``clahe`` stay selectable.
* region of interest (ROI): a full-frame pass (scaleFactor 1.1) costs
  30-45 ms, too slow for 30 Hz in real time beside a ~16 ms render, and
  misses faces under the cascade's 20 px window (3 m: 19 px). Once the
  tracker holds a face the detector searches only a square of
  ``roi_scale`` x the predicted diameter around the predicted centre, the
  crop scaled so that the face is ``target_size`` = 48 px (found 0.99; at
  40 px 0.94, at 52 px 1.00 for 20 % more time) with windows bounded to
  ``size_bounds`` = 0.8-1.25 x the predicted diameter, which also rejects
  posters of another apparent size (0.6-1.6 let the tracker jump to one).
  While no face is tracked a full-frame pass runs every ``acquire_every``
  passes (acquisition).
* rate: ``rate`` passes per second, 15 Hz by default (every other camera
  frame; the thesis published at 6 Hz, which formation uses);
  ``bench/face.py`` prints the scenario's real-time factor and accuracy at
  6, 15 and 30 Hz.
* windowed render: ``render_window`` tells a camera which pixels the next
  pass reads (the ROI around the prediction, or the full frame), and
  ``image_window`` where the image it got lies in the frame, so that a
  `uavlab.systems.sensors.cameras.WindowedColorCamera` renders only the ROI
  (~4 ms instead of ~21 ms CPU for 640x360 under llvmpipe,
  ``bench/formation.py``); the detections are nearly those on the full
  frame (a few of the ROI's edge pixels differ, see the camera).

Image noise (``noise_std`` grey levels, Gaussian, seeded per frame from
``seed`` and the frame time) is added to the pixels the detector reads: the
noise the thesis's blur step is for.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from uavlab.systems.validation import ConfigError

EMPTY = np.zeros((0, 3))


@dataclass(frozen=True)
class FaceDetectionParams:
    """Tuning of the Fig. 5-3 pipeline (see the module docstring for the
    measurements behind the defaults)."""

    cascade: str = "haarcascade_frontalface_alt2.xml"
    scale_factor: float = 1.1
    min_neighbors: int = 3
    blur: int = 3  # Gaussian kernel side [px], odd; 0 = no blur
    normalization: Literal["none", "equalize", "clahe"] = "none"
    clahe_clip: float = 2.0
    min_size: int = 20  # smallest full-frame window [px]
    rate: float = 15.0  # detection passes per second [Hz]
    roi: bool = True  # search around the track when one is held
    roi_scale: float = 4.0  # ROI side / predicted diameter
    roi_min: int = 48  # smallest ROI side [px]
    size_bounds: tuple[float, float] = (0.8, 1.25)  # x predicted d
    target_size: float = 48.0  # face size in the scaled ROI [px]
    max_upscale: float = 3.0
    acquire_every: int = 1  # full-frame pass every n passes while lost
    noise_std: float = 0.0  # image noise [grey levels]
    seed: int = 12  # noise stream id (uavlab.blocks.seeding); the SLAM has 0

    def __post_init__(self):
        if not self.scale_factor > 1.0:
            raise ConfigError("scale_factor", "must be > 1")
        if self.blur < 0 or (self.blur and self.blur % 2 == 0):
            raise ConfigError("blur", "must be 0 or odd")
        if not self.rate > 0:
            raise ConfigError("rate", "must be > 0 [Hz]")
        lo, hi = self.size_bounds
        if not 0 < lo < 1 < hi:
            raise ConfigError("size_bounds", "must satisfy "
                             "0 < low < 1 < high")
        if self.roi_scale < 2 * hi:
            raise ConfigError("roi_scale", "must be >= 2 x "
                             "size_bounds[1]")
        if self.acquire_every < 1:
            raise ConfigError("acquire_every", "must be >= 1")
        if self.noise_std < 0:
            raise ConfigError("noise_std", "must be >= 0")
        if self.normalization not in ("none", "equalize", "clahe"):
            raise ConfigError("normalization", "must be "
                             "none|equalize|clahe")
        if _cascade(self.cascade) is None:
            raise ConfigError("cascade", f"{self.cascade!r} is not an OpenCV "
                              "Haar cascade in cv2.data.haarcascades")

    @property
    def period(self) -> float:
        return 1.0 / self.rate


@functools.lru_cache(maxsize=4)
def _cascade(name: str):
    """The OpenCV cascade file ``name``, or None when there is none."""
    import cv2

    if not isinstance(name, str) or not name.endswith(".xml"):
        return None
    cascade = cv2.CascadeClassifier(cv2.data.haarcascades + name)
    return None if cascade.empty() else cascade


def to_gray(image: np.ndarray) -> np.ndarray:
    """(h, w) uint8 grey from an RGB(A) or grey uint8 array (ITU-R 601)."""
    import cv2

    if image.ndim == 2:
        return image
    code = cv2.COLOR_RGBA2GRAY if image.shape[2] == 4 else cv2.COLOR_RGB2GRAY
    return cv2.cvtColor(np.ascontiguousarray(image), code)


def preprocess(gray: np.ndarray, params: FaceDetectionParams,
               rng: np.random.Generator | None = None) -> np.ndarray:
    """Noise (if any), blur and contrast normalisation of Fig. 5-3."""
    import cv2

    if params.noise_std > 0 and rng is not None:
        noisy = gray + rng.normal(0.0, params.noise_std, gray.shape)
        gray = np.clip(noisy, 0, 255).astype(np.uint8)
    if params.blur:
        gray = cv2.GaussianBlur(gray, (params.blur, params.blur), 0)
    if params.normalization == "equalize":
        gray = cv2.equalizeHist(gray)
    elif params.normalization == "clahe":
        gray = cv2.createCLAHE(params.clahe_clip, (8, 8)).apply(gray)
    return gray


def _boxes_to_circles(boxes, scale: float, x0: float, y0: float):
    if len(boxes) == 0:
        return EMPTY.copy()
    b = np.asarray(boxes, dtype=float).reshape(-1, 4)
    d = b[:, 2] / scale
    return np.column_stack([x0 + (b[:, 0] + 0.5 * b[:, 2]) / scale,
                            y0 + (b[:, 1] + 0.5 * b[:, 3]) / scale, d])


def detect_full_frame(image: np.ndarray, params: FaceDetectionParams,
                      rng=None, upscale: float = 1.0) -> np.ndarray:
    """Every face on the whole frame (grey, RGB or RGBA uint8) as circles
    (N, 3) [px]."""
    import cv2

    image = preprocess(to_gray(image), params, rng)
    if upscale != 1.0:
        image = cv2.resize(image, None, fx=upscale, fy=upscale,
                           interpolation=cv2.INTER_LINEAR)
    boxes = _cascade(params.cascade).detectMultiScale(
        image, params.scale_factor, params.min_neighbors,
        minSize=(params.min_size, params.min_size))
    return _boxes_to_circles(boxes, upscale, 0.0, 0.0)


def roi_window(center_x: float, center_y: float, diameter: float,
               params: FaceDetectionParams, width: int, height: int):
    """(x0, y0, x1, y1) integer ROI around a predicted face, clipped to the
    image, or None if it falls outside."""
    half = 0.5 * max(params.roi_scale * diameter, params.roi_min)
    x0 = max(int(center_x - half), 0)
    y0 = max(int(center_y - half), 0)
    x1 = min(int(center_x + half) + 1, width)
    y1 = min(int(center_y + half) + 1, height)
    if x1 - x0 < 8 or y1 - y0 < 8:
        return None
    return x0, y0, x1, y1


def detect_in_roi(image: np.ndarray, center_x: float, center_y: float,
                  diameter: float, params: FaceDetectionParams,
                  rng=None, window=None) -> np.ndarray:
    """Faces near a predicted circle: the ROI scaled so the face is
    ``target_size`` px, windows bounded by ``size_bounds``. ``image`` is
    grey, RGB or RGBA; only the ROI is converted to grey. ``window``: the
    ROI (x0, y0, x1, y1) in ``image``'s pixels when the caller has it
    (e.g. the full frame's `roi_window` shifted into a rendered window);
    None: `roi_window` of the circle in ``image``."""
    import cv2

    h, w = image.shape[:2]
    if not diameter > 0:
        return EMPTY.copy()
    if window is None:
        window = roi_window(center_x, center_y, diameter, params, w, h)
    if window is None:
        return EMPTY.copy()
    x0, y0, x1, y1 = window
    scale = min(max(params.target_size / diameter, 1.0), params.max_upscale)
    image = preprocess(to_gray(image[y0:y1, x0:x1]), params, rng)
    if scale != 1.0:
        image = cv2.resize(image, None, fx=scale, fy=scale,
                           interpolation=cv2.INTER_LINEAR)
    lo, hi = params.size_bounds
    min_px = max(int(lo * diameter * scale), 20)
    max_px = max(int(math.ceil(hi * diameter * scale)), min_px + 1)
    boxes = _cascade(params.cascade).detectMultiScale(
        image, params.scale_factor, params.min_neighbors,
        minSize=(min_px, min_px), maxSize=(max_px, max_px))
    return _boxes_to_circles(boxes, scale, x0, y0)


def frame_rng(params: FaceDetectionParams, t: float) -> np.random.Generator:
    """The noise generator of the frame at time t: seeded by (seed, frame
    index), so the same seed gives the same images, bit for bit."""
    return np.random.default_rng([params.seed, int(round(t * 1e4))])


class FaceDetection(LeafSystem):
    """The Fig. 5-3 detector at ``params.rate``.

    .. pydrake_system::
        name: FaceDetection
        input_ports:
        - color_image
        - predicted_circle (optional)
        - image_window (optional)
        output_ports:
        - detections
        - detection_count
        - searched_roi
        - render_window

    ``color_image``: ImageRgba8U (the forward camera). ``predicted_circle``
    (4): ``[x_im, y_im, d, valid]`` from the face tracker; while valid (and
    ``params.roi``) only the ROI around it is searched; unconnected means
    full frame every pass. ``image_window`` (4, optional): ``[x0, y0, x1,
    y1]``, where ``color_image`` lies in the full frame (a
    `WindowedColorCamera`'s); unconnected: the image is the full frame.
    ``detections``: abstract (N, 3) circles [px, full frame];
    ``detection_count`` (1); ``searched_roi`` (5): ``[x0, y0, x1, y1,
    full_frame]`` of the last pass; ``render_window`` (5): ``[x0, y0, x1,
    y1, valid]``, the pixels the next pass will read (the ROI around
    ``predicted_circle``; valid 0: the full frame), for a windowed camera's
    ``window`` (needs ``image_size`` = the full frame's (w, h)). Abstract
    state holds the last pass's result; the update at the detection rate
    reads the image.
    """

    def __init__(self, params: FaceDetectionParams = FaceDetectionParams(), *,
                 offset: float = 0.0, image_size: tuple | None = None):
        super().__init__()
        self._params = params
        self._image_size = image_size
        _cascade(params.cascade)  # fail early on a bad name
        from pydrake.systems.sensors import ImageRgba8U

        self._image = self.DeclareAbstractInputPort(
            "color_image", AbstractValue.Make(ImageRgba8U()))
        self._predicted = self.DeclareVectorInputPort("predicted_circle", 4)
        self._window = self.DeclareVectorInputPort("image_window", 4)
        # State: (detections (N, 3), roi (5,), pass counter).
        self._state = self.DeclareAbstractState(
            AbstractValue.Make((EMPTY.copy(), np.zeros(5), 0)))
        self.DeclarePeriodicUnrestrictedUpdateEvent(params.period, offset,
                                                    self._update)
        ticket = {self.abstract_state_ticket(self._state)}
        self.DeclareAbstractOutputPort(
            "detections", lambda: AbstractValue.Make(EMPTY.copy()),
            self._calc_detections, prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("detection_count", 1, self._calc_count,
                                     prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("searched_roi", 5, self._calc_roi,
                                     prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort(
            "render_window", 5, self._calc_render_window,
            prerequisites_of_calc={self._predicted.ticket()})

    def _roi_for(self, hint, width: int, height: int):
        """The ROI window of the next pass for the tracker's ``hint``, or
        None (full frame)."""
        p = self._params
        if (p.roi and hint is not None and hint[3] > 0.5
                and np.all(np.isfinite(hint[:3])) and hint[2] > 0):
            return roi_window(hint[0], hint[1], hint[2], p, width, height)
        return None

    def _calc_render_window(self, context, output: BasicVector):
        # What the next pass reads: the ROI around the tracker's prediction
        # (the tracker's state does not change between the camera's tick
        # and this pass), or the full frame (valid 0).
        window = None
        if self._image_size is not None and self._predicted.HasValue(
                context):
            window = self._roi_for(self._predicted.Eval(context),
                                   *self._image_size)
        output.SetFromVector([*window, 1.0] if window is not None
                             else [0.0, 0.0, 0.0, 0.0, 0.0])

    def _update(self, context, state):
        p = self._params
        _, _, count = context.get_abstract_state(self._state).get_value()
        image = self._image.Eval(context)
        rgba = image.data
        if rgba.size == 0:
            result = (EMPTY.copy(), np.zeros(5), count + 1)
        else:
            rng = frame_rng(p, context.get_time()) if p.noise_std else None
            hint = (self._predicted.Eval(context)
                    if self._predicted.HasValue(context) else None)
            h, w = rgba.shape[:2]
            # The image may be a window (x0, y0) + (w, h) of the full frame
            # (a WindowedColorCamera rendering only what this pass reads).
            ox = oy = 0
            if self._window.HasValue(context):
                x0, y0, x1, y1 = (int(v) for v in self._window.Eval(context))
                ox, oy = x0, y0
                full_w, full_h = self._image_size or (x1, y1)
            else:
                full_w, full_h = w, h
            window = self._roi_for(hint, full_w, full_h)
            if window is not None:
                # The full frame's ROI, in the image's pixels.
                found = detect_in_roi(
                    rgba, hint[0] - ox, hint[1] - oy, hint[2], p, rng,
                    window=(window[0] - ox, window[1] - oy,
                            window[2] - ox, window[3] - oy))
                roi = np.array([*window, 0.0], dtype=float)
            elif count % p.acquire_every == 0 or hint is None:
                found = detect_full_frame(rgba, p, rng)
                roi = np.array([ox, oy, ox + w, oy + h, 1.0], dtype=float)
            else:
                found, roi = EMPTY.copy(), np.zeros(5)
            if len(found) and (ox or oy):
                found = found + np.array([ox, oy, 0.0])
            result = (found, roi, count + 1)
        state.get_mutable_abstract_state(int(self._state)).set_value(result)

    def _calc_detections(self, context, output):
        output.set_value(context.get_abstract_state(self._state)
                         .get_value()[0])

    def _calc_count(self, context, output: BasicVector):
        output.SetAtIndex(0, float(len(
            context.get_abstract_state(self._state).get_value()[0])))

    def _calc_roi(self, context, output: BasicVector):
        output.SetFromVector(context.get_abstract_state(self._state)
                             .get_value()[1])
