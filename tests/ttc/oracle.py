"""Independent brute-force TTC oracle (shapely) and scenario generators shared by the TTC tests.

The oracle never uses separating axes.  It moves shapely polygons in time and asks GEOS:

1. a coarse grid of ``grid`` times over ``[0, horizon]``: ``shapely.distance`` of every case at every time,
   vectorised over all cases with shapely 2's array functions;
2. the bound that keeps the coarse step safe: for two convex shapes in relative translation the distance is
   a convex function of time (the distance from the point ``w t`` to the convex Minkowski difference), so
   if no grid time touches, the only place a contact can hide is around the smallest sampled distance;
   a golden-section search there finds the closest approach;
3. bisection on ``shapely.intersects`` between the last separated time and a touching one: first contact
   to ~1e-13 s.

Also returns the minimum distance found, so a test can tell genuinely ambiguous grazing cases (closest
approach within ~1e-7 px of touching) from real disagreements.  A2 may import from here.
"""

from __future__ import annotations

import numpy as np
import shapely

from harborwatch.geometry import box_corners

GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0


def _moved(coords: np.ndarray, w: np.ndarray, t: np.ndarray):
    return shapely.polygons(coords + (w * t[:, None])[:, None, :])


def oracle_ttc(poly_a: np.ndarray, poly_b: np.ndarray, w: np.ndarray, horizon: float, grid: int = 33,
               golden_iters: int = 90, bisect_iters: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """First contact time of A (still) and B (moving with ``w``) in ``[0, horizon]``, brute force.

    ``poly_a`` (P, K, 2), ``poly_b`` (P, M, 2) convex polygons, ``w`` (P, 2).  Returns ``(ttc (P,), dmin (P,))``
    where ttc is inf when they do not touch within the horizon and dmin the smallest distance seen.
    """
    p = len(poly_a)
    ga = shapely.polygons(poly_a)
    ttc = np.full(p, np.inf)
    ts = np.linspace(0.0, horizon, grid)
    dist = np.empty((p, grid))
    for k, t in enumerate(ts):
        dist[:, k] = shapely.distance(ga, _moved(poly_b, w, np.full(p, t)))
    dmin = dist.min(axis=1)
    touching = dist == 0.0
    first = np.where(touching.any(axis=1), touching.argmax(axis=1), -1)
    ttc[first == 0] = 0.0
    lo = np.full(p, np.nan)
    hi = np.full(p, np.nan)
    has = first > 0
    lo[has] = ts[first[has] - 1]
    hi[has] = ts[first[has]]
    # No grid time touches: golden-section search for the closest approach around the smallest sample.
    miss = first < 0
    if miss.any():
        idx = np.flatnonzero(miss)
        km = dist[idx].argmin(axis=1)
        a = ts[np.maximum(km - 1, 0)]
        b = ts[np.minimum(km + 1, grid - 1)]
        gi, wi, gb = ga[idx], w[idx], poly_b[idx]
        x1 = b - GOLDEN * (b - a)
        x2 = a + GOLDEN * (b - a)
        f1 = shapely.distance(gi, _moved(gb, wi, x1))
        f2 = shapely.distance(gi, _moved(gb, wi, x2))
        for _ in range(golden_iters):
            left = f1 <= f2  # minimum in [a, x2]
            b = np.where(left, x2, b)
            a = np.where(left, a, x1)
            nx1 = np.where(left, b - GOLDEN * (b - a), x2)
            nx2 = np.where(left, x1, a + GOLDEN * (b - a))
            nf = shapely.distance(gi, _moved(gb, wi, np.where(left, nx1, nx2)))
            f1, f2 = np.where(left, nf, f2), np.where(left, f1, nf)
            x1, x2 = nx1, nx2
        tb = np.where(f1 <= f2, x1, x2)
        fb = np.minimum(f1, f2)
        dmin[idx] = np.minimum(dmin[idx], fb)
        found = fb == 0.0
        # The left end of the search bracket is separated (no grid time touched), so it brackets contact.
        lo[idx[found]] = np.maximum(a[found] - 0.0, ts[np.maximum(km[found] - 1, 0)])
        hi[idx[found]] = tb[found]
        has[idx[found]] = True
    # Bisection on intersects between a separated time and a touching one.
    if has.any():
        idx = np.flatnonzero(has)
        gi, wi, gb = ga[idx], w[idx], poly_b[idx]
        l, h = lo[idx], hi[idx]
        for _ in range(bisect_iters):
            m = 0.5 * (l + h)
            hit = shapely.intersects(gi, _moved(gb, wi, m))
            h = np.where(hit, m, h)
            l = np.where(hit, l, m)
        ttc[idx] = h
        dmin[idx] = 0.0
    return ttc, dmin


def oracle_boxes(boxes_a: np.ndarray, boxes_b: np.ndarray, va: np.ndarray, vb: np.ndarray,
                 horizon: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`oracle_ttc` for box pairs (P, 5) with velocities (P, 2); works about A's centre."""
    ref = boxes_a[:, :2].copy()
    a = boxes_a.copy()
    b = boxes_b.copy()
    a[:, :2] -= ref
    b[:, :2] -= ref
    return oracle_ttc(box_corners(a), box_corners(b), vb - va, horizon)


FAMILIES = ("random", "head_on", "overtaking", "aimed", "grazing", "parallel", "stationary", "overlapping")
N_PARAMS = 12


def make_cases(u: np.ndarray, family: np.ndarray, offset: float = 0.0):
    """Map uniform parameters ``u`` (P, 12) in [0, 1] and family indices (P,) to box-pair scenarios.

    Returns ``boxes_a (P, 5), boxes_b (P, 5), va (P, 2), vb (P, 2)``; every scene is rotated by a random
    angle and shifted by ``offset`` px plus a random amount, so no family is axis-aligned on purpose.
    Sizes are 1-60 px, speeds 0-15 px/s; most contacts fall within 60 s.
    """
    u = np.asarray(u, dtype=np.float64)
    fam = np.asarray(family) % len(FAMILIES)
    p = len(u)
    la = 2 + 58 * u[:, 0]
    wa = 1 + (la - 1) * u[:, 1] * 0.5
    lb = 2 + 58 * u[:, 2]
    wb = 1 + (lb - 1) * u[:, 3] * 0.5
    ang_a = np.pi * (2 * u[:, 4] - 1)
    ang_b = np.pi * (2 * u[:, 5] - 1)
    pa = np.zeros((p, 2))
    pb = np.column_stack([300 * (u[:, 6] - 0.5), 300 * (u[:, 7] - 0.5)])
    va = 15 * np.column_stack([u[:, 8] - 0.5, u[:, 9] - 0.5]) * 2
    vb = 15 * np.column_stack([u[:, 10] - 0.5, u[:, 11] - 0.5]) * 2
    speed_a = 1 + 10 * u[:, 8]
    speed_b = 1 + 10 * u[:, 9]

    def setf(k, mask_vals):
        for name, val in mask_vals.items():
            arr = {"ang_a": ang_a, "ang_b": ang_b, "pb": pb, "va": va, "vb": vb}[name]
            arr[fam == k] = val[fam == k]

    # head-on: B ahead of A on A's line (small lateral offset), reciprocal headings.
    ea = np.column_stack([np.cos(ang_a), np.sin(ang_a)])
    na = np.column_stack([-np.sin(ang_a), np.cos(ang_a)])
    lateral = (u[:, 10] - 0.5) * (wa + wb) * 1.5
    ahead = 40 + 200 * u[:, 6]
    setf(1, {"ang_b": ang_a + np.pi + 0.1 * (u[:, 5] - 0.5),
             "pb": ahead[:, None] * ea + lateral[:, None] * na,
             "va": speed_a[:, None] * ea, "vb": -speed_b[:, None] * ea})
    # overtaking: B behind A, same heading, faster.
    setf(2, {"ang_b": ang_a + 0.2 * (u[:, 5] - 0.5),
             "pb": -ahead[:, None] * ea + lateral[:, None] * na,
             "va": speed_a[:, None] * ea, "vb": (speed_a + 0.5 + 5 * u[:, 9])[:, None] * ea})
    # aimed: B heads for where A will be at time tc (plus a miss of up to a few px).
    tc = 5 + 40 * u[:, 7]
    target = pa + va * tc[:, None] + ((u[:, 11] - 0.5) * (wa + wb))[:, None] * na
    d = target - pb
    setf(3, {"vb": d / tc[:, None], "ang_b": np.arctan2(d[:, 1], d[:, 0]) + 0.3 * (u[:, 5] - 0.5)})
    # grazing: B passes A parallel to A's axis at a lateral gap of +-(1e-3 .. 1) px (signed), A still.
    gap = np.where(u[:, 11] < 0.5, -1, 1) * 10 ** (-3 + 3 * u[:, 10])
    off = 0.5 * (wa + wb) + gap
    setf(4, {"ang_b": ang_a.copy(), "pb": -ahead[:, None] * ea + off[:, None] * na,
             "va": np.zeros((p, 2)), "vb": speed_b[:, None] * ea})
    # parallel: identical velocities (never meet unless overlapping now).
    setf(5, {"vb": va.copy()})
    # stationary: A at rest, B at rest or moving.
    setf(6, {"va": np.zeros((p, 2)), "vb": np.where((u[:, 9] < 0.3)[:, None], 0.0, vb)})
    # overlapping: B's centre inside A's bounding circle.
    setf(7, {"pb": (0.3 * la * (u[:, 6] - 0.5))[:, None] * ea + (0.3 * wa * (u[:, 7] - 0.5))[:, None] * na})

    # Random rigid motion of the whole scene.
    rot = 2 * np.pi * ((u[:, 0] * 7.31 + u[:, 5] * 3.17) % 1.0)
    c, s = np.cos(rot), np.sin(rot)

    def turn(xy):
        return np.column_stack([c * xy[:, 0] - s * xy[:, 1], s * xy[:, 0] + c * xy[:, 1]])

    shift = offset + 500 * np.column_stack([u[:, 1], u[:, 3]])
    a = np.column_stack([turn(pa) + shift, la, wa, ang_a + rot])
    b = np.column_stack([turn(pb) + shift, lb, wb, ang_b + rot])
    return a, b, turn(va), turn(vb)


def case_batches(n_cases: int = 40):
    """Hypothesis strategy: ``(u (n, 12) floats in [0, 1], family (n,) ints, offset px)`` for :func:`make_cases`."""
    from hypothesis import strategies as st
    from hypothesis.extra import numpy as hnp

    unit = st.floats(0.0, 1.0, allow_nan=False, allow_infinity=False, width=32)
    return st.tuples(
        hnp.arrays(np.float64, (n_cases, N_PARAMS), elements=unit),
        hnp.arrays(np.int64, (n_cases,), elements=st.integers(0, len(FAMILIES) - 1)),
        st.sampled_from([0.0, 1e3, 1e5]),
    )
