"""Annotated frames like Fig. 5-4: every detection as a dotted red circle,
the tracked face as one solid yellow circle of centre (x, y), diameter d."""

from __future__ import annotations

import math

import numpy as np

RED = (230, 30, 30)  # RGB
YELLOW = (255, 230, 0)


def dotted_circle(image: np.ndarray, center, radius: float, color, *,
                  dots: int | None = None, size: int = 2) -> None:
    """Draws a dotted circle in place (RGB uint8)."""
    import cv2

    n = dots or max(12, int(2 * math.pi * radius / 5))
    for k in range(n):
        a = 2 * math.pi * k / n
        p = (int(round(center[0] + radius * math.cos(a))),
             int(round(center[1] + radius * math.sin(a))))
        cv2.circle(image, p, size, color, -1, lineType=cv2.LINE_AA)


def annotate_frame(rgb: np.ndarray, detections, tracked=None, *,
                   label: str | None = None) -> np.ndarray:
    """A copy of ``rgb`` with the detections (N, 3) [x, y, d] dotted red and
    the tracked circle (x, y, d) solid yellow; ``label`` top-left."""
    import cv2

    out = np.ascontiguousarray(rgb.copy())
    for x, y, d in np.asarray(detections, dtype=float).reshape(-1, 3):
        dotted_circle(out, (x, y), 0.5 * d + 3, RED)
    if (tracked is not None and np.all(np.isfinite(tracked))
            and tracked[2] > 0):
        x, y, d = tracked
        cv2.circle(out, (int(round(x)), int(round(y))),
                   int(round(0.5 * d)), YELLOW, 2, lineType=cv2.LINE_AA)
    if label:
        cv2.putText(out, label, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5,
                    (255, 255, 255), 1, cv2.LINE_AA)
    return out
