"""The paper's corner TTC method (harborwatch.ttc.corner) against the exact separating-axis TTC.

Where the method's assumption holds (long axis along the velocity, both moving, headings not parallel) it must
equal the exact answer to 1e-6 s; where it does not (parallel headings -> 1-D fallback, a vessel at rest,
drift) the tests show what it does instead.  References: A1's ``harborwatch.ttc.exact`` (separating axes)
and, independently, a shapely brute force (stepped time + bisection) on a subset.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import shapely

from harborwatch.geometry.boxes import box_corners
from harborwatch.ttc import ttc_matrix
from harborwatch.ttc.corner import EVENT_NONE, EVENT_OVERLAP, EVENT_PARALLEL, ttc_matrix_corner, ttc_pairs_corner
from harborwatch.ttc.exact import sat_boxes, ttc_exact

FACE_EVENTS = (3, 4, 5, 6, 7, 8)


def wrap_box_angle(theta):
    return (np.asarray(theta) + np.pi / 2) % np.pi - np.pi / 2


def random_pairs(m: int, seed: int, stationary: int = 0, drift_deg: float = 0.0):
    """m random pairs (b1, v1, b2, v2, th1, th2) in a 200 px window, boxes aligned with the velocity.

    ``stationary``: 0 none, 2 vessel 2 at rest (random box angle).  ``drift_deg``: box angle of vessel 1
    differs from its course by up to that many degrees.
    """
    rng = np.random.default_rng(seed)
    c1, c2 = rng.uniform(-100, 100, (m, 2)), rng.uniform(-100, 100, (m, 2))
    th1, th2 = rng.uniform(-np.pi, np.pi, m), rng.uniform(-np.pi, np.pi, m)
    sp1, sp2 = rng.uniform(0.5, 10, m), rng.uniform(0.5, 10, m)
    if stationary == 2:
        sp2[:] = 0.0
    l1, l2 = rng.uniform(5, 60, m), rng.uniform(5, 60, m)
    w1, w2 = l1 * rng.uniform(0.1, 1, m), l2 * rng.uniform(0.1, 1, m)
    drift = np.radians(rng.uniform(-drift_deg, drift_deg, m))
    b1 = np.column_stack([c1, l1, w1, wrap_box_angle(th1 + drift)])
    b2 = np.column_stack([c2, l2, w2, wrap_box_angle(th2)])
    v1 = sp1[:, None] * np.column_stack([np.cos(th1), np.sin(th1)])
    v2 = sp2[:, None] * np.column_stack([np.cos(th2), np.sin(th2)])
    return b1, v1, b2, v2


def exact_pairs(b1, v1, b2, v2):
    t_enter, t_leave, _ = sat_boxes(b1, b2, v1, v2)
    return np.where((t_enter <= t_leave) & (t_leave >= 0), np.maximum(t_enter, 0.0), np.inf)


def corner_pairs(b1, v1, b2, v2):
    """The public matrix function on blocks of 100 pairs (200 vessels); only the (2k, 2k+1) entries are read."""
    out = np.empty(len(b1))
    for s in range(0, len(b1), 100):
        sl = slice(s, s + 100)
        k = len(b1[sl])
        boxes = np.empty((2 * k, 5))
        vel = np.empty((2 * k, 2))
        boxes[0::2], boxes[1::2], vel[0::2], vel[1::2] = b1[sl], b2[sl], v1[sl], v2[sl]
        t = ttc_matrix_corner(boxes, vel)
        out[sl] = t[np.arange(0, 2 * k, 2), np.arange(1, 2 * k, 2)]
    return out


def same(a, b, atol=1e-6):
    return np.isclose(a, b, atol=atol, rtol=0) | (np.isinf(a) & np.isinf(b))


# ---------------------------------------------------------------- brute force (independent of exact.py)
def brute_ttc(b1, v1, b2, v2, horizon: float = 200.0, step_px: float = 0.25) -> float:
    """First time the two shapely polygons intersect: time steps of ``step_px`` relative motion, then
    bisection to 1e-9 s.  NaN when only a graze closer than one step is seen (ambiguous)."""
    p1 = shapely.Polygon(box_corners(b1))
    c2 = box_corners(b2)
    w = np.asarray(v2) - np.asarray(v1)
    if p1.intersects(shapely.Polygon(c2)):
        return 0.0
    speed = float(np.hypot(*w))
    if speed == 0:
        return np.inf
    ts = np.arange(0.0, horizon, step_px / speed)
    polys = shapely.polygons(c2[None, :, :] + ts[:, None, None] * w[None, None, :])
    hit = shapely.intersects(p1, polys)
    if not hit.any():
        gap = shapely.distance(p1, polys).min()
        return np.inf if gap > step_px else np.nan
    k = int(np.argmax(hit))
    lo, hi = ts[k - 1], ts[k]
    while hi - lo > 1e-10:
        mid = 0.5 * (lo + hi)
        if p1.intersects(shapely.Polygon(c2 + mid * w)):
            hi = mid
        else:
            lo = mid
    return hi


# ---------------------------------------------------------------- where the assumption holds
def test_equals_exact_on_10000_random_pairs():
    b1, v1, b2, v2 = random_pairs(10_000, seed=1)
    ex = exact_pairs(b1, v1, b2, v2)
    got = corner_pairs(b1, v1, b2, v2)
    assert np.isfinite(ex).sum() > 1000 and (ex > 0).sum() > 500 and (ex == 0).sum() > 300  # a real test
    bad = ~same(got, ex)
    assert not bad.any(), f"{bad.sum()} mismatches, e.g. corner {got[bad][:3]} exact {ex[bad][:3]}"


def test_equals_exact_matrix_dense_scene():
    """One call on 120 vessels (7140 pairs) in a crowded basin, against ttc_exact's matrix."""
    rng = np.random.default_rng(7)
    n = 120
    th = rng.uniform(-np.pi, np.pi, n)
    sp = rng.uniform(1, 8, n)
    boxes = np.column_stack([rng.uniform(0, 800, (n, 2)), rng.uniform(20, 80, n), np.zeros(n), wrap_box_angle(th)])
    boxes[:, 3] = boxes[:, 2] * rng.uniform(0.15, 0.5, n)
    vel = sp[:, None] * np.column_stack([np.cos(th), np.sin(th)])
    got, ex = ttc_matrix_corner(boxes, vel), ttc_exact(boxes, vel)
    assert np.array_equal(got, got.T) and np.all(np.isinf(np.diag(got)))
    assert (np.isfinite(ex) & (ex > 0)).sum() > 200
    assert same(got, ex).all()
    assert same(ttc_matrix(boxes, vel, method="corner"), got).all()  # A1's dispatcher reaches this function


def test_equals_shapely_brute_force_subset():
    b1, v1, b2, v2 = random_pairs(400, seed=11)
    got = corner_pairs(b1, v1, b2, v2)
    ex = exact_pairs(b1, v1, b2, v2)
    # mostly contacts, some misses, no overlaps-now: where the brute force has something to find
    pick = np.flatnonzero(ex > 0)[:60].tolist() + np.flatnonzero(np.isinf(ex))[:20].tolist()
    checked = 0
    for k in pick:
        ref = brute_ttc(b1[k], v1[k], b2[k], v2[k])
        if np.isnan(ref):
            continue
        checked += 1
        assert same(got[k], ref, atol=1e-6), (k, got[k], ref)
    assert checked >= 70


def test_axis_aligned_and_right_angle_headings():
    """0° and 90° headings break the paper's tan/cot eqs. 1-2; the parametric form must not."""
    b1, v1, b2, v2 = random_pairs(3000, seed=3)
    rng = np.random.default_rng(3)
    th1 = rng.integers(-2, 2, 3000) * np.pi / 2
    th2 = th1 + rng.choice([-1, 1], 3000) * np.pi / 2  # α = ±90° exactly (both tables apply)
    sp1, sp2 = np.hypot(*v1.T), np.hypot(*v2.T)
    b1[:, 4], b2[:, 4] = wrap_box_angle(th1), wrap_box_angle(th2)
    v1 = sp1[:, None] * np.column_stack([np.cos(th1), np.sin(th1)])
    v2 = sp2[:, None] * np.column_stack([np.cos(th2), np.sin(th2)])
    ex = exact_pairs(b1, v1, b2, v2)
    assert (np.isfinite(ex) & (ex > 0)).sum() > 100
    assert same(corner_pairs(b1, v1, b2, v2), ex).all()


def test_mirror_translation_rotation_permutation_invariance():
    rng = np.random.default_rng(5)
    n = 40
    th = rng.uniform(-np.pi, np.pi, n)
    boxes = np.column_stack([rng.uniform(0, 300, (n, 2)), rng.uniform(10, 50, n), rng.uniform(3, 10, n),
                             wrap_box_angle(th)])
    vel = rng.uniform(1, 6, n)[:, None] * np.column_stack([np.cos(th), np.sin(th)])
    base = ttc_matrix_corner(boxes, vel)
    assert np.isfinite(base[np.triu_indices(n, 1)]).sum() > 20
    # mirror y -> -y (this flips the sign of every α: the normalisation is exercised on every pair)
    mb = boxes * [1, -1, 1, 1, -1]
    mb[:, 4] = wrap_box_angle(mb[:, 4])
    assert same(ttc_matrix_corner(mb, vel * [1, -1]), base, 1e-7).all()
    # translation
    assert same(ttc_matrix_corner(boxes + [1e4, -3e3, 0, 0, 0], vel), base, 1e-6).all()
    # rotation by 90°: (x, y) -> (-y, x)
    rb = np.column_stack([-boxes[:, 1], boxes[:, 0], boxes[:, 2], boxes[:, 3], wrap_box_angle(boxes[:, 4] + np.pi / 2)])
    assert same(ttc_matrix_corner(rb, np.column_stack([-vel[:, 1], vel[:, 0]])), base, 1e-7).all()
    # relabelling
    p = rng.permutation(n)
    assert same(ttc_matrix_corner(boxes[p], vel[p]), base[np.ix_(p, p)], 1e-9).all()  # roles 1<->2 swap


# ---------------------------------------------------------------- face contacts (the paper's "Table 1" point)
def vertex_only_ttc(b1, v1, b2, v2) -> float:
    """A method that only compares the 16 TTX values at the 4 vertices P_XY (no face test): a corner of one
    reaches a vertex while the other's side through that vertex spans it."""
    best = np.inf
    boxes, vels = (b1, b2), (v1, v2)
    e = [np.array([np.cos(np.arctan2(v[1], v[0])), np.sin(np.arctan2(v[1], v[0]))]) for v in vels]
    sp = [float(np.hypot(*v)) for v in vels]
    cs = [box_corners(np.array([*b[:4], np.arctan2(v[1], v[0])])) for b, v in zip(boxes, vels)]
    lines = [{"L": (cs[k][0], cs[k][3]), "R": (cs[k][1], cs[k][2])} for k in (0, 1)]  # (front, rear) on each

    def T(k, corner, p):
        return float((p - corner) @ e[k]) / sp[k]

    for X in "LR":
        for Y in "LR":
            f1, r1 = lines[0][X]
            f2, r2 = lines[1][Y]
            den = e[0][0] * e[1][1] - e[0][1] * e[1][0]
            s = ((f2 - f1)[0] * e[1][1] - (f2 - f1)[1] * e[1][0]) / den
            p = f1 + s * e[0]
            for kc, (corner_k, other) in enumerate(((0, 1), (1, 0))):
                mine = lines[corner_k][X if corner_k == 0 else Y]
                theirs = lines[other][Y if corner_k == 0 else X]
                t_front, t_rear = T(other, theirs[0], p), T(other, theirs[1], p)
                for corner in mine:
                    t = T(corner_k, corner, p)
                    if t_front <= t <= t_rear and t >= 0:
                        best = min(best, t)
    return best


def test_face_contact_found_where_a_vertex_only_method_misses_it():
    # a wide-fronted barge going +x at 6 px/s; a tug crosses its bow heading 120° at 4 px/s, placed so that
    # its front-left corner A reaches the middle of the barge's front face (x = 60, y = 0) at t = 5 s: the
    # contact is on the face, at none of the 4 vertices of the side lines
    barge = np.array([0.0, 0.0, 60.0, 40.0, 0.0])
    v_barge = np.array([6.0, 0.0])
    th = np.radians(120.0)
    v_tug = 4.0 * np.array([np.cos(th), np.sin(th)])
    a_offset = box_corners(np.array([0.0, 0.0, 24.0, 8.0, th]))[0]
    cx, cy = np.array([60.0, 0.0]) - a_offset - 5.0 * v_tug
    tug = np.array([cx, cy, 24.0, 8.0, wrap_box_angle(th)])
    res = ttc_matrix_corner(np.stack([barge, tug]), np.stack([v_barge, v_tug]), return_details=True)
    ex = ttc_exact(np.stack([barge, tug]), np.stack([v_barge, v_tug]))[0, 1]
    assert 0 < ex < np.inf
    assert res.ttc[0, 1] == pytest.approx(ex, abs=1e-6)
    assert ex == pytest.approx(5.0, abs=1e-6)
    assert res.side[0, 1] == 0 and res.side_of[0, 1] == 0  # the barge's front ...
    assert res.corner_of[0, 1] == 1 and res.corner[0, 1] == 0  # ... met by the tug's corner A
    assert res.contact[0, 1] == pytest.approx([60.0, 0.0], abs=1e-6)
    assert brute_ttc(barge, v_barge, tug, v_tug) == pytest.approx(ex, abs=1e-6)
    vo = vertex_only_ttc(barge, v_barge, tug, v_tug)
    assert not vo == pytest.approx(ex, abs=1e-3)  # later or never: it misses the face contact
    assert vo > ex


def test_face_contacts_are_common_and_vertex_only_misses_them():
    b1, v1, b2, v2 = random_pairs(1500, seed=21)
    ex = exact_pairs(b1, v1, b2, v2)
    future = np.flatnonzero((ex > 0) & np.isfinite(ex))[:150]
    assert len(future) == 150
    assert same(corner_pairs(b1, v1, b2, v2)[future], ex[future]).all()
    vo = np.array([vertex_only_ttc(b1[k], v1[k], b2[k], v2[k]) for k in future])
    misses = ~same(vo, ex[future], 1e-6)
    assert 0.1 < misses.mean() < 0.7, misses.mean()  # "about a quarter" (~40 % here) of first contacts
    assert np.all(vo[misses] > ex[future][misses])  # a vertex-only method is always too late (or never)
    # and those are exactly the pairs whose first contact the corner method reports as a face event
    res_face = []
    for k in future:
        r = ttc_matrix_corner(np.stack([b1[k], b2[k]]), np.stack([v1[k], v2[k]]), return_details=True)
        res_face.append(r.side[0, 1] in (0, 2))  # a corner on a front or rear face
    assert np.array_equal(np.array(res_face), misses)


# ---------------------------------------------------------------- where the assumption does not hold
def test_stationary_vessel_equals_exact():
    """The paper's angle tests have a large vessel at rest; its box angle gives its axis and the tables are
    used multiplied through by the speeds (their v -> 0 limit), which is exact."""
    b1, v1, b2, v2 = random_pairs(4000, seed=4, stationary=2)
    b2[:, 4] = np.random.default_rng(4).uniform(-np.pi / 2, np.pi / 2, 4000)  # any axis for the one at rest
    ex = exact_pairs(b1, v1, b2, v2)
    assert (np.isfinite(ex) & (ex > 0)).sum() > 200
    assert same(corner_pairs(b1, v1, b2, v2), ex).all()
    # the other way round (the one at rest is vessel 1 of the pair) and a tiny speed below min_speed
    assert same(corner_pairs(b2, v2 + 1e-8, b1, v1), ex, 1e-5).all()


def test_both_at_rest():
    boxes = np.array([[0, 0, 10, 4, 0], [11, 0, 10, 4, 0.3], [5, 1, 4, 2, 1.0]], float)
    t = ttc_matrix_corner(boxes, np.zeros((3, 2)))
    ex = ttc_exact(boxes, np.zeros((3, 2)))
    assert np.array_equal(np.isinf(t), np.isinf(ex)) and same(t, ex).all()
    assert t[0, 1] == np.inf and t[0, 2] == 0.0


@pytest.mark.parametrize("opposite", [False, True])
def test_parallel_headings_fallback(opposite):
    """α = 0° (overtaking) or 180° (head-on): no side-line vertices; the 1-D fallback is exact for aligned
    boxes, and within the parallel tolerance (|sin α| <= 1e-7) the error stays far below 1e-6 s."""
    rng = np.random.default_rng(8 + opposite)
    m = 3000
    th1 = rng.uniform(-np.pi, np.pi, m)
    b1, v1, b2, v2 = random_pairs(m, seed=8 + opposite)
    for tilt in (0.0, 1e-9, 5e-8):  # inside the tolerance
        th2 = th1 + np.pi * opposite + tilt * rng.choice([-1, 1], m)
        sp1, sp2 = np.hypot(*v1.T), np.hypot(*v2.T)
        b1[:, 4], b2[:, 4] = wrap_box_angle(th1), wrap_box_angle(th2)
        along, across = rng.uniform(-150, 150, m), rng.uniform(-20, 20, m)  # lanes close: many pairs meet
        b2[:, 0] = b1[:, 0] + along * np.cos(th1) - across * np.sin(th1)
        b2[:, 1] = b1[:, 1] + along * np.sin(th1) + across * np.cos(th1)
        va = sp1[:, None] * np.column_stack([np.cos(th1), np.sin(th1)])
        vb = sp2[:, None] * np.column_stack([np.cos(th2), np.sin(th2)])
        ex = exact_pairs(b1, va, b2, vb)
        got = corner_pairs(b1, va, b2, vb)
        assert (np.isfinite(ex) & (ex > 0)).sum() > 300
        # the fallback ignores the tilt: a hull end sticks out by ~ size * tilt, which takes size * tilt /
        # closing speed seconds to close (the only error; 0 for exactly parallel headings)
        closing = np.abs(np.sum((vb - va) * va, axis=1)) / sp1
        bound = 1e-6 + np.sum(b1[:, 2:4] + b2[:, 2:4], axis=1) * tilt / closing
        fin = np.isfinite(ex)
        assert np.array_equal(np.isinf(got), ~fin), tilt
        assert np.all(np.abs(got[fin] - ex[fin]) <= bound[fin]), tilt
        if tilt <= 1e-9:
            assert same(got, ex, 1e-6).all()
    # the fallback is what answers (event 11, an end meets an end)
    res = ttc_matrix_corner(np.stack([b1[0], b1[0] + [100, 0, 0, 0, 0]]) * [1, 0, 1, 1, 0],
                            np.array([[5.0, 0], [-5.0 if opposite else 1.0, 0]]), return_details=True)
    assert res.ttc[0, 1] == pytest.approx((100 - b1[0, 2]) / (10.0 if opposite else 4.0))
    assert res.corner[0, 1] == -1 and res.side[0, 1] == (0 if opposite else 2)


def test_drift_breaks_the_method():
    """Heading (box axis) != course: the method puts the hull along the course, so a drifting tug's bow
    corner, swung forward and sideways, is not where it thinks.  It still equals exact on the
    velocity-aligned boxes it assumes."""
    big = np.array([0.0, 0.0, 200.0, 30.0, 0.0])  # at rest, spans x in [-100, 100], y in [-15, 15]
    hl, hw, speed = 20.0, 6.0, 3.0
    course = np.radians(-90.0)  # the tug comes straight up (image y down: -y is up)
    v = speed * np.array([np.cos(course), np.sin(course)])

    def pair(x, drift_deg):
        tug = np.array([x, 120.0, 2 * hl, 2 * hw, wrap_box_angle(course + np.radians(drift_deg))])
        return np.stack([big, tug]), np.stack([[0.0, 0.0], v])

    for drift in (0.0, 5.0, 10.0, 20.0, 30.0):
        boxes, vel = pair(-30.0, drift)  # bow-on into the big vessel's side
        got = ttc_matrix_corner(boxes, vel)[0, 1]
        aligned = boxes.copy()
        aligned[1, 4] = wrap_box_angle(course)
        assert got == pytest.approx(ttc_exact(aligned, vel)[0, 1], abs=1e-9)
        # the real hull reaches forward by hl cos δ + hw sin δ instead of hl: the method is late by that
        d = np.radians(drift)
        late = (hl * np.cos(d) + hw * np.sin(d) - hl) / speed
        assert got - ttc_exact(boxes, vel)[0, 1] == pytest.approx(late, abs=1e-6)
    assert late > 0.1
    # passing 2 px clear of the big vessel's end: the method says "no contact", the drifting hull
    # (half width hl sin δ + hw cos δ > hw) hits it
    x_clear = 100.0 + hw + 2.0
    assert np.isinf(ttc_exact(*pair(x_clear, 0.0))[0, 1]) and np.isinf(ttc_matrix_corner(*pair(x_clear, 0.0))[0, 1])
    for drift in (10.0, 20.0):
        assert np.isinf(ttc_matrix_corner(*pair(x_clear, drift))[0, 1])
        assert np.isfinite(ttc_exact(*pair(x_clear, drift))[0, 1])
    # and on random pairs with up to 20° drift most future contacts come out wrong
    b1, v1, b2, v2 = random_pairs(2000, seed=9, drift_deg=20)
    ex, got = exact_pairs(b1, v1, b2, v2), corner_pairs(b1, v1, b2, v2)
    fut = (ex > 0) & np.isfinite(ex)
    assert (~same(got[fut], ex[fut], 1e-3)).mean() > 0.5


# ---------------------------------------------------------------- details
def test_details_contact_point_corner_and_side_are_consistent():
    b1, v1, b2, v2 = random_pairs(1500, seed=13)
    boxes = np.empty((2 * 1500, 5))
    vel = np.empty((2 * 1500, 2))
    checked = 0
    for s in range(0, 1500, 100):
        k = 100
        boxes = np.empty((2 * k, 5))
        vel = np.empty((2 * k, 2))
        sl = slice(s, s + k)
        boxes[0::2], boxes[1::2], vel[0::2], vel[1::2] = b1[sl], b2[sl], v1[sl], v2[sl]
        res = ttc_matrix_corner(boxes, vel, return_details=True)
        assert res.method == "corner"
        for r in range(0, 2 * k, 2):
            q = r + 1
            t = res.ttc[r, q]
            for arr in (res.ttc, res.corner_of, res.corner, res.side_of, res.side):
                assert arr[r, q] == arr[q, r]
            if not np.isfinite(t):
                assert np.isnan(res.contact[r, q]).all() and res.corner[r, q] == -1
                continue
            if t == 0:
                assert np.isfinite(res.contact[r, q]).all()
                continue
            moved = boxes[[r, q]].copy()
            moved[:, :2] += t * vel[[r, q]]
            p = res.contact[r, q]
            polys = shapely.polygons(box_corners(moved))
            assert shapely.distance(polys, shapely.Point(p)).max() < 1e-6
            ci, k_, si, side = res.corner_of[r, q], res.corner[r, q], res.side_of[r, q], res.side[r, q]
            assert {ci, si} == {r, q} and 0 <= k_ < 4 and 0 <= side < 4
            # the box whose velocity gives the front: the method's own rectangles (boxes are aligned here)
            own = moved.copy()
            for idx, row in ((0, r), (1, q)):
                own[idx, 4] = np.arctan2(vel[row, 1], vel[row, 0])
            cc = box_corners(own[0 if ci == r else 1])[k_]
            assert np.hypot(*(cc - p)) < 1e-6
            sc = box_corners(own[0 if si == r else 1])
            seg = shapely.LineString([sc[side], sc[(side + 1) % 4]])
            assert seg.distance(shapely.Point(p)) < 1e-6
            checked += 1
    assert checked > 150


def test_details_overlap_and_describe():
    boxes = np.array([[0, 0, 40, 10, 0], [100, -100, 20, 6, -np.pi / 2], [10, 0, 10, 5, 0.3]], float)
    res = ttc_matrix_corner(boxes, [[5, 0], [0, 5], [1, 1]], return_details=True)
    assert res.ttc[0, 1] == pytest.approx(17.0)
    assert res.contact[0, 1] == pytest.approx([97.0, -5.0])
    # the tug (1) meets the big vessel's n-side ("right" in the vessel frame is -n ... here y = -5)
    assert res.corner_of[0, 1] == 1 and res.side_of[0, 1] == 0 and res.side[0, 1] == 1
    assert res.ttc[0, 2] == 0 and res.corner[0, 2] == -1
    inter = shapely.Polygon(box_corners(boxes[0])).intersection(shapely.Polygon(
        box_corners(np.array([10, 0, 10, 5, np.pi / 4]))))
    assert res.contact[0, 2] == pytest.approx([inter.centroid.x, inter.centroid.y], abs=1e-9)
    assert "meets" in res.describe(0, 1) and "overlapping" in res.describe(0, 2)


# ---------------------------------------------------------------- bad input
def test_bad_input_defined_results_without_warnings():
    boxes = np.array([
        [0, 0, 10, 4, 0],        # 0
        [np.nan, 0, 10, 4, 0],   # 1 NaN box
        [30, 0, 10, 4, 0],       # 2
        [30, 0, 10, 4, 0],       # 3 identical to 2
        [60, 0, 0, 0, 0],        # 4 zero-size (a point)
        [0, 50, 10, 4, np.inf],  # 5 inf angle
        [90, 0, 10, 4, 0],       # 6 velocity inf
    ], float)
    vel = np.array([[1, 0], [1, 0], [0, 0], [0, 0], [-1, 0], [0, 0], [np.inf, 0]], float)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        t = ttc_matrix_corner(boxes, vel)
        res = ttc_matrix_corner(boxes, vel, return_details=True)
        empty = ttc_matrix_corner(np.zeros((0, 5)), np.zeros((0, 2)))
        empty_d = ttc_matrix_corner([], [], return_details=True)
    assert empty.shape == (0, 0) and empty_d.ttc.shape == (0, 0)
    assert np.array_equal(t, t.T) and not np.isnan(t).any()
    for bad in (1, 5, 6):  # non-finite rows: inf with everyone (the TTCResult convention)
        assert np.all(np.isinf(t[bad])) and np.all(res.corner_of[bad] == -1)
    assert t[2, 3] == 0.0  # identical boxes overlap
    finite = [0, 2, 3, 4]
    ex = ttc_exact(boxes[finite], vel[finite])
    assert same(t[np.ix_(finite, finite)], ex).all()
    assert t[0, 2] == pytest.approx(20.0) and t[2, 4] == pytest.approx(25.0)  # the point runs into box 2
    assert np.array_equal(res.ttc, t)
    with pytest.raises(ValueError, match="boxes must have shape"):
        ttc_matrix_corner(np.zeros((3, 4)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="velocities must have shape"):
        ttc_matrix_corner(np.zeros((3, 5)), np.zeros((2, 2)))


def test_kernel_events_codes():
    b1, v1, b2, v2 = random_pairs(2000, seed=17)
    u = lambda v: v / np.hypot(*v.T)[:, None]  # noqa: E731
    with np.errstate(all="ignore"):
        t, ev, pt, mir = ttc_pairs_corner(b1[:, :2], u(v1), np.hypot(*v1.T), b1[:, 2] / 2, b1[:, 3] / 2,
                                          b2[:, :2], u(v2), np.hypot(*v2.T), b2[:, 2] / 2, b2[:, 3] / 2,
                                          details=True)
    assert np.array_equal(ev == EVENT_NONE, np.isinf(t)) and np.array_equal(ev == EVENT_OVERLAP, t == 0)
    assert not (ev == EVENT_PARALLEL).any()
    counts = np.bincount(ev[(ev >= 1) & (ev <= 10)], minlength=11)[1:]
    assert np.all(counts > 0), counts  # all 10 table rows occur as first contacts
    assert mir.any() and (~mir).any()


def test_pruning_changes_nothing():
    """The bounding-circle pre-test only skips pairs that can never touch."""
    rng = np.random.default_rng(23)
    n = 150
    th = rng.uniform(-np.pi, np.pi, n)
    boxes = np.column_stack([rng.uniform(0, 600, (n, 2)), rng.uniform(10, 60, n), rng.uniform(3, 10, n),
                             wrap_box_angle(th)])
    vel = np.where(rng.random(n) < 0.2, 0.0, rng.uniform(1, 6, n))[:, None] * np.column_stack([np.cos(th), np.sin(th)])
    vel[3] = np.nan
    a = ttc_matrix_corner(boxes, vel)
    b = ttc_matrix_corner(boxes, vel, prune=False)
    assert np.isfinite(a).sum() > 300
    assert np.array_equal(a, b)
    ra, rb = ttc_matrix_corner(boxes, vel, True), ttc_matrix_corner(boxes, vel, True, prune=False)
    for f in ("corner_of", "corner", "side_of", "side"):
        assert np.array_equal(getattr(ra, f), getattr(rb, f))
    assert np.array_equal(np.isnan(ra.contact), np.isnan(rb.contact))
    assert np.allclose(ra.contact, rb.contact, equal_nan=True)


# ---------------------------------------------------------------- A1's scenario families and oracle
from hypothesis import HealthCheck, given, settings  # noqa: E402
from oracle import FAMILIES, N_PARAMS, case_batches, make_cases, oracle_boxes  # noqa: E402

from harborwatch.ttc.exact import ttc_pairs  # noqa: E402


def align_to_velocity(boxes, vel):
    """The corner method's assumption: the long axis along the velocity (vessels at rest keep their box)."""
    out = boxes.copy()
    moving = np.hypot(vel[:, 0], vel[:, 1]) > 1e-6
    out[moving, 4] = np.arctan2(vel[moving, 1], vel[moving, 0])
    return out


def test_equals_exact_on_a1_families_10000_cases():
    """A1's seeded cases (random, head-on, overtaking, aimed, grazing, parallel, stationary, overlapping),
    boxes turned along their velocity: corner = exact to 1e-6 s in every family."""
    rng = np.random.default_rng(20221)
    p = 10_000
    fam = np.arange(p) % len(FAMILIES)
    a, b, va, vb = make_cases(rng.random((p, N_PARAMS)), fam)
    a, b = align_to_velocity(a, va), align_to_velocity(b, vb)
    ex = ttc_pairs(a, b, va, vb)
    got = corner_pairs(a, va, b, vb)
    for k, name in enumerate(FAMILIES):
        m = fam == k
        bad = ~same(got[m], ex[m])
        assert not bad.any(), (name, got[m][bad][:3], ex[m][bad][:3])
    assert ((ex > 0) & np.isfinite(ex)).sum() > 2000
    # the oracle (shapely, no separating axes) on a subset, as an independent check
    sub = np.arange(0, p, 10)
    ref, dmin = oracle_boxes(a[sub], b[sub], va[sub], vb[sub], 100.0)
    g = np.where(got[sub] > 100.0, np.inf, got[sub])  # the oracle looks 100 s ahead
    fr, fg = np.isfinite(ref), np.isfinite(g)
    assert np.all(dmin[fr != fg] <= 1e-7)  # contact or not may differ only for grazes within 1e-7 px
    assert (fr == fg).mean() > 0.99
    both = fr & fg
    assert both.sum() > 250 and np.abs(g[both] - ref[both]).max() <= 1e-6


def test_differs_from_exact_on_a1_raw_cases():
    """Without aligning (box angles arbitrary w.r.t. the velocity, i.e. drift of any size) the method is
    wrong on most future contacts; vessels at rest and overlaps now are still right."""
    rng = np.random.default_rng(20222)
    p = 4000
    fam = np.arange(p) % len(FAMILIES)
    a, b, va, vb = make_cases(rng.random((p, N_PARAMS)), fam)
    ex = ttc_pairs(a, b, va, vb)
    got = corner_pairs(a, va, b, vb)
    rand = (fam == FAMILIES.index("random")) & (ex > 0) & np.isfinite(ex)
    assert (~same(got[rand], ex[rand], 1e-3)).mean() > 0.5
    both_still = (np.hypot(*va.T) == 0) & (np.hypot(*vb.T) == 0)
    assert same(got[both_still], ex[both_still]).all()


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(case_batches(40))
def test_equals_exact_hypothesis(batch):
    u, fam, offset = batch
    a, b, va, vb = make_cases(u, fam, offset)
    a, b = align_to_velocity(a, va), align_to_velocity(b, vb)
    ex = ttc_pairs(a, b, va, vb)
    got = corner_pairs(a, va, b, vb)
    # far from the origin (offset 1e5 px) both lose ~1e-11 px of position: allow the matching tolerance
    tol = 1e-6 + 1e-12 * (offset + 1e3) / np.maximum(1e-3, np.hypot(*(vb - va).T))
    both_inf = np.isinf(got) & np.isinf(ex)
    diff = np.where(both_inf, 0.0, got) - np.where(both_inf, 0.0, ex)
    ok = both_inf | (np.abs(diff) <= tol)
    assert ok.all(), (got[~ok][:3], ex[~ok][:3])


def test_negative_sizes_and_huge_values():
    boxes = np.array([[0, 0, 10, 4, 0.5], [30, 0, 10, 4, 0.0]], float)
    vel = np.array([[2.0, 0], [-1.0, 0]])
    neg = boxes * [1, 1, -1, -1, 1]
    assert np.array_equal(ttc_matrix_corner(neg, vel), ttc_matrix_corner(boxes, vel))  # sizes by |value|
    huge = np.array([[1e300, 0, 10, 4, 0], [0, 1e300, 1e300, 4, 0], [0, 0, 10, 4, 0.5],
                     [5e307, 5e307, 1e307, 1e307, 0]], float)
    hv = np.array([[1e300, 0], [0, -1e300], [1, 0], [1e-300, 0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        t = ttc_matrix_corner(huge, hv)
        r = ttc_matrix_corner(huge, hv, return_details=True)
    assert np.array_equal(t, t.T) and not np.isnan(t).any() and np.array_equal(r.ttc, t)
    assert t[1, 2] == pytest.approx(0.5)  # a 1e300-long vessel at 1e300 px/s still gives a sane time


def test_equal_velocities_in_line_never_meet():
    """Found by the hypothesis test: two vessels in line with the same velocity, one near the origin. Their
    speeds' difference is rounding (~1e-15 px/s), which once gave a 'contact' in 5.9e16 s; the exact method
    says never, and so must the corner method."""
    boxes = np.array([[1.11022302e-13, 1.11022302e-13, 2.0, 1.0, -2.35619449],
                      [-150.0, -150.0, 2.0, 1.0, -2.35619449]])
    vel = np.array([[-15.0, -15.0], [-15.0, -15.0]])
    t = ttc_matrix_corner(boxes, vel)
    assert np.isinf(t[0, 1]) and np.isinf(t[1, 0])
    # a real closing in line, however slow, is still found
    slow = vel.copy()
    slow[1] = [-15.0 + 1e-3, -15.0 + 1e-3]                       # the one ahead slightly slower
    assert np.isfinite(ttc_matrix_corner(boxes, slow)[0, 1])
