"""Constant-turn-rate TTC: equals exact at zero turn rate, matches a shapely brute force when turning."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import shapely

from harborwatch.geometry import box_corners
from harborwatch.ttc import ttc_matrix
from harborwatch.ttc.exact import sat_boxes
from harborwatch.ttc.turning import ttc_turning, turning_pose
from oracle import FAMILIES, N_PARAMS, make_cases

HORIZON = 60.0


def test_pose_is_a_circle_and_straight_at_zero_rate():
    c0 = np.array([[10.0, 20.0]])
    v = np.array([[3.0, 4.0]])
    w = np.array([0.25])
    ts = np.linspace(0, 2 * np.pi / 0.25, 50)
    pts = np.vstack([turning_pose(c0, v, w, np.array([t]))[0] for t in ts])
    radius = 5.0 / 0.25
    centre = c0[0] + radius * np.array([-4.0, 3.0]) / 5.0  # to the +90 deg side of the velocity
    np.testing.assert_allclose(np.linalg.norm(pts - centre, axis=1), radius, atol=1e-9)
    np.testing.assert_allclose(pts[-1], c0[0], atol=1e-9)
    c, a = turning_pose(c0, v, np.zeros(1), np.array([2.0]))
    np.testing.assert_allclose(c, c0 + 2 * v) and np.testing.assert_allclose(a, 0)
    c_small, _ = turning_pose(c0, v, np.array([1e-12]), np.array([2.0]))
    np.testing.assert_allclose(c_small, c0 + 2 * v, atol=1e-9)


def test_zero_turn_rate_equals_exact_matrix():
    rng = np.random.default_rng(4)
    n = 80
    boxes = np.column_stack([rng.uniform(0, 900, (n, 2)), rng.uniform(10, 80, n), rng.uniform(3, 15, n),
                             rng.uniform(-np.pi, np.pi, n)])
    vel = rng.normal(0, 8, (n, 2))
    ex = ttc_matrix(boxes, vel, horizon_s=HORIZON)
    tu = ttc_turning(boxes, vel, np.zeros(n), horizon_s=HORIZON)
    fin = np.isfinite(ex)
    np.testing.assert_array_equal(fin, np.isfinite(tu))
    assert fin.sum() > 20 and np.abs(ex[fin] - tu[fin]).max() < 1e-6
    # Hulls (box corners) turning about the box centres give the same.
    tp = ttc_turning(list(box_corners(boxes)), vel, np.zeros(n), horizon_s=HORIZON, centres=boxes[:, :2])
    np.testing.assert_array_equal(fin, np.isfinite(tp))
    assert np.abs(ex[fin] - tp[fin]).max() < 1e-6


def test_zero_turn_rate_on_oracle_families():
    rng = np.random.default_rng(8)
    p = 300
    a, b, va, vb = make_cases(rng.random((p, N_PARAMS)), np.arange(p) % len(FAMILIES))
    got = np.array([ttc_turning(np.stack([a[k], b[k]]), np.stack([va[k], vb[k]]), np.zeros(2), HORIZON)[0, 1]
                    for k in range(p)])
    te, tl, _ = sat_boxes(a, b, va, vb)
    ex = np.where((te <= tl) & (tl >= 0) & (te <= HORIZON), np.maximum(te, 0), np.inf)
    disagree = np.isfinite(ex) != np.isfinite(got)
    # Only contacts shorter than h_min = horizon / 2000 may be missed.
    assert np.all((tl - np.maximum(te, 0))[disagree] < HORIZON / 2000)
    both = np.isfinite(ex) & np.isfinite(got)
    assert both.sum() > 100 and np.abs(ex[both] - got[both]).max() < 1e-6


def _oracle_turning(box_a, box_b, va, vb, wa, wb, horizon, steps):
    """Brute force: shapely polygons of the turned boxes on a fine grid of times, then bisection."""
    def polys(ts):
        out = []
        for box, v, w in ((box_a, va, wa), (box_b, vb, wb)):
            k = len(ts)
            c, ang = turning_pose(np.repeat(box[None, :2], k, 0), np.repeat(v[None], k, 0), np.full(k, w), ts)
            boxes = np.column_stack([c, np.repeat(box[None, 2:4], k, 0), box[4] + ang])
            out.append(shapely.polygons(box_corners(boxes)))
        return out

    ts = np.linspace(0, horizon, steps + 1)
    hit = shapely.intersects(*polys(ts))
    if not hit.any():
        return np.inf
    k = int(hit.argmax())
    if k == 0:
        return 0.0
    lo, hi = ts[k - 1], ts[k]
    for _ in range(50):
        m = 0.5 * (lo + hi)
        if shapely.intersects(*polys(np.array([m])))[0]:
            hi = m
        else:
            lo = m
    return hi


def test_turning_matches_shapely_brute_force():
    rng = np.random.default_rng(12)
    checked = hits = 0
    for _ in range(200):
        box_a = np.array([0.0, 0.0, rng.uniform(20, 60), rng.uniform(5, 12), rng.uniform(-np.pi, np.pi)])
        box_b = np.array([rng.uniform(-250, 250), rng.uniform(-250, 250), rng.uniform(20, 60), rng.uniform(5, 12),
                          0.0])
        va = rng.uniform(0, 6) * np.array([np.cos(box_a[4]), np.sin(box_a[4])])
        to_a = -box_b[:2] / np.linalg.norm(box_b[:2])
        hb = np.arctan2(to_a[1], to_a[0]) + rng.uniform(-0.3, 0.3)
        box_b[4] = hb
        vb = rng.uniform(3, 12) * np.array([np.cos(hb), np.sin(hb)])
        wa, wb = rng.uniform(-0.05, 0.05), rng.uniform(-0.08, 0.08)
        got = ttc_turning(np.stack([box_a, box_b]), np.stack([va, vb]), np.array([wa, wb]), HORIZON)[0, 1]
        ref = _oracle_turning(box_a, box_b, va, vb, wa, wb, HORIZON, 3000)
        if np.isfinite(got) != np.isfinite(ref):
            # Only extreme grazing can differ: at 10x finer resolution both must agree.
            got = ttc_turning(np.stack([box_a, box_b]), np.stack([va, vb]), np.array([wa, wb]), HORIZON,
                              min_steps=20000)[0, 1]
            ref = _oracle_turning(box_a, box_b, va, vb, wa, wb, HORIZON, 30000)
        assert np.isfinite(got) == np.isfinite(ref)
        if np.isfinite(ref):
            assert got == pytest.approx(ref, abs=1e-6)
            hits += 1
        checked += 1
    assert hits > 40


def test_turning_changes_the_answer():
    # B heads straight past A's bow; turning towards A makes them meet, turning away avoids it.
    boxes = np.array([[0, 0, 40, 10, 0], [-100, -60, 40, 10, 0]], float)
    vel = np.array([[0.0, 0], [10.0, 0]])
    straight = ttc_turning(boxes, vel, np.zeros(2), HORIZON)[0, 1]
    towards = ttc_turning(boxes, vel, np.array([0.0, 0.08]), HORIZON)[0, 1]
    away = ttc_turning(boxes, vel, np.array([0.0, -0.08]), HORIZON)[0, 1]
    assert np.isinf(straight) and np.isfinite(towards) and np.isinf(away)


def test_turning_bad_input():
    boxes = np.array([[0, 0, 40, 10, 0], [100, 0, 40, 10, np.pi], [np.nan, 0, 1, 1, 0]], float)
    vel = np.array([[5.0, 0], [-5.0, 0], [0, 0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        t = ttc_turning(boxes, vel, np.array([0.0, np.nan, 0.0]), HORIZON)
        assert np.isinf(t).all()
        t = ttc_turning(boxes, vel, np.zeros(3), HORIZON)
        assert t[0, 1] == pytest.approx(6.0, abs=1e-6) and np.isinf(t[2]).all()
        assert ttc_turning(np.zeros((0, 5)), np.zeros((0, 2)), np.zeros(0)).shape == (0, 0)
        assert ttc_turning([np.zeros((0, 2)), np.ones((1, 2))], np.zeros((2, 2)), np.zeros(2)).tolist() == [
            [np.inf, np.inf], [np.inf, np.inf]]
    with pytest.raises(ValueError):
        ttc_turning(boxes, vel, np.zeros(3), horizon_s=np.inf)
    with pytest.raises(ValueError):
        ttc_turning(boxes, vel, np.zeros(2))
