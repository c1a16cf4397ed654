"""Assignment: Hungarian matching with a cost ceiling, gating, cosine gallery distance, cascade order."""

import numpy as np
import pytest

from harborwatch.track.assign import (INFTY_COST, cosine_distance, gate, iou_cost, matching_cascade,
                                      min_cost_matching)


def test_min_cost_matching_is_optimal_not_greedy():
    # greedy would take (0, 0) = 0.1 and leave (1, 1) = 0.9; the optimum is 0.3 + 0.3
    cost = np.array([[0.1, 0.3], [0.3, 0.9]])
    m, ut, ud = min_cost_matching(cost, max_cost=1.0)
    assert sorted(map(tuple, m.tolist())) == [(0, 1), (1, 0)]
    assert len(ut) == 0 and len(ud) == 0


def test_min_cost_matching_drops_pairs_above_max_cost():
    cost = np.array([[0.2, 5.0], [5.0, 0.8]])
    m, ut, ud = min_cost_matching(cost, max_cost=0.5)
    assert m.tolist() == [[0, 0]]
    assert ut.tolist() == [1] and ud.tolist() == [1]


def test_forbidden_pairs_do_not_steal_matches():
    # row 1 can only take column 0; forbidden entries must not push row 0 off column 0 for nothing
    cost = np.array([[0.1, INFTY_COST], [INFTY_COST, INFTY_COST]])
    m, ut, ud = min_cost_matching(cost, max_cost=0.5)
    assert m.tolist() == [[0, 0]]
    cost = np.array([[0.1, np.nan], [0.2, 0.4]])
    m, _, _ = min_cost_matching(cost, max_cost=0.5)
    assert sorted(map(tuple, m.tolist())) == [(0, 0), (1, 1)]


def test_empty_cost():
    m, ut, ud = min_cost_matching(np.zeros((0, 3)), 1.0)
    assert m.shape == (0, 2) and ud.tolist() == [0, 1, 2]


def test_gate():
    g = gate(np.ones((2, 2)), np.array([[1.0, 20.0], [np.nan, 3.0]]), 11.07)
    assert g.tolist() == [[1.0, INFTY_COST], [INFTY_COST, 1.0]]


def test_cosine_distance_takes_best_of_gallery():
    rng = np.random.default_rng(0)
    e = rng.normal(size=(3, 128)).astype(np.float32)
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    galleries = [e[[1, 0]], np.zeros((0, 128), np.float32), e[[2]]]
    d = cosine_distance(galleries, e)
    assert d.shape == (3, 3)
    assert d[0, 0] == pytest.approx(0.0, abs=1e-6) and d[0, 1] == pytest.approx(0.0, abs=1e-6)
    assert np.all(d[1] == 1.0)                       # empty gallery
    assert d[2, 2] == pytest.approx(0.0, abs=1e-6)
    assert d[2, 0] == pytest.approx(1 - float(e[2] @ e[0]), abs=1e-6)


def test_iou_cost():
    a = np.array([[0, 0, 10, 4, 0.0]])
    b = np.array([[0, 0, 10, 4, 0.0], [100, 0, 10, 4, 0.0], [5, 0, 10, 4, 0.0]])
    c = iou_cost(a, b)
    assert c[0, 0] == pytest.approx(0.0, abs=1e-9)
    assert c[0, 1] == pytest.approx(1.0)
    assert c[0, 2] == pytest.approx(1 - 1 / 3, abs=1e-6)


def test_cascade_gives_recent_tracks_priority():
    # tracks 0 (missed 3 times) and 1 (seen last frame) both want detection 0 at the same cost:
    # the cascade gives it to track 1; a single Hungarian would be indifferent
    cost = np.array([[0.1, 0.9], [0.1, INFTY_COST]])
    fn = lambda ti, di: cost[np.ix_(ti, di)]  # noqa: E731
    m, ut, ud = matching_cascade(fn, 0.5, levels=np.array([3, 0]), track_indices=np.array([0, 1]),
                                 detection_indices=np.array([0, 1]))
    assert m.tolist() == [[1, 0]]
    assert ut.tolist() == [0] and ud.tolist() == [1]


def test_cascade_depth_limits_levels():
    cost = np.array([[0.1], [0.1]])
    fn = lambda ti, di: cost[np.ix_(ti, di)]  # noqa: E731
    m, ut, _ = matching_cascade(fn, 0.5, levels=np.array([5, 7]), track_indices=np.array([0, 1]),
                                detection_indices=np.array([0]), depth=1)
    assert m.tolist() == [[0, 0]]
    m, ut, ud = matching_cascade(fn, 0.5, levels=np.array([5, 7]), track_indices=np.array([1, 0]),
                                 detection_indices=np.array([0]), depth=1)
    assert m.tolist() == [[1, 0]]


def test_iou_cost_small_and_vectorised_paths_agree():
    from harborwatch.geometry import rotated_iou
    from harborwatch.track import assign

    rng = np.random.default_rng(2)
    a = np.column_stack([rng.uniform(0, 60, 12), rng.uniform(0, 60, 12), rng.uniform(10, 40, 12),
                         rng.uniform(3, 9, 12), rng.uniform(-1.5, 1.5, 12)])
    b = a + rng.normal(0, [2, 2, 1, 0.5, 0.1], a.shape)
    full = 1.0 - rotated_iou(a, b)
    np.testing.assert_allclose(iou_cost(a, b), full, atol=1e-6)            # many pairs: vectorised
    for k in range(12):
        np.testing.assert_allclose(iou_cost(a[k:k + 1], b[k:k + 1]), full[k:k + 1, k:k + 1], atol=1e-6)  # few
    assert assign.SMALL_IOU_PAIRS < 12 * 12
