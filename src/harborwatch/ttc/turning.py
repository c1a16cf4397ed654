"""First contact of vessels turning at constant rates, by a bracketed root search on the separating distance.

Motion model: vessel k keeps its speed and turns at ``omega_k`` rad/s (positive from image +x towards +y,
i.e. clockwise on screen: a turn to starboard); its velocity is ``R(omega t) v_k`` and its centre
``c_k + t (S(x) v_k + Q(x) v_k^perp)`` with ``x = omega t``, ``S = sin x / x``, ``Q = (1 - cos x) / x`` and
``v^perp = (-v_y, v_x)`` (exact for every x, including 0).  The hull turns with the velocity about the centre.

Separating distance: ``f(t)`` = the largest gap over the separating axes of the two shapes at time t (the
edge normals of both; for boxes e_i, n_i, e_j, n_j), minus the touch tolerance: positive iff separated, and
never more than the true distance.  The true distance changes at most at ``L = sum_k |v_k| + |omega_k|
rho_k`` px/s (rho_k the shape's radius about its centre), so nothing can touch before ``t + f(t) / L``.
The search advances by ``max(f / L, h_min)`` (``h_min = horizon / min_steps``) until ``f <= 0``, which gives
a bracket ``[separated, touching]``, then bisects it to ``1e-12`` s.  Contacts that begin and end within
``h_min`` (extreme grazing) can be missed; everything else is found.  With zero turn rates the result
equals the exact translating TTC (tested to 1e-6 s).

Pairs are pruned first: over the horizon each shape stays within ``rho_k + |v_k| horizon`` of its start.
"""

from __future__ import annotations

import numpy as np

from harborwatch.geometry.polygon import pad_polygons

from .exact import TOUCH_TOL_PX, _triu_mask, box_pair_axes

__all__ = ["ttc_turning", "turning_pose"]


def turning_pose(centres, velocities, turn_rates, t) -> tuple[np.ndarray, np.ndarray]:
    """Centre (P, 2) px and heading change (P,) rad after ``t`` (P,) s at constant speed and turn rate.

    >>> c, a = turning_pose(np.zeros((1, 2)), np.array([[1.0, 0.0]]), np.array([np.pi / 2]), np.array([1.0]))
    >>> c.round(6).tolist(), a.round(6).tolist()  # a quarter circle of radius 2/pi, turning towards +y
    ([[0.63662, 0.63662]], [1.570796])
    """
    c = np.asarray(centres, np.float64)
    v = np.asarray(velocities, np.float64)
    w = np.asarray(turn_rates, np.float64)
    t = np.asarray(t, np.float64)
    x = w * t
    s = np.sinc(x / np.pi)
    q = 0.5 * x * np.sinc(x / (2 * np.pi)) ** 2
    perp = np.column_stack([-v[:, 1], v[:, 0]])
    return c + t[:, None] * (s[:, None] * v + q[:, None] * perp), x


def _rotate(rel: np.ndarray, ang: np.ndarray) -> np.ndarray:
    c, s = np.cos(ang)[:, None], np.sin(ang)[:, None]
    return np.stack([c * rel[..., 0] - s * rel[..., 1], s * rel[..., 0] + c * rel[..., 1]], axis=-1)


def _box_separation(bi: np.ndarray, bj: np.ndarray, tol: float) -> np.ndarray:
    _, delta, radius = box_pair_axes(bi, bj, tol)
    return np.max(np.abs(delta) - radius, axis=1)


def _polygon_separation(pa: np.ndarray, ka: np.ndarray, pb: np.ndarray, kb: np.ndarray, tol: float) -> np.ndarray:
    """Largest signed gap over the edge normals of both polygons and the x, y axes (P,), minus tol."""
    p = len(pa)
    ref = pa[:, :1, :]
    a, b = pa - ref, pb - ref

    def normals(poly, cnt):
        kk = np.arange(poly.shape[1])[None, :]
        nxt = np.where(kk + 1 < cnt[:, None], kk + 1, 0)
        e = np.take_along_axis(poly, nxt[..., None].repeat(2, 2), axis=1) - poly
        ln = np.hypot(e[..., 0], e[..., 1])
        ok = (ln > 1e-12 * (1.0 + np.abs(poly).max(axis=(1, 2)))[:, None]) & (kk < cnt[:, None])
        safe = np.where(ok, ln, 1.0)
        return np.where(ok[..., None], np.stack([-e[..., 1] / safe, e[..., 0] / safe], -1), 0.0), ok

    na, oka = normals(a, ka)
    nb, okb = normals(b, kb)
    axes = np.concatenate([na, nb, np.broadcast_to(np.eye(2), (p, 2, 2))], axis=1)
    ok = np.concatenate([oka, okb, np.ones((p, 2), bool)], axis=1)
    # Repeat each polygon's last vertex over its padding, so plain min/max ignore the padding.
    ia = np.minimum(np.arange(a.shape[1])[None, :], np.maximum(ka - 1, 0)[:, None])
    ib = np.minimum(np.arange(b.shape[1])[None, :], np.maximum(kb - 1, 0)[:, None])
    pa_ = axes @ np.swapaxes(np.take_along_axis(a, ia[..., None], axis=1), 1, 2)
    pb_ = axes @ np.swapaxes(np.take_along_axis(b, ib[..., None], axis=1), 1, 2)
    amin, amax = pa_.min(axis=2), pa_.max(axis=2)
    bmin, bmax = pb_.min(axis=2), pb_.max(axis=2)
    gap = np.maximum(bmin - amax, amin - bmax)
    return np.max(np.where(ok, gap, -np.inf), axis=1) - tol


def ttc_turning(shapes, velocities, turn_rates, horizon_s: float = 60.0, centres=None,
                min_steps: int = 2000, touch_tol_px: float = TOUCH_TOL_PX) -> np.ndarray:
    """TTC matrix (N, N) seconds of vessels moving at constant speed and constant turn rate.

    ``shapes``: boxes (N, 5) px/rad, or N convex hulls (K_i, 2) px; ``velocities`` (N, 2) px/s now;
    ``turn_rates`` (N,) rad/s (positive turns from +x towards +y, clockwise on screen); ``horizon_s`` finite
    s (the search covers [0, horizon]); ``centres`` (N, 2) px the pivot of each hull (default: the middle of
    its bounding box; boxes turn about their centre).  ``min_steps`` sets ``h_min = horizon / min_steps``.
    Same conventions as :func:`harborwatch.ttc.ttc_matrix` (inf: no contact within the horizon; 0: touching
    now; diagonal inf; non-finite input inf).  With all turn rates 0 it equals the exact TTC.

    >>> b = np.array([[0, 0, 10, 4, 0], [30, 0, 10, 4, 0]], float)
    >>> round(float(ttc_turning(b, np.array([[5.0, 0], [-5.0, 0]]), np.zeros(2))[0, 1]), 6)
    2.0
    """
    if not (np.isfinite(horizon_s) and horizon_s > 0):
        raise ValueError(f"ttc_turning needs a finite positive horizon_s, got {horizon_s}")
    is_boxes = isinstance(shapes, np.ndarray) and shapes.ndim == 2 and shapes.shape[1] == 5
    if is_boxes:
        boxes = np.asarray(shapes, np.float64)
        n = len(boxes)
        cen = boxes[:, :2]
        with np.errstate(invalid="ignore"):
            rho = 0.5 * np.hypot(boxes[:, 2], boxes[:, 3])
        shape_ok = np.isfinite(boxes).all(axis=1)
    else:
        polys, counts = pad_polygons(list(shapes))
        n = len(polys)
        with np.errstate(invalid="ignore"):
            shape_ok = (counts > 0) & np.isfinite(polys).all(axis=(1, 2))
            safe = np.where(shape_ok[:, None, None], polys, 0.0)
            cen = 0.5 * (safe.min(axis=1) + safe.max(axis=1)) if centres is None else np.asarray(centres, np.float64)
            rel = safe - cen[:, None, :]
            rho = np.sqrt(np.max(np.sum(rel ** 2, axis=2), axis=1))
    v = np.asarray(velocities, np.float64).reshape(-1, 2)
    om = np.asarray(turn_rates, np.float64).reshape(-1)
    if len(v) != n or len(om) != n:
        raise ValueError(f"ttc_turning: {n} shapes, {len(v)} velocities, {len(om)} turn rates")
    out = np.full((n, n), np.inf)
    if n < 2:
        return out
    with np.errstate(invalid="ignore", over="ignore"):
        ok = shape_ok & np.isfinite(v).all(axis=1) & np.isfinite(om) & np.isfinite(cen).all(axis=1)
        speed = np.hypot(v[:, 0], v[:, 1])
        reach = np.where(ok, rho + speed * horizon_s, np.nan)
        d2 = (cen[:, None, 0] - cen[None, :, 0]) ** 2 + (cen[:, None, 1] - cen[None, :, 1]) ** 2
        keep = (d2 <= (reach[:, None] + reach[None, :] + touch_tol_px) ** 2) & _triu_mask(n)
    i, j = np.nonzero(keep)
    if len(i) == 0:
        return out
    lip = (speed + np.abs(om) * rho)[i] + (speed + np.abs(om) * rho)[j]
    lip = np.maximum(lip, 1e-300)

    def separation(idx: np.ndarray, t: np.ndarray) -> np.ndarray:
        a, b = i[idx], j[idx]
        ca, ra = turning_pose(cen[a], v[a], om[a], t)
        cb, rb = turning_pose(cen[b], v[b], om[b], t)
        if is_boxes:
            ba = np.column_stack([ca, boxes[a, 2:4], boxes[a, 4] + ra])
            bb = np.column_stack([cb, boxes[b, 2:4], boxes[b, 4] + rb])
            return _box_separation(ba, bb, touch_tol_px)
        pa = ca[:, None, :] + _rotate(rel[a], ra)
        pb = cb[:, None, :] + _rotate(rel[b], rb)
        return _polygon_separation(pa, counts[a], pb, counts[b], touch_tol_px)

    p = len(i)
    h_min = horizon_s / max(int(min_steps), 1)
    ttc = np.full(p, np.inf)
    t = np.zeros(p)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        f = separation(np.arange(p), t)
        ttc[f <= 0] = 0.0
        active = np.flatnonzero(f > 0)
        lo = np.zeros(p)
        hi = np.full(p, np.nan)
        for _ in range(int(min_steps) * 2 + 100):
            if len(active) == 0:
                break
            step = np.maximum(f[active] / lip[active], h_min)
            t_new = np.minimum(t[active] + step, horizon_s)
            f_new = separation(active, t_new)
            hit = f_new <= 0
            lo[active[hit]] = t[active[hit]]
            hi[active[hit]] = t_new[hit]
            t[active] = t_new
            f[active] = f_new
            done = hit | (t_new >= horizon_s)
            active = active[~done]
        br = np.flatnonzero(np.isfinite(hi))
        a_lo, a_hi = lo[br], hi[br]
        for _ in range(60):
            mid = 0.5 * (a_lo + a_hi)
            touch = separation(br, mid) <= 0
            a_hi = np.where(touch, mid, a_hi)
            a_lo = np.where(touch, a_lo, mid)
            if np.all(a_hi - a_lo <= 1e-12 * np.maximum(1.0, a_hi)):
                break
        ttc[br] = a_hi
    out[i, j] = ttc
    out[j, i] = ttc
    return out
