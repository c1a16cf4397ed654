"""`harborwatch run / eval / demo` end to end on a short simulated all-vs-all scenario, and bad input.

Scenario for the end-to-end tests: all-vs-all, seed 0, 150 frames at 15 fps (the whole 10 s, so all four
designed collisions happen) rendered at 640 x 360 (0.4 m/px) to keep the test fast.  `run` by default gives
the truth-noise detector mask-like hull outlines, so its TTC estimates first contact of the hulls; with
--boxes-only it estimates first contact of the boxes.  Bounds were measured on this scenario with
truth-noise detector seeds 0-3, on frames from t >= 1 s (tracks confirmed, Kalman velocity settled):

* MOTA 89.6-91.6 -> assert > 85;
* hulls (default), against the true hull contact (``ttc``): per pair 0.06-0.61 s -> assert < 0.8 s, pooled
  over the pairs 0.35-0.38 s -> assert < 0.45 s, median relative error |e| / TTC (truth TTC > 0.5 s)
  9.7-11.8 % -> assert < 15 %; missed estimations 0-5 of 29-111 frames per pair -> assert <= 10 %;
* --boxes-only, against the true box contact (``ttc_box``, what a box-based TTC can reach): per pair
  0.06-0.63 s -> assert < 0.8 s, pooled 0.25-0.37 s -> assert < 0.45 s, median relative error 10.7-11.2 %
  -> assert < 15 %; against the hull outlines per pair up to 0.91 s (box corners reach before a pointed
  bow) -> assert < 1.1 s; missed 0-6 of 29-111 frames per pair -> assert <= 10 %;
* false alarms whose predicted contact lies inside the scenario (before 10 s): 0-1 frames -> assert <= 3.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from harborwatch.cli import main
from harborwatch.eval import mot_metrics_dirs
from harborwatch.eval.ttc import match_estimates
from harborwatch.io.sinks import COLLISION_COLUMNS, TRACK_COLUMNS
from harborwatch.cli import MODEL_IS_DEFAULT, NO_DEFAULT_MESSAGE, NONE_MESSAGE
from harborwatch.pipeline import TRUTH_NOISE_LABEL
from harborwatch.sim import simulate

COLLIDING = {(1, 3), (2, 7), (4, 7), (5, 6)}


@pytest.fixture(scope="module")
def scenario(tmp_path_factory):
    out = tmp_path_factory.mktemp("p1") / "scenario"
    return simulate("all-vs-all", out, seed=0, frames=150, fps=15, width=640, height=360, progress=False)


@pytest.fixture(scope="module")
def run_dir(scenario, tmp_path_factory):
    out = tmp_path_factory.mktemp("p1run") / "run"
    rc = main(["run", str(scenario), "--out", str(out)])
    assert rc == 0
    return out


@pytest.fixture(scope="module")
def run_boxes(scenario, tmp_path_factory):
    out = tmp_path_factory.mktemp("p1boxes") / "run"
    rc = main(["run", str(scenario), "--out", str(out), "--boxes-only", "--no-video"])
    assert rc == 0
    return out


def test_run_writes_every_file_with_its_columns(run_dir, scenario):
    for name in ("tracks.csv", "tracks_mot.txt", "collisions.csv", "annotated.mp4", "summary.json"):
        assert (run_dir / name).is_file() and (run_dir / name).stat().st_size > 0, name
    tracks = pd.read_csv(run_dir / "tracks.csv")
    assert list(tracks.columns[:12]) == list(TRACK_COLUMNS)
    assert {"vx_mps", "speed_mps", "speed_kn"} <= set(tracks.columns)  # the scenario's gsd is known
    col = pd.read_csv(run_dir / "collisions.csv")
    assert list(col.columns[:10]) == list(COLLISION_COLUMNS) and (col["a"] < col["b"]).all()
    assert (col["method"] == "exact").all() and (col["ttc"] <= 60.0).all() and (col["ttc"] >= 0).all()
    mot = np.loadtxt(run_dir / "tracks_mot.txt", delimiter=",", ndmin=2)
    assert mot.shape[1] == 10 and mot[:, 0].min() >= 1 and len(mot) == len(tracks)
    s = json.loads((run_dir / "summary.json").read_text())
    meta = json.loads((scenario / "scenario.json").read_text())
    assert s["completed"] and s["frames"] == 150 and s["detector"] == TRUTH_NOISE_LABEL
    assert s["gsd"] == pytest.approx(meta["gsd"]) and s["units"]["dcpa"] == "m" and s["method"] == "exact"
    assert set(s["stage_ms_median"]) >= {"detect", "track", "ttc", "draw", "write"} and s["fps"] > 0
    times = tracks.groupby("frame")["time"].first()
    np.testing.assert_allclose(times.to_numpy(), times.index.to_numpy() / 15.0, atol=1e-9)


@pytest.mark.parametrize("mode", ["hulls", "boxes"])
def test_ttc_and_mot_against_truth(mode, run_dir, run_boxes, scenario, cli):
    run_dir = run_dir if mode == "hulls" else run_boxes
    assert json.loads((run_dir / "summary.json").read_text())["detector_hulls"] is (mode == "hulls")
    rc, out, _ = cli(["eval", str(run_dir), str(scenario)])
    assert rc == 0 and "MOTA" in out and "paper" in out and "3/81" in out
    report = json.loads((run_dir / "report.json").read_text())
    assert report["mot"]["mota"] > 85.0
    assert {(p["truth_a"], p["truth_b"]) for p in report["ttc"]["pairs"]} == COLLIDING
    assert (run_dir / "ttc_vs_truth.png").stat().st_size > 10_000
    assert "in 5-95 %" in out and "held the true TTC" in out
    if mode == "hulls":   # intervals sampling centres and velocities: 0.77 / 0.08 here (velocities alone: 0.52 / 0.19)
        assert report["ttc"]["interval_coverage"] > 0.7 and report["ttc"]["truth_before_interval"] < 0.12

    mapping = mot_metrics_dirs(run_dir, scenario).mapping
    col = pd.read_csv(run_dir / "collisions.csv")
    truth = pd.read_csv(scenario / "truth" / "ttc.csv")
    own = "ttc" if mode == "hulls" else "ttc_box"          # the contact this mode estimates
    checks = [("ttc", 0.8)] if mode == "hulls" else [("ttc_box", 0.8), ("ttc", 1.1)]
    pooled, relative = [], []
    for column, per_pair_bound in checks:
        table = match_estimates(col, truth, mapping, truth_column=column)
        late = table[table["time"] >= 1.0]
        assert {(a, b) for a, b in zip(late["truth_a"], late["truth_b"])} == COLLIDING
        for (a, b), g in late.groupby(["truth_a", "truth_b"]):
            err = (g["est_ttc"] - g["truth_ttc"]).dropna().abs()
            assert g["est_ttc"].isna().sum() <= 0.1 * len(g), (a, b)
            assert err.mean() < per_pair_bound, (column, a, b, err.mean())
            if column == own:
                pooled.append(err.to_numpy())
                sure = g[g["truth_ttc"] > 0.5].dropna(subset=["est_ttc"])
                relative.append(((sure["est_ttc"] - sure["truth_ttc"]).abs() / sure["truth_ttc"]).to_numpy())
    assert np.concatenate(pooled).mean() < 0.45
    assert np.median(np.concatenate(relative)) < 0.15

    # no warnings for pairs that never collide, where the truth can tell (contact predicted before 10 s)
    lut = {(f, t): g for f, t, g in zip(mapping["frame"], mapping["track_id"], mapping["truth_id"])}
    wrong = 0
    for f, t, a, b, x in col[["frame", "time", "a", "b", "ttc"]].itertuples(index=False):
        ga, gb = lut.get((f, a)), lut.get((f, b))
        if ga is not None and gb is not None and ga != gb and (min(ga, gb), max(ga, gb)) not in COLLIDING:
            wrong += t + x <= 10.0
    assert wrong <= 3


def test_run_offline_writes_the_smoothed_tracks_and_their_warnings(run_dir, scenario, tmp_path):
    """``--offline``: tracks_offline.csv has tracks.csv's columns and rows (the same seed, so the same run),
    boxes and velocities from the smoother, the knots from them; collisions_offline.csv has collisions.csv's
    columns, the warnings computed from the smoothed tracks; tracks.csv and collisions.csv are the run's
    without it.  Measured against the truth from 1 s on (the camera is still): median velocity error
    0.16 px/s online, 0.07 px/s offline; mean |TTC error| pooled over the four colliding pairs 0.226 s online,
    0.050 s offline (0.134 s before the hand-over cuts); asserted: the velocity under two thirds, the TTC lower."""
    out = tmp_path / "run"
    assert main(["run", str(scenario), "--out", str(out), "--offline", "--no-video"]) == 0
    on, off = pd.read_csv(out / "tracks.csv"), pd.read_csv(out / "tracks_offline.csv")
    assert list(off.columns) == list(on.columns)
    pd.testing.assert_frame_equal(off[["frame", "id", "class", "score"]], on[["frame", "id", "class", "score"]])
    pd.testing.assert_frame_equal(on, pd.read_csv(run_dir / "tracks.csv"))     # the online output is untouched
    pd.testing.assert_frame_equal(pd.read_csv(out / "collisions.csv"), pd.read_csv(run_dir / "collisions.csv"))
    gsd = json.loads((out / "summary.json").read_text())["gsd"]
    assert off["speed_mps"].to_numpy() == pytest.approx(np.hypot(off.vx, off.vy).to_numpy() * gsd, rel=1e-5, abs=1e-5)
    assert json.loads((out / "summary.json").read_text())["offline"] is True
    assert not list(out.glob("*.part"))
    truth = pd.read_csv(scenario / "truth" / "objects.csv")

    def velocity_error(tracks):
        err = []
        for k, rows in tracks[tracks.time >= 1.0].groupby("frame"):
            g = truth[truth.frame == k]
            for r in rows.itertuples():
                j = int(np.argmin(np.hypot(g.cx - r.cx, g.cy - r.cy)))
                err.append(np.hypot(r.vx - g.vx.iloc[j], r.vy - g.vy.iloc[j]))
        return float(np.median(err))

    e_on, e_off = velocity_error(on), velocity_error(off)
    mapping = mot_metrics_dirs(out, scenario).mapping
    ttc_truth = pd.read_csv(scenario / "truth" / "ttc.csv")

    def ttc_error(name):
        col = pd.read_csv(out / name)
        assert list(col.columns[:10]) == list(COLLISION_COLUMNS)
        table = match_estimates(col, ttc_truth, mapping, truth_column="ttc")
        late = table[table["time"] >= 1.0]
        assert {(a, b) for a, b in zip(late["truth_a"], late["truth_b"])} == COLLIDING
        return float((late["est_ttc"] - late["truth_ttc"]).dropna().abs().mean())

    t_on, t_off = ttc_error("collisions.csv"), ttc_error("collisions_offline.csv")
    print(f"median velocity error online {e_on:.2f} px/s, offline {e_off:.2f} px/s; "
          f"TTC error online {t_on:.3f} s, offline {t_off:.3f} s")
    assert e_off < 2 / 3 * e_on
    assert t_off < t_on


def test_run_refuses_sources_without_a_detector(scenario, tmp_path, cli):
    if not MODEL_IS_DEFAULT:   # the learned detector is opt-in (--detector model) while experimental
        rc, _, err = cli(["run", str(scenario / "video.mp4"), "--out", str(tmp_path / "r")])
        assert rc == 2 and err.strip() == f"harborwatch: error: {NO_DEFAULT_MESSAGE}"
    rc, _, err = cli(["run", str(scenario / "video.mp4"), "--detector", "none", "--out", str(tmp_path / "r")])
    assert rc == 2 and err.strip() == f"harborwatch: error: {NONE_MESSAGE}"
    rc, _, err = cli(["run", str(scenario), "--detector", "none", "--out", str(tmp_path / "r2")])
    assert rc == 2 and NONE_MESSAGE in err and len(err.strip().splitlines()) == 1
    rc, _, err = cli(["run", str(scenario / "video.mp4"), "--detector", "truth-noise"])
    assert rc == 2 and "scenario folder" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "r").exists() and not (tmp_path / "r2").exists()


def _bad_inputs(tmp_path):
    empty = tmp_path / "empty.mp4"
    empty.write_bytes(b"")
    junk = tmp_path / "junk.mp4"
    junk.write_bytes(np.random.default_rng(1).bytes(10_000))
    noimg = tmp_path / "noimg"
    noimg.mkdir()
    return [(tmp_path / "missing.mp4", "no such file"), (empty, "empty"), (junk, "video"), (noimg, "no images")]


def test_bad_input_is_one_line_nonzero(tmp_path, cli):
    for path, words in _bad_inputs(tmp_path):
        rc, _, err = cli(["run", str(path), "--fps", "10", "--out", str(tmp_path / "out")])
        assert rc == 2 and words in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    for argv in (["run", "x", "--gsd", "nan"], ["run", "x", "--fps", "0"], ["run", "x", "--method", "magic"]):
        rc, _, err = cli(argv)
        assert rc == 2 and len(err.strip().splitlines()) == 1
    rc, _, err = cli(["eval", str(tmp_path / "nope"), str(tmp_path)])
    assert rc == 2 and "not found" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_run_refuses_a_foreign_folder(scenario, tmp_path, cli):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("precious")
    rc, _, err = cli(["run", str(scenario), "--out", str(mine), "--no-video"])
    assert rc == 2 and "refusing" in err and (mine / "thesis.tex").read_text() == "precious"


def test_run_offline_refuses_a_live_source_before_opening_it(cli):
    for live, kind in (("0", "camera"), ("rtsp://127.0.0.1:9/live", "stream")):
        rc, _, err = cli(["run", live, "--offline", "--no-video"])
        assert rc == 2 and "--offline needs a recorded video" in err and kind in err


def test_camera_tilt_from_sizes_two_passes(scenario, tmp_path, cli, monkeypatch):
    """--camera-tilt sizes: a first pass fits the tilt on the vessels' sizes, the run records it and gives it
    to the compensation only when worth giving.  This view is still (it sweeps nothing) and nadir: measured
    (-1.70, -0.82) deg +- (1.78, 1.50), so the run estimates it on the way; with the bounds lifted it is given."""
    from harborwatch.track import size_tilt

    rc, out, err = cli(["run", str(scenario), "--out", str(tmp_path / "sz"), "--no-video", "--camera-tilt", "sizes"])
    assert rc == 0, err
    summary = json.loads((tmp_path / "sz" / "summary.json").read_text())
    assert summary["size_tilt_boxes"] > 100 and len(summary["size_tilt_deg"]) == 2
    assert summary["camera_tilt_deg"] == "estimated" and "not given" in out
    assert summary["view_sweep_px"] < 10 and summary["size_tilt_not_given"]
    assert summary["size_tilt_replay_frames"] == 150 and "detections replayed" in out
    se = summary["size_tilt_stderr_deg"]
    assert np.abs(summary["size_tilt_deg"]).max() < 3 * max(se) + 0.5      # the camera looks straight down
    assert len(pd.read_csv(tmp_path / "sz" / "tracks.csv")) > 0
    monkeypatch.setattr(size_tilt, "MAX_STDERR_DEG", 90.0)
    monkeypatch.setattr(size_tilt, "MIN_VIEW_SWEEP", 0.0)
    rc, out, err = cli(["run", str(scenario), "--out", str(tmp_path / "sz2"), "--no-video", "--camera-tilt",
                        "sizes"])
    assert rc == 0, err
    given = json.loads((tmp_path / "sz2" / "summary.json").read_text())
    assert given["camera_tilt_deg"] == given["size_tilt_deg"] == summary["size_tilt_deg"]
    assert given["ttc_in_ground_frame"] is True                           # a given tilt: the ground frame


def test_camera_tilt_from_sizes_after_a_first_pass_that_fails_midway(scenario, tmp_path, cli, monkeypatch):
    """A detector that fails at frame 60: the first pass fits on the 60 frames before it and says so, the
    second pass, which writes the run, meets the failure there too and keeps the rows before it."""
    from harborwatch.pipeline import TruthNoiseDetector

    call = TruthNoiseDetector.__call__
    calls = []

    def failing(self, image_bgr, frame):
        calls.append(frame.index)
        if frame.index == 60:
            raise RuntimeError("detector failed on frame 60")
        return call(self, image_bgr, frame)

    monkeypatch.setattr(TruthNoiseDetector, "__call__", failing)
    rc, out, err = cli(["run", str(scenario), "--out", str(tmp_path / "f"), "--no-video", "--camera-tilt", "sizes"])
    assert rc != 0 and "frame 60" in err
    summary = json.loads((tmp_path / "f" / "summary.json").read_text())
    assert summary["size_tilt_pass_frames"] == 60 and "frame 60" in summary["size_tilt_pass_error"]
    assert "stopped after 60 frames" in out
    assert summary["size_tilt_boxes"] > 50 and summary["camera_tilt_deg"] == "estimated"
    assert summary["completed"] is False and "frame 60" in summary["error"]
    assert pd.read_csv(tmp_path / "f" / "tracks.csv")["frame"].max() == 59
    # the second pass replays the first pass's detections: only frame 60 is detected again
    assert calls == [*range(61), 60] and summary["size_tilt_replay_frames"] == 60


def test_camera_tilt_sizes_refuses_a_live_source(cli):
    rc, _, err = cli(["run", "0", "--camera-tilt", "sizes", "--no-video"])
    assert rc == 2 and "--camera-tilt sizes needs a recorded video" in err


def test_every_command_has_help(cli):
    for cmd in ("run", "eval", "demo"):
        rc, out, _ = cli([cmd, "--help"])
        assert rc == 0 and "usage" in out.lower()
    rc, out, _ = cli(["run", "--help"])
    assert "truth-noise" in out and "--appearance" in out and "--gsd" in out


def test_corner_method_with_appearance(scenario, tmp_path, cli):
    out = tmp_path / "corner"
    rc, text, _ = cli(["run", str(scenario), "--out", str(out), "--method", "corner", "--appearance", "--no-video"])
    assert rc == 0 and "truth-noise" in text and not (out / "annotated.mp4").exists()
    s = json.loads((out / "summary.json").read_text())
    assert s["method"] == "corner" and s["appearance"] is True
    col = pd.read_csv(out / "collisions.csv")
    assert (col["method"] == "corner").all()
    rc, _, _ = cli(["eval", str(out), str(scenario)])
    report = json.loads((out / "report.json").read_text())
    assert rc == 0 and report["mot"]["mota"] > 85.0
    # measured on this scenario: worst mean |error| against the true boxes 0.58 s
    assert {(p["truth_a"], p["truth_b"]) for p in report["ttc_box"]["pairs"] if p["estimated"]} == COLLIDING
    assert report["ttc_box"]["worst_mean_abs_error"] < 0.8


def test_demo_simulates_runs_and_evaluates(tmp_path, cli):
    out = tmp_path / "demo"
    rc, text, _ = cli(["demo", "--out", str(out), "--frames", "24"])
    assert rc == 0
    for name in ("scenario/video.mp4", "scenario/truth/ttc.csv", "run/tracks.csv", "run/collisions.csv",
                 "run/annotated.mp4", "run/report.json", "run/ttc_vs_truth.png", "run/summary.json"):
        assert (out / name).is_file(), name
    assert str(out / "run" / "annotated.mp4") in text and str(out / "run" / "ttc_vs_truth.png") in text
    assert "MOTA" in text and "not by the learned detector" in text
    assert json.loads((out / "run" / "summary.json").read_text())["frames"] == 24


def test_damaged_scenario_video_is_a_counted_warning(scenario, tmp_path, cli):
    import shutil

    copy = tmp_path / "damaged"
    shutil.copytree(scenario, copy)
    video = copy / "video.mp4"
    data = bytearray(video.read_bytes())
    mid = len(data) // 2
    data[mid: mid + 20_000] = np.random.default_rng(3).bytes(20_000)
    video.write_bytes(bytes(data))
    out = tmp_path / "run"
    rc, text, _ = cli(["run", str(copy), "--out", str(out), "--no-video"])
    s = json.loads((out / "summary.json").read_text())
    assert rc == 0 and s["completed"] and 0 < s["frames"] < 150
    assert any("unreadable" in w for w in s["warnings"]) and "warning: " in text
    frames = pd.read_csv(out / "tracks.csv")["frame"]
    assert frames.max() == 149  # frames after the damage keep their index (and the truth's clock)


def test_nan_truth_everywhere_runs_to_a_defined_empty_result(scenario, tmp_path, cli):
    import shutil

    copy = tmp_path / "nan"
    shutil.copytree(scenario, copy)
    truth = pd.read_csv(copy / "truth" / "objects.csv")
    for c in ("cx", "cy", "length", "beam", "angle", "vx", "vy", "visibility"):
        truth[c] = np.nan
    truth.to_csv(copy / "truth" / "objects.csv", index=False)
    out = tmp_path / "run"
    rc, _, err = cli(["run", str(copy), "--out", str(out), "--no-video"])
    assert rc == 0 and "Traceback" not in err
    s = json.loads((out / "summary.json").read_text())
    assert s["completed"] and s["frames"] == 150
    assert len(pd.read_csv(out / "collisions.csv")) == 0
    rc, text, err = cli(["eval", str(out), str(copy)])
    report = json.loads((out / "report.json").read_text())
    assert rc == 0 and report["ttc"]["total_missed"] == report["ttc"]["total_frames"] > 0  # every one missed
    assert report["ttc"]["worst_mean_abs_error"] is None and "Traceback" not in err


def test_camera_tilt_given_is_recorded(scenario, run_dir, tmp_path, cli):
    rc, _, err = cli(["run", str(scenario), "--out", str(tmp_path / "t"), "--no-video", "--camera-tilt", "4,-2.5",
                      "--camera-fov", "65"])
    assert rc == 0, err
    summary = json.loads((tmp_path / "t" / "summary.json").read_text())
    assert summary["camera_tilt_deg"] == [4.0, -2.5] and summary["camera_fov_deg"] == 65.0
    assert summary["ttc_frame"] == "ground" and summary["ttc_in_ground_frame"] is True
    summary = json.loads((run_dir / "summary.json").read_text())                  # the default
    assert summary["camera_tilt_deg"] == "estimated" and summary["camera_fov_deg"] == 70.0   # the scenario's
    assert summary["ttc_frame"] == "ground" and summary["ttc_in_ground_frame"] is False     # estimated: image px
    rc, _, err = cli(["run", str(scenario), "--out", str(tmp_path / "u"), "--no-video", "--ttc-frame", "sideways"])
    assert rc == 2 and "--ttc-frame" in err and not (tmp_path / "u").exists()


def test_camera_tilt_from_a_scenario_and_bad_values(scenario, tmp_path, cli):
    from harborwatch.cli import CliError, _cmc_params
    from harborwatch.io.sources import read_scenario_meta
    from harborwatch.sim import build_scenario

    tilted = build_scenario("moving-uav", seed=0).camera.path.pose0
    meta = {"camera": {"fov_deg": 62.0, "path": {"pose0": list(tilted)}}}
    params, info = _cmc_params("scenario", None, meta, True)
    assert params.tilt == tuple(tilted[4:6]) and params.fov_deg == 62.0
    assert info["camera_tilt_deg"] == [round(float(np.degrees(v)), 4) for v in tilted[4:6]]
    params, _ = _cmc_params("estimate", None, read_scenario_meta(scenario), True)
    assert params.tilt == () and params.fov_deg == read_scenario_meta(scenario)["camera"]["fov_deg"]
    with pytest.raises(CliError, match="scenario folder"):
        _cmc_params("scenario", None, {}, False)
    with pytest.raises(CliError, match="camera tilt"):
        _cmc_params("scenario", None, {"camera": {}}, True)
    for argv in (["--camera-tilt", "100,0"], ["--camera-tilt", "nan,0"], ["--camera-tilt", "5"],
                 ["--camera-tilt", "up"], ["--camera-fov", "180"], ["--camera-fov", "-3"]):
        rc, _, err = cli(["run", str(scenario), "--out", str(tmp_path / "bad"), "--no-video", *argv])
        assert rc == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, (argv, err)
    rc, _, err = cli(["run", str(scenario / "video.mp4"), "--fps", "15", "--detector", "model", "--camera-tilt",
                      "scenario", "--out", str(tmp_path / "bad2"), "--no-video"])
    assert rc == 2 and "--camera-tilt scenario needs a simulated scenario folder" in err
    assert not (tmp_path / "bad").exists() and not (tmp_path / "bad2").exists()
