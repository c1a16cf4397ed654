"""Mask-like hulls from the truth-noise detector and the pipeline's hull path: hulls agree with their boxes,
follow the track's current pose (shift, turn, bow kept), fall back to boxes when the world cannot be rebuilt,
and bring the exact TTC closer to the true hull contact than the boxes on a simulated all-vs-all.

Scenario: all-vs-all, seed 0, 150 frames at 15 fps, 640 x 360 (0.4 m/px), as in ``tests/test_cli_run.py``.
Bounds measured with detector seeds 0-2 (engineer T1, 06:55 UTC tree): the worst pair's mean |error| against
the true hull contact, frames t >= 1 s, falls from 0.83-0.92 s (boxes; 4-7 or 5-6, box corners reach before
pointed bows; 4-7 alone 0.74-0.92 s) to 0.50-0.60 s (hulls; 5-6, whose 8 s TTC is dominated by velocity
noise; 4-7 alone 0.28-0.43 s) -> assert hulls < 0.7 s and boxes - hulls > 0.2 s (measured 0.27-0.38 s);
missed frames (t >= 1 s) 0-4.5 % per pair with either -> assert <= 10 %.
"""

from __future__ import annotations

import itertools
import json
import shutil

import numpy as np
import pandas as pd
import pytest

import harborwatch as hw
from harborwatch.eval import mot_metrics_dirs
from harborwatch.eval.ttc import match_estimates
from harborwatch.geometry import convex_hull
from harborwatch.geometry.mask import box_at_angle
from harborwatch.pipeline import Pipeline, TruthNoiseDetector, run_folder
from harborwatch.sim import simulate
from harborwatch.track import Tracker

COLLIDING = {(1, 3), (2, 7), (4, 7), (5, 6)}


@pytest.fixture(scope="module")
def scenario(tmp_path_factory):
    out = tmp_path_factory.mktemp("t1") / "scenario"
    return simulate("all-vs-all", out, seed=0, frames=150, fps=15, width=640, height=360, progress=False)


def _polygon_area(p):
    return 0.5 * abs(float(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])))


def test_truth_noise_hulls_agree_with_boxes_and_the_true_outline(scenario):
    det = TruthNoiseDetector(scenario, seed=1, hulls=True)
    plain = TruthNoiseDetector(scenario, seed=1)                         # default: boxes only
    assert det.has_hulls and not plain.has_hulls and det.warnings == [] and det.hull_mismatches == 0
    truth = pd.read_csv(scenario / "truth" / "objects.csv")
    img = np.zeros((360, 640, 3), np.uint8)
    n = 0
    for k in range(0, 150, 7):
        frame = hw.Frame(index=k, time=k / 15, image=img)
        d, p = det(img, frame), plain(img, frame)
        assert p.hulls is None and d.hulls is not None and len(d.hulls) == len(d)
        np.testing.assert_array_equal(d.boxes, p.boxes)                # hulls draw nothing from the noise
        g = truth[truth.frame == k]
        for box, hull in zip(d.boxes, d.hulls):
            if hull is None:
                continue
            n += 1
            np.testing.assert_allclose(box_at_angle(hull, box[4])[:4], box[:4], atol=1e-3)
            np.testing.assert_allclose(convex_hull(hull), hull)
            row = g.iloc[int(np.argmin(np.hypot(g.cx - box[0], g.cy - box[1])))]
            ratio = _polygon_area(hull) / (box[2] * box[3])
            # a vessel's outline fills its box less than a box does (pointed bow), and about as the truth does
            assert 0.6 < ratio < 0.97, (row["id"], ratio)
    assert n > 50


def test_truth_noise_falls_back_to_boxes_with_a_warning(scenario, tmp_path):
    bad = tmp_path / "edited"
    shutil.copytree(scenario, bad)
    meta = json.loads((bad / "scenario.json").read_text())
    meta["preset"] = "no-such-preset"
    (bad / "scenario.json").write_text(json.dumps(meta))
    det = TruthNoiseDetector(bad, seed=0, hulls=True)
    assert not det.has_hulls and len(det.warnings) == 1 and "boxes only" in det.warnings[0]
    img = np.zeros((360, 640, 3), np.uint8)
    d = det(img, hw.Frame(index=10, time=10 / 15, image=img))
    assert len(d) > 0 and d.hulls is None
    ref = TruthNoiseDetector(scenario, seed=0)(img, hw.Frame(index=10, time=10 / 15, image=img))
    np.testing.assert_array_equal(d.boxes, ref.boxes)

    # truth rows that do not match the rebuilt world get no hull, counted and reported
    moved = tmp_path / "moved"
    shutil.copytree(scenario, moved)
    truth = pd.read_csv(moved / "truth" / "objects.csv")
    shift = truth["id"] == 7
    truth.loc[shift, "cx"] += 25.0
    truth.to_csv(moved / "truth" / "objects.csv", index=False)
    det = TruthNoiseDetector(moved, seed=0, hulls=True)
    assert det.has_hulls and det.hull_mismatches == int(np.isfinite(truth.loc[shift, "cx"]).sum())
    assert any("without a hull" in w for w in det.warnings)
    d = det(img, hw.Frame(index=10, time=10 / 15, image=img))
    far = np.hypot(d.boxes[:, 0] - truth.loc[shift & (truth.frame == 10), "cx"].iloc[0],
                   d.boxes[:, 1] - truth.loc[shift & (truth.frame == 10), "cy"].iloc[0])
    assert d.hulls[int(np.argmin(far))] is None


def _bow(box):
    cx, cy, length, beam, a = box
    local = np.array([[0.5, 0.0], [0.2, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.2, -0.5]]) * [length, beam]
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    return local @ rot.T + [cx, cy]


def test_hull_follows_the_tracks_current_pose_and_keeps_its_bow():
    # the mask was seen with the box at angle -1.5 rad (bow at -1.5 rad, i.e. pointing up); the track has since
    # moved and turned by -0.09 rad, which the box convention writes as +1.55 rad (wrapped past -pi/2)
    mask_box = np.array([100.0, 100.0, 40.0, 10.0, -1.5])
    now = np.array([130.0, 60.0, 40.0, 10.0, 1.55])
    tracks = hw.Tracks(ids=[1, 2], boxes=np.array([now, [300.0, 60.0, 40.0, 10.0, 0.0]]),
                       velocities=np.zeros((2, 2)), status=np.array(["confirmed", "confirmed"], object),
                       hulls=[_bow(mask_box), None])
    shapes = Pipeline._hull_shapes(tracks, np.array([0, 1]))
    turn = 1.55 - (-1.5) - np.pi
    expected = _bow(np.r_[now[:4], -1.5 + turn])
    np.testing.assert_allclose(shapes[0], expected, atol=1e-9)         # bow still points (nearly) up
    assert shapes[0][0, 1] < now[1] - 19                               # the tip, not the stern, is on top
    np.testing.assert_allclose(shapes[1], hw.geometry.box_corners(tracks.boxes[1:])[0])  # no hull: its box
    assert Pipeline._hull_shapes(hw.Tracks(ids=[1], boxes=now[None], velocities=np.zeros((1, 2))),
                                 np.array([0])) is None


def test_turned_hull_changes_the_ttc_as_the_track_turns():
    # two tracks head-on along x; vessel 1's last mask was seen while it pointed 0.3 rad off its course, the
    # track's box is now straight: the TTC must be that of the straightened hull, not of the stale one
    b = np.array([[100.0, 150.0, 40.0, 10.0, 0.0], [200.0, 150.0, 40.0, 10.0, 0.0]])
    stale = _bow(np.r_[b[0, :4], 0.3])
    tracks = hw.Tracks(ids=[1, 2], boxes=b, velocities=np.array([[10.0, 0.0], [-10.0, 0.0]]),
                       covariances=np.zeros((2, 2, 2)), status=np.array(["confirmed", "confirmed"], object),
                       hulls=[stale, _bow(np.r_[b[1, :4], np.pi])])
    col = Pipeline(detector=lambda *a: None, min_track_age_s=0.0).collisions(tracks)
    expect = hw.ttc.ttc_polygons([_bow(b[0]), _bow(np.r_[b[1, :4], np.pi])],
                                 np.array([[10.0, 0.0], [-10.0, 0.0]]))[0, 1]
    assert expect == pytest.approx(3.0, abs=1e-6)                      # the bow tips meet at x = 150
    assert col.ttc[0] == pytest.approx(expect, abs=1e-6)


def _errors(run_dir, scenario):
    mapping = mot_metrics_dirs(run_dir, scenario).mapping
    table = match_estimates(pd.read_csv(run_dir / "collisions.csv"), pd.read_csv(scenario / "truth" / "ttc.csv"),
                            mapping, truth_column="ttc")
    late = table[table["time"] >= 1.0]
    out = {}
    for (a, b), g in late.groupby(["truth_a", "truth_b"]):
        err = (g["est_ttc"] - g["truth_ttc"]).dropna().abs()
        out[(a, b)] = (err.mean(), g["est_ttc"].isna().sum() / len(g))
    return out


def test_hulls_bring_the_exact_ttc_to_the_true_hull_contact(scenario, tmp_path):
    res = {}
    for hulls in (False, True):
        pipe = Pipeline(detector=TruthNoiseDetector(scenario, seed=0, hulls=hulls), tracker=Tracker(min_score=0.5))
        run_folder(pipe, scenario, tmp_path / f"run{hulls}", video=False, progress=False)
        res[hulls] = _errors(tmp_path / f"run{hulls}", scenario)
        assert set(res[hulls]) == COLLIDING
        assert all(missed <= 0.1 for _, missed in res[hulls].values()), res[hulls]
    worst_box = max(e for e, _ in res[False].values())
    worst_hull = max(e for e, _ in res[True].values())
    assert worst_hull < 0.7 and worst_box - worst_hull > 0.2, (res[False], res[True])
    assert res[True][(4, 7)][0] < res[False][(4, 7)][0] - 0.2        # the pointed-bow pair most of all


def test_hull_ttc_lies_inside_its_interval():
    # the interval comes from velocity samples of the boxes; with hulls it is moved by the hull-box difference
    b = np.array([[100.0, 150.0, 40.0, 10.0, 0.0], [200.0, 150.0, 40.0, 10.0, 0.0]])
    cov = np.tile(0.5 * np.eye(2), (2, 1, 1))
    hulls = [_bow(b[0]), _bow(np.r_[b[1, :4], np.pi])]
    tracks = hw.Tracks(ids=[1, 2], boxes=b, velocities=np.array([[10.0, 0.0], [-10.0, 0.0]]), covariances=cov,
                       status=np.array(["confirmed", "confirmed"], object), hulls=hulls)
    with_h = Pipeline(detector=lambda *a: None, min_track_age_s=0.0).collisions(tracks)
    boxes = Pipeline(detector=lambda *a: None, min_track_age_s=0.0, use_hulls=False).collisions(tracks)
    assert boxes.ttc[0] == pytest.approx(3.0) and with_h.ttc[0] == pytest.approx(3.0)   # bows: 150 px apart
    assert with_h.ttc_low[0] <= with_h.ttc[0] <= with_h.ttc_high[0]
    # on lines 8 px apart the box corners meet before the pointed bows do (which pass each other's shoulder)
    b2 = b.copy()
    b2[1, 1] += 8.0
    tracks = hw.Tracks(ids=[1, 2], boxes=b2, velocities=tracks.velocities, covariances=0.02 * cov,
                       status=tracks.status,
                       hulls=[_bow(b2[0]), _bow(np.r_[b2[1, :4], np.pi])])
    c = Pipeline(detector=lambda *a: None, min_track_age_s=0.0).collisions(tracks)
    boxes = Pipeline(detector=lambda *a: None, min_track_age_s=0.0, use_hulls=False).collisions(tracks)
    assert c.ttc[0] > boxes.ttc[0] + 0.3 and c.ttc[0] > boxes.ttc_high[0]   # outside the boxes' own interval
    assert c.ttc_low[0] <= c.ttc[0] <= c.ttc_high[0]
    assert c.ttc_high[0] - c.ttc_low[0] == pytest.approx(boxes.ttc_high[0] - boxes.ttc_low[0])


def test_run_folder_summary_says_hulls_and_young_pairs(scenario, tmp_path):
    pipe = Pipeline(detector=TruthNoiseDetector(scenario, seed=0, hulls=True), tracker=Tracker(min_score=0.5))
    src = hw.io.open_source(scenario)
    frames = list(itertools.islice(src, 30))
    src.close()
    s = run_folder(pipe, frames, tmp_path / "run", video=False, progress=False)
    assert s["detector_hulls"] is True and s["min_track_age_s"] == 0.5
    assert s["young_pairs_held_back"] == pipe.young_suppressed > 0     # every track is young at the start


def test_pipeline_default_tracker_takes_the_detectors_settings(scenario):
    """Whole truth boxes are never cut by the image border: the truth-noise detector says so, and a Pipeline
    built on it without a tracker turns the border completion off; other detectors get the tracker's own."""
    from harborwatch import Pipeline

    det = TruthNoiseDetector(scenario, seed=1)
    assert det.tracker_params == {"border_px": None}
    det.tracker_params["border_px"] = 1.0                     # a copy: the shared settings stay as they are
    assert TruthNoiseDetector(scenario, seed=1).tracker_params == {"border_px": None}
    assert Pipeline(detector=det).tracker.params.border_px is None
    assert Pipeline(detector=lambda img, frame: None).tracker.params.border_px == Tracker().params.border_px == 3.0
