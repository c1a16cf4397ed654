"""Hull simplification before the exact TTC (``harborwatch.pipeline.simplify_hull``): the simplified hull
lies inside the original, within ``eps`` of it, and moves a TTC only later, by ~2 eps / closing speed."""

import cv2
import numpy as np
import pytest

from harborwatch.pipeline import simplify_hull
from harborwatch.ttc import ttc_polygons


def _circle(r: float, n: int = 60, centre=(0.0, 0.0)) -> np.ndarray:
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([r * np.cos(t), r * np.sin(t)]) + centre


def _random_hull(rng) -> np.ndarray:
    pts = rng.normal(0, 1, (200, 2)) * rng.uniform(5, 60, 2) + rng.uniform(-500, 500, 2)
    return cv2.convexHull(pts.astype(np.float32)).reshape(-1, 2).astype(np.float64)


def _dist_to_polygon(pts: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """(P,) distance of points to the boundary-or-inside of the convex polygon (0 inside)."""
    d = np.full(len(pts), np.inf)
    inside = np.array([cv2.pointPolygonTest(poly.astype(np.float32), (float(x), float(y)), False) >= 0
                       for x, y in pts])
    q = np.roll(poly, -1, axis=0)
    for a, b in zip(poly, q):
        ab = b - a
        u = np.clip(((pts - a) @ ab) / max(ab @ ab, 1e-300), 0, 1)
        d = np.minimum(d, np.hypot(*(pts - a - u[:, None] * ab).T))
    return np.where(inside, 0.0, d)


@pytest.mark.parametrize("eps", [0.25, 0.5, 1.0])
def test_simplified_hull_is_inside_and_within_eps(eps):
    rng = np.random.default_rng(0)
    for _ in range(20):
        h = _random_hull(rng)
        s = simplify_hull(h, eps)
        assert 3 <= len(s) <= len(h)
        assert (s[:, None, :] == h[None]).all(axis=2).any(axis=1).all()   # its own vertices: inside
        assert _dist_to_polygon(h, s).max() <= eps + 1e-3           # every original point within eps


def test_fewer_vertices_on_a_dense_hull():
    assert len(simplify_hull(_circle(40.0, 60), 0.5)) < 30


def test_ttc_only_later_and_by_at_most_two_eps_over_speed_centre_on():
    eps, speed = 0.5, 7.0
    a, b = _circle(30.0), _circle(20.0, centre=(200.0, 0.0))
    v = np.array([[speed, 0.0], [0.0, 0.0]])
    t0 = ttc_polygons([a, b], v)[0, 1]
    t1 = ttc_polygons([simplify_hull(a, eps), simplify_hull(b, eps)], v)[0, 1]
    assert np.isfinite(t0) and np.isfinite(t1)
    assert -1e-9 <= t1 - t0 <= 2 * eps / speed + 1e-6


def test_random_pairs_never_earlier():
    rng = np.random.default_rng(3)
    for _ in range(30):
        a, b = _random_hull(rng), _random_hull(rng)
        v = rng.normal(0, 20, (2, 2))
        t0 = ttc_polygons([a, b], v)[0, 1]
        t1 = ttc_polygons([simplify_hull(a), simplify_hull(b)], v)[0, 1]
        assert t1 >= t0 - 1e-9 or not np.isfinite(t0)


def test_degenerate_inputs_pass_through():
    tri = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 3.0]])
    assert np.array_equal(simplify_hull(tri), tri)
    bad = _circle(10.0)
    bad[3] = np.nan
    assert np.array_equal(simplify_hull(bad), bad, equal_nan=True)
    assert np.array_equal(simplify_hull(_circle(10.0), 0.0), _circle(10.0))
    assert simplify_hull(np.zeros((0, 2))).shape == (0, 2)
