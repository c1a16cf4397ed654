"""Exact separating-axis TTC against the shapely brute-force oracle, and its conventions on bad input."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings

from harborwatch.geometry import box_corners
from harborwatch.ttc import ttc_matrix, ttc_polygons
from harborwatch.ttc.exact import candidate_pairs, ttc_pairs
from oracle import FAMILIES, N_PARAMS, case_batches, make_cases, oracle_boxes, oracle_ttc

HORIZON = 100.0
TOL_S = 1e-6
GRAZE_PX = 1e-7  # a closest approach this near touching is ambiguous in floating point


def _check_against_oracle(a, b, va, vb, exact):
    ref, dmin = oracle_boxes(a, b, va, vb, HORIZON)
    fr, fe = np.isfinite(ref), np.isfinite(exact)
    disagree = fr != fe
    # Contact/no-contact may differ only where the closest approach is within GRAZE_PX of touching.
    assert np.all(dmin[disagree] <= GRAZE_PX), (np.flatnonzero(disagree)[:5], ref[disagree][:5], exact[disagree][:5])
    both = fr & fe
    err = np.abs(ref[both] - exact[both])
    assert err.size == 0 or err.max() <= TOL_S, (err.max(), np.flatnonzero(both)[err.argmax()])
    return ref


def test_exact_matches_oracle_10000_seeded_cases():
    rng = np.random.default_rng(20221)
    p = 10_000
    fam = np.arange(p) % len(FAMILIES)
    a, b, va, vb = make_cases(rng.random((p, N_PARAMS)), fam)
    exact = ttc_pairs(a, b, va, vb, HORIZON)
    ref = _check_against_oracle(a, b, va, vb, exact)
    # The sample is not degenerate: every family contributes, contacts now, later and never all occur.
    finite = np.isfinite(ref)
    assert 0.3 * p < finite.sum() < 0.8 * p
    assert (ref == 0).sum() > 1000 and ((ref > 0) & finite).sum() > 2000
    for k, name in enumerate(FAMILIES):
        if name not in ("parallel", "stationary", "overlapping"):
            assert ((ref[fam == k] > 0) & np.isfinite(ref[fam == k])).sum() > 50, name


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(case_batches(40))
def test_exact_matches_oracle_hypothesis(batch):
    u, fam, offset = batch
    a, b, va, vb = make_cases(u, fam, offset)
    exact = ttc_pairs(a, b, va, vb, HORIZON)
    _check_against_oracle(a, b, va, vb, exact)


def test_matrix_equals_pairs_with_pruning():
    """The pruned N x N path gives exactly the unpruned pairwise answer for every pair."""
    rng = np.random.default_rng(3)
    n = 150
    boxes = np.column_stack([rng.uniform(0, 800, (n, 2)), rng.uniform(5, 60, n), rng.uniform(2, 15, n),
                             rng.uniform(-np.pi, np.pi, n)])
    vel = rng.normal(0, 8, (n, 2))
    for horizon, offset in ((np.inf, 0.0), (20.0, 0.0), (np.inf, 1e5), (20.0, -3e6), (np.inf, 2e9)):
        boxes = boxes.copy()
        boxes[:, :2] += offset
        mat = ttc_matrix(boxes, vel, horizon_s=horizon)
        i, j = np.triu_indices(n, 1)
        pairs = ttc_pairs(boxes[i], boxes[j], vel[i], vel[j], horizon)
        np.testing.assert_array_equal(mat[i, j], pairs)
        np.testing.assert_array_equal(mat, mat.T)
        assert np.isinf(np.diag(mat)).all()
        assert np.isfinite(pairs).sum() > 20


def test_public_matrix_on_oracle_cases():
    rng = np.random.default_rng(7)
    p = 400
    a, b, va, vb = make_cases(rng.random((p, N_PARAMS)), np.arange(p) % len(FAMILIES))
    got = np.array([ttc_matrix(np.stack([a[k], b[k]]), np.stack([va[k], vb[k]]), horizon_s=HORIZON)[0, 1]
                    for k in range(p)])
    _check_against_oracle(a, b, va, vb, got)


def test_head_on_closed_form():
    boxes = np.array([[0, 0, 10, 4, 0], [30, 0, 10, 4, np.pi]], float)
    t = ttc_matrix(boxes, np.array([[5.0, 0], [-5.0, 0]]))
    assert t[0, 1] == pytest.approx(2.0, abs=1e-9)
    # Rotated scene, far from the origin: same answer.
    rot = 0.7
    c, s = np.cos(rot), np.sin(rot)
    R = np.array([[c, -s], [s, c]])
    b2 = boxes.copy()
    b2[:, :2] = boxes[:, :2] @ R.T + 1e5
    b2[:, 4] += rot
    v2 = np.array([[5.0, 0], [-5.0, 0]]) @ R.T
    assert ttc_matrix(b2, v2)[0, 1] == pytest.approx(2.0, abs=1e-8)


def test_touching_overlapping_identical_are_zero():
    boxes = np.array([[0, 0, 10, 4, 0], [10, 0, 10, 4, 0], [0, 0, 10, 4, 0], [3, 1, 10, 4, 0.3]], float)
    t = ttc_matrix(boxes, np.zeros((4, 2)))
    assert t[0, 1] == 0 and t[0, 2] == 0 and t[0, 3] == 0
    # Sliding along a shared edge (parallel motion at zero gap) is contact now.
    t = ttc_matrix(boxes[:2], np.array([[0.0, 3.0], [0.0, -3.0]]))
    assert t[0, 1] == 0


def test_grazing_parallel_pass_and_gap():
    a = [0, 0, 20, 4, 0]
    for gap, expect_hit in ((0.01, False), (-0.01, True), (0.0, True)):
        b = [-50, 4 + gap, 20, 4, 0]
        t = ttc_matrix(np.array([a, b], float), np.array([[0.0, 0], [10.0, 0]]))[0, 1]
        assert np.isfinite(t) == expect_hit, gap
        if expect_hit:
            assert t == pytest.approx(3.0, abs=1e-9)


def test_parallel_same_velocity_never_meet_and_moving_apart():
    boxes = np.array([[0, 0, 10, 4, 0], [20, 0, 10, 4, 0]], float)
    assert np.isinf(ttc_matrix(boxes, np.array([[3.0, 1.0], [3.0, 1.0]]))[0, 1])
    assert np.isinf(ttc_matrix(boxes, np.array([[-1.0, 0], [1.0, 0]]))[0, 1])
    assert np.isinf(ttc_matrix(boxes, np.zeros((2, 2)))[0, 1])


def test_horizon_cuts_late_contacts():
    boxes = np.array([[0, 0, 10, 4, 0], [110, 0, 10, 4, 0]], float)
    vel = np.array([[1.0, 0], [0, 0]])
    assert ttc_matrix(boxes, vel)[0, 1] == pytest.approx(100.0, abs=1e-6)
    assert np.isinf(ttc_matrix(boxes, vel, horizon_s=99.0)[0, 1])
    assert ttc_matrix(boxes, vel, horizon_s=101.0)[0, 1] == pytest.approx(100.0, abs=1e-6)


def test_bad_input_defined_and_silent():
    boxes = np.array([[0, 0, 10, 4, 0], [20, 0, 10, 4, 0], [np.nan, 0, 10, 4, 0], [40, 0, np.inf, 4, 0],
                      [60, 0, 0, 0, 0], [60, 0, 0, 0, 0], [0, 30, 10, 4, np.nan]], float)
    vel = np.array([[1.0, 0], [-1.0, 0], [0, 0], [0, 0], [np.nan, 0], [0, 0], [0, 0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        t = ttc_matrix(boxes, vel)
        r = ttc_matrix(boxes, vel, return_details=True)
        assert ttc_matrix(np.zeros((0, 5)), np.zeros((0, 2))).shape == (0, 0)
        assert ttc_matrix(np.zeros((1, 5)), np.zeros((1, 2))).tolist() == [[np.inf]]
        assert ttc_polygons([], np.zeros((0, 2))).shape == (0, 0)
        assert ttc_pairs(np.zeros((0, 5)), np.zeros((0, 5)), np.zeros((0, 2)), np.zeros((0, 2))).shape == (0,)
    assert t[0, 1] == pytest.approx(5.0, abs=1e-6)
    assert np.isinf(t[2]).all() and np.isinf(t[3]).all() and np.isinf(t[4]).all() and np.isinf(t[6]).all()
    # Two points at the same place touch now; a point meets a box like a point does.
    assert t[5, 5] == np.inf
    pts = ttc_matrix(np.array([[0, 0, 0, 0, 0], [0, 0, 0, 0, 0.4], [10, 0, 10, 2, 0]], float),
                     np.array([[0, 0], [0, 0], [-1.0, 0]]))
    assert pts[0, 1] == 0 and pts[0, 2] == pytest.approx(5.0, abs=1e-6)
    np.testing.assert_array_equal(r.ttc, t)
    assert np.isnan(r.contact[2]).all() and (r.corner[2] == -1).all()
    with pytest.raises(ValueError):
        ttc_matrix(np.zeros((3, 4)), np.zeros((3, 2)))
    with pytest.raises(ValueError):
        ttc_matrix(np.zeros((3, 5)), np.zeros((2, 2)))
    with pytest.raises(ValueError):
        ttc_matrix(np.zeros((2, 5)), np.zeros((2, 2)), method="nope")


def _polygon_at(box, vel, t):
    b = np.array(box, float)
    b[:2] += np.asarray(vel) * t
    return box_corners(b)


def test_details_contact_lies_on_both_boxes_and_labels_match():
    rng = np.random.default_rng(11)
    p = 3000
    a, b, va, vb = make_cases(rng.random((p, N_PARAMS)), rng.integers(0, 5, p))
    checked = 0
    for k in range(p):
        boxes = np.stack([a[k], b[k]])
        vel = np.stack([va[k], vb[k]])
        r = ttc_matrix(boxes, vel, return_details=True)
        t = r.ttc[0, 1]
        if not np.isfinite(t) or t == 0:
            continue
        checked += 1
        polys = [_polygon_at(boxes[q], vel[q], t) for q in range(2)]
        pt = shapely.points(r.contact[0, 1])
        for q in range(2):
            assert shapely.distance(shapely.polygons(polys[q]), pt) < 1e-6
        np.testing.assert_array_equal(r.contact[0, 1], r.contact[1, 0])
        so, side = r.side_of[0, 1], r.side[0, 1]
        assert so in (0, 1) and 0 <= side < 4
        p0, p1 = polys[so][side], polys[so][(side + 1) % 4]
        seg = shapely.linestrings(np.stack([p0, p1]))
        assert shapely.distance(seg, pt) < 1e-6
        if r.corner[0, 1] >= 0:
            co = r.corner_of[0, 1]
            assert co == 1 - so
            assert np.linalg.norm(polys[co][r.corner[0, 1]] - r.contact[0, 1]) < 1e-6
    assert checked > 500


def test_details_named_event():
    # B's front (+e end) meets A's left (n side, +y) straight on: corner of B against A's left side.
    boxes = np.array([[0, 0, 40, 10, 0], [0, 40, 20, 6, -np.pi / 2 + 0.2]], float)
    r = ttc_matrix(boxes, np.array([[0, 0], [0, -5.0]]), return_details=True)
    assert np.isfinite(r.ttc[0, 1])
    assert r.side_of[0, 1] == 0 and r.side[0, 1] == 3  # left side DA of A
    assert r.corner_of[0, 1] == 1 and r.corner[0, 1] in (0, 1)  # a front corner of B
    # Overlapping now: contact is the overlap centroid.
    r = ttc_matrix(np.array([[0, 0, 10, 4, 0], [4, 0, 10, 4, 0]], float), np.zeros((2, 2)), return_details=True)
    assert r.ttc[0, 1] == 0 and np.allclose(r.contact[0, 1], [2.0, 0.0])


def test_polygons_equal_boxes_and_oracle_on_hulls():
    rng = np.random.default_rng(5)
    n = 60
    boxes = np.column_stack([rng.uniform(0, 300, (n, 2)), rng.uniform(5, 40, n), rng.uniform(2, 10, n),
                             rng.uniform(-3, 3, n)])
    vel = rng.normal(0, 5, (n, 2))
    tb = ttc_matrix(boxes, vel)
    tp = ttc_polygons(list(box_corners(boxes)), vel)
    fin = np.isfinite(tb)
    np.testing.assert_array_equal(fin, np.isfinite(tp))
    assert np.abs(tb[fin] - tp[fin]).max() < 1e-9 and fin.sum() > 20
    # Random convex hulls of 3-12 vertices (as from masks) against the oracle.
    p = 1500
    k = 12
    hulls_a, hulls_b = [], []
    for q in range(p):
        for hulls in (hulls_a, hulls_b):
            pts = rng.normal(0, rng.uniform(3, 20), (rng.integers(3, k + 1), 2))
            hulls.append(np.asarray(shapely.convex_hull(shapely.multipoints(pts)).exterior.coords)[:-1])
    shift = rng.uniform(-80, 80, (p, 2))
    wa = rng.normal(0, 4, (p, 2))
    wb = rng.normal(0, 4, (p, 2)) - shift * 0.1
    got = np.array([ttc_polygons([hulls_a[q], hulls_b[q] + shift[q]], np.stack([wa[q], wb[q]]),
                                 horizon_s=HORIZON)[0, 1] for q in range(p)])
    kmax = k
    pad = lambda hs: np.stack([np.vstack([h, np.repeat(h[-1:], kmax - len(h), 0)]) for h in hs])  # noqa: E731
    ref, dmin = oracle_ttc(pad(hulls_a), pad([h + s for h, s in zip(hulls_b, shift)]), wb - wa, HORIZON)
    fr, fe = np.isfinite(ref), np.isfinite(got)
    assert np.all(dmin[fr != fe] <= GRAZE_PX)
    both = fr & fe
    assert both.sum() > 200 and np.abs(ref[both] - got[both]).max() <= TOL_S


def test_polygons_degenerate_hulls():
    pt = np.array([[5.0, 0.0]])
    seg = np.array([[0.0, -1.0], [0.0, 1.0]])
    sq = np.array([[0, 0], [2, 0], [2, 2], [0, 2]], float)
    t = ttc_polygons([pt, seg, sq + [10, -1], np.zeros((0, 2))],
                     np.array([[-1.0, 0], [0, 0], [-2.0, 0], [1.0, 0]]))
    assert t[0, 1] == pytest.approx(5.0, abs=1e-6)
    assert t[1, 2] == pytest.approx(5.0, abs=1e-6)
    assert np.isinf(t[3]).all()
    # Collinear segments moving along their common line.
    s1 = np.array([[0.0, 0.0], [4.0, 0.0]])
    s2 = np.array([[10.0, 0.0], [12.0, 0.0]])
    assert ttc_polygons([s1, s2], np.array([[2.0, 0], [0, 0]]))[0, 1] == pytest.approx(3.0, abs=1e-6)


def test_candidate_pairs_is_conservative():
    rng = np.random.default_rng(2)
    n = 150
    c = rng.uniform(0, 700, (n, 2))
    r = rng.uniform(1, 30, n)
    v = rng.normal(0, 10, (n, 2))
    i, j = candidate_pairs(c, r, v, 30.0)
    keep = np.zeros((n, n), bool)
    keep[i, j] = True
    # Dense time sampling: any pair whose circles touch within 30 s must be a candidate.
    ts = np.linspace(0, 30, 601)
    iu, ju = np.triu_indices(n, 1)
    rel = (c[ju] - c[iu])[:, None, :] + (v[ju] - v[iu])[:, None, :] * ts[None, :, None]
    meets = (np.linalg.norm(rel, axis=2) <= (r[iu] + r[ju])[:, None]).any(axis=1)
    assert meets.sum() > 50
    assert keep[iu[meets], ju[meets]].all()
    assert keep.sum() < 3 * meets.sum() + 10  # and it prunes


def test_polygon_details_match_box_details():
    rng = np.random.default_rng(21)
    n = 60
    boxes = np.column_stack([rng.uniform(0, 400, (n, 2)), rng.uniform(5, 40, n), rng.uniform(2, 10, n),
                             rng.uniform(-3, 3, n)])
    vel = rng.normal(0, 5, (n, 2))
    rb = ttc_matrix(boxes, vel, return_details=True)
    rp = ttc_polygons(list(box_corners(boxes)), vel, return_details=True)
    later = np.isfinite(rb.ttc) & (rb.ttc > 0)
    assert later.sum() > 20
    for name in ("corner_of", "corner", "side_of", "side"):
        np.testing.assert_array_equal(getattr(rb, name)[later], getattr(rp, name)[later])
    fin = np.isfinite(rb.ttc)
    np.testing.assert_allclose(rb.contact[fin], rp.contact[fin], atol=1e-6)
    assert np.isnan(rp.contact[~fin]).all()
