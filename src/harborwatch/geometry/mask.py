"""Oriented box and convex hull from an instance mask or a point set (rotating calipers).

Pixel convention: pixel ``(row y, column x)`` of a mask is the unit square centred on ``(x, y)`` (OpenCV's:
``cv2.fillPoly`` fills the pixels whose centres lie inside a polygon).  The hull of a mask is the convex
hull of its pixel squares, so a one-pixel mask gives a 1 x 1 box and a box rendered with ``cv2.fillPoly``
comes back with its centre and angle.
"""

from __future__ import annotations

import cv2
import numpy as np

from .boxes import normalize_boxes
from .polygon import polygon_signed_area

__all__ = ["box_from_mask", "box_from_points", "convex_hull", "min_area_box"]

_OFFSETS2 = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=np.int32)


def convex_hull(points) -> np.ndarray:
    """Convex hull (K, 2) float64 of points (M, 2), counter-clockwise in (x, y) numbers (positive shoelace).

    Uses ``cv2.convexHull`` for the vertex selection (on float32 copies about the centroid) and returns the
    original float64 points.  Non-finite points are ignored; no finite point gives a (0, 2) array.

    >>> convex_hull([[0, 0], [2, 0], [1, 1], [2, 2], [0, 2]]).tolist()
    [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]]
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    p = p[np.isfinite(p).all(axis=1)]
    if len(p) == 0:
        return np.zeros((0, 2))
    ref = p.mean(axis=0)
    local = (p - ref).astype(np.float32)
    if len(p) < 3:
        idx = np.arange(len(p))
    else:
        idx = cv2.convexHull(local, returnPoints=False).reshape(-1)
    hull = p[idx]
    if len(hull) >= 3 and polygon_signed_area(hull - ref) < 0:
        hull = hull[::-1]
    if len(hull) >= 3:
        start = np.lexsort((hull[:, 1], hull[:, 0]))[0]  # deterministic start: smallest x, then y
        hull = np.roll(hull, -start, axis=0)
    return hull


def min_area_box(hull) -> np.ndarray:
    """Minimum-area oriented box (5,) enclosing a convex polygon (K, 2), by rotating calipers in float64.

    The minimum-area rectangle has a side collinear with a hull edge, so every edge direction is tried
    (vectorised, K x K projections).  One point gives a zero-size box; collinear points a zero-beam box;
    no point a NaN box.  Returned in the DESIGN.md convention.

    >>> min_area_box(np.array([[0, 0], [4, 0], [4, 2], [0, 2]], float)).tolist()
    [2.0, 1.0, 4.0, 2.0, 0.0]
    """
    h = np.asarray(hull, dtype=np.float64).reshape(-1, 2)
    if len(h) == 0:
        return np.full(5, np.nan)
    ref = h.mean(axis=0)
    q = h - ref
    if len(h) == 1:
        return normalize_boxes([h[0, 0], h[0, 1], 0.0, 0.0, 0.0])[0]
    edges = np.roll(q, -1, axis=0) - q
    lens = np.hypot(edges[:, 0], edges[:, 1])
    keep = lens > 1e-12 * (1.0 + np.abs(q).max())
    if not keep.any():
        return normalize_boxes([h[0, 0], h[0, 1], 0.0, 0.0, 0.0])[0]
    u = edges[keep] / lens[keep, None]  # (E, 2) candidate long-axis directions
    v = np.column_stack([-u[:, 1], u[:, 0]])
    pu = q @ u.T  # (K, E)
    pv = q @ v.T
    wu = pu.max(axis=0) - pu.min(axis=0)
    wv = pv.max(axis=0) - pv.min(axis=0)
    area = wu * wv
    # Prefer the smallest area; among (near-)ties take the first edge, which is deterministic.
    k = int(np.argmin(np.where(area <= area.min() * (1 + 1e-12) + 1e-300, np.arange(len(area)), len(area))))
    mu = 0.5 * (pu[:, k].max() + pu[:, k].min())
    mv = 0.5 * (pv[:, k].max() + pv[:, k].min())
    centre = ref + mu * u[k] + mv * v[k]
    angle = np.arctan2(u[k, 1], u[k, 0])
    return normalize_boxes([centre[0], centre[1], wu[k], wv[k], angle])[0]


def box_from_points(points) -> tuple[np.ndarray, np.ndarray]:
    """Minimum-area oriented box (5,) and convex hull (K, 2) of a point set (M, 2) px.

    Non-finite points are ignored.  No finite point gives ``(NaN box, (0, 2) hull)``.

    >>> box, hull = box_from_points([[0, 0], [4, 0], [4, 2], [0, 2], [1, 1]]); box.tolist(), len(hull)
    ([2.0, 1.0, 4.0, 2.0, 0.0], 4)
    """
    hull = convex_hull(points)
    return min_area_box(hull), hull


def box_from_mask(mask, origin=(0, 0)) -> tuple[np.ndarray, np.ndarray]:
    """Oriented box (5,) and convex hull (K, 2) px of a boolean instance mask.

    ``mask`` (H, W) bool or 0/1 (a crop); ``origin`` ``(x0, y0)`` the image position of the crop's top-left
    pixel.  The hull is that of the mask's pixel squares (module docstring), counter-clockwise in (x, y)
    numbers; the box is its minimum-area rectangle (rotating calipers), in image coordinates.  All
    connected components count.  An empty mask (or a 0-size array) gives ``(NaN box, (0, 2) hull)``.

    >>> m = np.zeros((5, 9), bool); m[1:4, 2:8] = True
    >>> box_from_mask(m)[0].tolist()
    [4.5, 2.0, 6.0, 3.0, 0.0]
    """
    m = np.asarray(mask)
    if m.ndim != 2:
        raise ValueError(f"mask must be a 2-D array, got shape {m.shape}")
    if m.size == 0 or not m.any():
        return np.full(5, np.nan), np.zeros((0, 2))
    m8 = np.ascontiguousarray(m != 0, dtype=np.uint8)
    contours, _ = cv2.findContours(m8, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    centres = np.concatenate([c.reshape(-1, 2) for c in contours], axis=0).astype(np.int32)
    # Pixel-square corners in doubled integer coordinates: 2 * (x +- 0.5) = 2x +- 1 (exact hull in int32).
    corners2 = (2 * centres[:, None, :] + _OFFSETS2[None]).reshape(-1, 2)
    idx = cv2.convexHull(corners2, returnPoints=False).reshape(-1)
    hull = corners2[idx].astype(np.float64) / 2.0
    if len(hull) >= 3 and polygon_signed_area(hull) < 0:
        hull = hull[::-1]
    start = np.lexsort((hull[:, 1], hull[:, 0]))[0]
    hull = np.roll(hull, -start, axis=0)
    box = min_area_box(hull)
    off = np.asarray(origin, dtype=np.float64).reshape(2)
    hull = hull + off
    box[:2] += off
    return box, hull
