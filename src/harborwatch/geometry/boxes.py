"""Oriented boxes ``(cx, cy, length, beam, angle)``: normalisation, corners, and OpenCV's rotated rectangles.

Convention (DESIGN.md): pixels, ``length >= beam >= 0``, ``angle`` in radians in ``[-pi/2, pi/2)`` measured
from the image +x axis towards +y (image y points down).  The long axis is ``e = (cos a, sin a)`` and the
"left" normal is ``n = (-sin a, cos a)``, as in ``reference/ttc-methods.md``.  On screen (y down) ``n`` points
to the right-hand side of ``e``; we still call it "left" so that the corner names match the reference.

This module is the ONE place where OpenCV's ``minAreaRect`` angle convention (degrees, which side is
"width", and its range, which changed in OpenCV 4.5.1) is converted into ours: see :func:`boxes_from_cv_rects`.
"""

from __future__ import annotations

from typing import Iterable, Sequence

import numpy as np

__all__ = [
    "normalize_boxes",
    "wrap_angle",
    "box_corners",
    "boxes_from_corners",
    "boxes_from_cv_rects",
    "boxes_to_cv_rects",
    "box_axes",
    "CORNER_NAMES",
    "SIDE_NAMES",
    "move_outline",
    "box_patch_transforms",
]

#: Corner order of :func:`box_corners`: front-left, front-right, rear-right, rear-left.
CORNER_NAMES: tuple[str, ...] = ("A", "B", "C", "D")
#: Side ``k`` runs from corner ``k`` to corner ``k + 1`` (mod 4): front AB, right BC, rear CD, left DA.
SIDE_NAMES: tuple[str, ...] = ("front", "right", "rear", "left")

_HALF_PI = np.pi / 2


def _as_boxes(boxes) -> np.ndarray:
    arr = np.asarray(boxes, dtype=np.float64)
    if arr.size == 0:
        return arr.reshape(0, 5)
    if arr.ndim == 1 and arr.shape[0] == 5:
        return arr.reshape(1, 5)
    if arr.ndim != 2 or arr.shape[1] != 5:
        raise ValueError(f"boxes must have shape (N, 5) (cx, cy, length, beam, angle), got {arr.shape}")
    return arr


def wrap_angle(angle, period: float = np.pi) -> np.ndarray:
    """Wrap angles (rad) into ``[-period/2, period/2)``; NaN/inf give NaN without a warning.

    >>> float(wrap_angle(np.pi / 2))
    -1.5707963267948966
    """
    a = np.asarray(angle, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        out = np.mod(a + period / 2, period) - period / 2
    # mod can return exactly `period` for tiny negative inputs; fold it back into range.
    out = np.where(out >= period / 2, out - period, out)
    return out


def normalize_boxes(boxes) -> np.ndarray:
    """Boxes in the DESIGN.md convention: ``length >= beam >= 0`` and angle in ``[-pi/2, pi/2)``.

    ``boxes`` (N, 5) or (5,) ``(cx, cy, length, beam, angle)`` px / rad, any angle, any order of the sides,
    negative sizes taken by absolute value.  Returns a new (N, 5) float64 array (a (5,) input gives (1, 5)).
    When ``beam > length`` the two are swapped and the angle turned by pi/2.  Rows with NaN keep their NaN.

    >>> normalize_boxes([10, 20, 4, 8, 0.0]).round(4).tolist()
    [[10.0, 20.0, 8.0, 4.0, -1.5708]]
    """
    b = _as_boxes(boxes).copy()
    length = np.abs(b[:, 2])
    beam = np.abs(b[:, 3])
    swap = beam > length
    b[:, 2] = np.where(swap, beam, length)
    b[:, 3] = np.where(swap, length, beam)
    b[:, 4] = wrap_angle(b[:, 4] + np.where(swap, _HALF_PI, 0.0))
    return b


def box_axes(angle) -> tuple[np.ndarray, np.ndarray]:
    """Unit long axis ``e = (cos a, sin a)`` and left normal ``n = (-sin a, cos a)``, each (..., 2).

    >>> e, n = box_axes(np.array([0.0])); e.tolist(), n.tolist()
    ([[1.0, 0.0]], [[-0.0, 1.0]])
    """
    a = np.asarray(angle, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        c, s = np.cos(a), np.sin(a)
    return np.stack([c, s], axis=-1), np.stack([-s, c], axis=-1)


def box_axis_ends(boxes) -> np.ndarray:
    """The two ends of each box's length axis, ``(N, 5) -> (N, 2, 2)`` px: ``c + (L/2) e`` and ``c - (L/2) e``.

    >>> box_axis_ends(np.array([[10.0, 5.0, 4.0, 2.0, 0.0]])).tolist()
    [[[12.0, 5.0], [8.0, 5.0]]]
    """
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
    with np.errstate(invalid="ignore", over="ignore"):
        half = b[:, 2:3] / 2 * box_axes(b[:, 4])[0]
        return np.stack([b[:, :2] + half, b[:, :2] - half], axis=1)


def box_patch_transforms(boxes, size: tuple[int, int], along_px, across_px) -> np.ndarray:
    """(N, 2, 3) affine maps from patch pixel (u, v) to image pixel (x, y): patches of ``size`` (H, W) px
    aligned with oriented ``boxes`` (N, 5), each spanning ``along_px`` image px along its box's long axis
    ``e`` and ``across_px`` along its normal ``n`` (scalars or (N,)), centred on the box.  Pixel centres:
    patch pixel (u, v) samples ``c + ((u + 0.5) / W - 0.5) * along * e + ((v + 0.5) / H - 0.5) * across * n``
    (``cv2.warpAffine`` with ``WARP_INVERSE_MAP`` takes these maps as they are).

    >>> m = box_patch_transforms(np.array([[100.0, 50.0, 20.0, 4.0, 0.0]]), (32, 64), 42.0, 22.0)
    >>> (m[0] @ [31.5, 15.5, 1.0]).round(6).tolist(), (m[0] @ [-0.5, -0.5, 1.0]).round(6).tolist()
    ([100.0, 50.0], [79.0, 39.0])
    """
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
    h, w = size
    e, n = box_axes(b[:, 4])
    su = np.broadcast_to(np.asarray(along_px, dtype=np.float64), (len(b),)) / w
    sv = np.broadcast_to(np.asarray(across_px, dtype=np.float64), (len(b),)) / h
    m = np.empty((len(b), 2, 3))
    m[:, :, 0] = su[:, None] * e
    m[:, :, 1] = sv[:, None] * n
    # image position of patch pixel (0, 0)'s centre minus half a pixel step, so that (u + 0.5) lands right
    m[:, :, 2] = b[:, :2] + (0.5 - 0.5 * w) * m[:, :, 0] + (0.5 - 0.5 * h) * m[:, :, 1]
    return m


def box_corners(boxes) -> np.ndarray:
    """Corners of oriented boxes, (N, 5) -> (N, 4, 2) px, in the order A, B, C, D.

    A = c + (L/2) e + (W/2) n (front-left), B = c + (L/2) e - (W/2) n (front-right),
    C = c - (L/2) e - (W/2) n (rear-right), D = c - (L/2) e + (W/2) n (rear-left), with
    e = (cos a, sin a) and n = (-sin a, cos a).  On screen (image y down) "left" (n) is the right-hand side
    of the direction e.  "Front" is the +e end: the box angle alone cannot tell bow from stern, so callers
    that know the heading pass a box whose angle is the heading (any angle is accepted here).
    In (x, y) numbers the order A, B, C, D has a negative shoelace area. A (5,) input gives (4, 2).

    >>> box_corners(np.array([[0, 0, 4, 2, 0]])).tolist()
    [[[2.0, 1.0], [2.0, -1.0], [-2.0, -1.0], [-2.0, 1.0]]]
    """
    single = np.ndim(boxes) == 1
    b = _as_boxes(boxes)
    with np.errstate(invalid="ignore", over="ignore"):  # non-finite rows give NaN/inf corners, silently
        e, n = box_axes(b[:, 4])
        he = (b[:, 2:3] / 2) * e
        hn = (b[:, 3:4] / 2) * n
        c = b[:, :2]
        out = np.stack([c + he + hn, c + he - hn, c - he - hn, c - he + hn], axis=1)
    return out[0] if single else out


def boxes_from_corners(corners) -> np.ndarray:
    """Oriented boxes from corners in the order of :func:`box_corners`, (N, 4, 2) -> (N, 5), normalised.

    The centre is the mean of the four corners, the length the mean of |AD| and |BC|, the beam the mean of
    |AB| and |DC|, the angle that of the rear-to-front direction.  For an exact rectangle this inverts
    :func:`box_corners` (up to the normalisation of the angle into ``[-pi/2, pi/2)``).  A (4, 2) input gives
    (1, 5).  Non-finite corners give a NaN row.

    >>> boxes_from_corners(box_corners(np.array([[5, 6, 4, 2, 0.3]]))).round(6).tolist()
    [[5.0, 6.0, 4.0, 2.0, 0.3]]
    """
    c = np.asarray(corners, dtype=np.float64)
    if c.size == 0:
        return np.zeros((0, 5))
    if c.ndim == 2:
        c = c[None]
    if c.ndim != 3 or c.shape[1:] != (4, 2):
        raise ValueError(f"corners must have shape (N, 4, 2), got {c.shape}")
    a, b, cc, d = c[:, 0], c[:, 1], c[:, 2], c[:, 3]
    centre = c.mean(axis=1)
    length = 0.5 * (np.linalg.norm(a - d, axis=1) + np.linalg.norm(b - cc, axis=1))
    beam = 0.5 * (np.linalg.norm(a - b, axis=1) + np.linalg.norm(d - cc, axis=1))
    fwd = 0.5 * (a + b) - 0.5 * (cc + d)
    left = 0.5 * (a + d) - 0.5 * (b + cc)
    # Degenerate length: fall back on the beam direction turned by -pi/2 (left normal = +pi/2).
    use_left = np.hypot(fwd[:, 0], fwd[:, 1]) <= 1e-12 * (1.0 + np.abs(centre).max(axis=1))
    ang = np.where(use_left, np.arctan2(left[:, 1], left[:, 0]) - _HALF_PI, np.arctan2(fwd[:, 1], fwd[:, 0]))
    out = np.column_stack([centre, length, beam, ang])
    bad = ~np.isfinite(c).all(axis=(1, 2))
    out[bad] = np.nan
    return normalize_boxes(out)


def boxes_from_cv_rects(rects: Iterable[Sequence]) -> np.ndarray:
    """Convert OpenCV rotated rectangles ``((cx, cy), (w, h), angle_deg)`` into normalised (N, 5) boxes.

    OpenCV's ``cv2.boxPoints`` puts the side of length ``w`` along ``(cos t, sin t)`` for ``t = angle_deg``
    in image coordinates, whatever range ``minAreaRect`` returns the angle in (``[-90, 0)`` before OpenCV
    4.5.1, ``(0, 90]`` after).  So the box is ``(cx, cy, w, h, radians(t))``, then normalised; this makes
    the result independent of the OpenCV version.  Accepts one rectangle or a list of them.

    >>> boxes_from_cv_rects([((10.0, 5.0), (2.0, 8.0), 90.0)]).round(6).tolist()
    [[10.0, 5.0, 8.0, 2.0, 0.0]]
    """
    rects = list(rects)
    if len(rects) == 3 and np.ndim(rects[2]) == 0 and np.ndim(rects[0]) == 1:
        rects = [rects]  # a single rectangle
    if not rects:
        return np.zeros((0, 5))
    rows = [[r[0][0], r[0][1], r[1][0], r[1][1], np.deg2rad(r[2])] for r in rects]
    return normalize_boxes(np.asarray(rows, dtype=np.float64))


def boxes_to_cv_rects(boxes) -> list[tuple[tuple[float, float], tuple[float, float], float]]:
    """Our (N, 5) boxes as OpenCV rotated rectangles ``((cx, cy), (length, beam), angle_deg)``.

    ``cv2.boxPoints`` of the result gives the same four corners as :func:`box_corners` (in another order).

    >>> boxes_to_cv_rects([[1, 2, 6, 3, 0.0]])
    [((1.0, 2.0), (6.0, 3.0), 0.0)]
    """
    b = _as_boxes(boxes)
    return [((float(r[0]), float(r[1])), (float(r[2]), float(r[3])), float(np.rad2deg(r[4]))) for r in b]


def move_outline(points: np.ndarray, src_box: np.ndarray, dst_box: np.ndarray, scale: bool = True,
                 max_scale: float = np.inf, square_ratio: float = 0.8) -> np.ndarray:
    """An outline (K, 2) px that sits in ``src_box`` (5,) moved into ``dst_box`` (5,): translated from the
    one centre to the other, rotated by the smallest turn that lays the source box's length axis on the
    destination's, modulo pi (a box does not tell its bow from its stern: the outline keeps its own bow
    where it was instead of flipping it), or modulo pi/2 when the source box is nearly square (beam /
    length above ``square_ratio``: its length and beam may swap labels from one frame to the next), and,
    with ``scale``, stretched along the source axes so that its extents follow the destination's length and
    beam (ratios clipped to ``[1 / max_scale, max_scale]``; a zero source size is not stretched).  Non-finite
    boxes or no points return the points unchanged.

    >>> tri = np.array([[0.0, -1.0], [4.0, 0.0], [0.0, 1.0]])          # bow at +x, in box (2, 0, 4, 2, 0)
    >>> move_outline(tri, np.array([2.0, 0, 4, 2, 0]), np.array([10.0, 10, 8, 2, 0.1])).round(3).tolist()
    [[6.12, 8.606], [13.98, 10.399], [5.92, 10.596]]
    >>> move_outline(tri, np.array([2.0, 0, 4, 2, 0]), np.array([10.0, 10, 8, 2, 0.1 - np.pi])).round(3).tolist()
    [[6.12, 8.606], [13.98, 10.399], [5.92, 10.596]]
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    src = np.asarray(src_box, dtype=np.float64).reshape(5)
    dst = np.asarray(dst_box, dtype=np.float64).reshape(5)
    if not (np.isfinite(src).all() and np.isfinite(dst).all()) or len(p) == 0:
        return p.copy()
    turn = dst[4] - src[4]
    square = src[2] > 0 and src[3] / src[2] > square_ratio
    period = np.pi / 2 if square else np.pi
    rot = (turn + period / 2) % period - period / 2                # smallest turn modulo the period
    swapped = square and int(np.rint((turn - rot) / (np.pi / 2))) % 2 == 1  # source length along dst beam
    c, s = np.cos(src[4]), np.sin(src[4])
    q = p - src[:2]
    along, across = q @ np.array([c, s]), q @ np.array([-s, c])
    k_along = k_across = 1.0
    if scale:
        d_len, d_beam = (dst[3], dst[2]) if swapped else (dst[2], dst[3])
        lim = max(float(max_scale), 1.0)
        k_along = float(np.clip(d_len / src[2], 1 / lim, lim)) if src[2] > 0 else 1.0
        k_across = float(np.clip(d_beam / src[3], 1 / lim, lim)) if src[3] > 0 else 1.0
    a = src[4] + rot
    u, v = np.array([np.cos(a), np.sin(a)]), np.array([-np.sin(a), np.cos(a)])
    return dst[:2] + (k_along * along)[:, None] * u + (k_across * across)[:, None] * v
