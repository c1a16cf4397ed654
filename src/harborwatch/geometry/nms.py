"""Rotated non-maximum suppression (greedy, by score)."""

from __future__ import annotations

import numpy as np

from .boxes import _as_boxes
from .iou import rotated_iou

__all__ = ["rotated_nms"]


def rotated_nms(boxes, scores, iou_threshold: float = 0.1, score_threshold: float = 0.0) -> np.ndarray:
    """Indices of the boxes kept by greedy rotated NMS, sorted by decreasing score.

    ``boxes`` (N, 5) oriented boxes px / rad, ``scores`` (N,).  Boxes with a score below
    ``score_threshold`` (or a non-finite score or box) are dropped first.  Then, from the highest score
    down, a box is kept unless its rotated IoU with an already kept box is greater than ``iou_threshold``
    (default 0.1, as the paper recommends for top views where vessels never overlap).  Ties in score keep
    the lower index first.  Returns an int64 array (empty for empty input).

    >>> b = np.array([[0, 0, 10, 4, 0], [1, 0, 10, 4, 0], [50, 0, 10, 4, 0]], float)
    >>> rotated_nms(b, np.array([0.9, 0.8, 0.7])).tolist()
    [0, 2]
    """
    b = _as_boxes(boxes)
    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    if len(s) != len(b):
        raise ValueError(f"rotated_nms: {len(b)} boxes but {len(s)} scores")
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(s) & np.isfinite(b).all(axis=1) & (s >= score_threshold)
    cand = np.flatnonzero(ok)
    if len(cand) == 0:
        return np.zeros(0, dtype=np.int64)
    cand = cand[np.argsort(-s[cand], kind="stable")]
    iou = rotated_iou(b[cand], b[cand])
    suppressed = np.zeros(len(cand), dtype=bool)
    keep = []
    for k in range(len(cand)):
        if suppressed[k]:
            continue
        keep.append(k)
        suppressed |= iou[k] > iou_threshold
    return cand[np.asarray(keep, dtype=np.int64)]
