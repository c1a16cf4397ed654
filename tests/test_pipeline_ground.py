"""The TTC under a tilted camera: computed in the ground frame (the tilt's rectification), not in the image."""

from __future__ import annotations

import numpy as np
import pytest

from harborwatch.pipeline import Pipeline, to_ground
from harborwatch.sim.camera import Camera, CameraPath
from harborwatch.track import Tracker
from harborwatch.track.motion import CMCParams, apply, jacobian, tilt_rectifier, transform_boxes
from harborwatch.ttc import ttc_matrix
from harborwatch.ttc.cpa import cpa_pairs
from harborwatch.types import Detections, Tracks

W, H, FOV = 1280, 720, 70.0
PITCH, ROLL = np.radians(10.0), np.radians(-4.0)


def _tilted_camera() -> Camera:
    alt = Camera.altitude_for_gsd(W, FOV, 0.3)
    return Camera(W, H, FOV, CameraPath((0.0, 0.0, alt, 0.3, PITCH, ROLL)))


def _crossing():
    """Two vessels on the water (m, m/s) that meet: A eastwards, B northwards, both at the origin at 20 s."""
    boxes = np.array([[-80.0, 0.0, 30.0, 8.0, 0.0], [0.0, -100.0, 40.0, 10.0, np.pi / 2]])
    vel = np.array([[4.0, 0.0], [0.0, 5.0]])
    return boxes, vel


def _image_tracks(cam: Camera) -> tuple[Tracks, np.ndarray]:
    """The two vessels as a tracker reports them in the image: boxes through the water-to-image homography,
    velocities through its local linear map at each centre (px/s, the camera held still)."""
    boxes, vel = _crossing()
    Hm = cam.homography(0.0)
    J = jacobian(Hm, boxes[:, :2])
    img_vel = np.einsum("nij,nj->ni", J, vel)
    tracks = Tracks(ids=np.array([1, 2]), boxes=transform_boxes(boxes, Hm), velocities=img_vel,
                    covariances=np.tile(0.01 * np.eye(2), (2, 1, 1)), status=np.array(["confirmed"] * 2))
    return tracks, Hm


def test_the_rectifier_takes_the_water_to_a_similarity():
    cam = _tilted_camera()
    M = tilt_rectifier(W, H, FOV, PITCH, ROLL) @ cam.homography(0.0)
    M = M / M[2, 2]
    assert np.abs(M[2, :2]).max() < 1e-12                                   # no perspective left
    assert M[0, 0] == pytest.approx(M[1, 1]) and M[0, 1] == pytest.approx(-M[1, 0])


def test_ttc_in_the_ground_frame_is_the_true_one_and_the_image_is_biased():
    cam = _tilted_camera()
    boxes, vel = _crossing()
    truth = ttc_matrix(boxes, vel, method="exact", return_details=True)
    t_true = float(truth.ttc[0, 1])
    assert 10.0 < t_true < 20.0
    tracks, Hm = _image_tracks(cam)
    pipe = Pipeline(detector=None, min_track_age_s=0.0)
    R = tilt_rectifier(W, H, FOV, PITCH, ROLL)
    ground = pipe.collisions(tracks, ground_from_image=R)
    image = pipe.collisions(tracks)
    assert ground.pairs.tolist() == [[1, 2]] and image.pairs.tolist() == [[1, 2]]
    err_ground = abs(float(ground.ttc[0]) - t_true)
    err_image = abs(float(image.ttc[0]) - t_true)
    assert err_ground < 1e-6 * t_true
    assert err_image > 0.01 * t_true                 # the perspective's bias: a vessel's px/s change over the frame
    # the contact point comes back in the image: the true one, projected
    assert np.abs(ground.contact[0] - apply(Hm, truth.contact[0, 1][None])[0]).max() < 1e-6
    # TCPA is a time too; DCPA in px of the image at the pair's midpoint
    tcpa, dcpa = cpa_pairs(boxes[:1, :2], boxes[1:, :2], vel[:1], vel[1:])
    assert float(ground.tcpa[0]) == pytest.approx(float(tcpa[0]), rel=1e-9)
    scale = np.sqrt(abs(np.linalg.det(jacobian(Hm, 0.5 * (boxes[:1, :2] + boxes[1:, :2]))[0])))
    assert float(ground.dcpa[0]) == pytest.approx(float(dcpa[0]) * scale, rel=0.02)
    # the interval is taken in the ground frame too, and holds the truth
    assert float(ground.ttc_low[0]) <= t_true <= float(ground.ttc_high[0])


def test_identity_or_no_frame_changes_nothing():
    tracks, _ = _image_tracks(_tilted_camera())
    pipe = Pipeline(detector=None, min_track_age_s=0.0)
    a, b = pipe.collisions(tracks), pipe.collisions(tracks, ground_from_image=np.eye(3))
    assert a.ttc.tolist() == b.ttc.tolist() and np.array_equal(a.contact, b.contact)
    c = pipe.collisions(tracks, ground_from_image=np.full((3, 3), np.nan))       # damaged: ignored, not NaN
    assert c.ttc.tolist() == a.ttc.tolist()


def test_to_ground_maps_covariances_with_the_local_map():
    G = tilt_rectifier(W, H, FOV, PITCH, ROLL)
    boxes = np.array([[300.0, 200.0, 80.0, 20.0, 0.4]])
    v = np.array([[3.0, -1.0]])
    cov = np.array([[[2.0, 0.3], [0.3, 1.0]]])
    sc = np.zeros((1, 4, 4))
    sc[0, :2, :2], sc[0, 2:, 2:] = 4.0 * np.eye(2), cov[0]
    b, vg, vt, cg, scg, shape, shapes = to_ground(G, boxes, v, v, cov, sc, np.array([[2.0, 1.0, 0.01]]),
                                                  [np.array([[260.0, 190.0], [340.0, 190.0], [300.0, 215.0]])])
    J = jacobian(G, boxes[:, :2])[0]
    assert np.allclose(vg[0], J @ v[0]) and np.allclose(vt, vg)
    assert np.allclose(cg[0], J @ cov[0] @ J.T) and np.allclose(scg[0, 2:, 2:], cg[0])
    assert np.allclose(scg[0, :2, :2], 4.0 * J @ J.T)
    assert shape[0, 2] == 0.01 and shape[0, 0] == pytest.approx(2.0 * np.sqrt(abs(np.linalg.det(J))))
    assert np.allclose(shapes[0], apply(G, np.array([[260.0, 190.0], [340.0, 190.0], [300.0, 215.0]])))
    assert np.allclose(b[0, :2], apply(G, boxes[:, :2])[0])


def test_the_tracker_gives_the_rectifier_of_a_given_tilt_only():
    img = np.zeros((H, W, 3), np.uint8)
    given = Tracker(cmc=CMCParams(tilt=(PITCH, ROLL)))
    assert np.array_equal(given.ground_from_image, np.eye(3))                 # before a frame: no size known
    given.update(Detections.empty(), 0.0, image_bgr=img)
    assert np.allclose(given.ground_from_image, tilt_rectifier(W, H, FOV, PITCH, ROLL))
    estimated = Tracker()
    estimated.update(Detections.empty(), 0.0, image_bgr=img)
    assert np.array_equal(estimated.ground_from_image, np.eye(3))             # an estimated tilt is not used
    off = Tracker(camera_motion=False, cmc=CMCParams(tilt=(PITCH, ROLL)))
    off.update(Detections.empty(), 0.0, image_bgr=img)
    assert np.array_equal(off.ground_from_image, np.eye(3))


class _StillTiltedCamera:
    """The tracker's camera-motion compensation for a still camera whose tilt is given: no image motion, and
    the tilt's rectification as the ground frame."""

    def __init__(self, ground: np.ndarray):
        self.ground_from_image = ground

    def step(self, image, boxes=None, wake_boxes=None):
        return np.eye(3), True


def _velocity_errors(ground: np.ndarray) -> np.ndarray:
    """A vessel at constant velocity on the water crossing the tilted camera's view for 8 s at 30 fps, its
    exact boxes in the image: the tracker's image velocity against the true one (the water velocity through
    the homography's local map at the vessel), relative, over the last 5 s."""
    cam = _tilted_camera()
    Hm = cam.homography(0.0)
    trk = Tracker(border_px=None)
    trk._cmc = _StillTiltedCamera(ground)
    image = np.zeros((H, W, 3), np.uint8)
    v = np.array([6.0, 2.5])                                   # m/s
    errs = []
    for k in range(240):
        t = k / 30.0
        box = np.array([[-120.0 + v[0] * t, -60.0 + v[1] * t, 40.0, 9.0, np.arctan2(v[1], v[0])]])
        d = Detections(boxes=transform_boxes(box, Hm), scores=np.array([0.9]), classes=np.zeros(1, int))
        o = trk.update(d, t, image_bgr=image)
        if k >= 90 and len(o):
            true = jacobian(Hm, box[:, :2])[0] @ v
            errs.append(np.linalg.norm(o.velocities[0] - true) / np.linalg.norm(true))
    return np.array(errs)


def test_the_tracker_filters_in_the_ground_frame_of_a_given_tilt():
    """The constant-velocity filter is exact where the motion is uniform: in the ground frame of the tilt, not
    in the tilted image, where the vessel's px/s change as it crosses the frame and the filter lags them."""
    in_ground = _velocity_errors(tilt_rectifier(W, H, FOV, PITCH, ROLL))
    in_image = _velocity_errors(np.eye(3))
    assert len(in_ground) == len(in_image) == 150
    assert np.median(in_ground) < 0.002
    assert np.median(in_image) > 5 * np.median(in_ground)


@pytest.mark.parametrize("tilt", [(np.nan, 0.0), (0.1, np.inf), (2.0, 0.0), (0.1,)])
def test_a_damaged_given_tilt_is_refused(tilt):
    with pytest.raises(ValueError, match="CMC tilt"):
        CMCParams(tilt=tilt)


def test_the_params_say_beforehand_whether_there_is_a_ground_frame():
    assert CMCParams(tilt=(PITCH, ROLL)).ground_frame
    assert not CMCParams().ground_frame                                   # estimated
    assert not CMCParams(tilt=(0.0, 0.0)).ground_frame                    # nadir
    assert not CMCParams(tilt=(PITCH, ROLL), model="similarity").ground_frame
    cm_est = Tracker()._cmc
    assert cm_est.params.ground_frame is False
