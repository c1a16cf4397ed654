"""Association of tracks with detections: costs, gating, Hungarian matching and Deep SORT's cascade.

All costs are ``(T, M)`` matrices between T tracks and M detections, lower is better; a cost above the
stage's ``max_cost`` (or set to :data:`INFTY_COST` by a gate) never produces a match.  Matching is an optimal
assignment (:func:`scipy.optimize.linear_sum_assignment`).

Example::

    >>> import numpy as np
    >>> cost = np.array([[0.1, 0.9], [0.8, 0.2]])
    >>> m, ut, ud = min_cost_matching(cost, max_cost=0.5)
    >>> m.tolist(), ut.tolist(), ud.tolist()
    ([[0, 0], [1, 1]], [], [])
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

#: Cost given to forbidden (gated-out) pairs.
INFTY_COST = 1e5

CostFn = Callable[[np.ndarray, np.ndarray], np.ndarray]


def _empty_matches() -> np.ndarray:
    return np.zeros((0, 2), dtype=np.int64)


def min_cost_matching(cost: np.ndarray, max_cost: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Optimal one-to-one matching of rows (tracks) to columns (detections) of ``cost`` ``(T, M)``.

    Pairs with cost ``> max_cost`` are dropped after the assignment.  NaN costs count as forbidden.
    Returns ``matches`` ``(K, 2)`` (row, column), ``unmatched_rows`` and ``unmatched_cols`` (sorted).
    """
    cost = np.asarray(cost, dtype=np.float64)
    t, m = cost.shape
    if t == 0 or m == 0:
        return _empty_matches(), np.arange(t), np.arange(m)
    c = np.where(np.isfinite(cost), cost, INFTY_COST)
    c = np.minimum(c, max_cost + 1e-5 if max_cost < INFTY_COST else INFTY_COST)
    rows, cols = linear_sum_assignment(c)
    ok = cost[rows, cols] <= max_cost
    matches = np.empty((int(ok.sum()), 2), np.int64)
    matches[:, 0], matches[:, 1] = rows[ok], cols[ok]
    free_rows = np.ones(t, bool)
    free_rows[matches[:, 0]] = False
    free_cols = np.ones(m, bool)
    free_cols[matches[:, 1]] = False
    return matches, np.flatnonzero(free_rows), np.flatnonzero(free_cols)


def gate(cost: np.ndarray, distance: np.ndarray, threshold: float) -> np.ndarray:
    """A copy of ``cost`` with :data:`INFTY_COST` where ``distance > threshold`` (or is not finite)."""
    out = np.array(cost, dtype=np.float64, copy=True)
    out[~(np.asarray(distance) <= threshold)] = INFTY_COST
    return out


def cosine_distance(galleries: Sequence[np.ndarray], embeddings: np.ndarray) -> np.ndarray:
    """Smallest cosine distance ``(T, M)`` from each track's gallery to each detection's embedding.

    ``galleries`` T arrays ``(B_i, D)`` of L2-normalised descriptors (a track's recent appearances);
    ``embeddings`` ``(M, D)`` L2-normalised.  A track with an empty gallery gets distance 1 (orthogonal)
    against every detection.  Distance is ``1 - cos``, in ``[0, 2]``.
    """
    emb = np.asarray(embeddings, dtype=np.float32)
    t, m = len(galleries), len(emb)
    out = np.ones((t, m))
    if t == 0 or m == 0:
        return out
    sizes = np.array([len(g) for g in galleries])
    nonempty = np.flatnonzero(sizes)
    if len(nonempty) == 0:
        return out
    stacked = np.concatenate([np.asarray(galleries[i], dtype=np.float32) for i in nonempty], axis=0)
    sims = stacked @ emb.T                                         # (sum B, M)
    starts = np.concatenate([[0], np.cumsum(sizes[nonempty])[:-1]])
    out[nonempty] = 1.0 - np.maximum.reduceat(sims, starts, axis=0)
    return out


def overlap_candidates(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``(N, M)`` bool: pairs of oriented boxes whose bounding circles overlap (IoU can only be > 0 there)."""
    a = np.asarray(a, np.float64).reshape(-1, 5)
    b = np.asarray(b, np.float64).reshape(-1, 5)
    ra = 0.5 * np.hypot(a[:, 2], a[:, 3])
    rb = 0.5 * np.hypot(b[:, 2], b[:, 3])
    dx = a[:, None, 0] - b[None, :, 0]
    dy = a[:, None, 1] - b[None, :, 1]
    reach = ra[:, None] + rb[None, :]
    with np.errstate(invalid="ignore"):
        return dx * dx + dy * dy < reach * reach


#: Up to this many candidate pairs, IoU is computed pair by pair with OpenCV (no vectorisation overhead).
SMALL_IOU_PAIRS = 16


def _iou_few(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotated IoU of box pairs row by row (P, 5), (P, 5) -> (P,), by ``cv2.rotatedRectangleIntersection``."""
    import cv2

    out = np.zeros(len(a))
    for k, (p, q) in enumerate(zip(a, b)):
        ra = ((p[0], p[1]), (p[2], p[3]), float(np.degrees(p[4])))
        rb = ((q[0], q[1]), (q[2], q[3]), float(np.degrees(q[4])))
        kind, pts = cv2.rotatedRectangleIntersection(ra, rb)
        if kind == cv2.INTERSECT_NONE or pts is None or len(pts) < 3:
            continue
        inter = float(cv2.contourArea(cv2.convexHull(pts)))
        union = p[2] * p[3] + q[2] * q[3] - inter
        out[k] = inter / union if union > 0 else 0.0
    return np.clip(out, 0.0, 1.0)


def iou_cost(track_boxes: np.ndarray, det_boxes: np.ndarray) -> np.ndarray:
    """``1 - rotated IoU`` ``(T, M)`` between oriented boxes ``(T, 5)`` and ``(M, 5)``.

    Only pairs whose bounding circles overlap are computed; the rest cost 1.  Many pairs go to the vectorised
    exact clipping (:func:`harborwatch.geometry.rotated_iou`), a handful (``SMALL_IOU_PAIRS``) to OpenCV's
    rotated-rectangle intersection one by one, which is faster for so few.  Non-finite boxes cost 1.
    """
    from harborwatch.geometry import rotated_iou

    a = np.asarray(track_boxes, np.float64).reshape(-1, 5)
    b = np.asarray(det_boxes, np.float64).reshape(-1, 5)
    out = np.ones((len(a), len(b)))
    if len(a) == 0 or len(b) == 0:
        return out
    cand = overlap_candidates(a, b)
    cand &= np.isfinite(a).all(axis=1)[:, None] & np.isfinite(b).all(axis=1)[None, :]
    i, j = np.nonzero(cand)
    if len(i) == 0:
        return out
    if len(i) <= SMALL_IOU_PAIRS:
        out[i, j] = 1.0 - _iou_few(a[i], b[j])
        return out
    rows, cols = np.flatnonzero(cand.any(axis=1)), np.flatnonzero(cand.any(axis=0))
    out[np.ix_(rows, cols)] = 1.0 - np.asarray(rotated_iou(a[rows], b[cols]))
    return out


def matching_cascade(cost_fn: CostFn, max_cost: float, levels: np.ndarray, track_indices: np.ndarray,
                     detection_indices: np.ndarray, depth: int | None = None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Deep SORT's matching cascade: tracks seen most recently choose first.

    ``levels`` ``(len(track_indices),)`` orders the tracks (here: the number of updates since a track was last
    matched, so tracks missed for the same time share a level); tracks of the lowest level are matched first
    to all detections, the next level to what is left, and so on, up to ``depth`` distinct levels (all when
    None).  ``cost_fn(track_idx, det_idx)`` returns the ``(len(track_idx), len(det_idx))`` cost of a subset.
    Returns ``matches`` ``(K, 2)`` of (track index, detection index) in the caller's numbering, the unmatched
    track indices and the unmatched detection indices.
    """
    track_indices = np.asarray(track_indices, dtype=np.int64)
    remaining = np.asarray(detection_indices, dtype=np.int64)
    levels = np.asarray(levels)
    all_matches = [_empty_matches()]
    order = np.unique(levels)
    if depth is not None:
        order = order[:depth]
    for level in order:
        if len(remaining) == 0:
            break
        tracks = track_indices[levels == level]
        if len(tracks) == 0:
            continue
        m, _, ud = min_cost_matching(cost_fn(tracks, remaining), max_cost)
        all_matches.append(np.stack([tracks[m[:, 0]], remaining[m[:, 1]]], axis=1))
        remaining = remaining[ud]
    matches = np.concatenate(all_matches, axis=0)
    unmatched_tracks = np.sort(track_indices[~np.isin(track_indices, matches[:, 0])])
    return matches, unmatched_tracks, remaining


__all__ = ["INFTY_COST", "min_cost_matching", "gate", "cosine_distance", "overlap_candidates", "iou_cost", "matching_cascade"]
