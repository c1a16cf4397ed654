"""Rotated IoU of oriented boxes, for all pairs, by exact convex-polygon clipping."""

from __future__ import annotations

import numpy as np

from .boxes import _as_boxes, box_corners
from .polygon import convex_intersection_area

__all__ = ["rotated_iou", "rotated_iou_pairs"]


def rotated_iou_pairs(a, b) -> np.ndarray:
    """IoU of oriented boxes row by row: ``a`` (P, 5), ``b`` (P, 5) -> (P,) in [0, 1].

    Each pair is translated so that ``a``'s centre is the origin before its corners are computed, so
    IoU(b, b) = 1 to ~1e-12 even at 1e5 px.  Pairs whose union has zero area (zero-size boxes), or with a
    non-finite value, give 0.

    >>> rotated_iou_pairs([[0, 0, 4, 2, 0]], [[1, 0, 4, 2, 0]]).round(4).tolist()
    [0.6]
    """
    a = _as_boxes(a)
    b = _as_boxes(b)
    if a.shape != b.shape:
        raise ValueError(f"rotated_iou_pairs needs boxes of equal shape, got {a.shape} and {b.shape}")
    if len(a) == 0:
        return np.zeros(0)
    al, bl = a.copy(), b.copy()
    al[:, :2] = 0.0
    bl[:, :2] = b[:, :2] - a[:, :2]
    area_a = np.abs(a[:, 2] * a[:, 3])
    area_b = np.abs(b[:, 2] * b[:, 3])
    finite = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
    al[~finite] = 0.0
    bl[~finite] = 0.0
    inter = convex_intersection_area(box_corners(al), box_corners(bl))
    union = area_a + area_b - inter
    ok = finite & (union > 0) & (area_a > 0) & (area_b > 0)
    iou = np.divide(inter, np.where(ok, union, 1.0))
    return np.where(ok, np.clip(iou, 0.0, 1.0), 0.0)


def rotated_iou(a, b) -> np.ndarray:
    """IoU of every box in ``a`` (N, 5) with every box in ``b`` (M, 5): (N, M) in [0, 1].

    Boxes ``(cx, cy, length, beam, angle)`` px / rad (any angle; sizes by absolute value).  Pairs whose
    bounding circles do not overlap are 0 without clipping; the rest are clipped exactly (see
    :func:`rotated_iou_pairs` for precision and bad input: zero-size or non-finite boxes give 0).

    >>> rotated_iou(np.array([[0, 0, 4, 2, 0.0]]), np.array([[0, 0, 4, 2, np.pi], [9, 9, 1, 1, 0]])).tolist()
    [[1.0, 0.0]]
    """
    a = _as_boxes(a)
    b = _as_boxes(b)
    out = np.zeros((len(a), len(b)))
    if len(a) == 0 or len(b) == 0:
        return out
    ra = 0.5 * np.hypot(a[:, 2], a[:, 3])
    rb = 0.5 * np.hypot(b[:, 2], b[:, 3])
    with np.errstate(invalid="ignore"):
        d2 = (a[:, None, 0] - b[None, :, 0]) ** 2 + (a[:, None, 1] - b[None, :, 1]) ** 2
        near = d2 <= (ra[:, None] + rb[None, :]) ** 2 * (1 + 1e-9)
    i, j = np.nonzero(near)
    if len(i):
        out[i, j] = rotated_iou_pairs(a[i], b[j])
    return out
