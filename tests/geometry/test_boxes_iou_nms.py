"""Oriented boxes, polygon clipping, rotated IoU (against shapely) and rotated NMS."""

from __future__ import annotations

import warnings

import cv2
import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from harborwatch.geometry import (
    box_corners,
    boxes_from_corners,
    boxes_from_cv_rects,
    boxes_to_cv_rects,
    clip_convex,
    convex_intersection_area,
    normalize_boxes,
    polygon_area,
    polygon_centroid,
    rotated_iou,
    rotated_iou_pairs,
    rotated_nms,
)


def random_boxes(rng, n, spread=30.0, offset=0.0):
    return np.column_stack([rng.uniform(0, spread, (n, 2)) + offset, rng.uniform(1, 20, n), rng.uniform(0.5, 8, n),
                            rng.uniform(-4, 4, n)])


def test_corner_order_and_convention():
    c = box_corners(np.array([[10, 20, 4, 2, 0.0]]))[0]
    np.testing.assert_allclose(c, [[12, 21], [12, 19], [8, 19], [8, 21]])
    # angle pi/2: e = +y (down on screen), n = -x
    c = box_corners(np.array([10, 20, 4, 2, np.pi / 2]))
    np.testing.assert_allclose(c, [[9, 22], [11, 22], [11, 18], [9, 18]], atol=1e-12)
    assert polygon_area(c) == pytest.approx(8.0)


def test_normalize_boxes_ranges_and_shape():
    rng = np.random.default_rng(0)
    b = np.column_stack([rng.normal(size=(500, 2)), rng.uniform(-10, 10, (500, 2)), rng.uniform(-20, 20, 500)])
    nb = normalize_boxes(b)
    assert (nb[:, 2] >= nb[:, 3]).all() and (nb[:, 3] >= 0).all()
    assert (nb[:, 4] >= -np.pi / 2).all() and (nb[:, 4] < np.pi / 2).all()
    # Same rectangle as a set of corners.
    ref = b.copy()
    ref[:, 2:4] = np.abs(ref[:, 2:4])
    for x, y in zip(box_corners(ref), box_corners(nb)):
        assert shapely.equals_exact(shapely.normalize(shapely.polygons(x)),
                                    shapely.normalize(shapely.polygons(y)), 1e-9)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert np.isnan(normalize_boxes([np.nan, 0, 1, 1, np.inf])).sum() == 2
    assert normalize_boxes(np.zeros((0, 5))).shape == (0, 5)


def test_corners_roundtrip():
    rng = np.random.default_rng(1)
    b = normalize_boxes(random_boxes(rng, 200, offset=1e5))
    back = boxes_from_corners(box_corners(b))
    np.testing.assert_allclose(back[:, :4], b[:, :4], atol=1e-8)
    d = np.angle(np.exp(1j * (back[:, 4] - b[:, 4])))
    # Squares are ambiguous by pi/2; otherwise the angle comes back exactly (mod pi after normalisation).
    assert np.all(np.abs(d) < 1e-9)
    assert np.isnan(boxes_from_corners(np.full((1, 4, 2), np.nan))).all()


def test_cv_rect_conversion_matches_boxpoints():
    rng = np.random.default_rng(2)
    pts = rng.normal(0, 20, (50, 7, 2)).astype(np.float32) + 100
    for p in pts:
        rect = cv2.minAreaRect(p)
        box = boxes_from_cv_rects([rect])[0]
        assert box[2] >= box[3] and -np.pi / 2 <= box[4] < np.pi / 2
        ours = shapely.polygons(box_corners(box))
        theirs = shapely.polygons(cv2.boxPoints(rect).astype(np.float64))
        assert shapely.area(shapely.symmetric_difference(ours, theirs)) < 1e-3 * shapely.area(ours) + 1e-6
        back = boxes_from_cv_rects(boxes_to_cv_rects(box[None]))
        np.testing.assert_allclose(back[0], box, atol=1e-9)
    # Both OpenCV angle conventions (before/after 4.5.1) give the same box.
    a = boxes_from_cv_rects([((5.0, 5.0), (2.0, 8.0), -90.0)])
    b = boxes_from_cv_rects([((5.0, 5.0), (8.0, 2.0), 0.0)])
    c = boxes_from_cv_rects([((5.0, 5.0), (2.0, 8.0), 90.0)])
    np.testing.assert_allclose(a, b, atol=1e-12)
    np.testing.assert_allclose(c, b, atol=1e-12)


def test_clip_and_area_against_shapely():
    rng = np.random.default_rng(3)
    a, b = random_boxes(rng, 400), random_boxes(rng, 400)
    pa, pb = box_corners(a), box_corners(b)
    got = convex_intersection_area(pa, pb)
    ref = shapely.area(shapely.intersection(shapely.polygons(pa), shapely.polygons(pb)))
    np.testing.assert_allclose(got, ref, atol=1e-9)
    assert (ref > 0).sum() > 50
    poly, cnt = clip_convex(pa, pb)
    cen = polygon_centroid(poly)
    inter = shapely.intersection(shapely.polygons(pa), shapely.polygons(pb))
    ok = ref > 1e-6
    np.testing.assert_allclose(cen[ok], shapely.get_coordinates(shapely.centroid(inter[ok])), atol=1e-6)
    # Hulls with different vertex counts, padded.
    sq = np.array([[[0, 0], [2, 0], [2, 2], [0, 2]]], float)
    tri = np.array([[[1, 1], [3, 1], [1, 3], [1, 3]]], float)  # padded triangle
    assert convex_intersection_area(sq, tri)[0] == pytest.approx(1.0)  # the unit square [1, 2]^2
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert convex_intersection_area(np.full((1, 4, 2), np.nan), sq).tolist() == [0.0]


def test_iou_self_is_one_even_far_away():
    rng = np.random.default_rng(4)
    for offset in (0.0, 1e3, 1e5):
        b = random_boxes(rng, 100, offset=offset)
        np.testing.assert_allclose(np.diag(rotated_iou(b, b)), 1.0, atol=1e-9)
        np.testing.assert_allclose(rotated_iou_pairs(b, b), 1.0, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_iou_invariances_and_shapely(seed):
    rng = np.random.default_rng(seed)
    a, b = random_boxes(rng, 30), random_boxes(rng, 30)
    iou = rotated_iou(a, b)
    pa, pb = shapely.polygons(box_corners(a))[:, None], shapely.polygons(box_corners(b))[None, :]
    ref = shapely.area(shapely.intersection(pa, pb)) / shapely.area(shapely.union(pa, pb))
    np.testing.assert_allclose(iou, ref, atol=1e-9)
    assert np.all((iou >= 0) & (iou <= 1))
    # translation (including 1e5 px), scale, theta vs theta +- pi, length/beam swap with theta + pi/2
    shift = np.array([1e5, -7e4])
    t = lambda x: np.column_stack([x[:, :2] + shift, x[:, 2:]])  # noqa: E731
    np.testing.assert_allclose(rotated_iou(t(a), t(b)), iou, atol=1e-8)
    s = 3.7
    sc = lambda x: np.column_stack([x[:, :4] * s, x[:, 4]])  # noqa: E731
    np.testing.assert_allclose(rotated_iou(sc(a), sc(b)), iou, atol=1e-9)
    flip = a.copy()
    flip[:, 4] += np.where(rng.random(30) < 0.5, np.pi, -np.pi)
    np.testing.assert_allclose(rotated_iou(flip, b), iou, atol=1e-9)
    swap = a[:, [0, 1, 3, 2, 4]].copy()
    swap[:, 4] += np.pi / 2
    np.testing.assert_allclose(rotated_iou(swap, b), iou, atol=1e-9)
    np.testing.assert_allclose(rotated_iou(b, a), iou.T, atol=1e-12)


def test_iou_disjoint_inside_and_bad():
    outer = np.array([[0, 0, 20, 10, 0.3]])
    inner = np.array([[0.5, 0.2, 6, 2, 1.0]])
    assert rotated_iou(outer, inner)[0, 0] == pytest.approx(12 / 200)
    far = np.array([[100, 0, 20, 10, 0.3]])
    assert rotated_iou(outer, far)[0, 0] == 0.0
    # Touching along an edge: zero overlap.
    a = np.array([[0, 0, 10, 4, 0]], float)
    assert rotated_iou(a, a + [10, 0, 0, 0, 0])[0, 0] == pytest.approx(0.0, abs=1e-12)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        bad = np.array([[np.nan, 0, 1, 1, 0], [0, 0, 0, 0, 0], [0, 0, np.inf, 1, 0]])
        assert (rotated_iou(bad, np.vstack([bad, a])) == 0).all()
        assert rotated_iou(np.zeros((0, 5)), a).shape == (0, 1)
        assert rotated_iou(a, np.zeros((0, 5))).shape == (1, 0)


def test_nms_keeps_best_and_respects_thresholds():
    boxes = np.array([[0, 0, 20, 6, 0], [2, 0, 20, 6, 0.05], [0, 30, 20, 6, 0], [60, 0, 20, 6, 1.0],
                      [60.5, 0, 20, 6, 1.0], [np.nan, 0, 1, 1, 0]], float)
    scores = np.array([0.6, 0.9, 0.8, 0.3, 0.2, 0.99])
    keep = rotated_nms(boxes, scores)
    assert keep.tolist() == [1, 2, 3]
    assert rotated_nms(boxes, scores, score_threshold=0.5).tolist() == [1, 2]
    assert rotated_nms(boxes, scores, iou_threshold=1.0).tolist() == [1, 2, 0, 3, 4]
    assert rotated_nms(np.zeros((0, 5)), np.zeros(0)).tolist() == []
    # Two vessels side by side, barely overlapping boxes (IoU < 0.1), are both kept at the default.
    side = np.array([[0, 0, 40, 10, 0], [0, 9.5, 40, 10, 0]], float)
    assert rotated_iou(side, side)[0, 1] < 0.1
    assert sorted(rotated_nms(side, np.array([0.5, 0.6])).tolist()) == [0, 1]


def test_nms_against_bruteforce_greedy():
    rng = np.random.default_rng(9)
    boxes = random_boxes(rng, 120, spread=80)
    scores = rng.random(120)
    keep = rotated_nms(boxes, scores, iou_threshold=0.2)
    order = np.argsort(-scores)
    iou = rotated_iou(boxes, boxes)
    kept = []
    for k in order:
        if all(iou[k, q] <= 0.2 for q in kept):
            kept.append(k)
    assert keep.tolist() == kept
    assert np.all(np.diff(scores[keep]) <= 0)


def test_clip_random_convex_hulls_against_shapely():
    rng = np.random.default_rng(13)
    from harborwatch.geometry import pad_polygons

    polys_a, polys_b = [], []
    for _ in range(300):
        for out in (polys_a, polys_b):
            pts = rng.normal(0, rng.uniform(2, 10), (rng.integers(1, 15), 2)) + rng.uniform(-5, 5, 2)
            hull = shapely.convex_hull(shapely.multipoints(pts))
            coords = np.asarray(hull.exterior.coords)[:-1] if hull.geom_type == "Polygon" else np.asarray(
                shapely.get_coordinates(hull))
            out.append(coords)
    pa, _ = pad_polygons(polys_a, 16)
    pb, _ = pad_polygons(polys_b, 16)
    got = convex_intersection_area(pa + 1e5, pb + 1e5)
    ga = [shapely.polygons(p) if len(p) >= 3 else shapely.Polygon() for p in polys_a]
    gb = [shapely.polygons(p) if len(p) >= 3 else shapely.Polygon() for p in polys_b]
    ref = shapely.area(shapely.intersection(np.array(ga), np.array(gb)))
    np.testing.assert_allclose(got, ref, atol=1e-7)
    assert (ref > 0).sum() > 100


def test_clip_with_no_vertices_is_empty_not_an_error():
    _, count = clip_convex(np.zeros((2, 4, 2)), np.zeros((2, 0, 2)))
    assert count.tolist() == [0, 0]
    _, count = clip_convex(np.zeros((0, 4, 2)), np.zeros((0, 4, 2)))
    assert count.shape == (0,)
    assert polygon_area(np.zeros((3, 0, 2))).tolist() == [0.0, 0.0, 0.0]
