"""The camera's tilt from the vessels' sizes (harborwatch.track.size_tilt), and the tracker's record of them."""

import numpy as np
import pytest

from harborwatch.geometry import box_corners
from harborwatch.geometry.homography import apply
from harborwatch.track import Tracker
from harborwatch.track.motion import tilt_rectifier
from harborwatch.track.size_tilt import (SizeTilt, fit_tilt_from_sizes, rectified_log_lengths,
                                         two_way_residuals)
from harborwatch.types import Detections

W, H, FOV = 1280, 720, 70.0


def _image_boxes(ground: np.ndarray, pitch: float, roll: float, scale: float = 1.0) -> np.ndarray:
    """Boxes ``(N, 5)`` of a nadir camera's px (``ground``), seen by the camera tilted by ``pitch``, ``roll``
    (its px: the rectifier's inverse) after the nadir view is scaled by ``scale`` about the image centre (the
    drone's altitude): the axis ends mapped, the box centred between them, the beam kept in proportion."""
    R_inv = np.linalg.inv(tilt_rectifier(W, H, FOV, pitch, roll))
    c0 = np.array([(W - 1) / 2, (H - 1) / 2])
    g = ground.copy()
    g[:, :2] = c0 + scale * (g[:, :2] - c0)
    g[:, 2:4] *= scale
    u = np.stack([np.cos(g[:, 4]), np.sin(g[:, 4])], axis=1) * g[:, 2:3] / 2
    a, b = apply(R_inv, g[:, :2] + u), apply(R_inv, g[:, :2] - u)
    c, d = (a + b) / 2, a - b
    length = np.linalg.norm(d, axis=1)
    return np.column_stack([c, length, g[:, 3] * length / g[:, 2], np.arctan2(d[:, 1], d[:, 0])])


def _crossing_fleet(pitch: float, roll: float, frames: int = 120, jitter: float = 0.0, seed: int = 0,
                    climb: float = 0.05):
    """Four ships of different headings under a drone that flies (the view sweeps them diagonally across the
    image), yaws (by 18 deg) and climbs (the view's scale shrinks by ``climb``, 5 %), seen by a camera tilted by
    ``pitch``, ``roll``: ``(track_ids, frames, boxes)`` of the whole boxes inside the image."""
    rng = np.random.default_rng(seed)
    # x, y (nadir px at frame 0), length, beam, heading, speed (px/frame along the heading)
    ships = np.array([[350.0, 260.0, 300.0, 50.0, 0.2, 1.0], [900.0, 200.0, 220.0, 40.0, 2.5, 0.8],
                      [420.0, 560.0, 160.0, 30.0, -0.9, 1.2], [820.0, 400.0, 260.0, 45.0, 1.9, 0.7]])
    centre = np.array([(W - 1) / 2, (H - 1) / 2])
    ids, fr, bx = [], [], []
    for k in range(frames):
        g = ships[:, :5].copy()
        g[:, :2] += ships[:, 5:6] * k * np.stack([np.cos(ships[:, 4]), np.sin(ships[:, 4])], axis=1)
        yaw = np.radians(0.15) * k
        rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
        g[:, :2] = centre + (g[:, :2] - centre) @ rot.T + np.array([-3.0, -1.5]) * (k - frames / 2)
        g[:, 4] += yaw
        b = _image_boxes(g, pitch, roll, scale=1.0 - climb * k / frames)
        b[:, 2] *= 1.0 + jitter * rng.standard_normal(len(b))
        c = box_corners(b)
        inside = (c[..., 0] >= 0).all(1) & (c[..., 0] <= W - 1).all(1) & (c[..., 1] >= 0).all(1) & \
            (c[..., 1] <= H - 1).all(1)
        ids += np.flatnonzero(inside).tolist()
        fr += [k] * int(inside.sum())
        bx.append(b[inside])
    return np.array(ids), np.array(fr), np.concatenate(bx)


def test_rectified_lengths_undo_the_tilt():
    ground = np.array([[400.0, 300.0, 250.0, 40.0, 0.3], [900.0, 500.0, 120.0, 25.0, -1.2]])
    seen = _image_boxes(ground, np.radians(8.0), np.radians(-4.0))
    assert not np.allclose(np.log(seen[:, 2]), np.log(ground[:, 2]), atol=0.01)   # the tilt changes them
    back = rectified_log_lengths(seen, tilt_rectifier(W, H, FOV, np.radians(8.0), np.radians(-4.0)))
    np.testing.assert_allclose(back, np.log(ground[:, 2]), atol=1e-9)


def _hulled_fleet(pitch: float, roll: float):
    """:func:`_crossing_fleet`'s ships as pointed hulls (a bow of a fifth of the length), each seen as the
    image of its outline and boxed by the minimum-area box of that image, as a mask detector boxes it:
    ``(track_ids, frames, boxes, outlines)``."""
    from harborwatch.geometry import min_area_box

    R_inv = np.linalg.inv(tilt_rectifier(W, H, FOV, pitch, roll))
    ids, fr, bx = _crossing_fleet(0.0, 0.0)          # nadir boxes: the ground (nadir px) geometry
    unit = np.array([[-0.5, -0.5], [0.3, -0.5], [0.5, 0.0], [0.3, 0.5], [-0.5, 0.5]])   # stern .. bow .. stern
    outlines, boxes = [], []
    for b in bx:
        c, s = np.cos(b[4]), np.sin(b[4])
        local = unit * [b[2], b[3]]
        ground = b[:2] + local @ np.array([[c, s], [-s, c]])
        img = apply(R_inv, ground)
        outlines.append(img)
        boxes.append(min_area_box(img))
    boxes = np.array(boxes)
    inside = (np.stack([o for o in outlines]) >= 0).all(axis=(1, 2)) & \
        (np.stack(outlines)[..., 0] <= W - 1).all(axis=1) & (np.stack(outlines)[..., 1] <= H - 1).all(axis=1)
    return ids[inside], fr[inside], boxes[inside], [o for o, k in zip(outlines, inside) if k]


def test_outlines_measure_the_hull_where_its_box_is_biased():
    """A pointed hull's box under perspective is not the image of its box: measured by the boxes alone the
    fit lands (-0.50, -0.16) deg off here without any jitter (residual 0.016 %), by the outlines (-0.02,
    +0.03) deg (residual 0.0005 %; the extent is taken along the image box's axis, itself a little off)."""
    ids, fr, bx, outl = _hulled_fleet(np.radians(8.0), np.radians(-4.0))
    boxes_only = fit_tilt_from_sizes(ids, fr, bx, W, H, FOV)
    hulls = fit_tilt_from_sizes(ids, fr, bx, W, H, FOV, outlines=outl)
    err = lambda f: np.abs(np.array(f.degrees) - (8.0, -4.0)).max()  # noqa: E731
    assert err(hulls) < 0.06 and err(boxes_only) > 0.3
    assert hulls.residual < 2e-5 and boxes_only.residual > 1e-4
    # a vessel with some boxes lacking a usable outline is measured by its boxes throughout: vessel 0 here
    some = [None if (i == 0 and k % 3 == 0) else o for i, k, o in zip(ids, range(len(ids)), outl)]
    some[int(np.flatnonzero(ids == 0)[1])] = np.full((5, 2), np.nan)
    mixed = fit_tilt_from_sizes(ids, fr, bx, W, H, FOV, outlines=some)
    assert err(mixed) < err(boxes_only)
    no_zero = [None if i == 0 else o for i, o in zip(ids, outl)]
    np.testing.assert_allclose(mixed.degrees, fit_tilt_from_sizes(ids, fr, bx, W, H, FOV, outlines=no_zero).degrees,
                               atol=1e-9)
    with pytest.raises(ValueError, match="one row per box"):
        fit_tilt_from_sizes(ids, fr, bx, W, H, FOV, outlines=outl[:-1])


def test_two_way_residuals_are_the_least_squares_fit():
    rng = np.random.default_rng(3)
    a = rng.integers(0, 4, 60)
    b = rng.integers(0, 7, 60)
    y = rng.normal(size=60)
    A = np.zeros((60, 11))
    A[np.arange(60), a] = 1
    A[np.arange(60), 4 + b] = 1
    dense = y - A @ np.linalg.lstsq(A, y, rcond=None)[0]
    np.testing.assert_allclose(two_way_residuals(y, a, b), dense, atol=1e-10)
    # weighted: the weighted least-squares fit's residuals
    w = rng.uniform(0.1, 5.0, 60)
    sw = np.sqrt(w)
    dense_w = y - A @ np.linalg.lstsq(A * sw[:, None], y * sw, rcond=None)[0]
    np.testing.assert_allclose(two_way_residuals(y, a, b, w), dense_w, atol=1e-10)
    # groups that do not connect (vessels 0-1 only in frames 0-2, vessels 2-3 only in 3-6)
    a2 = np.where(b < 3, a % 2, 2 + a % 2)
    A2 = np.zeros((60, 11))
    A2[np.arange(60), a2] = 1
    A2[np.arange(60), 4 + b] = 1
    np.testing.assert_allclose(two_way_residuals(y, a2, b, w),
                               y - A2 @ np.linalg.lstsq(A2 * sw[:, None], y * sw, rcond=None)[0], atol=1e-10)
    # many columns at once: each as on its own
    Y = np.column_stack([y, 2 * y + 1, rng.normal(size=60)])
    np.testing.assert_allclose(two_way_residuals(Y, a, b, w),
                               np.column_stack([two_way_residuals(c, a, b, w) for c in Y.T]), atol=1e-10)
    # a sum of the two kinds of constant is explained exactly
    np.testing.assert_allclose(two_way_residuals(np.array([1.0, 2, 5, 7])[a] + np.arange(7.0)[b], a, b), 0,
                               atol=1e-10)


@pytest.mark.parametrize("tilt_deg", [(8.0, -4.0), (-10.0, 3.0), (0.0, 0.0)])
def test_fit_finds_the_tilt_under_which_hulls_keep_their_length(tilt_deg):
    """Lengths jittered by 0.2 %: measured within 0.4 deg, standard errors 0.2-0.5 deg (over eight draws of
    the jitter at 0.5 %, the errors' rms was 0.45-0.78 of the standard error: a little conservative)."""
    pitch, roll = np.radians(tilt_deg)
    ids, fr, bx = _crossing_fleet(pitch, roll, jitter=0.002)
    fit = fit_tilt_from_sizes(ids, fr, bx, W, H, FOV)
    assert isinstance(fit, SizeTilt) and fit.tracks == 4 and fit.observations > 300
    err = np.abs(np.array(fit.degrees) - tilt_deg)
    assert (err < 3 * np.array(fit.stderr_degrees)).all() and (err < 0.8).all()
    assert fit.determined(0.6) and 0.001 < fit.residual < 0.004         # about the 0.2 % jitter given


def test_fit_is_exact_without_jitter_and_blind_to_the_climb():
    ids, fr, bx = _crossing_fleet(np.radians(6.0), np.radians(5.0))
    fit = fit_tilt_from_sizes(ids, fr, bx, W, H, FOV, init=(0.1, -0.1))
    np.testing.assert_allclose(fit.degrees, (6.0, 5.0), atol=0.01)
    assert fit.residual < 1e-4


def test_the_simulator_s_flying_drone_tilt_from_its_own_boxes_and_hulls():
    """moving-uav at seed 0, the simulator's projected boxes and hull outlines every 3rd frame over its 20 s
    (whole lengths in view), true (7.59, -3.85) deg.  Measured, error (pitch, roll): exact boxes (+0.30,
    -0.31) deg, exact outlines (+0.14, -0.06); lengths jittered by 0.6 % (the noise model's for ships, the
    outline stretched with its box) boxes (+0.35, -0.73), outlines (+0.16, -0.49), standard errors 0.18-0.19
    deg."""
    from harborwatch.sim import build_scenario
    from harborwatch.sim.truth import projected_boxes, projected_outlines

    sc = build_scenario("moving-uav", seed=0)
    rng = np.random.default_rng(0)
    ids, fr, bx, outl = [], [], [], []
    for k in range(0, sc.frames, 3):
        t = k / sc.fps
        b, o = projected_boxes(sc.world, sc.camera, t), projected_outlines(sc.world, sc.camera, t)
        half = b[:, 2:3] / 2 * np.stack([np.cos(b[:, 4]), np.sin(b[:, 4])], axis=1)
        ends = np.stack([b[:, :2] + half, b[:, :2] - half], axis=1)
        ok = (ends[..., 0] >= 0).all(1) & (ends[..., 0] <= sc.width - 1).all(1) & (ends[..., 1] >= 0).all(1) & \
            (ends[..., 1] <= sc.height - 1).all(1)
        for i in np.flatnonzero(ok):
            ids.append(sc.world.ids[i])
            fr.append(k)
            bx.append(b[i])
            outl.append(np.asarray(o[i], float))
    ids, fr, bx = np.array(ids), np.array(fr), np.array(bx)
    true = np.degrees(sc.camera.path.pose0[4:6])
    args = (sc.width, sc.height, sc.camera.fov_deg)
    exact_boxes = fit_tilt_from_sizes(ids, fr, bx, *args)
    exact_outl = fit_tilt_from_sizes(ids, fr, bx, *args, outlines=outl)
    assert np.abs(np.array(exact_outl.degrees) - true).max() < 0.25
    assert np.abs(np.array(exact_outl.degrees) - true).max() < np.abs(np.array(exact_boxes.degrees) - true).max()
    g = 1.0 + 0.006 * rng.standard_normal(len(bx))
    noisy = bx.copy()
    noisy[:, 2] *= g
    stretched = []
    for b, o, gk in zip(bx, outl, g):
        u = np.array([np.cos(b[4]), np.sin(b[4])])
        v = np.array([-u[1], u[0]])
        d = o - b[:2]
        stretched.append(b[:2] + np.outer(d @ u * gk, u) + np.outer(d @ v, v))
    fit = fit_tilt_from_sizes(ids, fr, noisy, *args, outlines=stretched)
    np.testing.assert_allclose(fit.degrees, true, atol=0.7)
    assert fit.determined(0.5)
    nadir = fit_tilt_from_sizes(ids, fr, noisy, *args, outlines=stretched, max_tilt_deg=0.5)   # held near nadir
    assert nadir.residual > 2 * fit.residual


def test_outliers_and_bad_rows_are_left_out():
    ids, fr, bx = _crossing_fleet(np.radians(8.0), np.radians(-4.0), jitter=0.002)
    corrupt = np.zeros(len(bx), bool)
    corrupt[::25] = corrupt[::31] = corrupt[[5, 9]] = True
    clean = fit_tilt_from_sizes(ids[~corrupt], fr[~corrupt], bx[~corrupt], W, H, FOV)   # as if never seen
    bad = bx.copy()
    bad[::25, 2] *= 0.6                       # a box cut short by another vessel
    bad[::31, 2:4] = bad[::31, 3:1:-1]        # length and beam read the other way
    bad[::31, 4] += np.pi / 2
    bad[5] = np.nan
    bad[9, 2] = 0.0
    fit = fit_tilt_from_sizes(ids, fr, bad, W, H, FOV)
    np.testing.assert_allclose(fit.degrees, clean.degrees, atol=0.02)
    assert fit.observations == clean.observations


def test_too_little_to_fit_is_a_clear_error_and_a_still_view_is_undetermined():
    ids, fr, bx = _crossing_fleet(np.radians(8.0), np.radians(-4.0), jitter=0.005)
    one = ids == 0
    with pytest.raises(ValueError, match="0 usable"):             # one vessel a frame: its size is the frame's
        fit_tilt_from_sizes(ids[one], fr[one], bx[one], W, H, FOV)
    # many short tracks: every box is explained by the per-vessel and per-frame constants, nothing is left to
    # tell the tilt (or its standard error) by
    k = np.arange(60)
    short_ids = np.stack([k, k + 1]).T.reshape(-1)                # vessel k in frames k and k + 1 ...
    short_fr = np.repeat(k, 2)                                    # ... and so two vessels a frame
    short_bx = np.tile(bx[:1], (120, 1))
    short_bx[:, 2] *= 1.0 + 0.01 * np.random.default_rng(2).standard_normal(120)
    keep = short_ids < 60
    with pytest.raises(ValueError, match="beyond the per-vessel and per-frame constants"):
        fit_tilt_from_sizes(short_ids[keep], short_fr[keep], short_bx[keep], W, H, FOV)
    with pytest.raises(ValueError, match="too few boxes"):
        fit_tilt_from_sizes(ids[:10], fr[:10], bx[:10], W, H, FOV)
    with pytest.raises(ValueError, match="one row per box"):
        fit_tilt_from_sizes(ids, fr[:-1], bx, W, H, FOV)
    with pytest.raises(ValueError, match="field of view"):
        fit_tilt_from_sizes(ids, fr, bx, W, H, 0.0)
    # vessels that do not move in the image: nothing tells the tilt
    still = np.concatenate([bx[fr == 0]] * 50)
    still_ids = np.concatenate([ids[fr == 0]] * 50)
    still_fr = np.repeat(np.arange(50), int((fr == 0).sum()))
    rng = np.random.default_rng(1)
    still[:, 2] *= 1.0 + 0.005 * rng.standard_normal(len(still))
    fit = fit_tilt_from_sizes(still_ids, still_fr, still, W, H, FOV)
    assert not fit.determined(2.0)


# ------------------------------------------------------------------ the tracker's record
def _dets(boxes: np.ndarray) -> Detections:
    return Detections(boxes=boxes, scores=np.full(len(boxes), 0.9), classes=np.zeros(len(boxes), np.int64))


def test_tracker_records_whole_boxes_of_confirmed_tracks_and_fits_the_tilt():
    ids, fr, bx = _crossing_fleet(np.radians(8.0), np.radians(-4.0), frames=120, jitter=0.002)
    trk = Tracker(record_sizes=True, camera_motion=False)
    for k in range(120):
        trk.update(_dets(bx[fr == k]), k / 30.0, image_size=(W, H))
    tid, tfr, tbx, touts = trk.size_observations()
    assert touts == [None] * len(tid)                               # no hulls given
    assert len(tid) == len(tfr) == len(tbx) > 300
    assert set(tfr.tolist()) <= set(range(120)) and tfr.min() >= trk.params.n_init - 1   # confirmed first
    assert len(np.unique(tid)) == 4
    half = tbx[:, 2:3] / 2 * np.stack([np.cos(tbx[:, 4]), np.sin(tbx[:, 4])], axis=1)
    for end in (tbx[:, :2] + half, tbx[:, :2] - half):           # the length's ends inside the image
        assert (end >= 0).all() and (end[:, 0] <= W - 1).all() and (end[:, 1] <= H - 1).all()
    fit = trk.tilt_from_sizes(fov_deg=FOV)
    err = np.abs(np.array(fit.degrees) - (8.0, -4.0))
    assert (err < 3 * np.array(fit.stderr_degrees)).all() and (err < 0.8).all()


def test_worth_giving_needs_a_determined_fit_and_a_sweeping_view():
    from harborwatch.track.size_tilt import MAX_STDERR_DEG, MIN_VIEW_SWEEP, worth_giving

    good = SizeTilt(0.1, -0.05, (np.radians(0.3), np.radians(0.4)), 1000, 5, 0.01)
    assert worth_giving(good, 300.0, 1280) == (True, "")
    ok, why = worth_giving(good, MIN_VIEW_SWEEP * 1280 - 1, 1280)
    assert not ok and "swept" in why
    loose = SizeTilt(0.1, -0.05, (np.radians(0.3), np.radians(MAX_STDERR_DEG + 0.1)), 1000, 5, 0.01)
    ok, why = worth_giving(loose, 300.0, 1280)
    assert not ok and "standard errors" in why
    blind = SizeTilt(0.1, -0.05, (np.inf, np.inf), 1000, 5, 0.01)
    assert not worth_giving(blind, 300.0, 1280)[0] and not worth_giving(good, float("nan"), 1280)[0]


def test_tracker_size_record_is_off_by_default_and_needs_a_frame_size():
    ids, fr, bx = _crossing_fleet(np.radians(8.0), np.radians(-4.0), frames=10)
    trk = Tracker(camera_motion=False)
    for k in range(10):
        trk.update(_dets(bx[fr == k]), k / 30.0, image_size=(W, H))
    assert len(trk.size_observations()[0]) == 0 and trk.image_size == (W, H)
    with pytest.raises(ValueError, match="record_sizes"):
        trk.tilt_from_sizes()
    blind = Tracker(record_sizes=True, camera_motion=False)
    for k in range(10):
        blind.update(_dets(bx[fr == k]), k / 30.0)                 # no image, no size: nothing is whole
    assert len(blind.size_observations()[0]) == 0 and blind.image_size is None
    with pytest.raises(ValueError, match="frame size"):
        blind.tilt_from_sizes()
    # a box whose length reaches past the image, or that the border cuts, is not recorded; one whose corners
    # only do (a broad box in a corner) is
    for border_px in (None, 3.0):
        cut = Tracker(record_sizes=True, camera_motion=False, border_px=border_px)
        edge = np.array([[40.0, 300.0, 200.0, 30.0, 0.0], [640.0, 360.0, 200.0, 30.0, 0.0],
                         [1000.0, 710.0, 200.0, 30.0, 0.0], [1000.0, 90.0, 200.0, 30.0, np.pi / 2]])
        for k in range(5):
            cut.update(_dets(edge), k / 30.0, image_size=(W, H))
        kept = cut.size_observations()[2]
        assert set(kept[:, 0].tolist()) == {640.0, 1000.0} and set(kept[:, 1].round().tolist()) == {360.0, 710.0}


def test_a_climb_beyond_the_outlier_screen_keeps_every_box():
    """The screen takes the drone's altitude out first: a climb that shrinks the view by 30 % (past the
    screen's 16 %) loses no box, and the fit stays exact."""
    from harborwatch.track import size_tilt

    ids, fr, bx = _crossing_fleet(np.radians(8.0), np.radians(-4.0), climb=0.3)
    fit = fit_tilt_from_sizes(ids, fr, bx, W, H, FOV)
    np.testing.assert_allclose(fit.degrees, (8.0, -4.0), atol=0.01)
    loose = size_tilt._usable(ids, fr, bx)
    assert fit.observations == int(loose.sum()) == len(ids)
    # and a box off by a fifth is still screened out, climb or not
    bad = bx.copy()
    bad[::40, 2] *= 0.8
    kept = size_tilt._usable(ids, fr, bad)
    alone = sum(int((fr == f).sum() == 2) for f in fr[::40])     # their frame partners, left alone, go too
    assert not kept[::40].any() and kept.sum() == len(ids) - len(bad[::40]) - alone


def test_a_degenerate_hull_falls_back_to_its_vessel_s_boxes():
    """A hull that does not measure its own box (no extent along it, or twice its length) is no hull: its
    vessel is measured by its boxes throughout, and the fit stays finite."""
    ids, fr, bx, outl = _hulled_fleet(np.radians(8.0), np.radians(-4.0))
    k = int(np.flatnonzero(ids == 1)[2])
    across = np.array([-np.sin(bx[k, 4]), np.cos(bx[k, 4])])
    centre = outl[k].mean(axis=0)
    without = fit_tilt_from_sizes(ids, fr, bx, W, H, FOV, outlines=[None if i == 1 else o for i, o in zip(ids, outl)])
    for broken in (np.tile(outl[k][:1], (5, 1)),                        # every point the same
                   centre + np.outer(np.linspace(-20, 20, 5), across),  # a line across the box's axis
                   centre + 2.0 * (outl[k] - centre)):                  # twice the box's length
        bad = list(outl)
        bad[k] = broken
        fit = fit_tilt_from_sizes(ids, fr, bx, W, H, FOV, outlines=bad)
        np.testing.assert_allclose(fit.degrees, without.degrees, atol=1e-9)
    assert np.isfinite(without.degrees).all() and np.isfinite(without.stderr_degrees).all()


def test_a_tilt_at_the_search_bound_is_not_determined():
    ids, fr, bx = _crossing_fleet(np.radians(8.0), np.radians(-4.0), jitter=0.002)
    fit = fit_tilt_from_sizes(ids, fr, bx, W, H, FOV, max_tilt_deg=3.0)     # the truth lies beyond the search
    assert abs(fit.degrees[0]) == pytest.approx(3.0, abs=1e-3)
    assert not fit.determined(90.0) and fit.stderr_degrees == (np.inf, np.inf)


def test_the_start_grid_is_the_same_in_batches(monkeypatch):
    """The grid of starting tilts is evaluated in batches of GRID_BATCH boxes x tilts (bounded memory on a
    long video); batches of a few tilts give the same starts as one batch, and the same costs as one tilt at
    a time."""
    from harborwatch.track import size_tilt

    ids, fr, bx = _crossing_fleet(np.radians(8.0), np.radians(-4.0), jitter=0.002)
    keep = size_tilt._usable(ids, fr, bx)
    _, ti = np.unique(ids[keep], return_inverse=True)
    _, fi = np.unique(fr[keep], return_inverse=True)
    args = (bx[keep], ti, fi, W, H, FOV, np.radians(30.0))
    one = size_tilt._grid_starts(*args)
    monkeypatch.setattr(size_tilt, "GRID_BATCH", 5 * int(keep.sum()))
    np.testing.assert_allclose(size_tilt._grid_starts(*args), one)
    R = np.stack([tilt_rectifier(W, H, FOV, p, r) for p, r in one])
    np.testing.assert_allclose(size_tilt._grid_log_lengths(bx[keep], R),
                               np.column_stack([rectified_log_lengths(bx[keep], r) for r in R]), atol=1e-12)
