"""Boxes into the stabilised frame under a tilted camera: the centre from the outline, and the truth velocity of
the vessel's body (issue 4, velocity on the flying drone)."""

import numpy as np
import pytest

from harborwatch.geometry import box_corners, min_area_box
from harborwatch.geometry.mask import box_at_angle
from harborwatch.sim import build_scenario
from harborwatch.sim.truth import projected_outlines, water_velocities_at
from harborwatch.track import Tracker
from harborwatch.track.motion import apply, transform_boxes, transform_boxes_with_outlines
from harborwatch.types import Detections

# a 60 x 12 m ship's outline (pointed bow), metres
SHIP = np.array([[-30.0, -6.0], [22.0, -6.0], [30.0, 0.0], [22.0, 6.0], [-30.0, 6.0]])


def _tilted():
    """The flying drone's camera of moving-uav at seed 1 (pitch 7.6, roll -3.9 deg, with sway)."""
    return build_scenario("moving-uav", seed=1)


def test_outline_centre_is_the_mapped_outline_rectangle_centre():
    cam = _tilted().camera
    world_pts = SHIP + [30.0, 10.0]
    a, b = cam.project(world_pts, 0.0), cam.project(world_pts, 12.0)
    H = cam.homography(12.0) @ np.linalg.inv(cam.homography(0.0))            # image at 12 s <- image at 0 s
    box_a = min_area_box(a)
    plain = transform_boxes(box_a[None], H)[0]
    exact = transform_boxes_with_outlines(box_a[None], [a], H)[0]
    along = box_at_angle(b, plain[4])          # the mapped outline's rectangle at the mapped box's angle
    # the box centre mapped as a point misses the mapped outline's rectangle centre (0.37 px); the outline's
    # does not, and that rectangle is close to the mapped outline's minimum-area one (0.11 px, 0.09 deg away,
    # against the point's 0.40 px)
    assert np.hypot(*(plain[:2] - along[:2])) > 0.3
    np.testing.assert_allclose(exact[:2], along[:2], atol=1e-6)
    box_b = min_area_box(b)
    assert np.hypot(*(exact[:2] - box_b[:2])) < 0.5 * np.hypot(*(plain[:2] - box_b[:2]))
    np.testing.assert_allclose(exact[2:], plain[2:])                        # sizes and angle as before


def test_outline_centre_keeps_a_refined_box_offset():
    cam = _tilted().camera
    a = cam.project(SHIP + [30.0, 10.0], 0.0)
    H = cam.homography(12.0) @ np.linalg.inv(cam.homography(0.0))
    box = min_area_box(a)
    moved = box + [1.5, -0.8, 0, 0, 0]                                       # a refiner's correction of the mask box
    d = transform_boxes_with_outlines(moved[None], [a], H)[0, :2] - transform_boxes_with_outlines(box[None], [a], H)[0, :2]
    np.testing.assert_allclose(d, apply(H, moved[None, :2])[0] - apply(H, box[None, :2])[0], atol=1e-9)


def test_outline_centre_identity_similarity_and_bad_outlines():
    box = np.array([[100.0, 80.0, 40.0, 10.0, 0.3], [300.0, 200.0, 20.0, 8.0, -1.0], [50.0, 60.0, 30.0, 6.0, 1.2],
                    [10.0, 10.0, 12.0, 4.0, 0.0]])
    outlines = [box_corners(box[:1])[0], np.array([[0.0, 0.0], [1.0, 1.0]]),
                np.array([[0.0, 0.0], [np.nan, 1.0], [2.0, 0.0]]), None]
    np.testing.assert_array_equal(transform_boxes_with_outlines(box, outlines, np.eye(3)), box)
    c, s = np.cos(0.2), np.sin(0.2)
    S = np.array([[1.1 * c, -1.1 * s, 7.0], [1.1 * s, 1.1 * c, -3.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(transform_boxes_with_outlines(box, outlines, S), transform_boxes(box, S), atol=1e-9)
    P = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1e-4, 2e-4, 1.0]])
    got, plain = transform_boxes_with_outlines(box, outlines, P), transform_boxes(box, P)
    assert not np.allclose(got[0, :2], plain[0, :2], atol=1e-3)             # the usable outline moves its box
    np.testing.assert_array_equal(got[1:], plain[1:])                       # too few points, NaN, None: as before
    with pytest.raises(ValueError, match="outlines for"):
        transform_boxes_with_outlines(box, outlines[:2], P)


def _finite_difference_water_velocity(sc, vessel, r: np.ndarray, t: float, dt: float = 1e-4):
    """The image velocity of the body point ``r`` (m, body frame) of ``vessel`` less the camera's image velocity
    of the water point under it, by central differences; and that point's image position."""

    def at(tt):
        x, y, h = (float(q) for q in vessel.motion.pose(tt))
        return np.array([[x, y]]) + r[None] @ np.array([[np.cos(h), np.sin(h)], [-np.sin(h), np.cos(h)]])

    w = at(t)
    img_v = (sc.camera.project(at(t + dt), t + dt) - sc.camera.project(at(t - dt), t - dt))[0] / (2 * dt)
    cam_v = (sc.camera.project(w, t + dt) - sc.camera.project(w, t - dt))[0] / (2 * dt)
    return img_v - cam_v, sc.camera.project(w, t)


def test_body_velocity_differs_from_the_box_centre_derivative_under_tilt():
    sc = _tilted()
    v = next(x for x in sc.world.vessels if x.id == 4)                       # a 566 px ship at constant velocity
    idx = list(sc.world.ids).index(4)
    vel = []
    for ti in np.arange(0.0, 12.0, 0.25):
        c = min_area_box(projected_outlines(sc.world, sc.camera, ti)[idx])[None, :2]
        vel.append(water_velocities_at(sc.world, sc.camera, ti, [4], c)[0])
    speed = np.hypot(*np.array(vel).T)
    # the body's image speed changes only with the slow zoom and tilt sway
    assert np.abs(np.diff(speed)).max() < 0.02 * speed.mean()
    # a finite difference of a fixed body point's image position agrees with it
    want, px = _finite_difference_water_velocity(sc, v, np.zeros(2), 5.0)
    np.testing.assert_allclose(water_velocities_at(sc.world, sc.camera, 5.0, [4], px)[0], want, rtol=1e-5)


def test_water_velocity_of_a_turning_vessel_includes_the_turn():
    sc = build_scenario("static-1", seed=0)
    turning = [x for x in sc.world.vessels if x.motion.turn_rate != 0.0 and x.motion.speed0 > 0]
    assert turning
    v = turning[0]
    want, px = _finite_difference_water_velocity(sc, v, np.array([8.0, 1.5]), 3.0)   # a point off the reference
    np.testing.assert_allclose(water_velocities_at(sc.world, sc.camera, 3.0, [v.id], px)[0], want, rtol=1e-5,
                               atol=1e-6)


class _ExactMotion:
    """Stands in for the tracker's camera-motion compensation: the scenario's exact water-plane homography."""

    def __init__(self, camera, fps):
        self.camera, self.fps, self.k = camera, fps, 0
        self.first_inv = np.linalg.inv(camera.homography(0.0))

    def step(self, image, boxes=None, wake_boxes=None):
        A = self.camera.homography(self.k / self.fps) @ self.first_inv
        self.k += 1
        return A, True


def _track_ship(outline_centres: bool, with_hulls: bool) -> float:
    """Median speed error (%) of one noiseless 566 px ship, 2-12 s, against its own motion."""
    sc = _tilted()
    idx = list(sc.world.ids).index(4)
    trk = Tracker(outline_centres=outline_centres, border_px=None)
    trk._cmc = _ExactMotion(sc.camera, sc.fps)
    image = np.zeros((sc.camera.height, sc.camera.width, 3), np.uint8)
    errs = []
    for k in range(int(12 * sc.fps)):
        t = k / sc.fps
        o = projected_outlines(sc.world, sc.camera, t)[idx]
        det = Detections(boxes=min_area_box(o)[None], scores=np.array([0.95]), classes=np.array([0]),
                         hulls=[o] if with_hulls else None)
        out = trk.update(det, t, image_bgr=image)
        if t >= 2.0 and len(out):
            truth = water_velocities_at(sc.world, sc.camera, t, [4], out.boxes[:1, :2])[0]
            errs.append(abs(np.hypot(*out.velocities[0]) / np.hypot(*truth) - 1.0))
    return 100 * float(np.median(errs))


def test_tracker_measures_the_ship_not_the_perspective():
    plain = _track_ship(outline_centres=False, with_hulls=True)
    hulls = _track_ship(outline_centres=True, with_hulls=True)
    corners = _track_ship(outline_centres=True, with_hulls=False)
    assert plain > 3.0                      # the centre mapped as a point: the body point slides with the sway
    assert hulls < 1.0
    assert corners < 0.5 * plain


def test_outline_shift_is_small_on_a_tie():
    """A triangle has three minimum-area rectangles of equal area; boxed along its box's axes instead, the
    shift stays at the perspective's size, vanishes with it, and does not depend on where the outline starts
    or which way round it goes.  (Each outline boxed on its own minimum area, the mapped triangle picked
    another rectangle for most of these directions: 105-147 px off.)"""
    tri = np.array([[0.0, 0.0], [500.0, 100.0], [200.0, 600.0]])
    box = min_area_box(tri)[None]
    for gx, gy in [(2e-5, -1e-5), (-2e-5, 1e-5), (1e-5, 2e-5), (-1e-5, -2e-5), (2e-5, 0.0), (-2e-5, 0.0)]:
        shifts = []
        for f in (1.0, 0.01):
            P = np.array([[1.0, 0.0, 3.0], [0.0, 1.0, -2.0], [f * gx, f * gy, 1.0]])
            shifts.append(transform_boxes_with_outlines(box, [tri], P)[0, :2] - transform_boxes(box, P)[0, :2])
        assert np.hypot(*shifts[0]) < 3.0                                    # the perspective's size
        # and it scales with it, within 5 % of its length (1.2-2.3 % here: the perspective's second order)
        assert np.hypot(*(shifts[1] * 100 - shifts[0])) < 0.05 * np.hypot(*shifts[0])
        for other in (np.roll(tri, 1, axis=0), tri[::-1]):
            np.testing.assert_allclose(transform_boxes_with_outlines(box, [other], P),
                                       transform_boxes_with_outlines(box, [tri], P), atol=1e-9)
