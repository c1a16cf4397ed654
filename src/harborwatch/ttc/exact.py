"""Exact time to first contact of translating convex shapes, by separating axes, for all pairs at once.

Method (``reference/ttc-methods.md``, after D. Eberly, "Intersection of Convex Objects: The Method of
Separating Axes", section 6): hold shape i still and move shape j with ``w = v_j - v_i``.  On each candidate
axis ``d`` (the edge normals of both shapes; for boxes ``e_i, n_i, e_j, n_j``) the projections of the two
shapes overlap while ``|delta + s t| <= R`` with ``delta = d . (c_j - c_i)``, ``s = d . w`` and ``R`` the sum
of the two projected half-widths; that is an interval of t (all t when ``s = 0`` and ``|delta| <= R``, none
when ``s = 0`` and ``|delta| > R``).  First contact is the latest entry over the axes, valid when it is not
after the earliest exit and the exit is not in the past.

Conventions (also those of :mod:`harborwatch.ttc.result`):

* closed shapes: touching counts as contact; a gap of at most ``touch_tol_px`` (default 1e-9 px) counts as
  touching, so boxes sharing an edge have TTC 0 and a pair that grazes within the tolerance is a contact;
  the TTC is the time the gap closes to that tolerance (earlier than the exact touch by tol / speed, i.e.
  1e-10 s at 10 px/s);
* ``|s| <= 1e-12 |w|`` is treated as ``s = 0`` (motion parallel to that axis; no division);
* TTC 0 where the shapes overlap or touch now; ``inf`` where they never meet or only after ``horizon_s``;
* zero-size boxes are points or segments and work as such (axes come from the angle); sizes are taken by
  absolute value; the box angle need not be normalised;
* a vessel with any non-finite box value or velocity gives ``inf`` with every vessel; the diagonal is inf;
  no numpy warning is emitted.

Pairs that cannot meet within the horizon are pruned first by their bounding circles (a closed-form,
division-free test over all N x N pairs); the exact test runs only on the survivors (hulls also pass an
exact test of their axis-aligned bounding boxes first).

The functions are stateless.  Hysteresis against flicker of the "overlapping now" state (a pair that
touches in one frame and is 0.1 px apart in the next) belongs to the caller, which knows the previous
frame: e.g. recompute the pairs that touched last frame with a larger ``touch_tol_px`` (a release margin).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from harborwatch.geometry.boxes import box_axes, box_corners
from harborwatch.geometry.polygon import clip_convex, pad_polygons, polygon_centroid

from .result import TTCResult

__all__ = ["ttc_exact", "ttc_pairs", "ttc_polygons", "candidate_pairs", "sat_boxes", "sat_polygons", "TOUCH_TOL_PX"]

#: Gap (px) that still counts as touching.
TOUCH_TOL_PX = 1e-9
#: Axis speeds below this fraction of the relative speed count as zero.
_PARALLEL_REL = 1e-12

_TRIU_CACHE: dict[int, np.ndarray] = {}


def _triu_mask(n: int) -> np.ndarray:
    m = _TRIU_CACHE.get(n)
    if m is None:
        m = np.triu(np.ones((n, n), dtype=bool), 1)
        if n <= 4096:
            _TRIU_CACHE[n] = m
    return m


def check_inputs(boxes, velocities) -> tuple[np.ndarray, np.ndarray]:
    """``boxes`` as float (N, 5) and ``velocities`` as float (N, 2); empty inputs reshaped; one-line
    ``ValueError`` for any other shape.  Shared by every TTC method."""
    b = np.asarray(boxes, dtype=np.float64)
    v = np.asarray(velocities, dtype=np.float64)
    if b.size == 0:
        b = b.reshape(0, 5)
    if v.size == 0:
        v = v.reshape(0, 2)
    if b.ndim != 2 or b.shape[1] != 5:
        raise ValueError(f"boxes must have shape (N, 5), got {b.shape}")
    if v.shape != (len(b), 2):
        raise ValueError(f"velocities must have shape ({len(b)}, 2), got {v.shape}")
    return b, v


def candidate_pairs(centres, radii, velocities, horizon_s: float = np.inf,
                    tol_px: float = TOUCH_TOL_PX) -> tuple[np.ndarray, np.ndarray]:
    """Pairs ``(i, j)``, ``i < j``, whose bounding circles can touch at some ``t`` in ``[0, horizon_s]``.

    ``centres`` (N, 2) px, ``radii`` (N,) px, ``velocities`` (N, 2) px/s.  With relative position r,
    relative velocity w and S the sum of the radii (+ tol): the pair survives when ``|r| <= S`` now, or it is
    approaching (``r.w < 0``) with a closest approach ``|r x w| <= S |w|`` that either comes within the
    horizon (``-r.w <= horizon |w|^2``) or is already inside the circle at the horizon.  Division-free;
    non-finite rows never survive.  Returns two int64 arrays, sorted by i then j.

    Stage 1 tests ``|r x w| <= S |w|`` on all N x N pairs in float32 (about the centroid, in place; every
    pair that overlaps now passes it too), with S inflated by ``4e-6 x`` the extent of the scene + 1e-6 px,
    which covers float32 rounding, so the stage never drops a pair the float64 test keeps (scenes with
    coordinates, speeds or radii beyond 1e9 run this stage in float64).  Stage 2 applies
    the full test in float64 to the survivors only.

    >>> i, j = candidate_pairs(np.array([[0, 0], [10, 0], [0, 50]]), np.ones(3), np.array([[1, 0], [0, 0], [0, 0]]))
    >>> list(zip(i.tolist(), j.tolist()))
    [(0, 1)]
    """
    c = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
    rad = np.asarray(radii, dtype=np.float64).reshape(-1)
    v = np.asarray(velocities, dtype=np.float64).reshape(-1, 2)
    n = len(c)
    if n < 2:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    with np.errstate(invalid="ignore", over="ignore"):
        ok = np.isfinite(c).all(axis=1) & np.isfinite(v).all(axis=1) & np.isfinite(rad)
        if not ok.any():
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        ref = c[ok].mean(axis=0)
        local = c - ref
        slack = 4e-6 * float(np.abs(local[ok]).max()) + 1e-6
        # float32 is safe while every product stays far below its range; otherwise stay in float64.
        big = max(float(np.abs(local[ok]).max()), float(np.abs(v[ok]).max()), float(rad[ok].max()))
        dt = np.float32 if big < 1e9 else np.float64
        cc = local.astype(dt)
        vv = v.astype(dt)
        s = (rad * (1.0 + 1e-6) + (tol_px + slack)).astype(dt)
        # cross(r, w) for all pairs; rx[i, j] = x_i - x_j (the sign flips of r and w cancel).
        rx = np.subtract.outer(cc[:, 0], cc[:, 0])
        ry = np.subtract.outer(cc[:, 1], cc[:, 1])
        wx = np.subtract.outer(vv[:, 0], vv[:, 0])
        wy = np.subtract.outer(vv[:, 1], vv[:, 1])
        cr = np.multiply(rx, wy, out=rx)
        ry *= wx
        cr -= ry
        cr *= cr
        wx *= wx
        wy *= wy
        wx += wy  # |w|^2
        ss = np.add.outer(s, s, out=ry)
        ss *= ss
        wx *= ss  # S^2 |w|^2
        keep = np.less_equal(cr, wx)
        keep &= _triu_mask(n)
        flat = np.flatnonzero(keep)
        i, j = np.divmod(flat, n)
        # Stage 2, float64, survivors only: overlapping now, or approaching and within the horizon.
        r = c[j] - c[i]
        w = v[j] - v[i]
        s2 = (rad[i] + rad[j] + tol_px) ** 2
        rr = np.einsum("pk,pk->p", r, r)
        rw = np.einsum("pk,pk->p", r, w)
        ww = np.einsum("pk,pk->p", w, w)
        cr2 = (r[:, 0] * w[:, 1] - r[:, 1] * w[:, 0]) ** 2
        closing = (rw < 0) & (cr2 <= s2 * ww)
        if np.isfinite(horizon_s):
            h = float(horizon_s)
            e = r + h * w
            closing &= (-rw <= h * ww) | (np.einsum("pk,pk->p", e, e) <= s2)
        sel = (rr <= s2) | closing
    return i[sel].astype(np.int64), j[sel].astype(np.int64)


def sat_boxes(bi: np.ndarray, bj: np.ndarray, vi: np.ndarray, vj: np.ndarray,
              tol_px: float = TOUCH_TOL_PX) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Separating-axis entry/exit times for box pairs, row by row.

    ``bi``, ``bj`` (P, 5) boxes px/rad, ``vi``, ``vj`` (P, 2) px/s.  Returns ``(t_enter (P,), t_leave (P,),
    axis (P,))``: the shapes overlap exactly for t in ``[t_enter, t_leave]`` (t_enter > t_leave: never;
    -inf/inf: always); ``axis`` in 0..3 is the axis that entered last (``e_i, n_i, e_j, n_j``).  Non-finite
    rows give NaN times.  Times are in seconds from now and may be negative (contact in the past).

    >>> te, tl, ax = sat_boxes(np.array([[0, 0, 10, 4, 0.0]]), np.array([[30, 0, 10, 4, 0.0]]),
    ...                        np.zeros((1, 2)), np.array([[-10.0, 0]]))
    >>> te.round(6).tolist(), tl.round(6).tolist(), ax.tolist()
    ([2.0], [4.0], [0])
    """
    axes, delta, radius = box_pair_axes(bi, bj, tol_px)
    w = vj - vi
    s = axes[..., 0] * w[:, 0:1] + axes[..., 1] * w[:, 1:2]
    return _intervals(delta, s, radius, np.hypot(w[:, 0], w[:, 1]))


def box_pair_axes(bi: np.ndarray, bj: np.ndarray, tol_px: float = TOUCH_TOL_PX):
    """The four separating axes of box pairs and the geometry on them, row by row.

    ``bi``, ``bj`` (P, 5).  Returns ``axes (P, 4, 2)`` = ``e_i, n_i, e_j, n_j`` (unit), ``delta (P, 4)`` the
    centre offset ``c_j - c_i`` on each axis (px) and ``radius (P, 4)`` the sum of the projected half-widths
    plus ``tol_px``.  The pair overlaps at time t iff ``|delta + (axes . w) t| <= radius`` on all four.

    >>> axes, delta, radius = box_pair_axes(np.array([[0, 0, 10, 4, 0.0]]), np.array([[30, 0, 10, 4, 0.0]]), 0.0)
    >>> delta.round(6).tolist(), radius.round(6).tolist()
    ([[30.0, 0.0, 30.0, 0.0]], [[10.0, 4.0, 10.0, 4.0]])
    """
    with np.errstate(invalid="ignore", over="ignore"):
        ai, aj = bi[:, 4], bj[:, 4]
        ci, si = np.cos(ai), np.sin(ai)
        cj, sj = np.cos(aj), np.sin(aj)
        hli, hwi = 0.5 * np.abs(bi[:, 2]), 0.5 * np.abs(bi[:, 3])
        hlj, hwj = 0.5 * np.abs(bj[:, 2]), 0.5 * np.abs(bj[:, 3])
        cd = np.abs(ci * cj + si * sj)  # |cos(aj - ai)|
        sd = np.abs(ci * sj - si * cj)  # |sin(aj - ai)|
        rx, ry = bj[:, 0] - bi[:, 0], bj[:, 1] - bi[:, 1]
        ax = np.stack([ci, -si, cj, -sj], axis=1)
        ay = np.stack([si, ci, sj, cj], axis=1)
        delta = ax * rx[:, None] + ay * ry[:, None]
        radius = np.stack([
            hli + hlj * cd + hwj * sd,
            hwi + hlj * sd + hwj * cd,
            hlj + hli * cd + hwi * sd,
            hwj + hli * sd + hwi * cd,
        ], axis=1) + tol_px
    return np.stack([ax, ay], axis=-1), delta, radius


def _intervals(delta: np.ndarray, s: np.ndarray, radius: np.ndarray, wnorm: np.ndarray,
               valid: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-axis overlap intervals of ``|delta + s t| <= radius`` combined over axes (the last axis).

    ``delta``, ``radius`` broadcast against ``s`` (..., A); ``wnorm`` (...,) the relative speed.
    """
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        moving = np.abs(s) > _PARALLEL_REL * wnorm[..., None]
        inv = np.divide(1.0, s, out=np.zeros_like(s), where=moving)
        t1 = (-radius - delta) * inv
        t2 = (radius - delta) * inv
        inside = np.abs(delta) <= radius
        enter = np.where(moving, np.minimum(t1, t2), np.where(inside, -np.inf, np.inf))
        leave = np.where(moving, np.maximum(t1, t2), np.where(inside, np.inf, -np.inf))
        if valid is not None:
            enter = np.where(valid, enter, -np.inf)
            leave = np.where(valid, leave, np.inf)
        axis = np.argmax(np.where(np.isnan(enter), -np.inf, enter), axis=-1)
        t_enter = np.max(enter, axis=-1)
        t_leave = np.min(leave, axis=-1)
    return t_enter, t_leave, axis


def _first_contact(t_enter: np.ndarray, t_leave: np.ndarray, horizon_s: float) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        hit = (t_enter <= t_leave) & (t_leave >= 0) & (t_enter <= horizon_s)
        return np.where(hit, np.maximum(t_enter, 0.0), np.inf)


def ttc_pairs(boxes_a, boxes_b, velocities_a, velocities_b, horizon_s: float = np.inf,
              touch_tol_px: float = TOUCH_TOL_PX) -> np.ndarray:
    """Exact TTC (P,) seconds of box pairs given row by row (no pruning): (P, 5), (P, 5), (P, 2), (P, 2).

    Same conventions as :func:`ttc_exact` (inf: no contact within the horizon or non-finite input; 0:
    touching now).  Used for many independent pairs, e.g. velocity samples in :mod:`.uncertainty`.

    >>> ttc_pairs([[0, 0, 10, 4, 0]], [[30, 0, 10, 4, 0]], [[5.0, 0]], [[-5.0, 0]]).round(6).tolist()
    [2.0]
    """
    a = np.asarray(boxes_a, dtype=np.float64).reshape(-1, 5)
    b = np.asarray(boxes_b, dtype=np.float64).reshape(-1, 5)
    va = np.asarray(velocities_a, dtype=np.float64).reshape(-1, 2)
    vb = np.asarray(velocities_b, dtype=np.float64).reshape(-1, 2)
    if not (len(a) == len(b) == len(va) == len(vb)):
        raise ValueError(f"ttc_pairs needs equal row counts, got {len(a)}, {len(b)}, {len(va)}, {len(vb)}")
    if len(a) == 0:
        return np.zeros(0)
    t_enter, t_leave, _ = sat_boxes(a, b, va, vb, touch_tol_px)
    with np.errstate(invalid="ignore"):
        finite = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
        finite &= np.isfinite(va).all(axis=1) & np.isfinite(vb).all(axis=1)
    return np.where(finite, _first_contact(t_enter, t_leave, horizon_s), np.inf)


def ttc_exact(boxes, velocities, horizon_s: float = np.inf, return_details: bool = False,
              touch_tol_px: float = TOUCH_TOL_PX):
    """Exact TTC matrix of translating oriented boxes.

    ``boxes`` (N, 5) ``(cx, cy, length, beam, angle)`` px/rad, ``velocities`` (N, 2) px/s, ``horizon_s``
    seconds (contacts later than this are inf; also prunes).  Returns the (N, N) float64 TTC matrix in
    seconds, or with ``return_details`` a :class:`~harborwatch.ttc.result.TTCResult` (contact point, which
    corner meets which side).  Conventions in the module docstring.

    >>> b = np.array([[0, 0, 10, 4, 0], [30, 0, 10, 4, 0]], float)
    >>> ttc_exact(b, np.array([[5.0, 0], [-5.0, 0]])).round(6).tolist()
    [[inf, 2.0], [2.0, inf]]
    """
    b, v = check_inputs(boxes, velocities)
    n = len(b)
    out = np.full((n, n), np.inf)
    with np.errstate(invalid="ignore", over="ignore"):
        finite = np.isfinite(b).all(axis=1) & np.isfinite(v).all(axis=1)
        radii = np.where(finite, 0.5 * np.hypot(b[:, 2], b[:, 3]), np.nan)
    i, j = candidate_pairs(np.where(finite[:, None], b[:, :2], np.nan), radii, v, horizon_s, touch_tol_px)
    if len(i):
        t_enter, t_leave, axis = sat_boxes(b[i], b[j], v[i], v[j], touch_tol_px)
        t = _first_contact(t_enter, t_leave, horizon_s)
        out[i, j] = t
        out[j, i] = t
    if not return_details:
        return out
    res = TTCResult.empty(n, "exact")
    res.ttc = out
    if len(i):
        hit = np.isfinite(t)
        ii, jj, tt, kk = i[hit], j[hit], t[hit], axis[hit]
        corners = box_corners(b)
        _fill_details(res, ii, jj, tt, corners, np.full(n, 4), v, kk < 2, _box_axis_vectors(b, ii, jj, kk))
    return res


def _box_axis_vectors(b: np.ndarray, ii: np.ndarray, jj: np.ndarray, kk: np.ndarray) -> np.ndarray:
    owner = np.where(kk < 2, ii, jj)
    e, nrm = box_axes(b[owner, 4])
    return np.where((kk % 2 == 0)[:, None], e, nrm)


def _fill_details(res: TTCResult, ii, jj, tt, verts: np.ndarray, counts: np.ndarray, v: np.ndarray,
                  owner_is_i: np.ndarray, axis_vec: np.ndarray) -> None:
    """Contact point and features for contact pairs (i, j) at times tt, written symmetrically into res."""
    if len(ii) == 0:
        return
    now = tt == 0
    # Overlapping now: the centroid of the overlap.
    if now.any():
        a, c = verts[ii[now]], verts[jj[now]]
        ref = a[:, :1, :]
        poly, cnt = clip_convex(a - ref, c - ref)
        cen = polygon_centroid(poly) + ref[:, 0, :]
        fallback = 0.5 * (a.mean(axis=1) + c.mean(axis=1))
        cen = np.where((cnt > 0)[:, None], cen, fallback)
        res.contact[ii[now], jj[now]] = cen
        res.contact[jj[now], ii[now]] = cen
    later = ~now
    if not later.any():
        return
    i, j, t = ii[later], jj[later], tt[later]
    oi = owner_is_i[later]
    owner = np.where(oi, i, j)
    other = np.where(oi, j, i)
    po = verts[owner] + (v[owner] * t[:, None])[:, None, :]
    px = verts[other] + (v[other] * t[:, None])[:, None, :]
    ko, kx = counts[owner], counts[other]
    u = axis_vec[later]
    # Orient u from owner to other.
    ref = po[:, 0, :]
    side_sign = np.sign(np.einsum("pk,pk->p", px.mean(axis=1) - po.mean(axis=1), u))
    u = u * np.where(side_sign == 0, 1.0, side_sign)[:, None]
    tan = np.column_stack([-u[:, 1], u[:, 0]])
    k_ar = np.arange(po.shape[1])
    k_ax = np.arange(px.shape[1])
    valid_o = k_ar[None, :] < ko[:, None]
    valid_x = k_ax[None, :] < kx[:, None]
    proj_o = np.einsum("pkd,pd->pk", po - ref[:, None, :], u)
    proj_x = np.einsum("pkd,pd->pk", px - ref[:, None, :], u)
    top_o = np.max(np.where(valid_o, proj_o, -np.inf), axis=1)
    bot_x = np.min(np.where(valid_x, proj_x, np.inf), axis=1)
    scale = 1.0 + np.abs(proj_o).max(axis=1) + np.abs(proj_x).max(axis=1)
    tol = 1e-9 * scale
    sup_o = valid_o & (proj_o >= top_o[:, None] - tol[:, None])
    sup_x = valid_x & (proj_x <= bot_x[:, None] + tol[:, None])
    to = np.einsum("pkd,pd->pk", po - ref[:, None, :], tan)
    tx = np.einsum("pkd,pd->pk", px - ref[:, None, :], tan)
    lo_o = np.min(np.where(sup_o, to, np.inf), axis=1)
    hi_o = np.max(np.where(sup_o, to, -np.inf), axis=1)
    lo_x = np.min(np.where(sup_x, tx, np.inf), axis=1)
    hi_x = np.max(np.where(sup_x, tx, -np.inf), axis=1)
    seg_o = (hi_o - lo_o) > tol
    seg_x = (hi_x - lo_x) > tol
    vo = np.argmax(np.where(valid_o, proj_o, -np.inf), axis=1)
    vx = np.argmin(np.where(valid_x, proj_x, np.inf), axis=1)
    # Contact point on the support line of the owner: midpoint of the shared part along the tangent.
    lo = np.maximum(lo_o, lo_x)
    hi = np.minimum(hi_o, hi_x)
    mid = np.where(lo <= hi, 0.5 * (lo + hi), 0.5 * (np.clip(lo_x, lo_o, hi_o) + np.clip(hi_x, lo_o, hi_o)))
    contact = ref + mid[:, None] * tan + top_o[:, None] * u

    def edge_of(sup, valid, cnt, proj_t):
        # Edge k from vertex k to vertex k+1 (mod count) with both ends in the support set.
        k = np.arange(sup.shape[1])[None, :]
        nxt = np.where(k + 1 < cnt[:, None], k + 1, 0)
        both = sup & np.take_along_axis(sup, nxt, axis=1) & valid & (k < cnt[:, None])
        # Prefer the edge with distinct ends (skip zero-length repeats).
        dist = np.abs(np.take_along_axis(proj_t, nxt, axis=1) - proj_t)
        score = np.where(both, dist, -1.0)
        return np.argmax(score, axis=1)

    e_o = edge_of(sup_o, valid_o, ko, to)
    e_x = edge_of(sup_x, valid_x, kx, tx)

    # Vertex-vertex: owner's edge at vo that is most perpendicular to u.
    def adjacent_edge(verts_, vi, cnt):
        prev = np.where(vi - 1 >= 0, vi - 1, cnt - 1)
        nxt = np.where(vi + 1 < cnt, vi + 1, 0)
        p0 = np.take_along_axis(verts_, vi[:, None, None].repeat(2, 2), 1)[:, 0]
        pn = np.take_along_axis(verts_, nxt[:, None, None].repeat(2, 2), 1)[:, 0]
        pp = np.take_along_axis(verts_, prev[:, None, None].repeat(2, 2), 1)[:, 0]
        dn, dp = pn - p0, p0 - pp
        cn = np.abs(np.einsum("pk,pk->p", dn, u)) / np.maximum(np.hypot(dn[:, 0], dn[:, 1]), 1e-300)
        cp = np.abs(np.einsum("pk,pk->p", dp, u)) / np.maximum(np.hypot(dp[:, 0], dp[:, 1]), 1e-300)
        return np.where(cn <= cp, vi, prev)

    corner_of = np.where(seg_x, np.where(seg_o, -1, owner), other)
    corner = np.where(seg_x, np.where(seg_o, -1, vo), vx)
    side_of = np.where(seg_o | ~seg_x, owner, other)
    side = np.where(seg_o, e_o, np.where(seg_x, e_x, adjacent_edge(po, vo, ko)))
    contact = np.where((~seg_x)[:, None], px[np.arange(len(vx)), vx],
                       np.where((~seg_o)[:, None], po[np.arange(len(vo)), vo], contact))
    for name, val in (("corner_of", corner_of), ("corner", corner), ("side_of", side_of), ("side", side)):
        arr = getattr(res, name)
        arr[i, j] = val
        arr[j, i] = val
    res.contact[i, j] = contact
    res.contact[j, i] = contact


def sat_polygons(pi: np.ndarray, ki: np.ndarray, pj: np.ndarray, kj: np.ndarray, w: np.ndarray,
                 tol_px: float = TOUCH_TOL_PX) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Separating-axis entry/exit times for convex polygon pairs, row by row.

    ``pi`` (P, K, 2), ``pj`` (P, M, 2) padded polygons px (vertex counts ``ki``, ``kj``), ``w`` (P, 2) the
    velocity of j relative to i, px/s.  Axes: every edge normal of both polygons plus the x and y axes
    (which complete the set for points and segments).  Returns ``(t_enter, t_leave, axis, axis_vectors)``;
    ``axis`` < K means an edge normal of polygon i, ``axis_vectors`` (P, 2) the unit axis that entered last.

    >>> sq = np.array([[[0, 0], [2, 0], [2, 2], [0, 2]]], float)
    >>> te, tl, ax, vec = sat_polygons(sq, np.array([4]), sq + [10, 0], np.array([4]), np.array([[-2.0, 0]]))
    >>> float(te[0].round(6)), float(tl[0].round(6))
    (4.0, 6.0)
    """
    p_count, k, m = pi.shape[0], pi.shape[1], pj.shape[1]
    ref = pi[:, :1, :]
    a = pi - ref
    b = pj - ref

    def normals(poly, cnt):
        kk = np.arange(poly.shape[1])[None, :]
        nxt = np.where(kk + 1 < cnt[:, None], kk + 1, 0)
        q = np.take_along_axis(poly, nxt[..., None].repeat(2, 2), axis=1)
        e = q - poly
        ln = np.hypot(e[..., 0], e[..., 1])
        scale = 1.0 + np.abs(poly).max(axis=(1, 2))
        ok = (ln > 1e-12 * scale[:, None]) & (kk < cnt[:, None])
        safe = np.where(ok, ln, 1.0)
        nrm = np.stack([-e[..., 1] / safe, e[..., 0] / safe], axis=-1)
        return np.where(ok[..., None], nrm, 0.0), ok

    with np.errstate(invalid="ignore", over="ignore"):
        na, oka = normals(a, ki)
        nb, okb = normals(b, kj)
        xy = np.broadcast_to(np.array([[1.0, 0.0], [0.0, 1.0]]), (p_count, 2, 2))
        axes = np.concatenate([na, nb, xy], axis=1)  # (P, K+M+2, 2)
        ok = np.concatenate([oka, okb, np.ones((p_count, 2), bool)], axis=1)
        # Repeat each polygon's last vertex over its padding, so plain min/max ignore the padding.
        ia = np.minimum(np.arange(k)[None, :], np.maximum(ki - 1, 0)[:, None])
        ib = np.minimum(np.arange(m)[None, :], np.maximum(kj - 1, 0)[:, None])
        a = np.take_along_axis(a, ia[..., None], axis=1)
        b = np.take_along_axis(b, ib[..., None], axis=1)
        pa = axes @ np.swapaxes(a, 1, 2)
        pb = axes @ np.swapaxes(b, 1, 2)
        amin, amax = pa.min(axis=2), pa.max(axis=2)
        bmin, bmax = pb.min(axis=2), pb.max(axis=2)
        centre_a, half_a = 0.5 * (amin + amax), 0.5 * (amax - amin)
        centre_b, half_b = 0.5 * (bmin + bmax), 0.5 * (bmax - bmin)
        delta = centre_b - centre_a
        radius = half_a + half_b + tol_px
        s = np.einsum("pad,pd->pa", axes, w)
        t_enter, t_leave, axis = _intervals(delta, s, radius, np.hypot(w[:, 0], w[:, 1]), ok)
    vec = axes[np.arange(p_count), axis]
    return t_enter, t_leave, axis, vec


def ttc_polygons(hulls: Sequence[np.ndarray], velocities, horizon_s: float = np.inf,
                 return_details: bool = False, touch_tol_px: float = TOUCH_TOL_PX):
    """Exact TTC matrix of translating convex polygons (e.g. mask hulls) with any vertex counts.

    ``hulls`` N arrays (K_i, 2) px, convex, either orientation (a point or a segment is fine; an empty or
    non-finite hull gives inf), ``velocities`` (N, 2) px/s.  Same return convention and tolerances as
    :func:`ttc_exact`; in the details ``corner`` is a vertex index and ``side`` the edge from vertex k to k+1.

    >>> sq = np.array([[0, 0], [2, 0], [2, 2], [0, 2]], float)
    >>> ttc_polygons([sq, sq + [10, 0]], np.array([[1.0, 0], [0, 0]])).round(6).tolist()
    [[inf, 8.0], [8.0, inf]]
    """
    v = np.asarray(velocities, dtype=np.float64)
    n = len(hulls)
    if v.size == 0:
        v = v.reshape(0, 2)
    if v.shape != (n, 2):
        raise ValueError(f"velocities must have shape ({n}, 2), got {v.shape}")
    polys, counts = pad_polygons(list(hulls))
    out = np.full((n, n), np.inf)
    res = TTCResult.empty(n, "exact") if return_details else None
    if n < 2:
        return res if return_details else out
    with np.errstate(invalid="ignore"):
        finite = (counts > 0) & np.isfinite(polys).all(axis=(1, 2)) & np.isfinite(v).all(axis=1)
        safe = np.where(finite[:, None, None], polys, 0.0)
        lo, hi = safe.min(axis=1), safe.max(axis=1)
        centre = 0.5 * (lo + hi)
        radius = np.sqrt(np.max(np.sum((safe - centre[:, None, :]) ** 2, axis=2), axis=1))
    centre = np.where(finite[:, None], centre, np.nan)
    i, j = candidate_pairs(centre, radius, v, horizon_s, touch_tol_px)
    if len(i):
        # Each hull lies in its axis-aligned bounding box, so hulls can only touch where those boxes do
        # (and not earlier): a cheap exact box test drops most of the remaining pairs.
        aabb = np.column_stack([centre, hi - lo, np.zeros(n)])
        te, tl, _ = sat_boxes(aabb[i], aabb[j], v[i], v[j], touch_tol_px)
        may = np.isfinite(_first_contact(te, tl, horizon_s))
        i, j = i[may], j[may]
    if len(i):
        t_enter, t_leave, axis, vec = sat_polygons(polys[i], counts[i], polys[j], counts[j], v[j] - v[i],
                                                   touch_tol_px)
        t = _first_contact(t_enter, t_leave, horizon_s)
        out[i, j] = t
        out[j, i] = t
    if not return_details:
        return out
    res.ttc = out
    if len(i):
        hit = np.isfinite(t)
        k = polys.shape[1]
        owner_is_i = axis[hit] < k
        # x/y axes (>= 2K) only decide for degenerate shapes; attribute them to i.
        owner_is_i = owner_is_i | (axis[hit] >= 2 * k)
        _fill_details(res, i[hit], j[hit], t[hit], polys, counts, v, owner_is_i, vec[hit])
    return res
