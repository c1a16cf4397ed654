"""Camera-motion compensation on synthetic textured frames (a drone drifting over a static harbor)."""

import cv2
import numpy as np
import pytest

import harborwatch as hw
from harborwatch.track import Tracker
from harborwatch.track.motion import CameraMotion, as_3x3, transform_boxes

W, H = 640, 480


def scene(seed=0, size=(900, 1200)):
    """A static 'harbor' larger than the view: dark water noise, light quays with texture at the edges."""
    rng = np.random.default_rng(seed)
    h, w = size
    img = np.full((h, w, 3), (40, 35, 20), np.uint8)
    img = cv2.add(img, rng.integers(0, 6, (h, w, 3), dtype=np.uint8))   # mottled water: low texture
    for y0 in (100, 610):   # two quays, in view above and below the basin
        quay = rng.integers(120, 220, (150, w, 1), dtype=np.uint8).repeat(3, axis=2)
        img[y0:y0 + 150] = cv2.GaussianBlur(quay, (3, 3), 0)
    for _ in range(300):  # containers on the quays
        x, y = int(rng.integers(0, w - 30)), int(rng.choice([rng.integers(100, 230), rng.integers(610, 740)]))
        cv2.rectangle(img, (x, y), (x + int(rng.integers(8, 30)), y + int(rng.integers(6, 20))),
                      tuple(int(c) for c in rng.integers(0, 255, 3)), -1)
    return img


def camera(t, jitter_rng=None):
    """world(scene px) -> image px: slow drift, slow yaw, optional hover jitter."""
    ang = 0.02 * t
    tx, ty = -200 - 30 * t, -200 + 10 * t
    if jitter_rng is not None:
        tx, ty = tx + jitter_rng.normal(0, 3), ty + jitter_rng.normal(0, 3)
    c, s = np.cos(ang), np.sin(ang)
    return np.array([[c, -s, tx], [s, c, ty], [0, 0, 1.0]])


def render(base, A, vessel_world=None):
    img = cv2.warpAffine(base, A[:2], (W, H), flags=cv2.INTER_LINEAR)
    if vessel_world is not None:
        b = transform_boxes(vessel_world[None], A)[0]
        pts = cv2.boxPoints(((b[0], b[1]), (b[2], b[3]), np.degrees(b[4])))
        cv2.fillConvexPoly(img, np.round(pts).astype(np.int32), (230, 230, 240))
    return img


def test_estimates_known_similarity():
    base = scene()
    A0, A1 = camera(0.0), camera(0.5)
    cm = CameraMotion()
    cm.step(render(base, A0))
    est, ok = cm.step(render(base, A1))
    assert ok and cm.last_inliers >= 12
    truth = A1 @ np.linalg.inv(A0)                 # previous image -> current image
    pts = np.array([[50.0, 50.0], [600.0, 400.0], [320.0, 240.0]])
    p_est = pts @ est[:2, :2].T + est[:2, 2]
    p_true = pts @ truth[:2, :2].T + truth[:2, 2]
    assert np.abs(p_est - p_true).max() < 0.5


def test_featureless_water_gives_identity_not_garbage():
    rng = np.random.default_rng(0)
    water = np.full((H, W, 3), 30, np.uint8) + rng.integers(0, 3, (H, W, 3), dtype=np.uint8)
    cm = CameraMotion()
    cm.step(water)
    A, ok = cm.step(np.roll(water, 5, axis=1))
    assert not ok and np.allclose(A, np.eye(3))


def test_moving_box_is_masked_out():
    base = scene(1)
    cm = CameraMotion()
    A = camera(0.0)
    vessel0 = np.array([600.0, 450.0, 220.0, 50.0, 0.3])
    img0 = render(base, A, vessel0)
    cm.step(img0)
    img1 = render(base, A, vessel0 + [40.0, 0, 0, 0, 0])    # camera still; only the vessel moved
    est, ok = cm.step(img1, exclude_boxes=transform_boxes(vessel0[None], A))
    assert ok and np.abs(est - np.eye(3)).max() < 0.05 and np.abs(est[:2, 2]).max() < 0.3


@pytest.mark.parametrize("with_image", [True, False])
def test_tracker_velocity_is_relative_to_the_scene(with_image):
    # a drifting, yawing, jittering drone; a moored vessel (v = 0) and one under way at 20 px/s (world)
    base = scene(2)
    rng = np.random.default_rng(3)
    moored = np.array([500.0, 300.0, 160.0, 36.0, 0.1])
    moving0 = np.array([450.0, 520.0, 200.0, 40.0, 0.0])
    v_world = np.array([20.0, 0.0])
    trk = Tracker(n_init=2)
    fps = 10.0
    for k in range(40):
        t = k / fps
        A = camera(t, rng)
        moving = moving0 + [v_world[0] * t, v_world[1] * t, 0, 0, 0]
        boxes = transform_boxes(np.stack([moored, moving]), A)
        img = render(base, A, moving) if with_image else None
        o = trk.update(hw.Detections(boxes=boxes, scores=[0.9, 0.9], classes=[1, 1]), t, img)
    assert len(o) == 2
    i_moored = int(np.argmin(np.abs(o.boxes[:, 0] - boxes[0, 0]) + np.abs(o.boxes[:, 1] - boxes[0, 1])))
    v_moored, v_moving = o.velocities[i_moored], o.velocities[1 - i_moored]
    # output boxes are in the current image
    assert o.boxes[i_moored, :2] == pytest.approx(boxes[0, :2], abs=3.0)
    # velocity in current image axes, relative to the water: rotate the world velocity by the yaw
    L = camera(39 / fps)[:2, :2]
    if with_image:
        assert np.hypot(*v_moored) < 1.5
        assert v_moving == pytest.approx(L @ v_world, abs=1.5)
        assert np.isnan(o.headings[i_moored])
    else:
        # without compensation the drone's 30 px/s drift shows up as vessel motion
        assert np.hypot(*v_moored) > 20


def test_transform_boxes_homography_matches_similarity_and_jacobian():
    from harborwatch.track.motion import apply, jacobian

    boxes = np.array([[100.0, 50.0, 80.0, 20.0, 0.3], [300.0, 200.0, 40.0, 30.0, -1.2]])
    S = camera(1.3)
    a = transform_boxes(boxes, S)
    c, s = np.cos(0.026), np.sin(0.026)
    assert a[:, 2:4] == pytest.approx(boxes[:, 2:4])          # rotation + shift keeps sizes
    assert a[:, 4] == pytest.approx(((boxes[:, 4] + 0.026 + np.pi / 2) % np.pi) - np.pi / 2)
    # a mild projective map: the Jacobian agrees with finite differences, boxes follow their centres
    H = np.array([[1.01, 0.02, 5.0], [-0.01, 0.99, -3.0], [2e-5, -1e-5, 1.0]])
    J = jacobian(H, boxes[:, :2])
    eps = 1e-4
    for k in range(2):
        d = np.zeros(2)
        d[k] = eps
        num = (apply(H, boxes[:, :2] + d) - apply(H, boxes[:, :2] - d)) / (2 * eps)
        assert J[:, :, k] == pytest.approx(num, rel=1e-6, abs=1e-9)
    from harborwatch.geometry.homography import apply_with_jacobian
    q, J2 = apply_with_jacobian(H, boxes[:, :2])                  # both at once: the very same numbers
    np.testing.assert_array_equal(q, apply(H, boxes[:, :2]))
    np.testing.assert_array_equal(J2, J)
    b = transform_boxes(boxes, H)
    assert b[:, :2] == pytest.approx(apply(H, boxes[:, :2]))
    assert np.all(b[:, 2] >= b[:, 3])
    back = transform_boxes(b, np.linalg.inv(H))
    assert back[:, :4] == pytest.approx(boxes[:, :4], rel=2e-3)


def test_keyframe_registration_does_not_drift():
    # 40 frames of a slowly drifting drone: the error against the truth stays sub-pixel (no random walk)
    from harborwatch.track.motion import apply

    base = scene(4)
    rng = np.random.default_rng(5)
    cm = CameraMotion()
    A0 = camera(0.0)
    grid = np.array([[50.0, 50.0], [600.0, 400.0], [320.0, 240.0]])
    errs = []
    for k in range(40):
        A = camera(k / 10, rng) if k else A0
        est, ok = cm.step(render(base, A))
        assert ok
        errs.append(np.abs(apply(est, grid) - apply(A @ np.linalg.inv(A0), grid)).max())
    assert max(errs) < 0.5 and cm.keyframes <= 3


def test_a_burned_in_display_at_the_edges_does_not_hold_the_camera_still():
    """A drone's on-screen display (a changing time stamp on a dark strip, REC, a centre cross) is fixed in
    the image while the scene moves 120 px in 4 s; were it to capture the compensation, the error would grow
    with that motion.

    Measured: 0.86 px at most over 40 frames; 0.24 without the display, 0.60 with the strip alone (it hides
    part of the scene); bound: 2 px."""
    from harborwatch.track.motion import apply

    base = scene(4)
    cm = CameraMotion()
    A0 = camera(0.0)
    grid = np.array([[50.0, 50.0], [600.0, 400.0], [320.0, 240.0]])
    errs = []
    for k in range(40):
        A = camera(k / 10)
        img = render(base, A)
        cv2.rectangle(img, (0, 440), (W - 1, H - 1), (10, 10, 10), -1)
        cv2.putText(img, f"2026-12-25 10:41:{k % 60:02d}.{k % 10}  ALT 120.4 m  HS 5.{k % 10} m/s", (8, 465),
                    cv2.FONT_HERSHEY_PLAIN, 1.0, (235, 235, 235), 1)
        cv2.putText(img, "REC", (570, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 255), 2)
        cv2.drawMarker(img, (W // 2, H // 2), (255, 255, 255), cv2.MARKER_CROSS, 30, 1)
        est, ok = cm.step(img)
        assert ok
        errs.append(np.abs(apply(est, grid) - apply(A @ np.linalg.inv(A0), grid)).max())
    moved = np.abs(apply(camera(3.9) @ np.linalg.inv(A0), grid) - grid).max()
    assert moved > 100.0
    assert max(errs) < 2.0


def test_on_rendered_moving_uav_frames(tmp_path):
    """The simulator's flying drone, through the encoded video: compensation removes most of the image
    motion of the water plane.

    Measured: 2.7 px left of 19.5 px after 1 s (before the pre-filter against the scrolling glint/shimmer
    and foam, C1's version removed only a third to a half); bound: under 0.3 of the uncompensated error.
    """
    import pandas as pd

    from harborwatch.eval.table1 import _video_frames
    from harborwatch.sim import build_scenario
    from harborwatch.track.motion import apply

    d = hw.simulate("moving-uav", tmp_path / "mu", seed=0, frames=30, progress=False)
    cam = build_scenario("moving-uav", seed=0).camera
    truth = pd.read_csv(d / "truth" / "objects.csv")
    pts = np.array([[640.0, 360.0], [320.0, 180.0], [960.0, 540.0]])
    w0 = cam.unproject(pts, 0.0)
    cm = CameraMotion()
    for k, img in enumerate(_video_frames(d / "video.mp4")):
        if img is None:
            break
        A, ok = cm.step(img, truth[truth.frame == k][["cx", "cy", "length", "beam", "angle"]].to_numpy())
        assert ok
    true = cam.project(w0, k / 30.0)
    err_cmc = np.linalg.norm(apply(A, pts) - true, axis=1).mean()
    err_none = np.linalg.norm(pts - true, axis=1).mean()
    assert err_none > 10.0                      # the drone really moved the image
    assert err_cmc < 0.3 * err_none


def test_prefilter_and_thin_bright_mask():
    from harborwatch.track.motion import CMCParams, prefilter, thin_bright_mask

    rng = np.random.default_rng(1)
    g = np.full((120, 160), 40, np.uint8)
    speck = rng.integers(0, 120 * 160, 300)
    g.flat[speck] = 250                                   # one-pixel glints
    f = prefilter(g, 3, (2.0, 16.0, 20.0))
    assert int(f.max()) - int(f.min()) <= 1               # glints gone, flat water stays flat
    g2 = np.full((120, 160), 40, np.uint8)
    g2[:, 20:24] = 90                                     # a foam trail
    g2[60:, 80:] = 200                                    # a quay
    m = thin_bright_mask(g2, 8.0, 15, 5)
    assert m[10, 21] == 1 and m[100, 140] == 0
    with pytest.raises(ValueError):
        CMCParams(model="affine")


def test_failed_frame_returns_the_constant_motion_prediction():
    base = scene()
    cm = CameraMotion()
    steps = [cm.step(render(base, camera(k / 10)))[0] for k in range(4)]
    A, ok = cm.step(np.full((H, W, 3), 30, np.uint8))     # a blank frame: no corners
    assert not ok
    step = steps[-1] @ np.linalg.inv(steps[-2])
    assert np.allclose(A, step @ steps[-1], atol=1e-6)


def test_a_refused_jump_stays_out_of_the_keyframe_template():
    # a still camera, then one frame 12 px off: registered, but refused as a jump (max_jump_px 5): it must not
    # be averaged into the keyframe's template (nor feed the tilt fit), or its error would stay with the keyframe
    from harborwatch.track.motion import CMCParams

    base = scene(4)
    A = camera(0.0)
    cm = CameraMotion(CMCParams(max_jump_px=5.0))
    for _ in range(5):
        cm.step(render(base, A))
    acc, n = cm._acc.copy(), cm._acc_n
    jumped = A.copy()
    jumped[0, 2] += 12.0
    est, ok = cm.step(render(base, jumped))
    assert not ok and cm.rejected == 1
    assert cm._acc_n == n and np.array_equal(cm._acc, acc)
    est, ok = cm.step(render(base, A))              # back in place: accepted and averaged in again
    assert ok and cm._acc_n == n + 1


def test_the_work_image_is_larger_where_the_tilt_is_given():
    """960 px where the compensation works in a ground frame (a given, non-zero tilt), 640 px otherwise (tilt
    estimated, nadir, other models); ``max_side`` set wins; the frame is registered at that scale."""
    from harborwatch.track.motion import CMCParams

    tilt = (0.12, -0.05)
    assert CMCParams(tilt=tilt).work_side == 960
    assert CMCParams().work_side == 640                                   # estimated
    assert CMCParams(tilt=(0.0, 0.0)).work_side == 640                    # nadir
    assert CMCParams(tilt=tilt, model="similarity").work_side == 640
    assert CMCParams(tilt=tilt, max_side=480).work_side == 480
    for bad in (10, 640.5, "640"):
        with pytest.raises(ValueError, match="max_side"):
            CMCParams(max_side=bad)
    frame = np.zeros((720, 1280, 3), np.uint8)
    for params, side in ((CMCParams(tilt=tilt), 960), (CMCParams(), 640)):
        cm = CameraMotion(params)
        cm.step(frame)
        assert cm._scale == pytest.approx(side / 1280)


def marina(seed=0, size=(900, 1200)):
    """A marina larger than the view: faint water and rows of thin, light finger piers (3-5 px wide: thin bright
    structure, as foam trails are, but static scene)."""
    rng = np.random.default_rng(seed)
    h, w = size
    img = np.full((h, w, 3), (60, 55, 30), np.uint8)                      # sheltered, featureless water
    for y in range(80, h - 80, 110):
        x0, x1 = int(rng.integers(40, 200)), int(rng.integers(w - 200, w - 40))
        cv2.rectangle(img, (x0, y), (x1, y + 4), (150, 180, 200), -1)                 # the main pier
        for x in range(x0 + 10, x1 - 10, int(rng.integers(22, 34))):                   # its fingers
            cv2.rectangle(img, (x, y - 28), (x + 2, y + 32), (150, 180, 200), -1)
    return img


def test_thin_piers_away_from_vessels_are_static_scene():
    # the thin-bright mask (foam, Kelvin arms) applies only in the moving vessels' wake zones: a marina's piers
    # elsewhere carry the registration; masked everywhere (bright_near 0), they are lost with the water's
    # lack of texture
    from harborwatch.track.motion import CMCParams, apply

    base = marina(3)
    vessel_world = np.array([900.0, 700.0, 60.0, 16.0, 0.0])      # a moving boat in the view's lower right
    grid = np.array([[50.0, 50.0], [600.0, 400.0], [320.0, 240.0]])
    errs = {}
    for near in (CMCParams().bright_near, 0.0):
        cm = CameraMotion(CMCParams(bright_near=near))
        A0, worst, fails = camera(0.0), 0.0, 0
        noise = np.random.default_rng(7)
        for k in range(30):
            A = camera(k / 10)
            v = vessel_world + [8.0 * k, 0, 0, 0, 0]
            img = render(base, A, v).astype(np.float32) + noise.normal(0.0, 3.0, (H, W, 1))   # sensor noise
            img = np.clip(img, 0, 255).astype(np.uint8)
            est, ok = cm.step(img, exclude_boxes=transform_boxes(v[None], A))
            fails += not ok
            worst = max(worst, float(np.abs(apply(est, grid) - apply(A @ np.linalg.inv(A0), grid)).max()))
        errs[near] = (worst, fails, cm.keyframes)
    assert CMCParams().bright_near > 0
    worst, fails, keys = errs[CMCParams().bright_near]
    assert fails == 0 and worst < 0.2 and keys <= 2, errs
    assert errs[0.0][1] > 0 or errs[0.0][0] > 3 * worst, errs      # 0.39 against 0.07 px here


def test_wake_zone_mask_covers_the_kelvin_wedge_at_either_end():
    from harborwatch.track.motion import wake_zone_mask

    box = np.array([[100.0, 60.0, 20.0, 6.0, 0.0]])               # a 20 px boat along x
    m = wake_zone_mask((120, 200), box, 1.0, 3.0)   # 3 lengths (60 px) at either end, 0.36 * 60 px to each side
    assert m[60, 100] and m[60, 100 + 10 + 59] and m[60, 100 - 10 - 59] and not m[60, 100 + 10 + 62]
    assert m[60 + 3 + 21, 100] and m[60 - 3 - 21, 100] and not m[60 + 3 + 24, 100]
    half = wake_zone_mask((60, 100), box, 0.5, 3.0)               # full px -> a work image at half scale
    assert half[30, 50] and half[30, 50 + 34] and not half[30, 50 + 37] and not half[30 + 14, 50]
    assert not wake_zone_mask((50, 50), np.array([[np.nan, 1, 1, 1, 0]]), 1.0, 3.0).any()


def test_velocity_covariance_carries_the_compensation_s_drift():
    # the reported velocity covariance = the filter's + (cmc_drift_fraction * the camera's image speed)^2 per
    # axis: the same frames and detections with the term on and off; a still camera adds (almost) nothing
    from harborwatch.track.motion import view_point_velocities
    from harborwatch.track.tracker import TrackerParams

    base = scene(2)
    vessel0 = np.array([450.0, 520.0, 200.0, 40.0, 0.0])
    fps, frac = 10.0, TrackerParams().cmc_drift_fraction
    assert frac > 0
    runs = {}
    for still in (False, True):
        for f in (frac, 0.0):
            trk = Tracker(n_init=2, cmc_drift_fraction=f)
            for k in range(30):
                t = k / fps
                A = camera(0.0 if still else t)
                v = vessel0 + [20.0 * t, 0, 0, 0, 0]
                box = transform_boxes(v[None], A)
                o = trk.update(hw.Detections(boxes=box, scores=[0.9], classes=[1]), t, render(base, A, v))
            runs[still, f] = (o, trk.camera_speed, trk.drift_variance)
    # the camera's image speed: how fast the view's corners and centre slide over the first image, ~31.6 px/s
    ref_from = [camera(0.0) @ np.linalg.inv(camera(2.9 + d)) for d in (-0.05, 0.05)]
    true_speed = float(np.sqrt(np.mean(np.sum(view_point_velocities(*ref_from, 0.1, W, H) ** 2, axis=1))))
    (o_on, speed, drift), (o_off, _, drift_off) = runs[False, frac], runs[False, 0.0]
    assert speed == pytest.approx(true_speed, rel=0.05) and drift_off == 0.0
    assert drift == pytest.approx((frac * speed) ** 2)
    assert o_on.velocities == pytest.approx(o_off.velocities)          # the filter itself is untouched
    added = o_on.covariances[0] - o_off.covariances[0]                 # the camera's yaw is small: ~drift * I
    assert np.diag(added) == pytest.approx([drift, drift], rel=0.05) and abs(added[0, 1]) < 0.05 * drift
    assert (o_on.state_covariances[0, 2:, 2:] - o_off.state_covariances[0, 2:, 2:]) == pytest.approx(added)
    o_still, speed_still, _ = runs[True, frac]
    assert speed_still < 0.5
    assert o_still.covariances[0] == pytest.approx(runs[True, 0.0][0].covariances[0], rel=0.01)
    with pytest.raises(ValueError):
        Tracker(cmc_drift_fraction=-0.1)


def test_the_view_sweep_follows_the_camera():
    # Tracker.view_sweep: the farthest the image centre has been from where it began, in the first image's px
    from harborwatch.geometry.homography import apply

    base = scene(2)
    centre = np.array([[(W - 1) / 2, (H - 1) / 2]])
    for still in (False, True):
        trk = Tracker()
        for k in range(30):
            t = k / 10.0
            trk.update(None, t, render(base, camera(0.0 if still else t)))
        true = max(float(np.linalg.norm(apply(camera(0.0) @ np.linalg.inv(camera(k / 10.0)), centre) - centre))
                   for k in range(30))
        if still:
            assert trk.view_sweep < 2.0
        else:
            assert true > 80 and trk.view_sweep == pytest.approx(true, rel=0.05)
