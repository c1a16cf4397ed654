"""The one rasterisation convention for vessel label regions (shared by renderer, truth and tests).

A vessel's label region is ``cv2.fillPoly`` of its world outline projected through ``camera.homography(t)``,
with vertices in fixed point, ``LABEL_SHIFT`` fractional bits (1/16 px), rounded to nearest, 8-connected, no
anti-aliasing.  Pixel ``(u, v)`` is the pixel whose centre is at integer coordinates ``(u, v)``.

Example::

    >>> m = np.zeros((10, 10), np.uint8)
    >>> fill_label(m, np.array([[2.0, 2.0], [7.0, 2.0], [7.0, 6.0], [2.0, 6.0]]), 1)
    >>> int(m.sum())
    30
"""

from __future__ import annotations

import cv2
import numpy as np

#: Fractional bits of the fixed-point vertices handed to ``cv2.fillPoly``.
LABEL_SHIFT = 4


def label_polygon(pts_px, offset=(0.0, 0.0)) -> np.ndarray:
    """(K, 2) float px (minus ``offset``, e.g. an ROI origin) -> (K, 1, 2) int32 fixed-point vertices.

    Non-finite or absurdly far vertices (|coord| > 1e6 px) are clipped to +-1e6 px so OpenCV never overflows.
    """
    p = np.asarray(pts_px, dtype=np.float64).reshape(-1, 2) - np.asarray(offset, dtype=np.float64)
    p = np.nan_to_num(p, nan=-1e6, posinf=1e6, neginf=-1e6).clip(-1e6, 1e6)
    return np.round(p * (1 << LABEL_SHIFT)).astype(np.int32).reshape(-1, 1, 2)


def fill_label(mask: np.ndarray, pts_px, value, offset=(0.0, 0.0)) -> None:
    """Rasterise one projected outline ``pts_px`` (K, 2) px into ``mask`` in place with ``value``."""
    if len(pts_px) < 3:
        return
    cv2.fillPoly(mask, [label_polygon(pts_px, offset)], value, lineType=cv2.LINE_8, shift=LABEL_SHIFT)
