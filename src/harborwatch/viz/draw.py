"""Frame overlays (the paper's Figures 1 and 5): translucent instance masks, rotated boxes, ids, velocity
arrows, and collision arrows that turn from green through yellow to red as a collision nears, plus a HUD.

Public API::

    DrawStyle                                  # colours, thresholds, sizes (frozen, hashable)
    ttc_colour(ttc_s, style) -> (M, 3) uint8   # BGR, green (>= green_at_s) -> yellow -> red (<= red_at_s)
    track_colour(ids) -> (N, 3) uint8          # BGR, a fixed palette indexed by track id
    format_ttc_label(ttc, low, high) -> str    # "9.4 s (8.8–10.1)", "9.4 s", "CONTACT"
    format_speed(v_px_s, gsd) -> str           # "4.1 kn" with a gsd (m/px), "12 px/s" without
    format_distance(d, gsd) -> str             # "12 m" with a gsd, "40 px" without
    draw_frame(image_bgr, detections=, tracks=, collisions=, time_s=, gsd=, style=, info=) -> new image

Units: positions px, velocities px/s, TTC s.  With a ground sample distance ``gsd`` (m/px) speeds are shown in
knots (1 kn = 0.514444 m/s) and DCPA in metres.  ``Collisions.dcpa`` is read as types.py defines it: px, or m
when a gsd is known (so with ``gsd`` given it is shown as metres unchanged); when ``dcpa`` is None it is
computed here from the tracks' centres and velocities (px, times ``gsd`` for metres).

Speed: everything is cv2 drawing on one copy of the frame; translucent fills are blended only inside each
object's bounding ROI (uint8 ``cv2.addWeighted`` + ``cv2.copyTo``), never a full-frame float conversion.

Robustness: rows with non-finite boxes are skipped; non-finite velocities/headings just omit the arrow/bow
mark; pairs whose TTC is NaN, beyond ``horizon_s``, or whose ids match no track are skipped; anything partly
or wholly outside the frame is clipped; no input gives a plain copy.  No numpy warnings are emitted.

>>> import numpy as np, harborwatch as hw
>>> img = np.zeros((120, 160, 3), np.uint8)
>>> tr = hw.Tracks(ids=[1, 2], boxes=[[40, 60, 40, 12, 0], [120, 60, 40, 12, 0]], velocities=[[5, 0], [-5, 0]])
>>> col = hw.Collisions(pairs=[[1, 2]], ttc=[4.0], contact=[[80, 60]])
>>> out = draw_frame(img, tracks=tr, collisions=col, time_s=0.0)
>>> out.shape, bool(out.any()), bool(img.any())
((120, 160, 3), True, False)
>>> ttc_colour(np.array([0.0, 60.0])).tolist()
[[0, 0, 255], [0, 255, 0]]
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Optional

import cv2
import numpy as np

from ..geometry.boxes import box_corners
from ..types import CLASSES, Collisions, Detections, Tracks

__all__ = ["DrawStyle", "PALETTE", "ttc_colour", "track_colour", "format_ttc_label", "format_speed",
           "format_distance", "draw_frame", "KNOT_M_S"]

#: One knot in m/s.
KNOT_M_S = 0.514444

#: Track colours (BGR): saturated, mutually distinct, and kept away from the pure red/yellow/green of the
#: collision arrows (blues, purples, cyans, oranges, pinks, browns, greys).
PALETTE: np.ndarray = np.array([
    (255, 144, 30), (180, 105, 255), (255, 255, 0), (0, 140, 255), (226, 43, 138),
    (203, 192, 255), (160, 158, 95), (255, 0, 255), (50, 205, 154), (0, 69, 255),
    (140, 180, 210), (147, 20, 255), (208, 224, 64), (30, 105, 210), (238, 130, 238),
    (139, 139, 0), (122, 160, 255), (205, 90, 106), (180, 180, 180), (92, 92, 205),
], dtype=np.uint8)

_UNMATCHED = (200, 200, 200)     # detections with no track
_COORD_LIMIT = 1.0e6             # px: coordinates are clipped to +-this before int conversion (cv2 is int32)
_SHIFT = 4                       # sub-pixel bits for polygons and lines
_FONT = cv2.FONT_HERSHEY_SIMPLEX


@dataclass(frozen=True)
class DrawStyle:
    """How a frame is annotated.

    ``mask_alpha`` opacity of instance fills (0..1); ``red_at_s`` TTC (s) at or below which a pair is pure
    red; ``green_at_s`` at or above which it is pure green; ``horizon_s`` only pairs with TTC at or below it
    are drawn; ``show_velocity`` draw each track's velocity arrow to where it will be in ``velocity_lookahead_s``
    seconds; ``font_scale`` Hershey font scale of labels; ``box_thickness`` px of box outlines;
    ``arrow_thickness`` (thin, thick) px of collision arrows at ``green_at_s`` and ``red_at_s``;
    ``hud_pairs`` how many urgent pairs the HUD lists; ``show_hud`` / ``show_legend`` / ``show_labels``
    switch the HUD panel, the TTC colour bar and the per-vessel labels; ``scale_with_frame`` grows the text
    on frames taller than 720 rows in proportion (``font_scale`` is for 720 rows).
    """

    mask_alpha: float = 0.35
    red_at_s: float = 5.0
    green_at_s: float = 30.0
    horizon_s: float = 60.0
    show_velocity: bool = True
    font_scale: float = 0.5
    velocity_lookahead_s: float = 5.0
    box_thickness: int = 2
    arrow_thickness: tuple[int, int] = (2, 6)
    hud_pairs: int = 6
    show_hud: bool = True
    show_legend: bool = True
    show_labels: bool = True
    scale_with_frame: bool = True


_DEFAULT = DrawStyle()


# ------------------------------------------------------------------------------------------- colours

def _urgency(ttc_s: np.ndarray, style: DrawStyle) -> np.ndarray:
    """0 (at/above green_at_s, or inf) .. 1 (at/below red_at_s); NaN stays NaN.  Vectorised, no warnings."""
    t = np.asarray(ttc_s, dtype=np.float64)
    lo, hi = float(style.red_at_s), float(style.green_at_s)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        if hi > lo:
            u = (hi - t) / (hi - lo)
        else:                                    # degenerate style: a step at red_at_s
            u = np.where(t <= lo, 1.0, 0.0)
        u = np.where(np.isnan(t), np.nan, np.clip(u, 0.0, 1.0))
    return u


def ttc_colour(ttc_s: np.ndarray, style: DrawStyle = _DEFAULT) -> np.ndarray:
    """BGR colours (M, 3) uint8 of TTCs ``ttc_s`` (M,) seconds: green -> yellow -> red as TTC falls.

    TTC <= ``style.red_at_s`` (also 0 and negative) is pure red (0, 0, 255); TTC >= ``style.green_at_s``
    (also inf) pure green (0, 255, 0); linear in between through yellow (0, 255, 255) at the midpoint, so
    red never decreases and green never increases as TTC falls.  NaN gives grey (128, 128, 128).

    >>> ttc_colour(np.array([5.0, 17.5, 30.0, np.nan])).tolist()
    [[0, 0, 255], [0, 255, 255], [0, 255, 0], [128, 128, 128]]
    """
    u = _urgency(np.asarray(ttc_s, dtype=np.float64).reshape(-1), style)
    nan = np.isnan(u)
    u = np.where(nan, 0.0, u)
    red = np.clip(2.0 * u, 0.0, 1.0) * 255.0
    green = np.clip(2.0 * (1.0 - u), 0.0, 1.0) * 255.0
    out = np.stack([np.zeros_like(u), np.rint(green), np.rint(red)], axis=1).astype(np.uint8)
    out[nan] = 128
    return out


def track_colour(ids) -> np.ndarray:
    """BGR colours (N, 3) uint8 of track ids (N,): ``PALETTE[id % len(PALETTE)]``, stable over a run.

    >>> track_colour([1, 21]).tolist() == [PALETTE[1].tolist()] * 2
    True
    """
    i = np.asarray(ids, dtype=np.int64).reshape(-1)
    return PALETTE[np.mod(i, len(PALETTE))]


# ------------------------------------------------------------------------------------------- labels

def _fmt_s(t: float) -> str:
    return f"{t:.0f}" if abs(t) >= 100 else f"{t:.1f}"


def format_ttc_label(ttc: float, low: float | None = None, high: float | None = None) -> str:
    """The collision label: ``"9.4 s (8.8–10.1)"`` with a finite interval, else ``"9.4 s"``; ``"CONTACT"``
    when TTC is 0 (or below); ``""`` when TTC is NaN.  One decimal below 100 s, none above.

    >>> format_ttc_label(9.42, 8.81, 10.06), format_ttc_label(9.42), format_ttc_label(0.0)
    ('9.4 s (8.8–10.1)', '9.4 s', 'CONTACT')
    """
    t = float(ttc)
    if np.isnan(t):
        return ""
    if t <= 0.0:
        return "CONTACT"
    if np.isinf(t):
        return "no contact"
    text = f"{_fmt_s(t)} s"
    if low is not None and high is not None and np.isfinite(low) and np.isfinite(high):
        text += f" ({_fmt_s(float(low))}–{_fmt_s(float(high))})"
    return text


def format_speed(v_px_s, gsd: float | None = None) -> str:
    """Speed label of a velocity (2,) px/s (or a scalar speed): knots with ``gsd`` (m/px), else px/s;
    ``""`` when not finite.

    >>> format_speed([3.0, 4.0]), format_speed([3.0, 4.0], gsd=0.5144444)
    ('5 px/s', '5.0 kn')
    """
    v = np.asarray(v_px_s, dtype=np.float64).reshape(-1)
    if not np.isfinite(v).all() or v.size == 0:
        return ""
    speed = float(np.hypot(v[0], v[1])) if v.size >= 2 else abs(float(v[0]))
    if gsd is not None and np.isfinite(gsd) and gsd > 0:
        return f"{speed * gsd / KNOT_M_S:.1f} kn"
    return f"{speed:.0f} px/s"


def format_distance(d, gsd: float | None = None, already_metres: bool = False) -> str:
    """Distance label: metres with ``gsd`` (``d`` px times gsd, or ``d`` itself when ``already_metres``),
    else px; ``""`` when not finite.

    >>> format_distance(40.0), format_distance(40.0, gsd=0.25), format_distance(12.0, 0.25, already_metres=True)
    ('40 px', '10 m', '12 m')
    """
    x = float(d)
    if not np.isfinite(x):
        return ""
    if gsd is not None and np.isfinite(gsd) and gsd > 0:
        m = x if already_metres else x * gsd
        return f"{m:.1f} m" if m < 10 else f"{m:.0f} m"
    return f"{x:.0f} px"


def _ascii(text: str) -> str:
    """Hershey fonts are ASCII only."""
    return text.replace("–", "-").replace("—", "-").encode("ascii", "replace").decode()


# ------------------------------------------------------------------------------------------- primitives

def _ipts(pts: np.ndarray) -> np.ndarray:
    """Float px points (..., 2) -> int32 fixed point with ``_SHIFT`` bits, clipped to the safe range."""
    a = np.asarray(pts, dtype=np.float64)
    if a.size and not (np.abs(a).max() <= _COORD_LIMIT):       # rare: far off-frame (NaN never gets here)
        a = np.clip(a, -_COORD_LIMIT, _COORD_LIMIT)
    return np.rint(a * (1 << _SHIFT)).astype(np.int32)


def _ipt(p) -> tuple[int, int]:
    """A finite point (2,) px -> integer pixel, clipped to the safe range."""
    x = min(max(float(p[0]), -_COORD_LIMIT), _COORD_LIMIT)
    y = min(max(float(p[1]), -_COORD_LIMIT), _COORD_LIMIT)
    return int(round(x)), int(round(y))


def _fx(x: float, y: float) -> tuple[int, int]:
    """A finite point px -> fixed point with ``_SHIFT`` bits, clipped to the safe range."""
    k = float(1 << _SHIFT)
    return (int(round(min(max(x, -_COORD_LIMIT), _COORD_LIMIT) * k)),
            int(round(min(max(y, -_COORD_LIMIT), _COORD_LIMIT) * k)))


def _roi_of(pts: np.ndarray, w: int, h: int, pad: int = 2):
    """Integer ROI (x0, y0, x1, y1) of points clipped to the frame, or None when empty."""
    x0 = int(max(0, np.floor(pts[:, 0].min()) - pad))
    y0 = int(max(0, np.floor(pts[:, 1].min()) - pad))
    x1 = int(min(w, np.ceil(pts[:, 0].max()) + pad + 1))
    y1 = int(min(h, np.ceil(pts[:, 1].max()) + pad + 1))
    return (x0, y0, x1, y1) if (x1 > x0 and y1 > y0) else None


def _blend(img: np.ndarray, roi, mask: np.ndarray, colour, alpha: float) -> None:
    """In place: ``img`` inside ``roi`` where ``mask`` (ROI-sized uint8) is set becomes
    ``(1 - alpha) img + alpha colour``."""
    x0, y0, x1, y1 = roi
    sub = img[y0:y1, x0:x1]
    solid = np.empty_like(sub)
    cv2.rectangle(solid, (0, 0), (solid.shape[1], solid.shape[0]), colour, -1)   # 15x faster than numpy fill
    mixed = cv2.addWeighted(sub, 1.0 - alpha, solid, alpha, 0.0)
    cv2.copyTo(mixed, mask, sub)


def _fill_polygon(img: np.ndarray, poly: np.ndarray, colour, alpha: float) -> None:
    h, w = img.shape[:2]
    poly = np.asarray(poly, dtype=np.float64).reshape(-1, 2)
    if len(poly) < 3 or not np.isfinite(poly).all():
        return
    roi = _roi_of(poly, w, h)
    if roi is None:
        return
    x0, y0, x1, y1 = roi
    mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
    cv2.fillPoly(mask, [_ipts(poly - (x0, y0)).reshape(-1, 1, 2)], 255, lineType=cv2.LINE_8, shift=_SHIFT)
    _blend(img, roi, mask, colour, alpha)


def _fill_mask(img: np.ndarray, mask: np.ndarray, origin, colour, alpha: float) -> bool:
    """Blend a cropped boolean mask placed at ``origin`` (x0, y0); False when nothing of it is in the frame."""
    m = np.asarray(mask)
    if m.ndim != 2 or m.size == 0:
        return False
    h, w = img.shape[:2]
    ox, oy = int(origin[0]), int(origin[1])
    x0, y0 = max(ox, 0), max(oy, 0)
    x1, y1 = min(ox + m.shape[1], w), min(oy + m.shape[0], h)
    if x1 <= x0 or y1 <= y0:
        return False
    crop = m[y0 - oy:y1 - oy, x0 - ox:x1 - ox]
    crop = crop.view(np.uint8) if crop.dtype == bool else (crop != 0).view(np.uint8)
    _blend(img, (x0, y0, x1, y1), np.ascontiguousarray(crop), colour, alpha)
    return True


def _line(img, p, q, colour, thickness: int) -> None:
    a, b = _ipts(np.asarray(p, float)), _ipts(np.asarray(q, float))
    cv2.line(img, (int(a[0]), int(a[1])), (int(b[0]), int(b[1])), colour, thickness, cv2.LINE_AA, _SHIFT)


def _arrow(img, p, q, colour, thickness: int, head_px: float, outline: bool = True) -> None:
    """An arrow p -> q with a head of about ``head_px`` px, on a dark outline for contrast."""
    px, py, qx, qy = float(p[0]), float(p[1]), float(q[0]), float(q[1])
    length = math.hypot(qx - px, qy - py)
    if not math.isfinite(length) or length < 1.0:
        return
    tip = min(0.5, head_px / length)
    pa, pb = _fx(px, py), _fx(qx, qy)
    if outline:
        cv2.arrowedLine(img, pa, pb, (0, 0, 0), thickness + 2, cv2.LINE_AA, _SHIFT, tip)
    cv2.arrowedLine(img, pa, pb, colour, thickness, cv2.LINE_AA, _SHIFT, tip)


def _text_size(text: str, scale: float, thick: int) -> tuple[int, int, int]:
    (tw, th), base = cv2.getTextSize(text, _FONT, scale, thick)
    return tw, th, base


def _label(img, text: str, anchor, scale: float, fg, bg, placed: list | None = None, centre: bool = False,
           pad: int = 3) -> None:
    """A text label on a solid box, anchored at its bottom-left (or centred), kept inside the frame and,
    with ``placed`` (list of boxes already drawn), moved down/up until it overlaps none of them."""
    text = _ascii(text)
    if not text:
        return
    h, w = img.shape[:2]
    thick = max(1, int(round(scale * 2)))
    tw, th, base = _text_size(text, scale, thick)
    bw, bh = tw + 2 * pad, th + base + 2 * pad
    ax, ay = _ipt(anchor)
    x0 = ax - bw // 2 if centre else ax
    y0 = ay - bh // 2 if centre else ay - bh
    x0 = int(min(max(x0, 0), max(w - bw, 0)))
    y0 = int(min(max(y0, 0), max(h - bh, 0)))
    if placed is not None:
        for _ in range(12):
            hit = next((r for r in placed if x0 < r[2] and r[0] < x0 + bw and y0 < r[3] and r[1] < y0 + bh), None)
            if hit is None:
                break
            y0 = hit[3] + 1 if hit[3] + 1 + bh <= h else hit[1] - bh - 1
            y0 = int(min(max(y0, 0), max(h - bh, 0)))
        placed.append((x0, y0, x0 + bw, y0 + bh))
    cv2.rectangle(img, (x0, y0), (x0 + bw - 1, y0 + bh - 1), bg, -1)
    cv2.putText(img, text, (x0 + pad, y0 + pad + th), _FONT, scale, fg, thick, cv2.LINE_AA)


def _ink_for(bg) -> tuple[int, int, int]:
    b, g, r = (float(c) for c in bg)
    return (0, 0, 0) if (0.114 * b + 0.587 * g + 0.299 * r) > 140 else (255, 255, 255)


# ------------------------------------------------------------------------------------------- scene parts

def _finite_rows(a: np.ndarray) -> np.ndarray:
    return np.isfinite(a.reshape(len(a), -1)).all(axis=1)


def _match_detections(det_boxes: np.ndarray, trk_boxes: np.ndarray) -> np.ndarray:
    """For each detection the index of its track (or -1): Hungarian on centre distance, a match only when
    the centres lie within half the longer of the two lengths."""
    nd, nt = len(det_boxes), len(trk_boxes)
    out = np.full(nd, -1, dtype=np.int64)
    if nd == 0 or nt == 0:
        return out
    with np.errstate(invalid="ignore", over="ignore"):
        d = np.hypot(det_boxes[:, None, 0] - trk_boxes[None, :, 0], det_boxes[:, None, 1] - trk_boxes[None, :, 1])
        gate = 0.5 * np.maximum(det_boxes[:, None, 2], trk_boxes[None, :, 2])
        ok = np.isfinite(d) & (d <= gate)
    if not ok.any():
        return out
    from scipy.optimize import linear_sum_assignment

    cost = np.where(ok, d, 1e12)
    r, c = linear_sum_assignment(cost)
    good = ok[r, c]
    out[r[good]] = c[good]
    return out


def _hull_fits(hull, box: np.ndarray) -> bool:
    """Whether a track's hull (K, 2) px (that of its last matched mask) is usable at the box (5,): finite, at
    least 3 vertices, and its vertex mean within a quarter length of the box centre (a coasting track's hull
    stays behind at the last match)."""
    if hull is None:
        return False
    q = np.asarray(hull, dtype=np.float64).reshape(-1, 2)
    if len(q) < 3 or not np.isfinite(q).all():
        return False
    m = q.mean(axis=0)
    return float(np.hypot(m[0] - box[0], m[1] - box[1])) <= 0.25 * max(float(box[2]), 2.0)


def _class_name(classes: Optional[np.ndarray], i: int) -> str:
    if classes is None:
        return ""
    k = int(classes[i])
    return CLASSES[k] if 0 <= k < len(CLASSES) else ""


def _bow_aligned(boxes: np.ndarray, headings: Optional[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Boxes (N, 5) whose angle points to the bow where the heading is known, and that mask (N,)."""
    b = boxes.copy()
    if headings is None:
        return b, np.zeros(len(b), bool)
    hd = np.asarray(headings, np.float64)
    known = np.isfinite(hd)
    with np.errstate(invalid="ignore"):
        flip = known & (np.cos(np.where(known, hd, 0.0) - b[:, 4]) < 0)
    b[flip, 4] += np.pi
    return b, known


def _bow_marks(corners: np.ndarray) -> np.ndarray:
    """(N, 3, 2) px chevrons pointing to the front edge AB of each box (N, 4, 2): from 0.8 beam (at most 0.3
    length) behind A, through the middle of AB, to the same distance behind B."""
    with np.errstate(invalid="ignore", over="ignore"):
        return _bow_marks_unchecked(corners)


def _bow_marks_unchecked(corners: np.ndarray) -> np.ndarray:
    a, b, c, d = corners[:, 0], corners[:, 1], corners[:, 2], corners[:, 3]
    front = 0.5 * (a + b)
    axis = front - 0.5 * (c + d)
    length = np.hypot(axis[:, 0], axis[:, 1])
    beam = np.hypot(*(a - b).T)
    e = axis / np.maximum(length, 1e-9)[:, None]
    back = np.minimum(0.8 * beam, 0.3 * length)[:, None]
    return np.stack([a - e * back, front, b - e * back], axis=1)


def _draw_box(img, corners_fx: np.ndarray, colour, thickness: int, chevron_fx: np.ndarray | None) -> None:
    """Outline of a box (fixed-point corners A, B, C, D (4, 2)); with a fixed-point chevron (3, 2) the bow:
    a thicker front edge AB and the chevron."""
    cv2.polylines(img, [corners_fx.reshape(-1, 1, 2)], True, colour, thickness, cv2.LINE_AA, _SHIFT)
    if chevron_fx is None:
        return
    cv2.polylines(img, [chevron_fx.reshape(-1, 1, 2)], False, colour, thickness, cv2.LINE_AA, _SHIFT)
    a, b = corners_fx[0], corners_fx[1]
    cv2.line(img, (int(a[0]), int(a[1])), (int(b[0]), int(b[1])), colour, thickness + 2, cv2.LINE_AA, _SHIFT)


@dataclass
class _Pair:
    i: int
    j: int
    ttc: float
    low: float
    high: float
    contact: np.ndarray
    dcpa: float
    probability: float
    a: int
    b: int


def _collision_pairs(tracks: Tracks, centres_ok: np.ndarray, collisions: Collisions, style: DrawStyle
                     ) -> list[_Pair]:
    """The drawable pairs (ids matched to tracks with finite centres, 0 <= TTC <= horizon), by TTC."""
    m = len(collisions)
    if m == 0 or len(tracks) == 0:
        return []
    ids = tracks.ids
    order = np.argsort(ids, kind="stable")
    sid = ids[order]
    pr = collisions.pairs
    pos = np.clip(np.searchsorted(sid, pr), 0, len(sid) - 1)
    found = sid[pos] == pr
    idx = order[pos]
    ttc = collisions.ttc
    with np.errstate(invalid="ignore"):
        keep = found.all(axis=1) & ~np.isnan(ttc) & (ttc <= style.horizon_s)
    keep &= centres_ok[idx[:, 0]] & centres_ok[idx[:, 1]] & (idx[:, 0] != idx[:, 1])
    nanm = np.full(m, np.nan)
    low = collisions.ttc_low if collisions.ttc_low is not None else nanm
    high = collisions.ttc_high if collisions.ttc_high is not None else nanm
    dcpa = collisions.dcpa if collisions.dcpa is not None else nanm
    prob = collisions.probability if collisions.probability is not None else nanm
    contact = collisions.contact if collisions.contact is not None else np.full((m, 2), np.nan)
    out = []
    for k in np.flatnonzero(keep):
        i, j = int(idx[k, 0]), int(idx[k, 1])
        c = contact[k]
        if not np.isfinite(c).all():
            c = 0.5 * (tracks.boxes[i, :2] + tracks.boxes[j, :2])
        out.append(_Pair(i, j, max(float(ttc[k]), 0.0), float(low[k]), float(high[k]), np.asarray(c, float),
                         float(dcpa[k]), float(prob[k]), int(pr[k, 0]), int(pr[k, 1])))
    out.sort(key=lambda p: p.ttc)
    return out


def _label_anchor(box_a: np.ndarray, box_b: np.ndarray, contact: np.ndarray, scale: float) -> np.ndarray:
    """Centre of a pair's TTC label: beside the contact point, off the line joining the two vessels (on its
    upper side), far enough not to sit on the smaller vessel's hull."""
    d = box_b[:2] - box_a[:2]
    n = np.array([d[1], -d[0]])
    norm = float(np.hypot(*n))
    n = n / norm if norm > 1e-9 else np.array([0.0, -1.0])
    if n[1] > 0:
        n = -n
    off = 14.0 + 24.0 * scale + 0.5 * float(min(box_a[3], box_b[3]))
    return np.asarray(contact, float) + n * off


def _pair_dcpa(tracks: Tracks, p: _Pair) -> float:
    from ..ttc.cpa import cpa_pairs

    _, d = cpa_pairs(tracks.boxes[p.i, :2], tracks.boxes[p.j, :2], tracks.velocities[p.i], tracks.velocities[p.j])
    return float(d[0])


@lru_cache(maxsize=16)
def _colour_bar(style: DrawStyle, width: int, height: int) -> np.ndarray:
    """(height, width, 3) uint8 gradient: left end red_at_s, right end green_at_s."""
    t = np.linspace(style.red_at_s, style.green_at_s, width)
    row = ttc_colour(t, style)
    bar = np.repeat(row[None], height, axis=0)
    bar.setflags(write=False)
    return bar


def _font_scale(style: DrawStyle, height: int) -> float:
    """``style.font_scale`` for a 720-row frame, grown in proportion on taller frames (1080p: x1.5)."""
    return float(style.font_scale) * (max(1.0, height / 720.0) if style.scale_with_frame else 1.0)


def _hud_layout(lines: list[tuple[str, tuple]], style: DrawStyle, legend: bool, height: int) -> dict:
    scale = _font_scale(style, height)
    thick = max(1, int(round(scale * 2)))
    pad = max(4, int(10 * scale))
    tw_h = _text_size("Ag", scale, thick)
    line_h = tw_h[1] + tw_h[2] + pad // 2 + 2
    widths = [_text_size(_ascii(t), scale, thick)[0] for t, _ in lines]
    bar_w, bar_h = max(int(260 * scale / 0.5), 60), max(int(12 * scale / 0.5), 6)
    panel_w = max([bar_w + 2 * pad] + [tw + 2 * pad for tw in widths])
    panel_h = pad + line_h * len(lines) + (2 * line_h + bar_h if legend else 0) + pad // 2
    return dict(scale=scale, thick=thick, pad=pad, line_h=line_h, bar_w=bar_w, bar_h=bar_h, w=panel_w, h=panel_h)


def _hud_origin(img_w: int, img_h: int, pw: int, ph: int, points: np.ndarray) -> tuple[int, int]:
    """Top-left unless the panel would hide vessels or contact points (``points`` (K, 2) px): then the
    corner (top-right, bottom-left, bottom-right) that hides the fewest."""
    cands = [(0, 0), (max(img_w - pw, 0), 0), (0, max(img_h - ph, 0)), (max(img_w - pw, 0), max(img_h - ph, 0))]
    if len(points) == 0:
        return cands[0]
    hidden = [int(((points[:, 0] >= x) & (points[:, 0] < x + pw) & (points[:, 1] >= y)
                   & (points[:, 1] < y + ph)).sum()) for x, y in cands]
    return cands[int(np.argmin(hidden))]


def _draw_hud(img, lines: list[tuple[str, tuple]], style: DrawStyle, legend: bool, points: np.ndarray) -> None:
    """Translucent dark panel with text lines (text, colour) and the TTC colour bar, top-left unless that
    hides ``points`` (vessel corners and contact points)."""
    h, w = img.shape[:2]
    L = _hud_layout(lines, style, legend, h)
    scale, thick, pad, line_h, bar_w, bar_h = (L[k] for k in ("scale", "thick", "pad", "line_h", "bar_w", "bar_h"))
    ox, oy = _hud_origin(w, h, L["w"], L["h"], points)
    x1, y1 = min(w, ox + L["w"]), min(h, oy + L["h"])
    if x1 <= ox or y1 <= oy:
        return
    sub = img[oy:y1, ox:x1]
    cv2.convertScaleAbs(sub, dst=sub, alpha=0.35)             # darken in place: 35 % of the scene shows
    y = oy + pad
    light = (235, 235, 235)
    for text, colour in lines:
        y += line_h
        cv2.putText(img, _ascii(text), (ox + pad, y - pad // 2 - 2), _FONT, scale, colour, thick, cv2.LINE_AA)
    if not legend:
        return
    y += line_h
    cv2.putText(img, "arrow to contact: TTC (s)", (ox + pad, y - pad // 2 - 2), _FONT, scale, light, thick, cv2.LINE_AA)
    by0, bx0 = y + 2, ox + pad
    bx1, by1 = min(bx0 + bar_w, w), min(by0 + bar_h, h)
    if bx1 > bx0 and by1 > by0:
        img[by0:by1, bx0:bx1] = _colour_bar(style, bar_w, bar_h)[: by1 - by0, : bx1 - bx0]
    ty = by0 + bar_h + line_h - pad // 2 - 2
    s2 = scale * 0.9
    mid = f"{0.5 * (style.red_at_s + style.green_at_s):g}"
    for text, x in ((f"<={style.red_at_s:g}", bx0), (mid, bx0 + bar_w // 2 - _text_size(mid, s2, thick)[0] // 2),
                    (f">={style.green_at_s:g}", bx0 + bar_w - _text_size(f">={style.green_at_s:g}", s2, thick)[0])):
        cv2.putText(img, text, (x, ty), _FONT, s2, light, thick, cv2.LINE_AA)


# ------------------------------------------------------------------------------------------- the frame

def _as_bgr(image_bgr) -> np.ndarray:
    img = np.asarray(image_bgr)
    if img.dtype != np.uint8 or img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] not in (1, 3)) \
            or img.shape[0] == 0 or img.shape[1] == 0:
        raise ValueError(f"draw_frame: image must be H x W x 3 (or H x W) uint8, got {img.shape} {img.dtype}")
    if img.ndim == 2 or img.shape[2] == 1:
        return cv2.cvtColor(np.ascontiguousarray(img.reshape(img.shape[:2])), cv2.COLOR_GRAY2BGR)
    return np.array(img, copy=True, order="C")


def draw_frame(image_bgr: np.ndarray, *, detections: Optional[Detections] = None, tracks: Optional[Tracks] = None,
               collisions: Optional[Collisions] = None, time_s: float | None = None, gsd: float | None = None,
               style: DrawStyle = _DEFAULT, info: dict | None = None) -> np.ndarray:
    """A NEW annotated copy of ``image_bgr`` (H, W, 3) uint8 BGR (an H x W grey image is accepted).

    Draws, in this order: translucent instance fills (``detections.masks`` at ``mask_origins``, else their
    ``hulls``; a track with no matched detection mask uses its own hull, else its box polygon) in the track's
    palette colour (detections are matched to tracks by centre distance; unmatched ones are grey); rotated
    boxes with the bow marked where ``tracks.headings`` is known; velocity arrows to where each vessel will be
    in ``style.velocity_lookahead_s`` s; collision arrows from both vessels' centres to the predicted contact
    point (``collisions.contact``, else the centres' midpoint) coloured by :func:`ttc_colour` and thicker as
    TTC shrinks, for pairs with TTC <= ``style.horizon_s``, labelled at the contact point
    (:func:`format_ttc_label`, beside the point); id/class/speed labels (kept off small vessels, contact
    points and each other); the HUD (``time_s`` s, ``info`` key/values, the most urgent pairs by TTC with
    DCPA and probability) with the TTC colour bar, top-left unless that corner hides vessels or contact
    points (then the corner hiding the fewest).  ``gsd`` (m/px): speeds in knots and DCPA in metres.
    Raises ``ValueError`` (one line) only for an image that is not uint8 H x W x 3.
    """
    out = _as_bgr(image_bgr)
    h, w = out.shape[:2]
    alpha = float(np.clip(style.mask_alpha, 0.0, 1.0))
    scale = _font_scale(style, h)
    placed: list = []                  # label boxes already drawn (no overlaps)

    det = detections if detections is not None and len(detections) else None
    trk = tracks if tracks is not None and len(tracks) else None

    # --- tracks: which rows are drawable, their colours, bow-aligned corners
    if trk is not None:
        t_ok = _finite_rows(trk.boxes)
        c_ok = np.isfinite(trk.boxes[:, :2]).all(axis=1)
        t_col = track_colour(trk.ids)
        t_boxes, bow_known = _bow_aligned(np.where(t_ok[:, None], trk.boxes, 0.0), trk.headings)
        t_corners = box_corners(t_boxes)
    else:
        t_ok = c_ok = np.zeros(0, bool)

    # --- instance fills: detections first (matched to tracks for the colour), then tracks without a mask
    filled = np.zeros(len(trk) if trk is not None else 0, bool)
    if det is not None:
        d_ok = _finite_rows(det.boxes)
        match = np.full(len(det), -1, np.int64)
        if trk is not None:
            sel_d, sel_t = np.flatnonzero(d_ok), np.flatnonzero(t_ok)
            m = _match_detections(det.boxes[sel_d], trk.boxes[sel_t])
            match[sel_d[m >= 0]] = sel_t[m[m >= 0]]
        d_col = [tuple(int(c) for c in t_col[k]) if k >= 0 else (_UNMATCHED if trk is not None else
                 tuple(int(c) for c in PALETTE[i % len(PALETTE)])) for i, k in enumerate(match)]
        corners = box_corners(np.where(d_ok[:, None], det.boxes, 0.0))    # (D, 4, 2); rows not d_ok unused
        corners_fx = _ipts(corners)
        for i in range(len(det)):
            done = False
            if det.masks is not None and det.masks[i] is not None:
                origin = det.mask_origins[i] if det.mask_origins is not None else (0, 0)
                done = _fill_mask(out, det.masks[i], origin, d_col[i], alpha)
            elif det.hulls is not None and det.hulls[i] is not None:
                _fill_polygon(out, det.hulls[i], d_col[i], alpha)
                done = True
            elif d_ok[i] and match[i] < 0:      # a matched one is filled by its track (hull or box) below
                _fill_polygon(out, corners[i], d_col[i], alpha)
            if done and match[i] >= 0:
                filled[match[i]] = True
        if trk is None:                 # detections alone: their boxes and labels
            for i in np.flatnonzero(d_ok):
                _draw_box(out, corners_fx[i], d_col[i], style.box_thickness, None)
            if style.show_labels:
                for i in np.flatnonzero(d_ok):
                    text = " ".join(s for s in (_class_name(det.classes, i), f"{det.scores[i]:.2f}") if s)
                    top = corners[i][np.argmin(corners[i][:, 1])]
                    _label(out, text, top - (0, 4), scale, _ink_for(d_col[i]), d_col[i], placed)
        else:
            for i in np.flatnonzero(d_ok & (match < 0)):
                _draw_box(out, corners_fx[i], _UNMATCHED, 1, None)

    if trk is not None:
        for i in np.flatnonzero(t_ok & ~filled):
            col = tuple(int(c) for c in t_col[i])
            hull = trk.hulls[i] if trk.hulls is not None else None
            _fill_polygon(out, hull if _hull_fits(hull, trk.boxes[i]) else t_corners[i], col, alpha)

        # --- boxes and velocity arrows
        lost = np.zeros(len(trk), bool) if trk.status is None else np.array([s == "lost" for s in trk.status])
        tentative = np.zeros(len(trk), bool) if trk.status is None else np.array(
            [s == "tentative" for s in trk.status])
        t_fx = _ipts(np.where(t_ok[:, None, None], t_corners, 0.0))
        bow_ok = bow_known & t_ok & (trk.boxes[:, 2] >= 4)
        chev_fx = _ipts(np.where(bow_ok[:, None, None], _bow_marks(t_corners), 0.0))
        for i in np.flatnonzero(t_ok):
            col = tuple(int(c) for c in t_col[i])
            thick = 1 if (lost[i] or tentative[i]) else style.box_thickness
            _draw_box(out, t_fx[i], col, thick, chev_fx[i] if bow_ok[i] else None)
        v_ok = c_ok & np.isfinite(trk.velocities).all(axis=1)
        if style.show_velocity and np.isfinite(style.velocity_lookahead_s):
            with np.errstate(invalid="ignore", over="ignore"):
                ends = trk.boxes[:, :2] + trk.velocities * style.velocity_lookahead_s
            for i in np.flatnonzero(v_ok):
                _arrow(out, trk.boxes[i, :2], ends[i], (255, 255, 255), 1, 8.0, outline=False)

    # --- keep labels off small vessels (a label would hide them entirely)
    if trk is not None and style.show_labels and t_ok.any():
        lo_xy, hi_xy = t_corners[t_ok].min(axis=1), t_corners[t_ok].max(axis=1)
        small = (hi_xy - lo_xy).max(axis=1) < 80
        for (ax0, ay0), (ax1, ay1) in zip(lo_xy[small], hi_xy[small]):
            placed.append((int(max(ax0, -1)), int(max(ay0, -1)), int(min(ax1, w + 1)) + 1, int(min(ay1, h + 1)) + 1))

    # --- collision arrows and labels
    pairs = _collision_pairs(trk, c_ok, collisions, style) if (trk is not None and collisions is not None) else []
    if pairs:
        cols = ttc_colour(np.array([p.ttc for p in pairs]), style)
        urg = _urgency(np.array([p.ttc for p in pairs]), style)
        thin, thick_max = style.arrow_thickness
        for p, col, u in zip(reversed(pairs), cols[::-1], urg[::-1]):     # most urgent drawn last (on top)
            colour = tuple(int(c) for c in col)
            th0 = thin + (thick_max - thin) * float(u)
            r = int(round(th0)) + 2                                             # contact marker radius
            for k in (p.i, p.j):
                d = p.contact - trk.boxes[k, :2]
                length = float(np.hypot(d[0], d[1]))
                th = int(round(max(min(th0, length / 10.0), min(thin, th0))))     # short arrows stay slim
                if length > r + 2:                       # the head stops at the marker's rim, pointing at it
                    end = p.contact - d * ((r + 1) / length)
                    _arrow(out, trk.boxes[k, :2], end, colour, max(th, 1), 10.0 + 2.0 * th)
            th = r - 2
            cv2.circle(out, _ipt(p.contact), th + 2, (0, 0, 0), -1, cv2.LINE_AA)
            cv2.circle(out, _ipt(p.contact), th + 1, colour, -1, cv2.LINE_AA)
        for p in pairs:                     # contact points stay visible
            cx, cy = _ipt(p.contact)
            placed.append((cx - 7, cy - 7, cx + 8, cy + 8))
        for p, col in zip(pairs, cols):
            colour = tuple(int(c) for c in col)
            text = format_ttc_label(p.ttc, p.low, p.high)
            at = _label_anchor(trk.boxes[p.i], trk.boxes[p.j], p.contact, scale)
            _label(out, text, at, scale * 1.1, _ink_for(colour), colour, placed, centre=True)

    # --- per-vessel labels (after collision labels so those keep their place)
    if trk is not None and style.show_labels:
        for i in np.flatnonzero(t_ok):
            col = tuple(int(c) for c in t_col[i])
            parts = [f"#{int(trk.ids[i])}", _class_name(trk.classes, i)]
            if v_ok[i]:
                parts.append(format_speed(trk.velocities[i], gsd))
            if lost[i]:
                parts.append("(lost)")
            top = t_corners[i][np.argmin(t_corners[i][:, 1])]
            _label(out, " ".join(s for s in parts if s), top - (0, 4), scale, _ink_for(col), col, placed)

    # --- HUD
    if style.show_hud:
        lines: list[tuple[str, tuple]] = []
        if time_s is not None and np.isfinite(time_s):
            lines.append((f"t = {float(time_s):.2f} s", (255, 255, 255)))
        for k, v in (info or {}).items():
            if isinstance(v, float):
                v = f"{v:.3g}" if np.isfinite(v) else "-"
            lines.append((f"{k}: {v}", (220, 220, 220)))
        if pairs:
            lines.append((f"collision warnings ({len(pairs)}):", (255, 255, 255)))
            for p, col in list(zip(pairs, cols))[: max(0, int(style.hud_pairs))]:
                d = p.dcpa if np.isfinite(p.dcpa) else _pair_dcpa(trk, p)
                dist = format_distance(d, gsd, already_metres=collisions.dcpa is not None)
                text = f"#{p.a} x #{p.b}  {format_ttc_label(p.ttc, p.low, p.high)}"
                if dist:
                    text += f"  DCPA {dist}"
                if np.isfinite(p.probability):
                    text += f"  p={p.probability:.2f}"
                lines.append((text, tuple(int(c) for c in col)))
            if len(pairs) > style.hud_pairs:
                lines.append((f"... {len(pairs) - style.hud_pairs} more", (200, 200, 200)))
        elif trk is not None:
            lines.append(("no collision course", (0, 255, 0)))
        if trk is not None and style.show_legend and style.show_velocity and v_ok.any():
            lines.append((f"white arrow: position in {style.velocity_lookahead_s:g} s", (200, 200, 200)))
        if lines:
            pts = [t_corners[t_ok].reshape(-1, 2)] if trk is not None else [np.zeros((0, 2))]
            pts += [np.array([p.contact for p in pairs]).reshape(-1, 2)]
            _draw_hud(out, lines, style, style.show_legend and trk is not None, np.vstack(pts))
    return out
