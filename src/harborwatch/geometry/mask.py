"""Oriented box and convex hull from an instance mask or a point set (rotating calipers).

Pixel convention: pixel ``(row y, column x)`` of a mask has its centre at ``(x, y)`` (OpenCV's:
``cv2.fillPoly`` fills the pixels whose centres lie inside a polygon) and stands for one unit of area.  The
hull of a mask is the convex hull of its pixel centres grown by half a pixel on every side (mitred), so a
one-pixel mask gives a 1 x 1 box, an axis-aligned block of w x h pixels a w x h box, and a rotated
rectangle rasterised by centre-inside comes back about its true size at any angle (the hull of the pixel
squares would add up to 0.4 px per side at 45 degrees).
"""

from __future__ import annotations

import cv2
import numpy as np
import shapely

from .boxes import normalize_boxes
from .polygon import polygon_signed_area

__all__ = ["box_from_mask", "box_from_points", "convex_hull", "min_area_box", "box_at_angle", "extent_centres"]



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


def extent_centres(points: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """Batched :func:`box_at_angle`'s centre: for polygons ``(M, K, 2)`` (padded by repeating a vertex) and
    directions ``(M, 2)`` (any length but zero), the centre ``(M, 2)`` of each one's smallest enclosing
    rectangle along its direction and the perpendicular: the middle of its extents.  Non-finite where a
    direction is zero or not finite.

    >>> tri = np.array([[[0.0, 0.0], [4.0, 0.0], [0.0, 2.0]]])
    >>> extent_centres(tri, np.array([[1.0, 0.0]])).tolist()
    [[2.0, 1.0]]
    """
    a = np.asarray(axes, dtype=np.float64).reshape(-1, 2)
    with np.errstate(invalid="ignore", divide="ignore"):
        u = a / np.hypot(a[:, 0], a[:, 1])[:, None]
    ref = points[:, 0]
    qx, qy = points[..., 0] - ref[:, 0:1], points[..., 1] - ref[:, 1:2]    # (M, K)
    ux, uy = u[:, 0:1], u[:, 1:2]
    pu, pv = qx * ux + qy * uy, qy * ux - qx * uy       # along u and along v = (-uy, ux), by plain products
    mu = 0.5 * (pu.min(axis=1) + pu.max(axis=1))        # (a batched (M, K, 2) @ (M, 2, 2) took twice as long)
    mv = 0.5 * (pv.min(axis=1) + pv.max(axis=1))
    return ref + mu[:, None] * u + mv[:, None] * np.stack([-u[:, 1], u[:, 0]], axis=1)


def box_at_angle(hull, angle: float) -> np.ndarray:
    """Smallest box (5,) at a fixed angle (rad) that encloses a polygon (K, 2): the hull's extents.

    >>> box_at_angle(np.array([[0, 0], [4, 0], [4, 2], [0, 2]], float), 0.0).tolist()
    [2.0, 1.0, 4.0, 2.0, 0.0]
    """
    h = np.asarray(hull, dtype=np.float64).reshape(-1, 2)
    if len(h) == 0 or not np.isfinite(angle):
        return np.full(5, np.nan)
    ref = h.mean(axis=0)
    q = h - ref
    u = np.array([np.cos(angle), np.sin(angle)])
    v = np.array([-u[1], u[0]])
    pu, pv = q @ u, q @ v
    centre = ref + 0.5 * (pu.max() + pu.min()) * u + 0.5 * (pv.max() + pv.min()) * v
    return normalize_boxes([centre[0], centre[1], np.ptp(pu), np.ptp(pv), angle])[0]


def _refine_angle(box: np.ndarray, boundary: np.ndarray) -> float:
    """Long-side angle fitted to the boundary pixels along the two long sides of a calipers box.

    On a pixel grid the minimum-area rectangle snaps to lattice directions of the staircase hull (errors
    up to ~1.5 degrees for short, thin boxes near 45 degrees).  The boundary pixel centres within 1 px of
    either long side, away from the ends, are fitted by least squares with one common slope and one
    intercept per side.  Falls back on the calipers angle when there are too few such pixels.
    """
    a = box[4]
    u = np.array([np.cos(a), np.sin(a)])
    v = np.array([-u[1], u[0]])
    q = boundary - box[:2]
    pu, pv = q @ u, q @ v
    half_l, half_w = box[2] / 2, box[3] / 2
    mid = np.abs(pu) <= 0.8 * half_l
    sides = [mid & (np.abs(pv - half_w) <= 2.0), mid & (np.abs(pv + half_w) <= 2.0)]
    if box[2] < 1.5 * box[3] or sum(int(m.sum()) for m in sides) < 8:
        return float(a)
    x_parts, y_parts = [], []
    for k, m in enumerate(sides):
        if m.sum() < 2:
            continue
        cols = np.zeros((int(m.sum()), 3))
        cols[:, 0] = pu[m]
        cols[:, 1 + k] = 1.0
        x_parts.append(cols)
        y_parts.append(pv[m])
    x = np.vstack(x_parts)
    y = np.concatenate(y_parts)
    keep = np.any(x[:, 1:] != 0, axis=0)
    coef, *_ = np.linalg.lstsq(x[:, np.r_[True, keep]], y, rcond=None)
    return float(a + np.arctan(coef[0]))


def _offset_hull(hull: np.ndarray, d: float) -> np.ndarray:
    """Convex polygon grown outward by ``d`` px with mitred corners (a point becomes a square, a segment a
    rectangle), counter-clockwise, starting at its smallest-x vertex."""
    if len(hull) == 1:
        geom = shapely.buffer(shapely.points(hull[0]), d, cap_style="square")
    elif len(hull) == 2:
        geom = shapely.buffer(shapely.linestrings(hull), d, cap_style="square", join_style="mitre")
    else:
        geom = shapely.buffer(shapely.polygons(hull), d, join_style="mitre", mitre_limit=10.0)
    out = np.asarray(geom.exterior.coords)[:-1]
    out = convex_hull(out)  # drops collinear mitre points, fixes orientation and start
    return out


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
    pixel.  The hull is that of the pixel centres grown by 0.5 px (module docstring), counter-clockwise in (x, y)
    numbers; the box is its minimum-area rectangle (rotating calipers), in image coordinates.  All
    connected components count.  An empty mask (or a 0-size array) gives ``(NaN box, (0, 2) hull)``.
    When the box is elongated (length >= 1.5 beam), its angle is refined by a least-squares fit of the
    boundary pixels along the two long sides (the pure minimum-area rectangle snaps to the pixel lattice,
    up to ~1.5 degrees off for small boxes) and the box is then the hull's extent at that angle.

    >>> m = np.zeros((5, 9), bool); m[1:4, 2:8] = True
    >>> box_from_mask(m)[0].round(9).tolist()
    [4.5, 2.0, 6.0, 3.0, 0.0]
    """
    m = np.asarray(mask)
    if m.ndim != 2:
        raise ValueError(f"mask must be a 2-D array, got shape {m.shape}")
    if m.size == 0 or not m.any():
        return np.full(5, np.nan), np.zeros((0, 2))
    m8 = np.ascontiguousarray(m != 0, dtype=np.uint8)
    contours, _ = cv2.findContours(m8, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    centres = np.concatenate([c.reshape(-1, 2) for c in contours], axis=0).astype(np.float64)
    hull = _offset_hull(convex_hull(centres), 0.5)
    box = min_area_box(hull)
    angle = _refine_angle(box, centres.astype(np.float64))
    if angle != box[4]:
        box = box_at_angle(hull, angle)
    off = np.asarray(origin, dtype=np.float64).reshape(2)
    hull = hull + off
    box[:2] += off
    return box, hull
