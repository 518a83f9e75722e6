"""Primitive visuals shared by the drone, the room and the walker.

:func:`visual_instance` builds a ``GeometryInstance`` with the illustration
role (Meshcat) and the perception role (the VTK cameras: a plain Phong
colour or a PNG ``diffuse_map`` texture, and a render label);
:func:`write_png` writes a generated texture atomically, so that runs in
parallel sharing a cache folder never read a half-written file.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from pydrake.geometry import (
    GeometryInstance,
    MakePhongIllustrationProperties,
    PerceptionProperties,
    RenderLabel,
    Rgba,
)


def visual_instance(X, shape, name: str, *, label, rgba=None, texture=None,
                    illustration_rgba=None,
                    perception: bool = True) -> GeometryInstance:
    """``GeometryInstance(X, shape, name)`` with both visual roles.

    Perception (unless ``perception`` is False): Phong diffuse ``rgba``, or
    the ``texture`` PNG on a white diffuse; render label ``label`` (an int
    or a RenderLabel). Illustration: Phong ``illustration_rgba``, by
    default ``rgba``.
    """
    instance = GeometryInstance(X, shape, name)
    if perception:
        props = PerceptionProperties()
        props.AddProperty("label", "id", label if isinstance(
            label, RenderLabel) else RenderLabel(label))
        if texture is not None:
            props.AddProperty("phong", "diffuse_map", texture)
            props.AddProperty("phong", "diffuse", Rgba(1, 1, 1, 1))
        else:
            props.AddProperty("phong", "diffuse", Rgba(*rgba))
        instance.set_perception_properties(props)
    instance.set_illustration_properties(MakePhongIllustrationProperties(
        list(rgba if illustration_rgba is None else illustration_rgba)))
    return instance


def write_png(path: Path, rgb: np.ndarray) -> str:
    """Writes the RGB image ``rgb`` to ``path`` (through a temporary file
    renamed into place) and returns ``str(path)``."""
    import cv2

    tmp = path.with_suffix(f".{os.getpid()}.tmp.png")
    cv2.imwrite(str(tmp), np.ascontiguousarray(rgb[:, :, ::-1]))
    os.replace(tmp, path)
    return str(path)
