"""Convex polygons as padded arrays: area, centroid, and vectorised convex-convex clipping.

A batch of polygons is a (P, K, 2) float array of vertices in order (either orientation).  Polygons with
fewer than K vertices are padded by repeating their last vertex: a repeated vertex adds a zero-length edge,
which changes neither the area nor a clip.  :func:`pad_polygons` builds such an array from a list.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

__all__ = [
    "polygon_area",
    "polygon_signed_area",
    "polygon_centroid",
    "pad_polygons",
    "clip_convex",
    "convex_intersection_area",
]

#: Points within this distance (px) of a clipping line count as inside it.
CLIP_TOL_PX = 1e-9


def _next_vertex(a: np.ndarray, axis: int) -> np.ndarray:
    """``a`` with each vertex replaced by the next one, cyclically along ``axis``: a roll by -1 at a fraction
    of ``np.roll``'s fixed cost (these arrays are small and the clipper shifts several per edge)."""
    k = a.shape[axis]
    if k == 0:
        return a.copy()
    idx = np.arange(1, k + 1)
    idx[-1] = 0
    return np.take(a, idx, axis=axis)


def polygon_signed_area(poly) -> np.ndarray:
    """Shoelace signed area (px²) of polygons (..., K, 2) -> (...); positive when counter-clockwise in (x, y).

    >>> float(polygon_signed_area([[0, 0], [2, 0], [2, 1], [0, 1]]))
    2.0
    """
    p = np.asarray(poly, dtype=np.float64)
    if p.shape[-2] == 0:
        return np.zeros(p.shape[:-2])
    x, y = p[..., 0], p[..., 1]
    xn, yn = _next_vertex(x, -1), _next_vertex(y, -1)
    return 0.5 * np.sum(x * yn - xn * y, axis=-1)


def polygon_area(poly) -> np.ndarray:
    """Area (px²) of simple polygons (..., K, 2) -> (...), either orientation.

    >>> float(polygon_area([[0, 0], [0, 1], [2, 1], [2, 0]]))
    2.0
    """
    return np.abs(polygon_signed_area(poly))


def polygon_centroid(poly) -> np.ndarray:
    """Area centroid (px) of polygons (..., K, 2) -> (..., 2); the vertex mean where the area is ~0.

    >>> polygon_centroid([[0, 0], [2, 0], [2, 2], [0, 2]]).tolist()
    [1.0, 1.0]
    """
    p = np.asarray(poly, dtype=np.float64)
    if p.shape[-2] == 0:
        return np.full(p.shape[:-2] + (2,), np.nan)
    # Work about the vertex mean, for precision far from the origin.
    ref = p.mean(axis=-2, keepdims=True)
    q = p - ref
    x, y = q[..., 0], q[..., 1]
    xn, yn = _next_vertex(x, -1), _next_vertex(y, -1)
    cr = x * yn - xn * y
    a = 0.5 * cr.sum(axis=-1)
    cx = ((x + xn) * cr).sum(axis=-1)
    cy = ((y + yn) * cr).sum(axis=-1)
    scale = np.max(np.abs(q), axis=(-2, -1)) ** 2
    ok = np.abs(a) > 1e-12 * np.maximum(scale, 1e-300)
    safe_a = np.where(ok, a, 1.0)
    c = np.stack([cx / (6 * safe_a), cy / (6 * safe_a)], axis=-1)
    c = np.where(ok[..., None], c, 0.0)
    return c + ref[..., 0, :]


def pad_polygons(polys: Sequence[np.ndarray], k: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Stack polygons of different vertex counts into (P, K, 2) by repeating each one's last vertex.

    Returns ``(array, counts)``; an empty polygon becomes K copies of NaN with count 0.

    >>> arr, n = pad_polygons([np.zeros((3, 2)), np.ones((1, 2))]); arr.shape, n.tolist()
    ((2, 3, 2), [3, 1])
    """
    counts = np.array([len(p) for p in polys], dtype=np.int64)
    kmax = int(max(counts.max(initial=0), 1) if k is None else k)
    out = np.full((len(polys), kmax, 2), np.nan)
    for i, p in enumerate(polys):
        p = np.asarray(p, dtype=np.float64).reshape(-1, 2)
        if len(p) == 0:
            continue
        m = min(len(p), kmax)
        out[i, :m] = p[:m]
        out[i, m:] = p[m - 1]
    return out, np.minimum(counts, kmax)


def _compact(cand: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Move valid candidate vertices to the front (stable), pad by the last valid one, trim the width."""
    order = np.argsort(~valid, axis=1, kind="stable")
    count = valid.sum(axis=1)
    width = max(int(count.max(initial=0)), 1)
    rows = np.arange(len(cand))
    pts = cand[rows[:, None], order[:, :width]]
    last = pts[rows, np.maximum(count - 1, 0)][:, None, :]
    pad = np.arange(width)[None, :] >= count[:, None]
    pts = np.where(pad[..., None], last, pts)
    return pts, count


def clip_convex(subject, clip) -> tuple[np.ndarray, np.ndarray]:
    """Intersection of convex polygons, pair by pair (Sutherland-Hodgman), vectorised over the batch.

    ``subject`` (P, K, 2) and ``clip`` (P, M, 2) px, both convex, either orientation, padded as described
    in the module docstring.  Returns ``(poly (P, K', 2), counts (P,))``: the intersection of pair p is
    ``poly[p, :counts[p]]`` (padded by its last vertex; count 0 and NaN-free zeros when empty).  Points within
    ``CLIP_TOL_PX`` of a clipping line count as inside, so touching polygons give a zero-area sliver, not a
    spurious vertex.  Non-finite input gives an empty result.  For precision, translate each pair near the
    origin first (see :func:`convex_intersection_area`).

    >>> sq = np.array([[[0, 0], [2, 0], [2, 2], [0, 2]]], float)
    >>> poly, n = clip_convex(sq, sq + 1); float(polygon_area(poly[0, :n[0]]))
    1.0
    """
    s = np.asarray(subject, dtype=np.float64)
    q = np.asarray(clip, dtype=np.float64)
    if s.ndim != 3 or q.ndim != 3 or s.shape[0] != q.shape[0] or s.shape[2] != 2 or q.shape[2] != 2:
        raise ValueError(f"clip_convex needs (P, K, 2) and (P, M, 2), got {s.shape} and {q.shape}")
    p_count = s.shape[0]
    finite = np.isfinite(s).all(axis=(1, 2)) & np.isfinite(q).all(axis=(1, 2))
    s = np.where(finite[:, None, None], s, 0.0)
    q = np.where(finite[:, None, None], q, 0.0)
    orient = np.sign(polygon_signed_area(q))  # +1 ccw, -1 cw, 0 degenerate
    alive = finite & (orient != 0)
    count = np.where(alive, s.shape[1], 0)
    pts = s
    qn = _next_vertex(q, 1)
    for m in range(q.shape[1]):
        a = q[:, m]  # (P, 2)
        edge = qn[:, m] - a
        elen = np.hypot(edge[:, 0], edge[:, 1])
        rel = pts - a[:, None, :]
        d = orient[:, None] * (edge[:, None, 0] * rel[..., 1] - edge[:, None, 1] * rel[..., 0])
        inside = d >= -CLIP_TOL_PX * elen[:, None]
        # Padding vertices (beyond count) repeat the last valid one, so the cyclic structure is kept.
        nxt = _next_vertex(pts, 1)
        dn = _next_vertex(d, 1)
        inn = _next_vertex(inside, 1)
        cross = inside != inn
        denom = d - dn
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(cross & (denom != 0), d / np.where(denom != 0, denom, 1.0), 0.0)
        t = np.clip(t, 0.0, 1.0)
        x = pts + t[..., None] * (nxt - pts)
        k = pts.shape[1]
        cand = np.empty((p_count, 2 * k, 2))
        cand[:, 0::2] = pts
        cand[:, 1::2] = x
        valid = np.empty((p_count, 2 * k), dtype=bool)
        valid[:, 0::2] = inside
        valid[:, 1::2] = cross
        valid &= alive[:, None]
        pts, count = _compact(cand, valid)
        alive = count > 0
    pts = np.where(alive[:, None, None], pts, 0.0)
    return pts, count


def convex_intersection_area(p, q) -> np.ndarray:
    """Area (px²) of the intersection of convex polygons, pair by pair: (P, K, 2), (P, M, 2) -> (P,).

    Each pair is translated so the first polygon's first vertex is at the origin before clipping, so that
    coordinates of 1e5 px lose no precision.  Non-finite input gives 0.

    >>> sq = np.array([[[0, 0], [2, 0], [2, 2], [0, 2]]], float) + 1e5
    >>> convex_intersection_area(sq, sq).tolist()
    [4.0]
    """
    p = np.asarray(p, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    if p.shape[0] == 0:
        return np.zeros(0)
    ref = p[:, :1, :]
    with np.errstate(invalid="ignore"):
        poly, count = clip_convex(p - ref, q - ref)
    area = polygon_area(poly)
    return np.where(count >= 3, area, 0.0)
