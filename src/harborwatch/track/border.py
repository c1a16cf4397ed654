"""Vessels cut by the image border: which ends of a box the border cut, the part of a box inside the image,
and a cut box completed from its track's size.

A detector sees only the part of a vessel inside the image.  Leaving the frame, a 126 px tug shrinks to a
60 px box whose centre lies 33 px inside its true one; the track follows, and the box no longer overlaps the
vessel enough to count (nor to warn about the hull beyond the edge).  The tracker uses these functions to:

1. find the detections that the border cut (:func:`cut_ends`): an end of a box is cut when one corner of
   its edge lies on the border (within ``margin`` px) and the other on it or beyond.  That is the box of a
   mask clipped by the border: its end lies along the border, or (a vessel crossing it at an angle) passes
   through the border point farthest out.  The edges of a box that reaches past the border (as the whole
   hull does) cross it with no corner on it, unless an end lies within ``margin`` px of the border, and the
   sides of a box cut at its end have their other corner inside: neither is cut;
2. compare such a detection with the part of each prediction inside the image (:func:`visible_part`), so
   that like is matched with like;
3. complete a cut detection from the track it matched (:func:`complete_cut`): along an axis cut at one end
   only, a box shorter than the track's size is lengthened to it, keeping its uncut end where it was seen.

Pure functions on arrays of oriented boxes ``(N, 5) = (cx, cy, length, beam, angle)`` in image px;
``image_size`` is ``(width, height)`` px, and the image covers ``[-0.5, width - 0.5] x [-0.5, height - 0.5]``:
pixel centres lie at integer px, as for the boxes of :func:`harborwatch.geometry.box_from_mask`.
"""

from __future__ import annotations

import numpy as np

from harborwatch.geometry import box_corners
from harborwatch.geometry.boxes import box_axes
from harborwatch.geometry.polygon import clip_convex, convex_intersection_area

# Corners of :func:`harborwatch.geometry.box_corners`: A (+e, +n), B (+e, -n), C (-e, -n), D (-e, +n).
# The edges, as [axis (length, beam)][end (+, -)] -> its two corners.
_EDGES = np.array([[[0, 1], [2, 3]],      # length axis: the +e end (A, B), the -e end (C, D)
                   [[0, 3], [1, 2]]])     # beam axis: the +n side (A, D), the -n side (B, C)


#: Where the image's outer pixel edges lie, px from the first pixel's centre.
_EDGE = 0.5


def _image_size(image_size) -> tuple[float, float]:
    w, h = (float(v) for v in image_size)
    if not (np.isfinite(w) and np.isfinite(h) and w > 0 and h > 0):
        raise ValueError(f"image_size must be a positive (width, height), got {image_size!r}")
    return w, h


def _frame(image_size) -> np.ndarray:
    """The image's outline (4, 2) px."""
    w, h = _image_size(image_size)
    lo, xr, yb = -_EDGE, w - _EDGE, h - _EDGE
    return np.array([[lo, lo], [xr, lo], [xr, yb], [lo, yb]])


def outside_distance(points, image_size) -> np.ndarray:
    """How far points ``(..., 2)`` lie outside the image, px: positive outside (the largest of the distances
    past each edge), minus the distance to the nearest edge inside.

    >>> outside_distance(np.array([[10.0, 5.0], [-2.5, 50.0], [50.0, 50.0]]), (100, 80)).tolist()
    [-5.5, 2.0, -29.5]
    """
    w, h = _image_size(image_size)
    p = np.asarray(points, dtype=np.float64)
    x, y = p[..., 0] + _EDGE, p[..., 1] + _EDGE
    return np.maximum.reduce([-x, x - w, -y, y - h])


def cut_ends(boxes, image_size, margin: float = 3.0) -> np.ndarray:
    """Which ends of each box the image border cut: ``(N, 2, 2)`` bool, ``[i, axis, end]`` with axis 0 the
    length (ends at ``+-length/2`` along the box angle) and 1 the beam, end 0 the ``+`` one.

    An edge is cut when one of its corners lies within ``margin`` px of the border (inside or out) and the
    other at most ``margin`` px inside the image (or outside it).  Non-finite boxes have no cut ends.

    >>> cut_ends(np.array([[19.5, 40.0, 40.0, 10.0, 0.0]]), (100, 80))[0].tolist()   # left end on the edge
    [[False, True], [False, False]]
    """
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
    if margin < 0 or not np.isfinite(margin):
        raise ValueError(f"margin must be a finite px >= 0, got {margin!r}")
    out = np.zeros((len(b), 2, 2), bool)
    with np.errstate(invalid="ignore"):    # a box whose circumcircle stays margin px inside touches no border
        reach = 0.5 * np.hypot(b[:, 2], b[:, 3]) + margin
        near = np.flatnonzero(np.isfinite(b).all(axis=1) & (outside_distance(b[:, :2], image_size) >= -reach))
    if len(near) == 0:
        return out
    o = outside_distance(box_corners(b[near]), image_size)[:, _EDGES]   # (K, 2, 2, 2): [axis, end, corner]
    on = np.abs(o) <= margin
    out[near] = (on[..., 0] & (o[..., 1] >= -margin)) | (on[..., 1] & (o[..., 0] >= -margin))
    return out


def touches_border(masks, origins, image_size) -> np.ndarray:
    """``(N,)`` bool: the instance masks with a pixel on the image's outermost rows or columns (``masks``
    boolean, cropped at ``origins`` ``(N, 2)`` (x0, y0), as :class:`harborwatch.types.Detections` carries
    them; a None mask touches nothing, and pixels of a mask beyond the image are not the image's).

    >>> m = np.ones((3, 4), bool)
    >>> touches_border([m, m, None], np.array([[0, 5], [3, 3], [0, 0]]), (20, 8)).tolist()
    [True, False, False]
    """
    w, h = (int(v) for v in _image_size(image_size))
    out = np.zeros(len(masks), bool)
    if len(origins) != len(masks):
        raise ValueError(f"touches_border: {len(masks)} masks, {len(origins)} origins")
    for i, (m, o) in enumerate(zip(masks, origins)):
        if m is None:
            continue
        m = np.asarray(m, dtype=bool)
        if m.ndim != 2:
            raise ValueError(f"touches_border: a mask must be 2-D, got shape {m.shape}")
        x0, y0 = (int(v) for v in np.asarray(o).reshape(2))
        mh, mw = m.shape
        if x0 > 0 and y0 > 0 and x0 + mw < w and y0 + mh < h:
            continue                                   # its extent reaches no outer row or column
        rows, cols = slice(max(0, -y0), min(mh, h - y0)), slice(max(0, -x0), min(mw, w - x0))   # inside the image
        for c in (-x0, w - 1 - x0):                    # the image's first and last columns, in mask columns
            if 0 <= c < mw and m[rows, c].any():
                out[i] = True
        for r in (-y0, h - 1 - y0):
            if 0 <= r < mh and m[r, cols].any():
                out[i] = True
    return out


def _visible_extents(boxes: np.ndarray, image_size, angles) -> tuple[np.ndarray, np.ndarray, tuple, np.ndarray]:
    """For the finite boxes that reach past the border: their rows ``sel`` ``(K,)``, a validity mask ``(K,)``
    (some area in view), the extents of their parts inside the image along the axes at ``angles``
    (``(lo_e, hi_e, lo_n, hi_n)`` px from each box's centre, the axes ``e``, ``n`` and their angles) and how
    far their corners lie outside the image ``(K, 4)`` px (:func:`outside_distance`)."""
    corners = box_corners(boxes)
    finite = np.isfinite(corners).all(axis=(1, 2))
    o = np.where(finite[:, None], outside_distance(np.where(finite[:, None, None], corners, 0.0), image_size), -1.0)
    sel = np.flatnonzero(finite & (o.max(axis=1) > 0))              # reaches past the border somewhere
    if len(sel) == 0:
        return sel, np.zeros(0, bool), (), np.zeros((0, 4))
    frame = np.broadcast_to(_frame(image_size), (len(sel), 4, 2))
    poly, count = clip_convex(corners[sel], frame)
    ang = boxes[sel, 4] if angles is None else np.asarray(angles, dtype=np.float64).reshape(len(boxes))[sel]
    e, n = box_axes(ang)
    rel = poly - boxes[sel, None, :2]
    se, sn = np.einsum("pkd,pd->pk", rel, e), np.einsum("pkd,pd->pk", rel, n)   # padding repeats a vertex
    ok = (count >= 3) & np.isfinite(ang)
    return sel, ok, (se.min(axis=1), se.max(axis=1), sn.min(axis=1), sn.max(axis=1), e, n, ang), o[sel]


def hidden_ends(boxes, image_size, margin: float = 3.0) -> np.ndarray:
    """Which ends of each whole box (a vessel's predicted hull) the image border may hide: ``(N, 2, 2)`` bool
    as for :func:`cut_ends`.  Along the length, an end whose edge has a corner more than ``margin`` px beyond
    the border: a bow or stern tapers, so the hull's end may cross the border anywhere along the box's end,
    not only at its corners (and a small craft moored along the border, its prediction's corner a pixel past
    it, hides nothing).  Along the beam, a side that the part of the box inside the image falls more than
    ``margin`` px short of: a hull's sides run straight, so the beam shows wherever any of them is in view (a
    hull leaving through the border at an angle has its length hidden at the one end and its beam whole).
    Boxes wholly inside the image, wholly outside it or not finite hide nothing.  For a detection whose mask
    touches the border (:func:`touches_border`), the tracker takes its track's prediction's hidden ends as
    the detection's cut ones.

    >>> hidden_ends(np.array([[9.5, 40.0, 40.0, 10.0, 0.0], [50.0, 40.0, 40.0, 10.0, 0.0]]), (100, 80)).tolist()
    [[[False, True], [False, False]], [[False, False], [False, False]]]
    """
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
    if margin < 0 or not np.isfinite(margin):
        raise ValueError(f"margin must be a finite px >= 0, got {margin!r}")
    out = np.zeros((len(b), 2, 2), bool)
    sel, ok, ext, o = _visible_extents(b, image_size, None)      # boxes past the border (ok: some area in view)
    if len(sel):
        lo_n, hi_n = ext[2], ext[3]
        half_b = 0.5 * b[sel, 3]
        out[sel[ok], 0] = o[ok][:, _EDGES[0]].max(axis=2) > margin                  # (K, end, corner)
        out[sel[ok], 1] = np.stack([hi_n < half_b - margin, lo_n > -half_b + margin], axis=1)[ok]
    return out


def visible_part(boxes, image_size, angles=None) -> tuple[np.ndarray, np.ndarray]:
    """The part of each box inside the image, as a box: the extent of the box clipped to the image along
    the axes at ``angles`` ``(N,)`` rad (None: each box's own angle).  A detector's box of a hull's last
    corner in view turns to lie along the border; measured at that box's angle, a prediction's visible part
    compares with it like with like.  Returns ``(parts (N, 5), clipped (N,) bool)``: boxes wholly inside,
    wholly outside or not finite are returned as they are, with ``clipped`` False.

    >>> parts, clipped = visible_part(np.array([[9.5, 40.0, 40.0, 10.0, 0.0]]), (100, 80))   # 10 px outside
    >>> parts.round(6).tolist(), clipped.tolist()
    ([[14.5, 40.0, 30.0, 10.0, 0.0]], [True])
    """
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
    out = b.copy()
    sel, ok, ext, _ = _visible_extents(b, image_size, angles)
    if len(sel) == 0:
        return out, np.zeros(len(b), bool)
    lo_e, hi_e, lo_n, hi_n, e, n, ang = ext
    ce, cn = 0.5 * (lo_e + hi_e), 0.5 * (lo_n + hi_n)
    part = np.column_stack([b[sel, 0] + ce * e[:, 0] + cn * n[:, 0], b[sel, 1] + ce * e[:, 1] + cn * n[:, 1],
                            hi_e - lo_e, hi_n - lo_n, ang])
    out[sel[ok]] = part[ok]
    clipped = np.zeros(len(b), bool)
    clipped[sel[ok]] = True
    return out, clipped


def out_of_view(boxes, image_size) -> np.ndarray:
    """``(N,)`` bool: the boxes that lie wholly outside the image (no part of them inside its pixel area;
    touching its edge is outside).  Boxes that are not finite are not out of view (they are nowhere).

    Decided by separating axes (a box and the image are convex: they share no area exactly when, along one
    of the image's axes or one of the box's, their extents do not overlap), not by clipping the polygons:
    ~55 us for 3 boxes against 450 us (2026-12-25).

    >>> out_of_view(np.array([[-30.0, 40.0, 40.0, 10.0, 0.0], [-10.0, 40.0, 40.0, 10.0, 0.0]]), (100, 80)).tolist()
    [True, False]
    """
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
    frame = _frame(image_size)                                              # (4, 2): lo-lo, hi-lo, hi-hi, lo-hi
    finite = np.isfinite(b).all(axis=1)
    with np.errstate(invalid="ignore"):
        c, s = np.cos(b[:, 4]), np.sin(b[:, 4])
        hl, hb = np.abs(b[:, 2]) / 2, np.abs(b[:, 3]) / 2
        ex, ey = hl * np.abs(c) + hb * np.abs(s), hl * np.abs(s) + hb * np.abs(c)   # the box's half extents in x, y
        out = (b[:, 0] + ex <= frame[0, 0]) | (b[:, 0] - ex >= frame[2, 0]) | \
              (b[:, 1] + ey <= frame[0, 1]) | (b[:, 1] - ey >= frame[2, 1])
        dx, dy = frame[None, :, 0] - b[:, 0:1], frame[None, :, 1] - b[:, 1:2]   # (N, 4): the image's corners
        pu, pv = dx * c[:, None] + dy * s[:, None], dy * c[:, None] - dx * s[:, None]   # in the box's axes
        out |= (pu.min(axis=1) >= hl) | (pu.max(axis=1) <= -hl) | (pv.min(axis=1) >= hb) | (pv.max(axis=1) <= -hb)
    return out & finite


def complete_cut(boxes, sizes, cut) -> tuple[np.ndarray, np.ndarray]:
    """Boxes ``(N, 5)`` cut by the border, lengthened to their tracks' ``sizes`` ``(N, 2)`` (length, beam
    along the same axes as the boxes: align each box with its track first, see
    :func:`harborwatch.track.kalman.align`).

    ``cut`` ``(N, 2, 2)`` from :func:`cut_ends` of these boxes.  Along an axis cut at exactly one end, a box
    shorter than its size is given that size, its uncut end kept in place (the centre moves towards the cut
    end by half the difference).  Returns ``(completed (N, 5), filled (N, 2) bool)``, ``filled[i, k]`` where
    axis ``k`` of box ``i`` was lengthened (its size there is the track's, not a measurement).

    >>> box = np.array([[14.5, 40.0, 30.0, 10.0, 0.0]])             # the visible 30 px of a 40 px vessel
    >>> done, filled = complete_cut(box, np.array([[40.0, 10.0]]), cut_ends(box, (100, 80)))
    >>> done.tolist(), filled.tolist()
    ([[9.5, 40.0, 40.0, 10.0, 0.0]], [[True, False]])
    """
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
    s = np.asarray(sizes, dtype=np.float64).reshape(-1, 2)
    c = np.asarray(cut, dtype=bool).reshape(-1, 2, 2)
    if not (len(b) == len(s) == len(c)):
        raise ValueError(f"complete_cut: {len(b)} boxes, {len(s)} sizes, {len(c)} cut flags")
    one_end = c[:, :, 0] ^ c[:, :, 1]                               # (N, 2)
    with np.errstate(invalid="ignore"):
        grow = s - b[:, 2:4]
        filled = one_end & np.isfinite(grow) & (grow > 0)
    shift = np.where(filled, 0.5 * np.where(filled, grow, 0.0), 0.0) * np.where(c[:, :, 0], 1.0, -1.0)
    e, n = box_axes(b[:, 4])
    out = b.copy()
    out[:, :2] += shift[:, 0:1] * e + shift[:, 1:2] * n
    out[:, 2:4] = np.where(filled, s, b[:, 2:4])
    return out, filled


__all__ = ["outside_distance", "cut_ends", "touches_border", "hidden_ends", "visible_part", "complete_cut"]
