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

from ..camera import FILL_SHIFT

#: Fractional bits of the fixed-point vertices handed to ``cv2.fillPoly`` (B1's ``camera.FILL_SHIFT``; at
#: offset 0 :func:`fill_label` is bit-identical to ``harborwatch.sim.camera.fill_outline``).
LABEL_SHIFT = FILL_SHIFT


_LIMIT = 1e6  # px; vertices are clipped to +-_LIMIT so the fixed-point values never overflow int32


def label_polygon(pts_px, offset=(0, 0)) -> np.ndarray:
    """(K, 2) float px -> (K, 1, 2) int32 fixed-point vertices ``round(p * 2**LABEL_SHIFT)``.

    ``offset`` (integers, e.g. an ROI's top-left pixel) is subtracted AFTER rounding, in integers, so a region
    filled into an ROI is bit-identical to the same region filled into the full frame.  Non-finite or absurdly
    far vertices are clipped to +-1e6 px.
    """
    p = np.asarray(pts_px, dtype=np.float64).reshape(-1, 2)
    p = np.nan_to_num(p, nan=-_LIMIT, posinf=_LIMIT, neginf=-_LIMIT).clip(-_LIMIT, _LIMIT)
    q = np.round(p * (1 << LABEL_SHIFT)).astype(np.int64)
    q -= np.asarray(offset, dtype=np.int64).reshape(1, 2) << LABEL_SHIFT
    return q.astype(np.int32).reshape(-1, 1, 2)


def fill_label(mask: np.ndarray, pts_px, value, offset=(0, 0)) -> None:
    """Rasterise one projected outline ``pts_px`` (K, 2) px into ``mask`` in place with ``value``
    (``offset``: integer pixel position of ``mask[0, 0]`` in the frame).  Fewer than 3 vertices: no-op."""
    if len(pts_px) < 3:
        return
    cv2.fillPoly(mask, [label_polygon(pts_px, offset)], value, lineType=cv2.LINE_8, shift=LABEL_SHIFT)
