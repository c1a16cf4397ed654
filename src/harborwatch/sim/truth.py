"""Exact ground truth: per-frame oriented boxes, velocities, visibility, and pairwise time to first contact.

* Box: the minimum-area rectangle (:func:`harborwatch.geometry.box_from_points`, float64 rotating calipers)
  of the vessel's true hull outline projected through the camera, px, DESIGN.md convention.
* Velocity: the time derivative of that box centre, px/s, by a central difference with ``dt = 1e-4 s``
  on the calipers' branch chosen at t (the same outline edge), so a switch between two nearly equal
  minimum-area candidates cannot produce a spurious jump.
* Visibility: visible label pixels (``labels == id`` in the rendered frame) / pixels of the full projected
  outline rasterised without clipping by the project's fill convention
  (:func:`harborwatch.sim.render.labels.fill_label`).  Occluders and frame edges reduce it.
* TTC (world, physical seconds, independent of the camera): for each pair, the first time within the
  horizon at which the true hull outlines touch under their true future motion (turning and braking
  included), found by conservative advancement on the exact polygon distance (shapely) bounded by the
  largest relative point speed ``|v| + |w| r`` of each vessel; ``ttc_box`` the same for the two true
  ``length x beam`` boxes.  Vessels pass through each other after contact, so only the first contact
  counts.  Converged to a distance below ``1e-10`` m, i.e. to better than 1e-6 s for approach speeds above
  1e-4 m/s.

>>> from harborwatch.sim.world import Motion
>>> sq = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
>>> round(first_contact(sq, Motion(0, 0, 0), sq, Motion(10, 0, np.pi, speed0=2.0), 0.0, 10.0), 9)
4.0
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely

from .camera import Camera
from ..geometry.homography import jacobian
from .render.labels import fill_label
from .world import Motion, VesselSpec, World, body_to_world

__all__ = ["Contact", "first_contact", "pair_contacts", "ttc_table", "projected_outlines", "projected_boxes",
           "box_velocities", "water_velocities_at", "outline_boxes", "full_pixel_counts", "visible_boxes",
           "CONTACT_TOLERANCE_M", "VELOCITY_DT"]

#: Polygon distance (m) below which two outlines count as touching.
CONTACT_TOLERANCE_M = 1e-10
#: Half step (s) of the central difference for box-centre velocities.
VELOCITY_DT = 1e-4


def outline_boxes(outlines: list[np.ndarray]) -> np.ndarray:
    """(N, 5) min-area boxes (px) of N projected outlines (each (K, 2) px), by
    :func:`harborwatch.geometry.box_from_points`; no outline gives a (0, 5) array."""
    from ..geometry import box_from_points

    return np.array([box_from_points(p)[0] for p in outlines]) if len(outlines) else np.zeros((0, 5))


@dataclass(frozen=True)
class Contact:
    """First contact of the pair ``a < b`` (truth ids): ``t_hull`` s for the hull outlines, ``t_box`` s for
    the true boxes (``inf`` where that one never touches within the horizon)."""

    a: int
    b: int
    t_hull: float
    t_box: float


def _speed_bound(motion: Motion, outline: np.ndarray, t0: float, t1: float) -> float:
    r = float(np.hypot(outline[:, 0], outline[:, 1]).max())
    return motion.max_speed(t0, t1) + abs(motion.turn_rate) * r


def first_contact(outline_a: np.ndarray, motion_a: Motion, outline_b: np.ndarray, motion_b: Motion,
                  t0: float, t1: float, clearance: float = 0.0, max_iter: int = 200_000) -> float:
    """First time in ``[t0, t1]`` (s) at which two moving convex outlines come within ``clearance`` m.

    ``outline_*`` (K, 2) body-frame polygons (m), ``motion_*`` their :class:`Motion`.  Conservative
    advancement: with ``d(t)`` the exact polygon distance and ``V`` a bound on how fast any point of one
    can approach any point of the other, no contact happens before ``t + (d - clearance) / V``; iterate
    until ``d - clearance < CONTACT_TOLERANCE_M``.  Returns ``inf`` if none within the interval, ``t0`` if
    they already touch.
    """
    va = _speed_bound(motion_a, outline_a, t0, t1)
    vb = _speed_bound(motion_b, outline_b, t0, t1)
    vmax = va + vb

    def dist(t: float) -> float:
        pa = shapely.Polygon(body_to_world(outline_a, *motion_a.pose(t)))
        pb = shapely.Polygon(body_to_world(outline_b, *motion_b.pose(t)))
        return float(shapely.distance(pa, pb)) - clearance

    t = float(t0)
    for _ in range(max_iter):
        d = dist(t)
        if d < CONTACT_TOLERANCE_M:
            return t
        if vmax <= 0:
            return math.inf
        t += d / vmax
        if t > t1:
            return math.inf
    raise RuntimeError(f"first_contact did not converge in {max_iter} steps (grazing contact near t={t:.6f} s)")


def pair_contacts(vessels: list[VesselSpec], t0: float, t1: float) -> list[Contact]:
    """Every pair (``a < b`` by id) whose boxes touch within ``[t0, t1]`` s, with hull and box contact times.

    The box contains the hull, so the hull search starts at the box contact time.
    """
    vs = sorted(vessels, key=lambda v: v.id)
    out = []
    for i in range(len(vs)):
        for j in range(i + 1, len(vs)):
            a, b = vs[i], vs[j]
            tb = first_contact(a.box_outline(), a.motion, b.box_outline(), b.motion, t0, t1)
            if not math.isfinite(tb):
                continue
            th = first_contact(a.outline, a.motion, b.outline, b.motion, tb, t1)
            out.append(Contact(int(a.id), int(b.id), th, tb))
    return out


def ttc_table(contacts: list[Contact], frame_times: np.ndarray) -> np.ndarray:
    """Rows ``(frame, time, a, b, ttc, ttc_box)`` (M, 6) float64 for every pair and every frame before contact.

    "Before contact" means ``time < t_hull`` (or ``< t_box`` when the hulls never touch); ``ttc`` is
    ``t_hull - time`` (``inf`` if the hulls never touch), ``ttc_box`` is ``max(t_box - time, 0)``.
    """
    times = np.asarray(frame_times, dtype=np.float64)
    rows = []
    for k, time in enumerate(times):
        for c in contacts:
            end = c.t_hull if math.isfinite(c.t_hull) else c.t_box
            if time < end:
                rows.append((k, time, c.a, c.b, c.t_hull - time, max(c.t_box - time, 0.0)))
    return np.array(rows, dtype=np.float64).reshape(-1, 6)


def projected_outlines(world: World, camera: Camera, t: float) -> list[np.ndarray]:
    """The N hull outlines at ``t`` projected to pixels, (K_i, 2) each (one homography for all).

    A vessel with any outline point at or behind the camera's horizon (homogeneous w <= 0) gets an all-NaN
    outline: it is neither drawn nor labelled by the renderer, and its truth box is NaN."""
    h = camera.homography(t)
    out = []
    for p in world.hulls(t):
        q = p @ h[:, :2].T + h[:, 2]
        if (q[:, 2] <= 1e-9).any():
            out.append(np.full((len(p), 2), np.nan))
        else:
            out.append(q[:, :2] / q[:, 2:3])
    return out


def projected_boxes(world: World, camera: Camera, t: float) -> np.ndarray:
    """(N, 5) min-area boxes (px) of the projected hull outlines at ``t`` s."""
    if not world.vessels:
        return np.zeros((0, 5))
    return outline_boxes(projected_outlines(world, camera, t))


def _edge_of_box(points: np.ndarray, angle: float) -> int:
    """Index k of the polygon edge (k -> k+1) whose direction is closest to ``angle`` modulo pi/2."""
    d = np.roll(points, -1, axis=0) - points
    ang = np.arctan2(d[:, 1], d[:, 0])
    diff = np.abs((ang - angle + np.pi / 4) % (np.pi / 2) - np.pi / 4)
    diff[np.hypot(d[:, 0], d[:, 1]) < 1e-9] = np.inf
    return int(np.argmin(diff))


def _centre_along_edge(points: np.ndarray, k: int) -> np.ndarray:
    """Centre (2,) of the rectangle enclosing ``points`` with a side parallel to edge ``k``."""
    d = points[(k + 1) % len(points)] - points[k]
    u = d / np.hypot(d[0], d[1])
    v = np.array([-u[1], u[0]])
    pu, pv = points @ u, points @ v
    return u * (pu.max() + pu.min()) / 2 + v * (pv.max() + pv.min()) / 2


def box_velocities(world: World, camera: Camera, t: float, dt: float = VELOCITY_DT,
                   boxes: np.ndarray | None = None, outlines: list[np.ndarray] | None = None) -> np.ndarray:
    """(N, 2) px/s: central difference over ``t +- dt`` of the projected box centres.

    The rectangle is kept on the calipers' branch chosen at ``t`` (the same outline edge), so a switch of
    the minimum-area edge between ``t - dt`` and ``t + dt`` (two nearly equal candidates, e.g. the two long
    sides of a hull seen in perspective) does not show up as a spurious jump.  ``boxes`` (N, 5) and
    ``outlines`` at ``t``, when already known, save recomputing them.
    """
    if not world.vessels:
        return np.zeros((0, 2))
    now = projected_outlines(world, camera, t) if outlines is None else outlines
    if boxes is None:
        boxes = outline_boxes(now)
    plus = projected_outlines(world, camera, t + dt)
    minus = projected_outlines(world, camera, t - dt)
    out = np.zeros((len(now), 2))
    for i, p in enumerate(now):
        if not (np.isfinite(p).all() and np.isfinite(plus[i]).all() and np.isfinite(minus[i]).all()):
            out[i] = np.nan
            continue
        k = _edge_of_box(p, float(boxes[i, 4]))
        out[i] = (_centre_along_edge(plus[i], k) - _centre_along_edge(minus[i], k)) / (2 * dt)
    return out


def water_velocities_at(world: World, camera: Camera, t: float, ids, px) -> np.ndarray:
    """(M, 2) px/s: the image velocity, relative to the water, of the body point of vessel ``ids[i]`` that lies
    under the image point ``px[i]`` at ``t`` s (``ids`` (M,), ``px`` (M, 2) px).

    The camera's local linear map at that water point times the point's water velocity, ``v + w x r`` (the
    vessel's velocity, its turn rate ``w`` and ``r`` from its reference point): what a tracker of the vessel
    itself, in a frame fixed to the water, would see there.  It differs from the truth's ``vx, vy`` (the time
    derivative of the box centre, :func:`box_velocities`) less the camera's own image velocity in that,
    under a tilted camera, the box centre is not a fixed body point: the middle of a ship's image is not the
    image of its middle, and which body point it is moves with the camera's sway and the vessel's place in
    the frame (on the flying drone's scene, ±8 % on a 560 px ship at constant velocity).  An unknown id or a
    point beyond the horizon gives NaN.

    >>> from .camera import Camera
    >>> from .world import Motion, VesselSpec, World
    >>> cam = Camera.nadir(640, 480, (0.0, 0.0), gsd=0.1)
    >>> box = np.array([[-10.0, -3.0], [10.0, -3.0], [10.0, 3.0], [-10.0, 3.0]])
    >>> w = World([VesselSpec(7, "tug", "tug", 20.0, 6.0, box, (0, 0, 255), 0, Motion(0.0, 0.0, 0.0, speed0=2.0))])
    >>> bow = cam.project(np.array([[10.0, 0.0]]), 0.0)          # 2 m/s east at 0.1 m/px: 20 px/s
    >>> water_velocities_at(w, cam, 0.0, [7, 8], np.vstack([bow, bow])).round(6).tolist()
    [[20.0, 0.0], [nan, nan]]
    """
    ids = np.asarray(ids).reshape(-1)
    px = np.asarray(px, dtype=np.float64).reshape(-1, 2)
    out = np.full((len(ids), 2), np.nan)
    index = {int(v.id): i for i, v in enumerate(world.vessels)}
    if not len(ids):
        return out
    h = camera.homography(t)
    w = camera.unproject(px, t)                                    # (M, 2) water points, m
    poses, vel = world.poses(t), world.velocities(t)
    turn = np.array([float(v.motion.angular_velocity(t)) for v in world.vessels])
    rows = np.array([index.get(int(i), -1) for i in ids])
    ok = (rows >= 0) & np.isfinite(w).all(axis=1)
    ok[ok] &= w[ok] @ h[2, :2] + h[2, 2] > 1e-9                    # in front of the camera
    r = w[ok] - poses[rows[ok], :2]
    vw = vel[rows[ok]] + turn[rows[ok], None] * np.stack([-r[:, 1], r[:, 0]], axis=1)
    out[ok] = np.einsum("mij,mj->mi", jacobian(h, w[ok]), vw)
    return out


#: Largest canvas (px) rasterised for a full-outline pixel count; beyond it the polygon area is used.
_MAX_CANVAS_PX = 6_000_000


def full_pixel_counts(outlines_px: list[np.ndarray], frame_size: tuple[int, int] | None = None) -> np.ndarray:
    """(N,) pixels of each projected outline rasterised WITHOUT clipping to the frame (fill convention).

    Non-finite outlines count 0.  An outline lying wholly outside the frame ``(width, height)`` (when
    given), or one whose bounding box exceeds 6 Mpx, counts its polygon area rounded (its visibility is 0
    or tiny anyway), so a far-away vessel never allocates a huge canvas."""
    out = np.zeros(len(outlines_px), dtype=np.int64)
    for i, p in enumerate(outlines_px):
        if not np.isfinite(p).all():
            continue
        x0, y0 = np.floor(p.min(axis=0)).astype(np.int64) - 1
        x1, y1 = np.ceil(p.max(axis=0)).astype(np.int64) + 2
        outside = frame_size is not None and (x1 < 0 or y1 < 0 or x0 >= frame_size[0] or y0 >= frame_size[1])
        if outside or (x1 - x0) * (y1 - y0) > _MAX_CANVAS_PX:
            d = np.roll(p, -1, axis=0)
            out[i] = int(round(abs(float(np.sum(p[:, 0] * d[:, 1] - d[:, 0] * p[:, 1]))) / 2))
            continue
        canvas = np.zeros((int(y1 - y0), int(x1 - x0)), dtype=np.uint8)
        fill_label(canvas, p, 1, offset=(int(x0), int(y0)))
        out[i] = int(np.count_nonzero(canvas))
    return out


def visible_boxes(labels: np.ndarray, ids: np.ndarray, outlines_px: list[np.ndarray]
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Visible pixel counts (N,) and axis-aligned boxes (N, 4) ``(x0, y0, w, h)`` (0-based pixel indices of
    the top-left visible pixel, size in px; NaN where nothing is visible) of ``labels == id``.

    ``outlines_px`` (the projected outlines) only bound the search window of each vessel.
    """
    h, w = labels.shape
    counts = np.zeros(len(ids), dtype=np.int64)
    boxes = np.full((len(ids), 4), np.nan)
    for i, (vid, p) in enumerate(zip(ids, outlines_px)):
        if not np.isfinite(p).all():
            continue
        x0, y0 = np.floor(p.min(axis=0)).astype(np.int64) - 2
        x1, y1 = np.ceil(p.max(axis=0)).astype(np.int64) + 3
        x0, y0, x1, y1 = max(int(x0), 0), max(int(y0), 0), min(int(x1), w), min(int(y1), h)
        if x1 <= x0 or y1 <= y0:
            continue
        sub = labels[y0:y1, x0:x1] == vid
        n = int(np.count_nonzero(sub))
        if n == 0:
            continue
        counts[i] = n
        cols = np.flatnonzero(sub.any(axis=0))
        rows = np.flatnonzero(sub.any(axis=1))
        boxes[i] = (x0 + cols[0], y0 + rows[0], cols[-1] - cols[0] + 1, rows[-1] - rows[0] + 1)
    return counts, boxes
