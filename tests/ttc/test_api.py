"""The public TTC interface: names, dispatch, shared conventions across methods."""

from __future__ import annotations

import numpy as np
import pytest

import harborwatch as hw
from harborwatch import ttc
from harborwatch.ttc import TTCResult


def test_public_names():
    for name in ("ttc_matrix", "ttc_polygons", "cpa", "encounter_type", "ttc_interval", "ttc_turning", "TTCResult"):
        assert hasattr(ttc, name), name
    assert callable(hw.ttc.cpa) and hw.ttc.ttc_matrix is ttc.ttc_matrix
    g = hw.geometry
    for name in ("box_corners", "normalize_boxes", "boxes_from_corners", "box_from_mask", "box_from_points",
                 "rotated_iou", "rotated_nms", "polygon_area", "convex_intersection_area"):
        assert hasattr(g, name), name


def _scene():
    boxes = np.array([[0, 0, 40, 10, 0], [200, 3, 30, 8, np.pi], [100, -150, 50, 12, np.pi / 2],
                      [10, 4, 20, 6, 0.3], [1000, 1000, 20, 6, 0]], float)
    vel = np.array([[5.0, 0], [-15.0, 0], [0, 10.0], [0.0, 0.0], [1.0, 1.0]])
    return boxes, vel


def test_exact_conventions():
    boxes, vel = _scene()
    t = ttc.ttc_matrix(boxes, vel)
    assert t.shape == (5, 5) and t.dtype == np.float64
    np.testing.assert_array_equal(t, t.T)
    assert np.isinf(np.diag(t)).all()
    assert t[0, 3] == 0  # overlapping now
    assert np.isinf(t[4, :4]).all()
    assert 0 < t[0, 1] < np.inf
    r = ttc.ttc_matrix(boxes, vel, return_details=True)
    assert isinstance(r, TTCResult) and r.method == "exact"
    np.testing.assert_array_equal(r.ttc, t)
    assert "meets" in r.describe(0, 1) and "no contact" in r.describe(0, 4) and "overlapping" in r.describe(0, 3)


def test_corner_dispatch_if_present():
    pytest.importorskip("harborwatch.ttc.corner", reason="A2's corner module not present yet")
    boxes, vel = _scene()
    # The corner method assumes the long axis along the velocity: use such a scene.
    heading = np.arctan2(vel[:, 1], vel[:, 0])
    b = boxes.copy()
    b[:, 4] = np.where(np.hypot(vel[:, 0], vel[:, 1]) > 0, heading, b[:, 4])
    b[3, :2] = [-300, 300]
    t_c = ttc.ttc_matrix(b, vel, method="corner")
    t_e = ttc.ttc_matrix(b, vel, method="exact")
    assert t_c.shape == (5, 5)
    both = np.isfinite(t_c) & np.isfinite(t_e)
    assert both.any() and np.allclose(t_c[both], t_e[both], atol=1e-6)
    r = ttc.ttc_matrix(b, vel, method="corner", return_details=True)
    assert isinstance(r, TTCResult)
    capped = ttc.ttc_matrix(b, vel, method="corner", horizon_s=1.0)
    assert np.isinf(capped[t_c > 1.0]).all()


def test_unknown_method():
    boxes, vel = _scene()
    with pytest.raises(ValueError, match="unknown TTC method"):
        ttc.ttc_matrix(boxes, vel, method="magic")
