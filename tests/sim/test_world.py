"""World kinematics, hull outlines and the camera model."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from scipy.integrate import quad

from harborwatch.geometry import convex_hull, min_area_box, polygon_signed_area
from harborwatch.sim.camera import Camera, CameraPath
from harborwatch.sim.camera import _rotation
from harborwatch.sim.hulls import KIND_CLASS, KINDS, SHAPES, hull_outline, random_dimensions
from harborwatch.sim.world import Motion


@pytest.mark.parametrize("seed", range(6))
def test_motion_closed_form_matches_integration(seed):
    rng = np.random.default_rng(seed)
    m = Motion(rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(-3, 3), speed0=rng.uniform(0, 8),
               accel=rng.uniform(-0.6, 0.4), turn_rate=rng.choice([0.0, 1e-6, rng.uniform(-0.2, 0.2)]))
    t_stop = m.speed0 / -m.accel if m.accel < 0 else math.inf
    for t in (0.3, 4.0, 17.0):
        tau = min(t, t_stop)
        sp = lambda s: m.speed0 + m.accel * s  # noqa: E731
        fx = quad(lambda s: sp(s) * math.cos(m.heading0 + m.turn_rate * s), 0, tau, epsabs=1e-12)[0]
        fy = quad(lambda s: sp(s) * math.sin(m.heading0 + m.turn_rate * s), 0, tau, epsabs=1e-12)[0]
        x, y, h = m.pose(t)
        assert abs(x - m.x0 - fx) < 1e-8 and abs(y - m.y0 - fy) < 1e-8
        assert abs(h - (m.heading0 + m.turn_rate * tau)) < 1e-12
        vx, vy = m.velocity(t)
        d = 1e-5
        if abs(t - t_stop) > 1e-3:
            assert abs(vx - (m.pose(t + d)[0] - m.pose(t - d)[0]) / (2 * d)) < 1e-5
            assert abs(vy - (m.pose(t + d)[1] - m.pose(t - d)[1]) / (2 * d)) < 1e-5


def test_motion_rejects_bad_values():
    with pytest.raises(ValueError):
        Motion(0, 0, 0, speed0=-1.0)
    with pytest.raises(ValueError):
        Motion(float("nan"), 0, 0)


@pytest.mark.parametrize("kind", KINDS)
def test_hull_outlines_are_convex_ccw_with_exact_box(kind):
    rng = np.random.default_rng(1)
    s = SHAPES[kind]
    for _ in range(10):
        length, beam = random_dimensions(kind, rng)
        assert s.length[0] <= length <= s.length[1]
        assert s.ratio[0] <= length / beam <= s.ratio[1]
        p = hull_outline(kind, length, beam)
        assert polygon_signed_area(p) > 0
        assert len(convex_hull(p)) == len(p)            # strictly convex: every vertex is on the hull
        for a in (0.0, 0.7, 2.1):
            r = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
            b = min_area_box(p @ r.T + [300.0, -40.0])
            assert abs(b[2] - length) < 1e-9 and abs(b[3] - beam) < 1e-9
            assert abs(b[0] - 300.0) < 1e-9 and abs(b[1] + 40.0) < 1e-9


def test_real_dimensions_per_class():
    ranges = {"large": (120, 300), "ferry": (40, 80), "tug": (20, 35), "small": (6, 15)}
    for kind in KINDS:
        lo, hi = ranges[KIND_CLASS[kind]]
        assert lo <= SHAPES[kind].length[0] and SHAPES[kind].length[1] <= hi
    assert 6 <= SHAPES["container"].ratio[0] and SHAPES["container"].ratio[1] <= 8
    assert 3 <= SHAPES["tug"].ratio[0] and SHAPES["tug"].ratio[1] <= 4


def test_nadir_camera_is_scale_and_offset():
    cam = Camera.nadir(1280, 720, centre=(30.0, -10.0), gsd=0.25)
    pts = np.array([[30.0, -10.0], [40.0, -10.0], [30.0, 5.0]])
    px = cam.project(pts, 0.0)
    assert np.allclose(px, [[639.5, 359.5], [679.5, 359.5], [639.5, 419.5]], atol=1e-9)
    assert abs(cam.gsd(0.0) - 0.25) < 1e-12
    assert np.allclose(cam.unproject(px, 0.0), pts, atol=1e-9)


def test_homography_matches_opencv_projection_and_tilt_is_projective():
    path = CameraPath((10.0, 20.0, 150.0, 0.3, 0.15, -0.05))
    cam = Camera(1280, 720, 70.0, path)
    r = _rotation(0.3, 0.15, -0.05)
    rvec, _ = cv2.Rodrigues(r)
    tvec = -r @ np.array([10.0, 20.0, -150.0])
    world = np.array([[30.0, 40.0, 0.0], [-20.0, 5.0, 0.0], [0.0, 0.0, 0.0]])
    ref = cv2.projectPoints(world, rvec, tvec, cam.intrinsics, None)[0].reshape(-1, 2)
    assert np.allclose(cam.project(world[:, :2], 0.0), ref, atol=1e-6)
    h = cam.homography(0.0)
    assert abs(h[2, 0]) + abs(h[2, 1]) > 1e-6          # tilted: not an affine map (image plane not parallel)
    # a unit square's image has different areas in different parts of the view
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    a1 = polygon_signed_area(cam.project(sq + [-60, -40], 0.0))
    a2 = polygon_signed_area(cam.project(sq + [80, 80], 0.0))
    assert abs(a1 / a2 - 1) > 0.02


def test_flying_camera_moves_yaws_and_changes_altitude():
    from harborwatch.sim.scenarios import build_scenario

    sc = build_scenario("moving-uav", seed=3)
    p0, p1 = sc.camera.pose(0.0), sc.camera.pose(sc.world.duration)
    assert np.hypot(*(p1[:2] - p0[:2])) > 10.0
    assert abs(p1[3] - p0[3]) > math.radians(5)
    assert abs(p1[2] - p0[2]) > 0.01 * p0[2] or abs(p1[2] - p0[2]) > 0.5
    assert abs(p0[4]) > math.radians(4)                 # tilted
    with pytest.raises(ValueError):
        Camera.nadir(1280, 720, (0.0, 0.0), gsd=-1.0)
