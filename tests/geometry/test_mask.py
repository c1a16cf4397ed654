"""Boxes and hulls from instance masks (rotating calipers) and from point sets."""

from __future__ import annotations

import warnings

import cv2
import numpy as np
import pytest
import shapely

from harborwatch.geometry import (box_corners, box_from_mask, box_from_points, convex_hull, extent_centres,
                                  min_area_box, polygon_signed_area)
from harborwatch.geometry.mask import box_at_angle


def _render(box, shape=(600, 700)):
    img = np.zeros(shape, np.uint8)
    cv2.fillPoly(img, [np.round(box_corners(np.asarray(box, float)) * 16).astype(np.int32)], 1, shift=4)
    return img.astype(bool)


def _angle_diff(a, b, period=np.pi):
    d = (a - b + period / 2) % period - period / 2
    return abs(d)


def _random_box(rng, lo, hi):
    length = rng.uniform(lo, hi)
    return np.array([rng.uniform(330, 370), rng.uniform(280, 320), length, max(3.0, rng.uniform(0.1, 0.5) * length),
                     rng.uniform(-np.pi / 2, np.pi / 2)])


def test_rendered_rectangles_recovered():
    """Vessel-sized boxes (60-300 px long): centre within 1 px, angle within 1 degree."""
    rng = np.random.default_rng(0)
    for _ in range(80):
        box = _random_box(rng, 60, 300)
        got, hull = box_from_mask(_render(box))
        assert np.hypot(*(got[:2] - box[:2])) < 1.0
        assert np.degrees(_angle_diff(got[4], box[4])) < 1.0
        # fillPoly also fills pixels the edges touch, so the mask is ~0.5 px larger per side than the box.
        assert -0.5 < got[2] - box[2] < 3.0 and -0.5 < got[3] - box[3] < 3.0
        assert got[2] >= got[3] and -np.pi / 2 <= got[4] < np.pi / 2
        # The hull is convex, counter-clockwise in (x, y) numbers, and the box contains it.
        assert polygon_signed_area(hull) > 0
        hp = shapely.polygons(hull)
        assert shapely.is_valid(hp) and shapely.area(shapely.convex_hull(hp)) == pytest.approx(shapely.area(hp))
        assert shapely.area(shapely.difference(hp, shapely.polygons(box_corners(got)))) < 1e-6


def test_small_rendered_rectangles():
    """Below ~60 px cv2.fillPoly's own rasterisation bends the sides (a partial extra row of edge pixels
    near 45 degrees), so only the typical angle error stays under 1 degree."""
    rng = np.random.default_rng(1)
    errs = []
    for _ in range(100):
        box = _random_box(rng, 20, 60)
        got, _ = box_from_mask(_render(box))
        assert np.hypot(*(got[:2] - box[:2])) < 1.0
        errs.append(np.degrees(_angle_diff(got[4], box[4])))
    assert np.median(errs) < 0.5 and np.max(errs) < 4.0


def test_mask_origin_and_pixel_convention():
    m = np.zeros((5, 9), bool)
    m[1:4, 2:8] = True
    box, hull = box_from_mask(m, origin=(100, 50))
    np.testing.assert_allclose(box, [104.5, 52.0, 6.0, 3.0, 0.0], atol=1e-12)
    assert shapely.area(shapely.polygons(hull)) == pytest.approx(18.0)
    one = np.zeros((3, 3), bool)
    one[1, 2] = True
    box, hull = box_from_mask(one)
    np.testing.assert_allclose(box[:4], [2, 1, 1, 1], atol=1e-12)
    assert len(hull) == 4


def test_empty_and_degenerate_masks():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        box, hull = box_from_mask(np.zeros((4, 4), bool))
        assert np.isnan(box).all() and hull.shape == (0, 2)
        box, hull = box_from_mask(np.zeros((0, 0), bool))
        assert np.isnan(box).all() and hull.shape == (0, 2)
        line = np.zeros((3, 10), bool)
        line[1, 2:9] = True
        box, _ = box_from_mask(line)
        np.testing.assert_allclose(box, [5, 1, 7, 1, 0], atol=1e-12)
        # Two separate blobs: one box around both.
        two = np.zeros((10, 20), bool)
        two[2:4, 1:3] = True
        two[6:8, 15:18] = True
        box, hull = box_from_mask(two)
        assert box[2] > 15
    with pytest.raises(ValueError):
        box_from_mask(np.zeros(5, bool))


def test_box_from_points_min_area_against_bruteforce():
    rng = np.random.default_rng(1)
    for _ in range(40):
        pts = rng.normal(0, [30, 8], (25, 2)) @ np.array([[np.cos(1), -np.sin(1)], [np.sin(1), np.cos(1)]]) + 1e5
        box, hull = box_from_points(pts)
        poly = shapely.polygons(box_corners(box))
        assert shapely.covers(shapely.buffer(poly, 1e-6), shapely.multipoints(pts))
        # No rotation of a brute-force sweep does better.
        ang = np.linspace(0, np.pi / 2, 2001)
        q = pts - pts.mean(0)
        best = min(np.ptp(q @ [np.cos(a), np.sin(a)]) * np.ptp(q @ [-np.sin(a), np.cos(a)]) for a in ang)
        assert box[2] * box[3] <= best + 1e-6
        assert len(convex_hull(pts)) == len(hull)
    box, hull = box_from_points(np.array([[1.0, 2.0]]))
    np.testing.assert_allclose(box[:4], [1, 2, 0, 0])
    box, hull = box_from_points(np.array([[0.0, 0.0], [4.0, 0.0], [2.0, 0.0]]))
    np.testing.assert_allclose(box[:4], [2, 0, 4, 0], atol=1e-12)
    box, hull = box_from_points(np.full((3, 2), np.nan))
    assert np.isnan(box).all() and hull.shape == (0, 2)
    assert np.isnan(min_area_box(np.zeros((0, 2)))).all()


def test_extent_centres_batch_matches_box_at_angle():
    """The batched rectangle along given directions: the centre of box_at_angle's, for any polygon (padded
    by repeating its last vertex), any direction length; a zero or NaN direction gives NaN, not a warning."""
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(40, 9, 2)) * rng.uniform(1, 300, (40, 1, 1)) + rng.uniform(-500, 500, (40, 1, 2))
    pts[::3, 6:] = pts[::3, 5:6]                                           # padded ones
    a = rng.uniform(-np.pi, np.pi, 40)
    axes = np.stack([np.cos(a), np.sin(a)], axis=1) * rng.uniform(0.01, 50, (40, 1))
    want = np.array([box_at_angle(p, t)[:2] for p, t in zip(pts, a)])
    np.testing.assert_allclose(extent_centres(pts, axes), want, atol=1e-9)
    sq = np.array([[[0.0, 0.0], [4.0, 0.0], [4.0, 2.0], [0.0, 2.0]]] * 3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = extent_centres(sq, np.array([[0.0, 1.0], [0.0, 0.0], [np.nan, 1.0]]))
    np.testing.assert_allclose(got[0], [2.0, 1.0])                         # along y: the same rectangle
    assert np.isnan(got[1:]).all()
