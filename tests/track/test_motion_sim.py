"""Camera-motion compensation against the simulator's exact water-plane homography.

The true map of the water plane from the first image to the frame at ``t`` is
``H(t) @ inv(H(0))`` (``scenario.camera.homography``: world m -> px).  Frames are rendered directly
(``Renderer.render``), one second (31 frames at 30 fps) per scenario, moving vessels' boxes masked.

Bounds, from measurements on these renders (seed 0, 1280 x 720; mean over a 9 x 6 grid of image points):
* moving-uav (flying, yawing, tilted drone; the image moves ~20 px in this second): worst frame 1.9 px
  with the default "tilted" model (the former default, the pre-filtered similarity fit: 2.9 px; before the
  pre-filter 8-20 px, the estimate followed the scrolling glint and shimmer); bound 3.0 px, and at most a
  quarter of the uncompensated error at t = 1 s.
* moving-uav over 2 s (61 frames) with the camera's tilt given (``CMCParams.tilt``, gimbal telemetry):
  worst frame 2.7 px, mean 1.2 px (estimated tilt, not yet known this early: 4.4 / 2.0 px; the former
  similarity default 4.7 / 2.5 px); bounds 3.5 and 1.8 px.
* static-1 (hovering jitter): worst frame 0.25 px (former default 0.49 px, before the pre-filter 1.3 px);
  bound 0.5 px.
"""

import cv2
import numpy as np
import pytest

from harborwatch.sim import build_scenario
from harborwatch.sim.render import Renderer
from harborwatch.track.motion import CameraMotion, CMCParams, apply


def _moving_boxes(sc, t: float) -> np.ndarray:
    """Oriented boxes (K, 5) in image px of the vessels that move at ``t``."""
    out = []
    for v in sc.world.vessels:
        x, y, hd = v.motion.pose(t)
        x1, y1, _ = v.motion.pose(t + 0.1)
        if np.hypot(x1 - x, y1 - y) < 0.005:
            continue
        c, s = np.cos(hd), np.sin(hd)
        px = sc.camera.project(v.outline @ np.array([[c, -s], [s, c]]).T + [x, y], t)
        (cx, cy), (w, h), a = cv2.minAreaRect(px.astype(np.float32))
        if w < h:
            w, h, a = h, w, a + 90.0
        out.append([cx, cy, w, h, np.deg2rad(a)])
    return np.array(out, float).reshape(-1, 5)


def _errors(preset: str, frames: int = 31, params: CMCParams = CMCParams()) -> tuple[np.ndarray, float]:
    """Per-frame mean reprojection error (px) of the estimate, and the uncompensated error at the end."""
    errs, none, _ = _run(preset, frames, params)
    return errs, none


def _run(preset: str, frames: int, params: CMCParams, seed: int = 0) -> tuple[np.ndarray, float, CameraMotion]:
    """:func:`_errors` for a given scene seed, with the compensation object (its keyframe count)."""
    sc = build_scenario(preset, seed=seed)
    r = Renderer(sc.world, sc.camera, seed=sc.seed)
    cm = CameraMotion(params)
    gx, gy = np.meshgrid(np.linspace(0, sc.width - 1, 9), np.linspace(0, sc.height - 1, 6))
    grid = np.stack([gx.ravel(), gy.ravel()], axis=1)
    H0inv = np.linalg.inv(sc.camera.homography(0.0))
    errs = []
    for k in range(frames):
        t = k / sc.fps
        A, ok = cm.step(r.render(t, k).image, _moving_boxes(sc, t))
        assert ok
        true = apply(sc.camera.homography(t) @ H0inv, grid)
        errs.append(float(np.linalg.norm(apply(A, grid) - true, axis=1).mean()))
    return np.array(errs), float(np.linalg.norm(true - grid, axis=1).mean()), cm


def test_moving_uav_follows_the_water_plane():
    errs, none = _errors("moving-uav")
    assert none > 10.0                          # the drone really moved the image
    assert errs.max() < 3.0
    assert errs[-1] < 0.25 * none


def test_moving_uav_with_a_known_tilt_follows_the_water_plane_for_2_s():
    pitch, roll = build_scenario("moving-uav", seed=0).camera.path.pose0[4:6]    # the gimbal's telemetry
    errs, none = _errors("moving-uav", 61, CMCParams(tilt=(pitch, roll)))
    assert none > 40.0
    assert errs.max() < 3.5 and errs.mean() < 1.8


def test_faint_water_keeps_its_keyframes():
    """moving-uav at seed 3 (calm, nearly featureless water), tilt given, 5 s: at the former RANSAC threshold
    (0.5 px) too few of the tracked corners count as inliers, the keyframes wear out early and each hand-off
    freezes an error (measured: 6 keyframes, mean 1.9 px, 5.3 px at the end); at the default 0.75 px, 3
    keyframes, mean 1.3 px, 1.4 px at the end.  Both on the 640 px work image the threshold was chosen on (with
    a given tilt the default work image is now 960 px, where 0.5 px keeps its keyframes too)."""
    pitch, roll = build_scenario("moving-uav", seed=3).camera.path.pose0[4:6]
    errs, _, cm = _run("moving-uav", 150, CMCParams(tilt=(pitch, roll), max_side=640), seed=3)
    errs_05, _, cm_05 = _run("moving-uav", 150, CMCParams(tilt=(pitch, roll), ransac_px=0.5, max_side=640), seed=3)
    assert CMCParams().ransac_px == 0.75
    assert cm.keyframes < cm_05.keyframes
    assert errs.mean() < 1.6 < errs_05.mean()
    assert errs[-1] < 2.5 < errs_05[-1]


@pytest.mark.parametrize("preset", ["static-1"])
def test_hovering_jitter_is_sub_pixel(preset):
    errs, _ = _errors(preset)
    assert errs.max() < 0.5


def test_table1_cmc_scores_a_known_drift():
    from harborwatch.eval.table1 import cmc_drift, cmc_grid, cmc_summary

    grid = cmc_grid(1280, 720)
    fps = 30.0
    drifts = []
    for k in range(61):                       # the estimate lags the truth by 2 px/s along x
        true = np.array([[1.0, 0.0, 10.0 * k / fps], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
        est = np.array([[1.0, 0.0, 8.0 * k / fps], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
        drifts.append(cmc_drift(np.linalg.inv(est), true, grid))
    s = cmc_summary(np.stack(drifts), fps)
    assert s["median_velocity_px_s"] == pytest.approx(2.0)
    assert s["max_px"] == pytest.approx(4.0)
    assert cmc_summary(np.zeros((5, len(grid), 2)), fps)["median_px"] == 0.0


def test_a_marina_s_finger_piers_carry_the_hovering_registration():
    """static-2 at seed 8, a marina under a hovering drone, 3 s rendered in memory: with the thin-bright mask in
    the moving vessels' wake zones only (``bright_near``) the piers are static scene, one keyframe, worst frame
    0.58 px; masked everywhere, as before 2026-12-25 (latest), 7 keyframes and 5.41 px (the held-out video of
    this scene drifted to 17-20 px so; README, *Held-out seeds and the marina's piers*)."""
    errs, none, cm = _run("static-2", 91, CMCParams(), seed=8)
    assert none > 3.0                                   # the hovering drone moved the image
    assert errs.max() < 1.0 and cm.keyframes <= 2
    errs_all, _, cm_all = _run("static-2", 91, CMCParams(bright_near=0.0), seed=8)
    assert errs_all.max() > 2.0 * errs.max() and cm_all.keyframes > cm.keyframes
