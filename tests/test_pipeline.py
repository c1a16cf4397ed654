"""The pipeline on synthetic scenes with known answers: TTC from real timestamps, intervals, CPA, units,
the corner method's speed floor, bad detections, no detector, and a run that fails midway."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

import harborwatch as hw
from harborwatch.pipeline import (NO_DETECTOR_MESSAGE, NoDetectorError, Pipeline, run_folder, stationary_mask)
from harborwatch.track import Tracker
from harborwatch.ttc import ttc_matrix

W, H = 480, 300


def _head_on(t):
    """Two 40 x 10 vessels on one line closing at 40 px/s: fronts meet at x = 250 when t = 6.5 s."""
    return np.array([[100.0 + 20.0 * t, 150.0, 40.0, 10.0, 0.0], [400.0 - 20.0 * t, 150.0, 40.0, 10.0, 0.0]])


class BoxDetector:
    """Exact boxes of a scene function of time (a perfect detector), optional jitter."""

    def __init__(self, scene, jitter=0.0, seed=0):
        self.scene, self.jitter, self.rng = scene, jitter, np.random.default_rng(seed)

    def __call__(self, image, frame):
        b = self.scene(frame.time).copy()
        b[:, :2] += self.rng.normal(0, self.jitter, (len(b), 2)) if self.jitter else 0.0
        return hw.Detections(boxes=b, scores=np.full(len(b), 0.95), classes=np.full(len(b), 2))


def _frames(times):
    img = np.zeros((H, W, 3), np.uint8)
    return [hw.Frame(index=k, time=t, image=img) for k, t in enumerate(times)]


def _irregular_times():
    # 2 s at 20 fps, then 3 s at 5 fps: a frame counter with one nominal rate would get speeds wrong by 2x
    return np.concatenate([np.arange(0, 2.0, 0.05), 2.0 + np.arange(0, 3.0, 0.2)])


def test_ttc_uses_real_timestamps_on_irregular_frames():
    times = _irregular_times()
    pipe = Pipeline(detector=BoxDetector(_head_on), tracker=Tracker(camera_motion=False))
    results = list(pipe.run(_frames(times)))
    assert [r.frame.time for r in results] == pytest.approx(times.tolist())
    late = [r for r in results if r.frame.time >= 1.0]
    assert all(len(r.collisions) == 1 for r in late)
    for r in late:
        c = r.collisions
        assert c.pairs.tolist() == [[1, 2]] and c.method == "exact"
        assert c.ttc[0] == pytest.approx(6.5 - r.frame.time, abs=0.05)
        assert c.ttc_low[0] <= c.ttc[0] + 1e-9 <= c.ttc_high[0] + 2e-9 and 0.0 <= c.probability[0] <= 1.0
        assert c.contact[0] == pytest.approx([250.0, 150.0], abs=1.0)
        assert c.tcpa[0] == pytest.approx((300.0 - 40.0 * r.frame.time) / 40.0, abs=0.05)
    speeds = np.hypot(*results[-1].tracks.velocities.T)
    assert speeds == pytest.approx([20.0, 20.0], abs=0.2)
    assert set(results[-1].timings) >= {"detect", "track", "ttc"}


def test_gsd_gives_dcpa_in_metres_and_horizon_cuts():
    def offset(t):  # a near miss: centres pass 30 px apart, boxes (beam 10) never touch
        b = _head_on(t)
        b[1, 1] += 30.0
        return b

    frames = _frames(np.arange(0, 2.0, 0.1))
    none = list(Pipeline(detector=BoxDetector(offset), tracker=Tracker(camera_motion=False)).run(frames))
    assert all(len(r.collisions) == 0 for r in none)
    tight = Pipeline(detector=BoxDetector(_head_on), tracker=Tracker(camera_motion=False), horizon_s=3.0, gsd=0.25)
    res = list(tight.run(frames))
    assert all(len(r.collisions) == 0 for r in res if r.frame.time < 3.4)  # TTC 6.5 - t > 3 s: not reported
    pipe = Pipeline(detector=BoxDetector(_head_on), tracker=Tracker(camera_motion=False), gsd=0.25)
    last = list(pipe.run(frames))[-1].collisions
    px = Pipeline(detector=BoxDetector(_head_on), tracker=Tracker(camera_motion=False))
    last_px = list(px.run(frames))[-1].collisions
    assert last.dcpa[0] == pytest.approx(0.25 * last_px.dcpa[0]) and last.ttc[0] == pytest.approx(last_px.ttc[0])


def test_corner_speed_floor_keeps_a_stationary_box_still():
    boxes = np.array([[100.0, 100.0, 60.0, 12.0, 0.0], [220.0, 104.0, 80.0, 16.0, 0.35]])
    vel = np.array([[15.0, 0.0], [0.25, -0.3]])  # vessel 2 is moored: its 0.4 px/s is noise
    cov = np.stack([0.01 * np.eye(2), 0.04 * np.eye(2)])
    tracks = hw.Tracks(ids=[4, 9], boxes=boxes, velocities=vel, covariances=cov, status=["confirmed"] * 2)
    assert stationary_mask(vel, cov).tolist() == [False, True]
    got = Pipeline(detector=None, ttc_method="corner").collisions(tracks)
    want = ttc_matrix(boxes, np.array([[15.0, 0.0], [0.0, 0.0]]), method="corner")[0, 1]
    assert got.method == "corner" and got.ttc[0] == pytest.approx(want, abs=1e-9)
    raw = ttc_matrix(boxes, vel, method="corner")[0, 1]
    assert abs(raw - want) > 0.05  # without the floor, the noise turns the moored box and moves the answer
    floorless = Pipeline(detector=None, ttc_method="corner", stationary_speed_px_s=0.0, stationary_sigmas=0.0)
    assert floorless.collisions(tracks).ttc[0] == pytest.approx(raw, abs=1e-9)


def test_collisions_skip_tentative_and_non_finite_tracks():
    boxes = np.array([_head_on(0)[0], _head_on(0)[1], [250.0, 150.0, 30.0, 8.0, 0.0]])
    vel = np.array([[20.0, 0.0], [-20.0, 0.0], [np.nan, 0.0]])
    pipe = Pipeline(detector=None)
    t = hw.Tracks(ids=[1, 2, 3], boxes=boxes, velocities=vel, status=["confirmed", "tentative", "confirmed"])
    assert len(pipe.collisions(t)) == 0
    t = hw.Tracks(ids=[7, 2, 3], boxes=boxes, velocities=vel, status=["confirmed", "lost", "confirmed"])
    c = pipe.collisions(t)
    assert c.pairs.tolist() == [[2, 7]] and np.isnan(c.ttc_low).sum() == 0  # no covariance: exact ends
    assert len(Pipeline(detector=None, ttc_on_coasting=False).collisions(t)) == 0


def test_interval_takes_the_centres_uncertainty():
    """Exact velocities, uncertain centres: the velocity covariance alone gives an interval of no width,
    ``Tracks.state_covariances`` a 5-95 % interval about gap std / closing speed wide (2 x 1.645 x sqrt(2)
    px / 40 px/s here)."""
    boxes = np.array(_head_on(0))
    vel = np.array([[20.0, 0.0], [-20.0, 0.0]])
    sc = np.zeros((2, 4, 4))
    sc[:, 0, 0] = sc[:, 1, 1] = 1.0
    pipe = Pipeline(detector=None, interval_samples=256)
    base = hw.Tracks(ids=[1, 2], boxes=boxes, velocities=vel, covariances=np.zeros((2, 2, 2)))
    c0 = pipe.collisions(base)
    assert c0.ttc_low[0] == pytest.approx(c0.ttc[0]) and c0.ttc_high[0] == pytest.approx(c0.ttc[0])
    c = pipe.collisions(hw.Tracks(ids=[1, 2], boxes=boxes, velocities=vel, covariances=np.zeros((2, 2, 2)),
                                  state_covariances=sc))
    assert c.ttc[0] == pytest.approx(c0.ttc[0])
    assert c.ttc_low[0] < c.ttc[0] < c.ttc_high[0]
    assert c.ttc_high[0] - c.ttc_low[0] == pytest.approx(2 * 1.645 * np.sqrt(2) / 40, rel=0.15)
    sc[1] = np.nan      # a damaged row keeps its velocity covariance and an exact centre, never an error
    vcov = np.stack([np.zeros((2, 2)), 0.04 * np.eye(2)])
    c = pipe.collisions(hw.Tracks(ids=[1, 2], boxes=boxes, velocities=vel, covariances=vcov, state_covariances=sc))
    want = sc.copy()
    want[1] = 0.0
    want[1, 2:, 2:] = vcov[1]
    c2 = pipe.collisions(hw.Tracks(ids=[1, 2], boxes=boxes, velocities=vel, covariances=vcov, state_covariances=want))
    np.testing.assert_array_equal([c.ttc_low, c.ttc_high], [c2.ttc_low, c2.ttc_high])
    assert c.ttc_high[0] - c.ttc_low[0] > 2 * 1.645 * 1.0 / 40   # wider than the other centre's 1 px alone



def test_interval_takes_the_boxes_shape_uncertainty():
    """``Tracks.box_stds`` (length, beam, angle std) widen the interval: lengths with std 2 px move a head-on
    contact's gap by std sqrt(2) px, +-1.645 x sqrt(2) / 40 s here; ``interval_shapes=False`` ignores them."""
    boxes = np.array(_head_on(0))
    vel = np.array([[20.0, 0.0], [-20.0, 0.0]])
    stds = np.array([[2.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    tracks = hw.Tracks(ids=[1, 2], boxes=boxes, velocities=vel, covariances=np.zeros((2, 2, 2)), box_stds=stds)
    c = Pipeline(detector=None, interval_samples=2000).collisions(tracks)
    assert c.ttc_high[0] - c.ttc_low[0] == pytest.approx(2 * 1.645 * np.sqrt(2) / 40, rel=0.1)
    c0 = Pipeline(detector=None, interval_samples=2000, interval_shapes=False).collisions(tracks)
    assert c0.ttc_low[0] == pytest.approx(c0.ttc[0]) and c0.ttc_high[0] == pytest.approx(c0.ttc[0])
    with pytest.raises(ValueError, match="box_stds"):
        hw.Tracks(ids=[1, 2], boxes=boxes, velocities=vel, box_stds=np.zeros((2, 2)))

def test_no_detector_is_a_clear_error():
    with pytest.raises(NoDetectorError) as info:
        Pipeline().run(_frames([0.0]))
    assert str(info.value) == NO_DETECTOR_MESSAGE and "truth-noise" in NO_DETECTOR_MESSAGE
    bad = Pipeline(detector=lambda img, f: "boxes")
    with pytest.raises(TypeError, match="Detections"):
        list(bad.run(_frames([0.0])))
    with pytest.raises(ValueError, match="TTC method"):
        Pipeline(ttc_method="psychic")
    with pytest.raises(ValueError, match="gsd"):
        Pipeline(gsd=float("nan"))


def test_nan_detections_everywhere_are_dropped_and_counted(tmp_path):
    def nan_detector(image, frame):
        return hw.Detections(boxes=np.full((3, 5), np.nan), scores=np.full(3, np.nan), classes=np.zeros(3))

    pipe = Pipeline(detector=nan_detector, tracker=Tracker(camera_motion=False))
    summary = run_folder(pipe, _frames(np.arange(0, 1.0, 0.1)), tmp_path / "run", video=False, progress=False)
    assert summary["completed"] and summary["frames"] == 10
    assert any("bad boxes" in w for w in summary["warnings"])
    assert len(pd.read_csv(tmp_path / "run" / "tracks.csv")) == 0


def test_a_run_failing_midway_keeps_its_rows_and_says_so(tmp_path):
    def source():
        for f in _frames(np.arange(0, 3.0, 0.1)):
            if f.index == 10:
                raise RuntimeError("camera unplugged")
            yield f

    pipe = Pipeline(detector=BoxDetector(_head_on), tracker=Tracker(camera_motion=False))
    with pytest.raises(RuntimeError, match="unplugged"):
        run_folder(pipe, source(), tmp_path / "run", video=True, progress=False)
    out = tmp_path / "run"
    tracks = pd.read_csv(out / "tracks.csv")
    assert tracks["frame"].max() == 9 and set(tracks["id"]) == {1, 2}
    assert len(pd.read_csv(out / "collisions.csv")) > 0
    s = json.loads((out / "summary.json").read_text())
    assert s["completed"] is False and s["frames"] == 10 and "camera unplugged" in s["error"]
    assert (out / "annotated.mp4").stat().st_size > 0


def _bow_hull(box):
    """A pointed-bow outline inside an oriented box (the bow at +length/2)."""
    cx, cy, length, beam, a = box
    local = np.array([[0.5, 0.0], [0.2, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.2, -0.5]]) * [length, beam]
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    return local @ rot.T + [cx, cy]


def test_exact_ttc_uses_mask_hulls_when_the_detector_gives_them():
    def scene(t):  # head-on on parallel lines 8 px apart: the box corners overlap laterally, the bows do not
        b = _head_on(t)
        b[1, 1] += 8.0
        return b  # box angles 0 for both; vessel 2's bow (pointing -x) is in its hull only

    class HullDetector(BoxDetector):
        def __call__(self, image, frame):
            d = super().__call__(image, frame)
            b = d.boxes.copy()
            hulls = [_bow_hull(b[0]), _bow_hull(np.r_[b[1, :4], np.pi])]
            return hw.Detections(boxes=d.boxes, scores=d.scores, classes=d.classes, hulls=hulls)

    frames = _frames(np.arange(0, 2.0, 0.1))
    with_hulls = list(Pipeline(detector=HullDetector(scene), tracker=Tracker(camera_motion=False)).run(frames))
    boxes_only = list(Pipeline(detector=HullDetector(scene), tracker=Tracker(camera_motion=False),
                               use_hulls=False).run(frames))
    t_last = frames[-1].time
    b = scene(t_last)
    truth_hull = hw.ttc.ttc_polygons([_bow_hull(b[0]), _bow_hull(np.r_[b[1, :4], np.pi])],
                                     np.array([[20.0, 0.0], [-20.0, 0.0]]))[0, 1]
    truth_box = ttc_matrix(b, np.array([[20.0, 0.0], [-20.0, 0.0]]))[0, 1]
    assert truth_hull > truth_box + 0.1, (truth_hull, truth_box)  # the shapes matter here
    assert with_hulls[-1].collisions.ttc[0] == pytest.approx(truth_hull, abs=0.05)
    assert boxes_only[-1].collisions.ttc[0] == pytest.approx(truth_box, abs=0.05)


# ------------------------------------------------------------------------------------------- young tracks

def _first_warning_time(results):
    return next(r.frame.time for r in results if len(r.collisions))


def test_young_tracks_wait_min_track_age_s_from_their_timestamps():
    times = _irregular_times()                                   # 20 fps, then 5 fps: age is seconds, not frames
    runs = {}
    for age in (0.0, 0.5, 2.5):
        pipe = Pipeline(detector=BoxDetector(_head_on), tracker=Tracker(camera_motion=False), min_track_age_s=age)
        runs[age] = (pipe, list(pipe.run(_frames(times))))
    first_seen = next(r.frame.time for r in runs[0.0][1] if len(r.tracks))     # confirmation (n_init = 3)
    assert first_seen == pytest.approx(0.10)
    assert _first_warning_time(runs[0.0][1]) == pytest.approx(first_seen)
    assert runs[0.0][0].young_suppressed == 0
    assert _first_warning_time(runs[0.5][1]) == pytest.approx(first_seen + 0.5)
    assert runs[0.5][0].young_suppressed == 10                   # 0.10 ... 0.55 s at 20 fps
    assert _first_warning_time(runs[2.5][1]) == pytest.approx(2.6)   # 5 fps after 2 s: first frame past 2.6 s
    for a, b in zip(runs[0.0][1], runs[0.5][1]):                 # afterwards the very same warnings
        if b.frame.time >= first_seen + 0.5:
            np.testing.assert_allclose(a.collisions.ttc, b.collisions.ttc)
    # a second run (a fresh tracker) starts its ages afresh
    pipe = runs[0.5][0]
    pipe.tracker = Tracker(camera_motion=False)
    again = list(pipe.run(_frames(times)))
    assert _first_warning_time(again) == pytest.approx(first_seen + 0.5)


def test_collisions_without_a_time_skip_the_age_rule():
    tracks = hw.Tracks(ids=[1, 2], boxes=_head_on(0.0), velocities=np.array([[20.0, 0.0], [-20.0, 0.0]]),
                       status=np.array(["confirmed", "confirmed"], object))
    pipe = Pipeline(detector=BoxDetector(_head_on), min_track_age_s=0.5)
    assert len(pipe.collisions(tracks)) == 1                     # no clock: nothing to age
    assert len(pipe.collisions(tracks, 3.0)) == 0                # first seen now: too young
    assert len(pipe.collisions(tracks, 3.49)) == 0 and len(pipe.collisions(tracks, 3.5)) == 1
    np.testing.assert_allclose(pipe.track_ages(tracks, 4.0), [1.0, 1.0])
    np.testing.assert_allclose(pipe.track_ages(tracks, 1.0), [0.0, 0.0])   # clock went back: age 0


def test_max_interval_ratio_drops_uncertain_warnings():
    times = np.arange(0, 3.0, 0.05)
    kw = dict(tracker=Tracker(camera_motion=False), min_track_age_s=0.0)
    loose = list(Pipeline(detector=BoxDetector(_head_on, jitter=1.5, seed=3), **kw).run(_frames(times)))
    pipe = Pipeline(detector=BoxDetector(_head_on, jitter=1.5, seed=3), tracker=Tracker(camera_motion=False),
                    min_track_age_s=0.0, max_interval_ratio=0.5)
    strict = list(pipe.run(_frames(times)))
    wide = sum(int(np.sum(~(r.collisions.ttc_high - r.collisions.ttc_low <= 0.5 * r.collisions.ttc)))
               for r in loose if len(r.collisions))
    assert wide > 0 and pipe.young_suppressed == wide
    for r in strict:
        c = r.collisions
        if not len(c):
            continue
        assert np.all(c.ttc_high - c.ttc_low <= 0.5 * c.ttc + 1e-12)
    assert sum(len(r.collisions) for r in strict) == sum(len(r.collisions) for r in loose) - wide


def _beamy_head_on(t):
    """Two 60 x 40 boxes closing at 40 px/s (wide: lateral velocity noise rarely makes them miss)."""
    return np.array([[100.0 + 20.0 * t, 150.0, 60.0, 40.0, 0.0], [400.0 - 20.0 * t, 150.0, 60.0, 40.0, 0.0]])


def test_young_interval_ratio_lets_confident_young_pairs_through():
    times = np.arange(0, 3.0, 0.05)
    det = lambda: BoxDetector(_beamy_head_on, jitter=1.5, seed=3)  # noqa: E731
    # every pair stays young (10 s); those whose interval is within 0.15 x TTC are reported all the same:
    # the same warnings as the interval rule alone on every track
    young = Pipeline(detector=det(), tracker=Tracker(camera_motion=False), min_track_age_s=10.0,
                     young_interval_ratio=0.15)
    ref = Pipeline(detector=det(), tracker=Tracker(camera_motion=False), min_track_age_s=0.0,
                   max_interval_ratio=0.15)
    a, b = list(young.run(_frames(times))), list(ref.run(_frames(times)))
    assert sum(len(r.collisions) for r in a) > 0 and young.young_suppressed == ref.young_suppressed > 0
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.collisions.ttc, y.collisions.ttc)
    # past the age, the interval no longer matters
    older = Pipeline(detector=det(), tracker=Tracker(camera_motion=False), min_track_age_s=0.5,
                     young_interval_ratio=1e-9)
    plain = Pipeline(detector=det(), tracker=Tracker(camera_motion=False), min_track_age_s=0.5)
    for x, y in zip(older.run(_frames(times)), plain.run(_frames(times))):
        np.testing.assert_array_equal(x.collisions.ttc, y.collisions.ttc)
    assert older.young_suppressed == plain.young_suppressed > 0


@pytest.mark.parametrize("kw", [dict(min_track_age_s=-1.0), dict(min_track_age_s=float("nan")),
                                dict(max_interval_ratio=0.0), dict(max_interval_ratio=-2.0),
                                dict(young_interval_ratio=0.0)])
def test_young_track_settings_are_checked(kw):
    with pytest.raises(ValueError, match=next(iter(kw))):
        Pipeline(detector=BoxDetector(_head_on), **kw)


def test_a_learned_detector_brings_its_operating_point_to_the_default_tracker():
    from harborwatch.detect import Detector
    from harborwatch.detect.calibration import tracker_params

    det = Detector()
    cal = det.calibration
    pipe = Pipeline(detector=det)
    p = pipe.tracker.params
    assert p.min_score == det.score_threshold == cal["score_threshold"]
    assert p.n_init == cal["n_init"]
    # the second stage and its births, as `harborwatch run --detector model` sets them
    assert det.low_score == cal.get("low_score")
    assert p.low_score == cal.get("low_score") and p.low_n_init == cal.get("low_n_init")
    assert tracker_params(det) == {k: getattr(p, k) for k in tracker_params(det)}
    # a tracker given is kept, and the detector left as it was
    other = Detector()
    mine = Tracker()
    assert Pipeline(detector=other, tracker=mine).tracker is mine and other.low_score is None
