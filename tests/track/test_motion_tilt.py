"""The "tilted" camera-motion model: a similarity in the frame rectified for a fixed camera tilt, and the
tilt's least-squares fit; synthetic homographies and the simulator's camera."""

import cv2
import numpy as np
import pytest

from harborwatch.track.motion import (CameraMotion, CMCParams, apply, fit_tilt, similarity_lsq, similarity_wls,
                                      structure_tensors, tilt_rectifier)

SIMILARITY = CMCParams(model="similarity", background=0, aperture_px=0.0)  # the former default

W, H = 640, 480


def _sim(angle: float, scale: float, tx: float, ty: float) -> np.ndarray:
    c, s = scale * np.cos(angle), scale * np.sin(angle)
    return np.array([[c, -s, tx], [s, c, ty], [0.0, 0.0, 1.0]])


def test_rectifier_turns_the_simulators_tilted_camera_into_a_nadir_one():
    from harborwatch.sim import build_scenario

    cam = build_scenario("moving-uav", seed=0).camera
    _, _, _, _, pitch, roll = cam.path.pose0
    assert abs(pitch) > np.radians(3) and abs(roll) > np.radians(1)        # really tilted
    for t in (0.0, 4.0, 9.0):                           # world -> rectified px: a similarity
        *_, p_t, r_t = cam.pose(t)
        G = tilt_rectifier(cam.width, cam.height, cam.fov_deg, p_t, r_t) @ cam.homography(t)
        G = G / G[2, 2]
        assert np.abs(G[2, :2]).max() < 1e-12
        assert G[0, 0] == pytest.approx(G[1, 1], rel=1e-9) and G[0, 1] == pytest.approx(-G[1, 0], rel=1e-9)
    # with the mean tilt (the jitter left out) the water plane's map over 9 s is inv(R) S R, S a similarity
    R = tilt_rectifier(cam.width, cam.height, cam.fov_deg, pitch, roll)
    T = cam.homography(9.0) @ np.linalg.inv(cam.homography(0.0))
    S = R @ T @ np.linalg.inv(R)
    S = S / S[2, 2]
    assert np.abs(S[2, :2]).max() < 2e-5 and S[0, 0] == pytest.approx(S[1, 1], rel=5e-3)


def test_similarity_lsq_is_exact_on_a_similarity():
    rng = np.random.default_rng(0)
    a = rng.uniform(0, 500, (30, 2))
    S = _sim(0.3, 1.07, -12.0, 5.5)
    assert np.allclose(similarity_lsq(a, apply(S, a)), S, atol=1e-9)


@pytest.mark.parametrize("pitch_deg, roll_deg", [(8.0, -4.0), (-10.0, 3.0), (0.0, 0.0)])
def test_fit_tilt_recovers_the_tilt_from_noisy_matches(pitch_deg, roll_deg):
    """Six sets of matches (a drifting, yawing, climbing camera), 0.2 px noise and 10 % gross outliers."""
    rng = np.random.default_rng(1)
    w, h, fov = 1280, 720, 70.0
    R = tilt_rectifier(w, h, fov, np.radians(pitch_deg), np.radians(roll_deg))
    Ri = np.linalg.inv(R)
    sets = []
    for j in range(6):
        S = _sim(np.radians(1.0 + 0.4 * j), 1.0 + 0.01 * j, 15.0 + 3 * j, -10.0 + 2 * j)
        a = rng.uniform([0, 0], [w, h], (150, 2))
        b = apply(Ri @ S @ R, a) + rng.normal(0, 0.2, (150, 2))
        bad = rng.random(150) < 0.1
        b[bad] += rng.uniform(-8, 8, (int(bad.sum()), 2))
        sets.append((a, b))
    pitch, roll, rms = fit_tilt(sets, w, h, fov)
    assert np.degrees(pitch) == pytest.approx(pitch_deg, abs=0.5)
    assert np.degrees(roll) == pytest.approx(roll_deg, abs=0.5)
    assert rms < 1.0


def _texture(seed: int = 0, size=(900, 1100)) -> np.ndarray:
    """Faint mottled water (a few grey levels of texture at 3-10 px) over a dark grey."""
    rng = np.random.default_rng(seed)
    g = cv2.resize(rng.normal(0, 1, (size[0] // 4, size[1] // 4)).astype(np.float32), (size[1], size[0]),
                   interpolation=cv2.INTER_CUBIC)
    img = np.clip(60 + 4 * cv2.GaussianBlur(g, (0, 0), 1.0), 0, 255).astype(np.uint8)
    return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)


def _tilted_run(params: CMCParams, frames: int = 12):
    """Frames of a flat textured scene seen by a camera tilted 12 deg pitch, -5 deg roll that drifts, yaws
    and climbs; returns (per-frame mean error over a grid of the view, px; the CameraMotion)."""
    base = _texture()
    R = tilt_rectifier(W, H, 70.0, np.radians(12.0), np.radians(-5.0))
    Ri = np.linalg.inv(R)
    world_to_nadir0 = _sim(0.0, 1.0, -230.0, -210.0)
    gx, gy = np.meshgrid(np.linspace(0, W - 1, 7), np.linspace(0, H - 1, 5))
    grid = np.stack([gx.ravel(), gy.ravel()], axis=1)
    cm = CameraMotion(params)
    errs = []
    first_inv = None
    for k in range(frames):
        S = _sim(np.radians(0.5 * k), 1.0 + 0.004 * k, -4.0 * k, 2.0 * k)
        img_from_world = Ri @ S @ world_to_nadir0
        img = cv2.warpPerspective(base, img_from_world, (W, H), flags=cv2.INTER_LINEAR)
        A, ok = cm.step(img)
        assert ok
        if first_inv is None:
            first_inv = np.linalg.inv(img_from_world)
        true = img_from_world @ first_inv                  # current <- first image
        errs.append(float(np.linalg.norm(apply(A, grid) - apply(true, grid), axis=1).mean()))
    return np.array(errs), cm


def test_tilted_model_with_a_known_tilt_follows_the_homography():
    tilt = (np.radians(12.0), np.radians(-5.0))
    err_t, _ = _tilted_run(CMCParams(model="tilted", tilt=tilt), frames=30)
    err_s, _ = _tilted_run(SIMILARITY, frames=30)
    assert err_t.max() < 0.8                               # measured 0.48
    assert err_s[-1] > 10.0                                # the similarity cannot (measured 23 px): a homography


def test_tilted_model_estimates_the_tilt_on_the_way():
    """Unknown tilt: the error grows as the similarity's until the first fit (4.6 px by frame 8), then
    stops growing (measured: +0.5 px over the next 21 frames)."""
    err, cm = _tilted_run(CMCParams(model="tilted", tilt_every=3, tilt_baseline=0, background=0), frames=30)
    assert cm.tilt_fits >= 1
    assert np.degrees(cm.tilt[0]) == pytest.approx(12.0, abs=1.0)
    assert np.degrees(cm.tilt[1]) == pytest.approx(-5.0, abs=1.0)
    assert err[-1] - err[10] < 1.5


def test_background_template_and_bad_tilt_params():
    err, cm = _tilted_run(CMCParams(model="tilted", tilt=(np.radians(12.0), np.radians(-5.0)), background=10),
                          frames=30)
    assert err.max() < 0.8 and cm._acc_n > 1
    with pytest.raises(ValueError):
        CMCParams(model="tilted", tilt=(0.1,))


def test_tilt_from_long_baselines():
    """``tilt_baseline``: templates set aside every ``tilt_every`` frames are matched to the frame that many
    frames later; the fit on those finds the tilt as well."""
    err, cm = _tilted_run(CMCParams(model="tilted", tilt_every=3, tilt_baseline=6, tilt_step_deg=0.25,
                                    background=0), frames=30)
    assert cm.tilt_fits >= 1
    assert np.degrees(cm.tilt[0]) == pytest.approx(12.0, abs=1.0)
    assert np.degrees(cm.tilt[1]) == pytest.approx(-5.0, abs=1.0)
    assert err[-1] - err[15] < 1.5


def test_structure_tensor_and_weighted_fit_ignore_motion_along_crests():
    """Stripes along y: a track knows the motion across them (x), not along (y).  Tracks whose y is off by
    up to 3 px bias a plain least-squares fit; weighed by their tensors the fit keeps the true shift."""
    img = np.tile((127 + 60 * np.sin(np.arange(200) * 2 * np.pi / 9)).astype(np.uint8), (200, 1))
    G = structure_tensors(img, np.array([[100.0, 100.0]]), 15)[0]
    assert G[0, 0] > 1000 and abs(G[1, 1]) < 1e-6 * G[0, 0]
    rng = np.random.default_rng(0)
    src = rng.uniform(0, 300, (60, 2))
    S = np.array([[1.0, 0.0, 4.0], [0.0, 1.0, -2.0], [0.0, 0.0, 1.0]])
    dst = apply(S, src)
    striped = np.arange(60) < 40                           # 40 tracks on stripes: y wrong by +1..3 px
    dst[striped, 1] += rng.uniform(1.0, 3.0, 40)
    Gs = np.where(striped[:, None, None], np.diag([1.0, 1e-4])[None], np.eye(2)[None])
    plain = similarity_lsq(src, dst)
    weighted = similarity_wls(src, dst, Gs, plain)
    assert abs(plain[1, 2] - S[1, 2]) > 1.0
    assert np.abs(apply(weighted, src) - apply(S, src)).max() < 0.05


def test_frame_size_change_drops_the_tilt_material():
    """Templates set aside and match sets of the former frame size are not used on the new one."""
    base = _texture()
    cm = CameraMotion(CMCParams(tilt_every=2, tilt_baseline=4))
    for k in range(12):
        cm.step(cv2.warpAffine(base, _sim(0.0, 1.0, -200.0 - 3 * k, -200.0)[:2], (W, H)))
    assert cm._snaps
    for k in range(6):
        A, ok = cm.step(cv2.warpAffine(base, _sim(0.0, 1.0, -250.0 - 3 * k, -200.0)[:2], (W // 2, H // 2)))
        assert np.all(np.isfinite(A))
    assert all(s[0].shape == cm._key.shape for s in cm._snaps)


def test_adopted_tilt_keeps_the_keyframe():
    """``tilt_rekey`` False (the default): a refitted tilt is adopted without a new keyframe (each hand-off
    freezes the current error); measured on this run 3 keyframes against 4, worst frame 8.7 against 9.3 px."""
    kw = dict(model="tilted", tilt_every=3, tilt_baseline=6, tilt_step_deg=0.25, background=0)
    err, cm = _tilted_run(CMCParams(**kw), frames=30)
    err_r, cm_r = _tilted_run(CMCParams(tilt_rekey=True, **kw), frames=30)
    assert cm.tilt_fits >= 1 and cm.tilt_fits == cm_r.tilt_fits
    assert cm.keyframes == cm_r.keyframes - cm_r.tilt_fits
    assert np.degrees(cm.tilt[0]) == pytest.approx(12.0, abs=1.0)
    assert np.degrees(cm.tilt[1]) == pytest.approx(-5.0, abs=1.0)
    assert err.max() <= err_r.max() + 0.1 and err[-1] - err[15] < 1.5


def test_hand_off_through_the_keyframes_registration():
    """``rekey_from_key``: a worn-out keyframe hands off through its own registration, not a frame-to-frame
    one; with a keyframe every few frames (``rekey_fraction`` 0.9) the drift after 30 frames measured 0.060 px
    against 0.098 px (0.105 against 0.146 px before 2026-12-25, latest, when the thin-bright mask still applied
    away from any vessel and took this scene's thin bright texture from both; RANSAC at 0.75 px)."""
    kw = dict(model="tilted", tilt=(np.radians(12.0), np.radians(-5.0)), rekey_fraction=0.9, background=0)
    err, cm = _tilted_run(CMCParams(**kw), frames=30)
    err_f, cm_f = _tilted_run(CMCParams(rekey_from_key=False, **kw), frames=30)
    assert cm.keyframes >= 4 and cm_f.keyframes >= 4
    assert err.max() < 0.08 < err_f.max()


def test_set_residuals_equal_one_similarity_fit_per_set():
    """fit_tilt's vectorised residuals equal a closed-form similarity fitted to each set on its own,
    including a set without extent (one point repeated: a shift only) and sets of different sizes."""
    from harborwatch.track.motion import _set_residuals

    rng = np.random.default_rng(3)
    sets = []
    for j, n in enumerate((5, 40, 200, 7)):
        a = rng.uniform(0, 1000, (n, 2))
        b = apply(_sim(0.02 * j, 1.0 + 0.01 * j, 5.0 * j, -3.0), a) + rng.normal(0, 0.5, (n, 2))
        sets.append((a, b))
    sets.append((np.tile([[300.0, 200.0]], (6, 1)), np.tile([[310.0, 190.0]], (6, 1)) + rng.normal(0, 0.3, (6, 2))))
    P = max(len(a) for a, _ in sets)
    A, B, w = np.zeros((len(sets), P, 2)), np.zeros((len(sets), P, 2)), np.zeros((len(sets), P))
    for j, (a, b) in enumerate(sets):
        A[j, :len(a)], B[j, :len(a)], w[j, :len(a)] = a, b, 1.0
    A[0, 10:] = 1e6                                        # padding must not count, whatever it holds
    out = _set_residuals(A, B, w)
    assert np.all(out[w == 0] == 0)
    got = out[w > 0]
    want = np.concatenate([b - apply(similarity_lsq(a, b), a) for a, b in sets])
    assert np.allclose(got, want, atol=1e-9)


def test_structure_tensors_equal_whole_image_filters_also_at_the_borders():
    # the per-point patches must give what Scharr + box filters over the whole image give (OpenCV's
    # reflected borders included), for points inside, on and outside the image edges
    import cv2

    rng = np.random.default_rng(5)
    img = cv2.GaussianBlur(rng.integers(0, 255, (90, 130)).astype(np.uint8), (0, 0), 1.2)
    pts = np.concatenate([rng.uniform(-4, 134, (60, 2)), [[0, 0], [129, 89], [2, 45], [64, 88.6]]])
    for window in (5, 15):
        r = window // 2
        g = img.astype(np.float32)
        gx = cv2.Scharr(g, cv2.CV_32F, 1, 0) / 32.0
        gy = cv2.Scharr(g, cv2.CV_32F, 0, 1) / 32.0
        xs = np.clip(np.round(pts[:, 0]).astype(int), r, 129 - r)
        ys = np.clip(np.round(pts[:, 1]).astype(int), r, 89 - r)
        box = lambda a: cv2.boxFilter(a, -1, (window, window), normalize=False)[ys, xs]  # noqa: E731
        want = np.stack([box(gx * gx), box(gx * gy), box(gx * gy), box(gy * gy)], 1).reshape(-1, 2, 2)
        np.testing.assert_allclose(structure_tensors(img, pts, window), want, rtol=1e-5, atol=1e-3)


def test_structure_tensors_of_a_subset_are_the_subset_of_the_tensors():
    # CameraMotion makes a frozen keyframe's tensors once for all its corners and picks each frame's tracked
    # ones out of them: that must be bit-identical to computing them for those points alone
    rng = np.random.default_rng(11)
    img = rng.integers(0, 256, (240, 320), dtype=np.uint8)
    pts = rng.uniform([-5, -5], [325, 245], (300, 2))
    sub = rng.random(300) < 0.4
    assert np.array_equal(structure_tensors(img, pts, 15)[sub], structure_tensors(img, pts[sub], 15))


def test_fit_tilt_refuses_sets_that_are_not_pairs():
    a = np.zeros((10, 2))
    with pytest.raises(ValueError, match="pairs|sets"):
        fit_tilt([(a, a, np.tile(np.eye(2), (10, 1, 1)))], W, H, 70.0)


def test_a_match_set_is_kept_for_the_tilt_fit_once():
    """tilt_baseline 0: each keyframe registration's matches may be kept; a frame that then fails (blank)
    must not keep the same matches a second time (they would weigh double in the fit)."""
    base = _texture()
    R = tilt_rectifier(W, H, 70.0, np.radians(12.0), np.radians(-5.0))
    Ri = np.linalg.inv(R)
    w2n = _sim(0.0, 1.0, -230.0, -210.0)
    cm = CameraMotion(CMCParams(model="tilted", tilt_every=1, tilt_baseline=0, background=0))
    for k in range(30):
        S = _sim(np.radians(0.5 * k), 1.0 + 0.004 * k, -4.0 * k, 2.0 * k)
        img = cv2.warpPerspective(base, Ri @ S @ w2n, (W, H))
        cm.step(np.full_like(img, 60) if k % 7 == 6 else img)
    sets = cm._tilt_sets
    assert len(sets) >= 5
    for i in range(len(sets)):
        for j in range(i):
            assert not (sets[i][0].shape == sets[j][0].shape and np.array_equal(sets[i][0], sets[j][0]))
