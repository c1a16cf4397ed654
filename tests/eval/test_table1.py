"""The Table 1 report: simulate the four presets briefly, track noisy truth, score, write JSON + markdown."""

import json

import numpy as np
import pandas as pd
import pytest

from harborwatch.eval import table1


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("table1")
    return out, table1.run_table1(out, frames=30, seed=0, progress=False)


def test_report_files_and_structure(report):
    out, rep = report
    saved = json.loads((out / "table1.json").read_text())
    assert saved["presets"].keys() == set(table1.PRESETS)
    assert saved["paper"]["combined"]["mota"] == 90.89
    md = (out / "table1.md").read_text()
    for name in (*table1.PRESETS, "combined"):
        assert f"| {name} |" in md
    assert "98.55" in md and "86.59" in md                       # the paper's numbers beside ours
    for p in table1.PRESETS:
        tracks = pd.read_csv(out / p / "tracks.csv")
        assert list(tracks.columns) == list(table1.TRACK_CSV_COLUMNS)
        # the velocity covariance of every track: positive variances, a valid correlation
        vx, vy, cxy = tracks["var_vx"].to_numpy(), tracks["var_vy"].to_numpy(), tracks["cov_vxvy"].to_numpy()
        assert (vx > 0).all() and (vy > 0).all() and (cxy ** 2 < vx * vy).all()
        assert (out / p / "scenario" / "truth" / "objects.csv").is_file()


def test_pooled_counts_add_up_and_tracking_is_sane(report):
    _, rep = report
    per = rep["presets"].values()
    for key in ("tp", "fn", "fp", "idsw", "gt"):
        assert rep["combined"][key] == sum(s[key] for s in per)
    assert rep["combined"]["mota"] == pytest.approx(
        100 * (1 - (rep["combined"]["fn"] + rep["combined"]["fp"] + rep["combined"]["idsw"]) / rep["combined"]["gt"]))
    for name, s in rep["presets"].items():
        # one second of video: the first n_init frames of every vessel are misses, nothing else should be
        assert s["mota"] > 80, (name, s)
        assert s["idsw"] == 0 and np.isfinite(s["motp"]) and s["motp"] > 80


def test_cli_rejects_bad_frames(capsys):
    assert table1.main(["--frames", "0"]) == 2
    assert "frames" in capsys.readouterr().err


# ------------------------------------------------------------------ --detector model (the learned detector)
@pytest.fixture(scope="module")
def model_report(tmp_path_factory):
    """20 frames of one preset through the shipped learned detector (~2-10 s on a shared 2-core machine)."""
    out = tmp_path_factory.mktemp("table1_model")
    return out, table1.run_table1(out, frames=20, seed=0, presets=("occlusion",), detector="model", progress=False)


def test_model_detector_report_is_well_formed(model_report):
    out, rep = model_report
    saved = json.loads((out / "table1.json").read_text())
    st = saved["settings"]
    assert st["detector"] == "model" and st["complete"] is True and st["presets_done"] == ["occlusion"]
    from harborwatch.detect import Detector

    shipped = Detector()
    assert st["min_score"] == shipped.score_threshold == shipped.calibration["score_threshold"]  # the model's own
    from harborwatch.detect.calibration import tracker_params, use_second_stage

    assert st["tracker_params"] == tracker_params(use_second_stage(Detector()))   # n_init (and any low_score)
    assert st["detector_model"].endswith("detector.onnx") and st["detector_ms_median"] > 0
    assert st["detector_scale"] == shipped.scale                      # the calibration's input scale (or None)
    assert "Detector input: " in (out / "table1.md").read_text()
    s = saved["presets"]["occlusion"]
    assert s["run"]["detector"] == "model" and s["run"]["frames"] == 20 and s["run"]["detector_ms_median"] > 0
    # counts add up: every required truth box is matched or missed, MOTA from the counts, pooled = per preset
    assert s["tp"] + s["fn"] == s["gt"] > 0
    assert s["mota"] == pytest.approx(100 * (1 - (s["fn"] + s["fp"] + s["idsw"]) / s["gt"]))
    for key in ("tp", "fn", "fp", "idsw", "gt"):
        assert saved["combined"][key] == s[key]
    assert s["tp"] > 0 and 0.0 <= s["motp"] <= 100.0
    # the detections the tracker saw: the detector's scores, all at or above the threshold
    dets = pd.read_csv(out / "occlusion" / "detections.csv")
    assert list(dets.columns) == list(table1.DETECTION_CSV_COLUMNS)
    assert len(dets) == s["run"]["detections"] > 0
    low = st["tracker_params"].get("low_score")
    floor = st["min_score"] if low is None else min(st["min_score"], low)       # the second stage's too
    assert dets["frame"].between(0, 19).all() and (dets["score"] >= floor).all()
    assert (dets["score"] <= 1).all() and dets["score"].nunique() > 1      # real scores, not a constant
    md = (out / "table1.md").read_text()
    assert "| occlusion |" in md and "harborwatch.detect.Detector" in md and "ms per frame" in md


def test_missing_model_is_a_one_line_error(tmp_path, capsys):
    missing = tmp_path / "nope.onnx"
    assert table1.main(["--detector", "model", "--model", str(missing), "--frames", "5", "--out",
                        str(tmp_path / "out"), "--quiet"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("table1: ") and "not found" in err and str(missing) in err and "\n" not in err
    assert not (tmp_path / "out" / "static-1" / "scenario").exists()     # failed before simulating anything
    from harborwatch.detect import ModelError

    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not an onnx file")
    with pytest.raises(ModelError):
        table1.run_table1(tmp_path / "out2", frames=5, presets=("static-1",), detector="model", model=bad,
                          progress=False)


def test_cli_option_checks(capsys):
    assert table1.main(["--model", "x.onnx"]) == 2                      # --model needs --detector model
    assert "--detector model" in capsys.readouterr().err
    assert table1.main(["--detector-backend", "openvino"]) == 2         # so does --detector-backend
    assert "--detector-refine need --detector model" in capsys.readouterr().err
    assert table1.main(["--detector-min-aspect", "2"]) == 2              # and --detector-min-aspect
    assert "--detector-refine need --detector model" in capsys.readouterr().err
    assert table1.main(["--detector-merge-px", "100"]) == 2              # and --detector-merge-px
    assert "need --detector model" in capsys.readouterr().err
    assert table1.main(["--detector-flip", "on"]) == 2                   # and --detector-flip
    assert "need --detector model" in capsys.readouterr().err
    assert table1.main(["--detector-refine", "on"]) == 2                 # and --detector-refine
    assert "need --detector model" in capsys.readouterr().err
    assert table1.main(["--detector", "model", "--detector-merge-px", "-5", "--frames", "2", "--quiet",
                        "--presets", "occlusion"]) == 1
    assert "merge_px" in capsys.readouterr().err
    assert table1.main(["--detector", "model", "--detector-min-aspect", "0.5", "--frames", "2", "--quiet",
                        "--presets", "occlusion"]) == 1                  # the Detector refuses it, before rendering
    assert "min_aspect" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        table1.main(["--detector", "model", "--detector-backend", "tensorrt"])   # argparse: exit 2 up front
    with pytest.raises(SystemExit):
        table1.main(["--detector", "yolo"])
    with pytest.raises(ValueError):
        table1.resolve_min_score("yolo", None)
    assert table1.resolve_min_score("noise", None) == 0.5 and table1.resolve_min_score("model", 0.3) == 0.3


def test_failure_midway_keeps_the_presets_already_scored(model_report, tmp_path, capsys):
    out, _ = model_report           # holds occlusion/scenario (20 frames) but no moving-uav scenario
    rc = table1.main(["--frames", "20", "--presets", "occlusion", "moving-uav", "--scenarios", str(out),
                      "--out", str(tmp_path), "--quiet"])
    assert rc == 1 and "moving-uav" in capsys.readouterr().err
    saved = json.loads((tmp_path / "table1.json").read_text())
    assert saved["settings"]["complete"] is False and list(saved["presets"]) == ["occlusion"]
    assert saved["settings"]["detector"] == "noise" and saved["presets"]["occlusion"]["gt"] > 0
    assert "INCOMPLETE" in (tmp_path / "table1.md").read_text()
    # a reused scenario of another length is refused, not silently scored
    assert table1.main(["--frames", "25", "--presets", "occlusion", "--scenarios", str(out),
                        "--out", str(tmp_path / "b"), "--quiet"]) == 1
    assert "requested" in capsys.readouterr().err


def test_replay_of_a_model_run_reproduces_it(model_report, tmp_path):
    # the recorded detections through the same post-processing give the same tracks and counts
    from harborwatch.eval import table1_tune

    out, rep = model_report
    st = rep["settings"]
    assert st["box_scale"] == list(table1.load_detector(None, st["min_score"]).box_scale)
    assert st["box_margin"] == list(table1.load_detector(None, st["min_score"]).box_margin)
    again = table1_tune.replay_table1(out, out, tmp_path / "replay", seed=0, presets=("occlusion",))
    for key in ("tp", "fn", "fp", "idsw", "gt"):
        assert again["presets"]["occlusion"][key] == rep["presets"]["occlusion"][key], key
    saved = json.loads((tmp_path / "replay" / "table1.json").read_text())
    assert saved["settings"]["complete"] and saved["settings"]["presets_done"] == ["occlusion"]
    assert saved["settings"]["cmc_tilt"] == "estimate"
    # the hovering drone's telemetry: a nadir camera (tilt 0, 0) given instead of estimated
    tel = table1_tune.replay_table1(out, out, tmp_path / "tel", seed=0, presets=("occlusion",), cmc_tilt="telemetry")
    assert tel["settings"]["cmc_tilt"] == "telemetry"
    assert tel["presets"]["occlusion"]["run"]["cmc_tilt_deg"] == [0.0, 0.0]
    with pytest.raises(ValueError, match="cmc_tilt"):
        table1_tune.replay_table1(out, out, tmp_path / "x", seed=0, presets=("occlusion",), cmc_tilt="imu")
    # raw boxes asked of calibrated detections: they are un-scaled, so the counts change (a copy of the run that
    # records no margin, so that the factors' arithmetic is tested whatever margin the shipped model has)
    nomargin = _run_copy(out, tmp_path / "nomargin", box_margin=[0.0, 0.0])
    raw = table1_tune.replay_table1(nomargin, out, tmp_path / "raw", seed=0, box_scale=(1.0, 1.0),
                                    min_score=st["min_score"], n_init=st["tracker_params"]["n_init"],
                                    presets=("occlusion",))
    assert raw["settings"]["box_scale"] == [1.0, 1.0]
    # and the boxes handed to the tracker are the recorded ones divided by the recorded calibration
    from harborwatch.detect.infer import scale_boxes

    dets = pd.read_csv(out / "occlusion" / "detections.csv").assign(area=np.inf)
    k = int(dets["frame"].iloc[0])
    b = table1_tune.Replay(dets, k + 1, st["min_score"], 0, (1 / st["box_scale"][0], 1 / st["box_scale"][1]))
    got = b.frames[k].boxes
    rec = dets[(dets["frame"] == k) & (dets["score"] >= st["min_score"])][["cx", "cy", "length", "beam", "angle"]]
    rec = rec.to_numpy(float)
    assert np.allclose(got[:, 2:4], rec[:, 2:4] / np.array(st["box_scale"]))
    back, _ = scale_boxes(got, None, tuple(st["box_scale"]))
    assert np.allclose(back, rec)


def _run_copy(out, dest, **settings):
    """A copy of a model run's table1.json (settings updated) and its occlusion detections."""
    import shutil

    (dest / "occlusion").mkdir(parents=True)
    shutil.copy(out / "occlusion" / "detections.csv", dest / "occlusion" / "detections.csv")
    saved = json.loads((out / "table1.json").read_text())
    saved["settings"].update(settings)
    (dest / "table1.json").write_text(json.dumps(saved))
    return dest


def test_replay_with_box_margins(model_report, tmp_path):
    """Margins cannot be undone: a run whose boxes carry one replays only with its own box calibration (and
    then exactly); a run without one replays with margins added after the factors."""
    from harborwatch.eval import table1_tune

    out, rep = model_report
    st = rep["settings"]
    with_margin = _run_copy(out, tmp_path / "m", box_margin=[3.0, 4.0])
    with pytest.raises(ValueError, match="margin"):
        table1_tune.replay_table1(with_margin, out, tmp_path / "r1", seed=0, box_scale=(1.0, 1.0),
                                  presets=("occlusion",))
    same = table1_tune.replay_table1(with_margin, out, tmp_path / "r2", seed=0,
                                     box_scale=(*st["box_scale"], 3.0, 4.0), presets=("occlusion",))
    for key in ("tp", "fn", "fp", "idsw"):
        assert same["presets"]["occlusion"][key] == rep["presets"]["occlusion"][key], key
    nomargin = _run_copy(out, tmp_path / "n", box_margin=[0.0, 0.0], min_aspect=1.0)    # (no aspect filter either)
    added = table1_tune.replay_table1(nomargin, out, tmp_path / "r3", seed=0,
                                      box_scale=(*st["box_scale"], 2.0, 3.0), presets=("occlusion",))
    assert added["settings"]["box_margin"] == [2.0, 3.0] and added["settings"]["box_scale"] == st["box_scale"]
    assert "box_margin (2.0, 3.0)" in added["settings"]["detections"]


def test_replay_with_a_minimum_aspect(model_report, tmp_path):
    """The run records the detector's aspect limit; a replay may raise it (dropping the squatter recorded boxes
    not cut by the border, as the detector would) but not lower it, nor change the box calibration under it."""
    from harborwatch.detect.infer import ASPECT_BORDER_PX, vessel_shaped
    from harborwatch.eval import table1_tune

    out, rep = model_report
    st = rep["settings"]
    assert st["min_aspect"] == table1.load_detector(None, st["min_score"]).min_aspect
    dets = pd.read_csv(out / "occlusion" / "detections.csv")
    aspect = (dets["length"] / dets["beam"]).to_numpy()
    limit = float(np.quantile(aspect, 0.3))           # drops some recorded boxes
    assert limit > st["min_aspect"]
    raised = table1_tune.replay_table1(out, out, tmp_path / "a", seed=0, min_aspect=limit, presets=("occlusion",))
    assert raised["settings"]["min_aspect"] == limit and f"min_aspect {limit:g}" in raised["settings"]["detections"]
    # the same as replaying a run whose detections.csv holds only the boxes the filter keeps
    boxes = dets[["cx", "cy", "length", "beam", "angle"]].to_numpy(float)
    kept = vessel_shaped(boxes, limit, (1280, 720), ASPECT_BORDER_PX)
    assert 0 < kept.sum() < len(dets)
    pre = _run_copy(out, tmp_path / "pre")
    dets[kept].to_csv(pre / "occlusion" / "detections.csv", index=False)
    same = table1_tune.replay_table1(pre, out, tmp_path / "b", seed=0, presets=("occlusion",))
    for key in ("tp", "fn", "fp", "idsw"):
        assert raised["presets"]["occlusion"][key] == same["presets"]["occlusion"][key], key
    assert raised["presets"]["occlusion"]["tp"] < rep["presets"]["occlusion"]["tp"]
    # a run filtered at 3: neither a lower limit nor another box calibration can bring its dropped boxes back
    filtered = _run_copy(out, tmp_path / "c", min_aspect=3.0)
    with pytest.raises(ValueError, match="min_aspect"):
        table1_tune.replay_table1(filtered, out, tmp_path / "d", seed=0, min_aspect=2.0, presets=("occlusion",))
    with pytest.raises(ValueError, match="box calibration"):
        table1_tune.replay_table1(filtered, out, tmp_path / "e", seed=0, box_scale=(*st["box_scale"], 9.0, 9.0),
                                  presets=("occlusion",))
    with pytest.raises(ValueError, match="min_aspect"):
        table1_tune.replay_table1(out, out, tmp_path / "f", seed=0, min_aspect=float("nan"), presets=("occlusion",))


def test_replay_refuses_a_run_that_does_not_record_its_box_calibration(model_report, tmp_path):
    from harborwatch.eval import table1_tune

    out, rep = model_report
    old = tmp_path / "old"
    old.mkdir()
    settings = {k: v for k, v in rep["settings"].items() if k != "box_scale"}
    (old / "table1.json").write_text(json.dumps({"settings": settings}))
    with pytest.raises(ValueError, match="box calibration"):
        table1_tune.replay_table1(old, out, tmp_path / "r", seed=0, min_score=rep["settings"]["min_score"],
                                  presets=("occlusion",))


def test_cached_detections_equal_the_run_detections(model_report):
    # table1_tune's cache: the same detector on the same frames gives the rows the run wrote, plus mask areas
    from harborwatch.eval import table1_tune

    out, rep = model_report
    det = table1.load_detector(None, rep["settings"]["min_score"])
    cached = table1_tune.cache_detections(out / "occlusion" / "scenario", det, progress=False)
    written = pd.read_csv(out / "occlusion" / "detections.csv")
    assert list(cached.columns[:-1]) == list(written.columns) and cached.columns[-1] == "area"
    assert len(cached) == len(written) > 0 and (cached["area"] > 0).all()
    np.testing.assert_allclose(cached[["cx", "cy", "length", "beam", "angle", "score"]].to_numpy(),
                               written[["cx", "cy", "length", "beam", "angle", "score"]].to_numpy(), atol=1e-5)


def test_sweep_scores_a_second_stage_configuration(model_report):
    # table1_tune.score_config with a low_score: the tracker also takes the cached detections between the
    # floor and the threshold, so it matches at least as many truths, and the row says which floor it used
    from harborwatch.detect import Detector
    from harborwatch.eval import table1_tune

    out, _ = model_report
    sdir = out / "occlusion" / "scenario"
    det = Detector(score_threshold=table1_tune.CACHE_MIN_SCORE, box_scale=(1.0, 1.0), min_area=12)
    caches = {("occlusion", 0): table1_tune.cache_detections(sdir, det, progress=False)}
    scenes = [("occlusion", 0, sdir)]
    off = table1_tune.score_config(scenes, caches, (0.975, 0.75), 0.93, 1, 12)
    on = table1_tune.score_config(scenes, caches, (0.975, 0.75), 0.93, 1, 12, low_score=0.5)
    assert off[0]["low_score"] == "off" and on[0]["low_score"] == "0.5"
    assert on[0]["tp"] >= off[0]["tp"] and on[0]["gt"] == off[0]["gt"] > 0
    # the replayed detections under the threshold reach the tracker and update its tracks (a coasting track is
    # reported too, so a short dip need not change the counts): one vessel's detections pushed under the
    # threshold for 5 frames give track rows scoring under it only with the stage
    dets = caches[("occlusion", 0)].copy()
    first = dets[(dets["frame"] == 4) & (dets["score"] >= 0.93)]
    assert len(first), "no confident detection to dip"
    x, y = first.iloc[0][["cx", "cy"]]
    for k in range(8, 13):
        rows = dets.index[dets["frame"] == k]
        near = dets.loc[rows, ["cx", "cy"]].sub([x, y]).pow(2).sum(axis=1).idxmin()
        dets.loc[near, "score"] = 0.6
    for low in (None, 0.5):
        rep = table1_tune.Replay(dets, 20, 0.93 if low is None else low, 12, (0.975, 0.75))
        tracks, _, _ = table1.track_scenario(sdir, "occlusion", 0, min_score=0.93, detector="model", model=rep,
                                             tracker_params={"n_init": 1, "low_score": low})
        dipped = int(((tracks["score"] < 0.93) & (tracks["score"] >= 0.5)).sum())
        assert (dipped > 0) == (low is not None), low
    assert sorted(table1_tune.pooled(pd.DataFrame(off + on))["low_score"]) == ["0.5", "off"]   # two configurations


def test_sweep_scores_a_configuration_the_same_in_parallel(model_report):
    """``score_config`` (the held-out sweep's unit) gives the same rows serially and over a process pool, and
    records the second stage's track births (``low_n_init``); those births change nothing when no recorded
    detection lies under the threshold."""
    from concurrent.futures import ProcessPoolExecutor

    from harborwatch.eval import table1_tune

    out, rep = model_report
    st = rep["settings"]
    dets = pd.read_csv(out / "occlusion" / "detections.csv").assign(area=np.inf)
    scenes = [("occlusion", 0, out / "occlusion" / "scenario")] * 2
    caches = {("occlusion", 0): dets}
    thr = float(dets["score"].min())                  # every recorded detection at or above the threshold
    cfg = ((1.0, 1.0), thr, 3, 0, thr - 0.1, 1.0)
    serial = table1_tune.score_config(scenes, caches, *cfg, low_n_init=8)
    with ProcessPoolExecutor(2) as pool:
        parallel = table1_tune.score_config(scenes, caches, *cfg, low_n_init=8, pool=pool)
    assert serial == parallel and serial[0] == serial[1]
    assert serial[0]["low_n_init"] == "8" and serial[0]["low_score"] == f"{thr - 0.1:g}" and serial[0]["gt"] > 0
    off = table1_tune.score_config(scenes[:1], caches, *cfg)
    assert off[0]["low_n_init"] == "off"
    assert {k: off[0][k] for k in ("tp", "fn", "fp", "idsw")} == {k: serial[0][k] for k in ("tp", "fn", "fp", "idsw")}


def test_sweep_passes_the_tentative_gap_tolerance_to_the_tracker(model_report):
    """``score_config(..., tentative_max_age_s=S)``: with the detections of every other frame dropped, no
    track is ever confirmed when a tentative track dies at its first miss (n_init 3 needs 3 hits in a row),
    and vessels are tracked when it outlives a one-frame gap; the row records the setting."""
    from harborwatch.eval import table1_tune

    out, _ = model_report
    dets = pd.read_csv(out / "occlusion" / "detections.csv").assign(area=np.inf)
    dets = dets[dets["frame"] % 2 == 0]
    scenes = [("occlusion", 0, out / "occlusion" / "scenario")]
    caches = {("occlusion", 0): dets}
    cfg = ((1.0, 1.0), float(dets["score"].min()), 3, 0)
    dies = table1_tune.score_config(scenes, caches, *cfg)
    outlives = table1_tune.score_config(scenes, caches, *cfg, tentative_max_age_s=0.1)
    assert dies[0]["tentative_max_age_s"] == 0.0 and outlives[0]["tentative_max_age_s"] == 0.1
    assert dies[0]["tp"] == 0 and outlives[0]["tp"] > 0 and dies[0]["gt"] == outlives[0]["gt"] > 0


def test_tuner_scores_only_the_listed_configurations(model_report, tmp_path, capsys):
    """``table1_tune --configs``: the listed configurations are scored on the cached scenes (no ascent), written
    to sweep.csv, and the same counts as ``score_config`` gives them."""
    import shutil

    from harborwatch.eval import table1_tune

    out, _ = model_report
    d = tmp_path / "tune" / "occlusion-s1"
    d.mkdir(parents=True)
    shutil.copytree(out / "occlusion" / "scenario", d / "scenario")
    dets = pd.read_csv(out / "occlusion" / "detections.csv").assign(area=1000)
    from harborwatch.detect import Detector      # the cache is recorded as the tuner's own (as main builds it)

    table1_tune.check_cache_model(tmp_path / "tune", Detector(score_threshold=table1_tune.CACHE_MIN_SCORE,
                                                              box_scale=(1.0, 1.0), min_area=12, scale=None,
                                                              min_aspect=1.0, flip=False, refine=False))
    dets.to_csv(d / "detections.csv", index=False)
    cfgs = [[[1, 1], 0.85, 3, 100, None, 1, None], [[1, 1], 0.85, 3, 100, 0.7, 2.0, 10]]
    rc = table1_tune.main(["--out", str(tmp_path / "tune"), "--seeds", "1", "--presets", "occlusion",
                           "--configs", json.dumps(cfgs)])
    assert rc == 0
    sweep = pd.read_csv(tmp_path / "tune" / "sweep.csv")
    assert len(sweep) == 2 and sweep["low_n_init"].astype(str).tolist() == ["off", "10"]
    direct = table1_tune.score_config([("occlusion", 1, d / "scenario")], {("occlusion", 1): dets},
                                      (1.0, 1.0), 0.85, 3, 100, 0.7, 2.0, 10)[0]
    row = sweep.iloc[1]
    assert [int(row[k]) for k in ("tp", "fn", "fp", "idsw")] == [direct[k] for k in ("tp", "fn", "fp", "idsw")]
    assert "best:" in capsys.readouterr().err


# ------------------------------------------------------------------ --cmc-tilt telemetry
def test_cmc_settings_give_the_scenario_tilt_or_leave_the_estimate(tmp_path):
    from harborwatch.track.motion import CMCParams

    meta = {"camera": {"fov_deg": 66.0, "path": {"pose0": [0, 0, 300, 0.1, 0.12, -0.05]}}}
    params: dict = {}
    assert table1.cmc_settings(meta, "estimate", params) == {"cmc_tilt": "estimate"} and params == {}
    rec = table1.cmc_settings(meta, "telemetry", params)
    assert params["cmc"] == CMCParams(tilt=(0.12, -0.05), fov_deg=66.0)
    assert rec == {"cmc_tilt": "telemetry", "cmc_tilt_deg": [round(float(np.degrees(0.12)), 4),
                                                               round(float(np.degrees(-0.05)), 4)]}
    with pytest.raises(ValueError, match="cmc_tilt"):
        table1.cmc_settings(meta, "gyro", {})
    with pytest.raises(ValueError, match="cmc_tilt"):
        table1.run_table1(tmp_path / "never", cmc_tilt="gyro")
    assert not (tmp_path / "never").exists()


def test_telemetry_tilt_steadies_the_flying_drone_s_compensation(tmp_path):
    """moving-uav, 90 frames (3 s) at seed 0: the tilt is not yet estimated this early, so given as telemetry
    the compensation follows the water plane better.  Measured: the grid's median drift 3.16 px estimated,
    1.99 px with the telemetry (worst frame 6.18 / 4.07 px; with OpenCV's optimised paths off 3.00 / 2.06 px,
    worst 5.60 / 4.06 px); asserted: at least 20 % lower, a lower worst frame, and recorded.  Both on the 640 px
    work image, so that only the tilt differs (with a given tilt the default is 960 px: 2.72 px here, whose gain
    is in the velocities over whole runs, ``CMCParams.work_side``); the other settings given stay with the
    telemetry's tilt."""
    import harborwatch as hw
    from harborwatch.sim import build_scenario
    from harborwatch.track.motion import CMCParams

    sdir = hw.simulate("moving-uav", tmp_path / "s", seed=0, frames=90, progress=False)
    same = {"cmc": CMCParams(max_side=640)}
    _, _, est = table1.track_scenario(sdir, "moving-uav", 0, tracker_params=dict(same))
    _, _, tel = table1.track_scenario(sdir, "moving-uav", 0, cmc_tilt="telemetry", tracker_params=dict(same))
    pose = build_scenario("moving-uav", seed=0).camera.path.pose0
    assert est["cmc_tilt"] == "estimate" and "cmc_tilt_deg" not in est
    assert tel["cmc_tilt_deg"] == [round(float(np.degrees(v)), 4) for v in pose[4:6]]
    assert tel["cmc"]["median_px"] < 0.8 * est["cmc"]["median_px"]
    assert tel["cmc"]["max_px"] < est["cmc"]["max_px"]
    json.dumps(tel)                                        # the run info stays JSON (no CMCParams in it)


def _one_ship(seed: int, seconds: float):
    """Truth rows (truth/objects.csv columns) of moving-uav's vessel 4 (a 566 px ship at constant velocity
    under the flying drone's tilted camera at seed 1), every 5th frame, from the simulator's own geometry."""
    from harborwatch.sim import build_scenario
    from harborwatch.sim.truth import box_velocities, projected_boxes, projected_outlines, water_velocities_at

    sc = build_scenario("moving-uav", seed=seed)
    i = list(sc.world.ids).index(4)
    rows, body = [], []
    for k in range(0, int(seconds * sc.fps), 5):
        t = k / sc.fps
        outl = projected_outlines(sc.world, sc.camera, t)
        b = projected_boxes(sc.world, sc.camera, t)[i]
        v = box_velocities(sc.world, sc.camera, t, outlines=outl)[i]
        rows.append((k, t, 4, "large", *b, *v, 1.0))
        body.append(water_velocities_at(sc.world, sc.camera, t, [4], b[None, :2])[0])
    truth = pd.DataFrame(rows, columns=["frame", "time", "id", "class", "cx", "cy", "length", "beam", "angle", "vx",
                                        "vy", "visibility"])
    return truth, np.array(body)


def test_velocity_reference_is_the_vessel_s_own_motion():
    truth, body = _one_ship(seed=1, seconds=12.0)
    mapping = pd.DataFrame({"frame": truth.frame, "track_id": 1, "truth_id": 4, "iou": 1.0, "required": True})
    perfect = truth[["frame", "time", "cx", "cy", "length", "beam", "angle"]].assign(id=1, **{"class": "large"})
    perfect["vx"], perfect["vy"] = body[:, 0], body[:, 1]
    v = table1.velocity_errors(perfect, truth, mapping, "moving-uav", 1)
    assert v["cv_n"] == int((truth.time >= 1.0).sum())        # the first second is left out (track age)
    assert v["cv_median_speed_error_pct"] < 1e-6 and v["cv_median_heading_error_deg"] < 1e-6
    # against the box centre's derivative the same perfect tracker is off: the box centre slides on the hull
    box = table1.velocity_errors(perfect, truth, mapping, "moving-uav", 1, reference="box")
    assert box["cv_median_speed_error_pct"] > 2.0
    with pytest.raises(ValueError, match="reference"):
        table1.velocity_errors(perfect, truth, mapping, "moving-uav", 1, reference="centre")


def test_velocity_error_in_px_s_beside_the_percentage():
    """The CV velocity error is also given as a length in px/s with the true speed, so that a slow vessel's
    large percentage can be read as the small absolute error it is: a constant 0.3 px/s offset reads 0.3."""
    truth, body = _one_ship(seed=1, seconds=6.0)
    mapping = pd.DataFrame({"frame": truth.frame, "track_id": 1, "truth_id": 4, "iou": 1.0, "required": True})
    off = truth[["frame", "time", "cx", "cy", "length", "beam", "angle"]].assign(id=1, **{"class": "large"})
    off["vx"], off["vy"] = body[:, 0] + 0.18, body[:, 1] - 0.24      # |(0.18, -0.24)| = 0.3 px/s
    v = table1.velocity_errors(off, truth, mapping, "moving-uav", 1)
    later = (truth.time >= 1.0).to_numpy()
    assert v["cv_median_velocity_error_px_s"] == pytest.approx(0.3, abs=1e-9)
    assert v["cv_median_true_speed_px_s"] == pytest.approx(float(np.median(np.hypot(*body[later].T))), rel=1e-9)
    assert v["cv_median_speed_error_pct"] > 0.0
    st = {"seed": 1, "frames": None, "camera_motion": False, "min_score": 0.0, "detections": "given"}
    md = table1.markdown({"presets": {"moving-uav": {"velocity": v}}, "combined": {}, "paper": {}, "settings": st})
    assert "0.30 (" in md


def test_velocity_nees_tells_an_honest_covariance_from_an_overconfident_one():
    """Velocity errors drawn from each track's own covariance score a NEES median near chi-square(2)'s 1.39 and
    about 5 % over its 95 % bound; the same errors under a covariance a ninth of the size (an overconfident
    track, its sigma a third of the truth's) score far above both."""
    truth, body = _one_ship(seed=1, seconds=12.0)
    mapping = pd.DataFrame({"frame": truth.frame, "track_id": 1, "truth_id": 4, "iou": 1.0, "required": True})
    n = len(truth)
    C = np.array([[0.09, 0.03], [0.03, 0.05]])                   # px^2/s^2, correlated
    err = np.random.default_rng(7).multivariate_normal(np.zeros(2), C, size=n)
    trk = truth[["frame", "time", "cx", "cy", "length", "beam", "angle"]].assign(id=1, **{"class": "large"})
    trk["vx"], trk["vy"] = body[:, 0] + err[:, 0], body[:, 1] + err[:, 1]

    def scored(scale: float) -> dict:
        t = trk.assign(var_vx=C[0, 0] * scale, cov_vxvy=C[0, 1] * scale, var_vy=C[1, 1] * scale)
        return table1.velocity_errors(t, truth, mapping, "moving-uav", 1)

    honest, overconfident = scored(1.0), scored(1.0 / 9.0)
    assert 0.9 < honest["cv_velocity_nees_median"] < 2.0
    assert honest["cv_velocity_nees_over_95_pct"] < 12.0
    assert overconfident["cv_velocity_nees_median"] == pytest.approx(9.0 * honest["cv_velocity_nees_median"])
    assert overconfident["cv_velocity_nees_over_95_pct"] > 50.0
    # without the covariance columns (tracks from elsewhere) the figures are None, the rest is scored
    plain = table1.velocity_errors(trk, truth, mapping, "moving-uav", 1)
    assert plain["cv_velocity_nees_median"] is None and plain["cv_median_velocity_error_px_s"] > 0
    # a covariance that is not positive definite is no evidence either way
    assert np.isnan(table1.velocity_nees(np.array([[1.0, 1.0]]), np.array([[[1.0, 2.0], [2.0, 1.0]]]))).all()
    md = table1.markdown({"presets": {"moving-uav": {"velocity": honest}}, "combined": {}, "paper": {},
                          "settings": {"seed": 1, "frames": None, "camera_motion": False, "min_score": 0.0,
                                       "detections": "given"}})
    assert f"{honest['cv_velocity_nees_median']:.2f} / {honest['cv_velocity_nees_over_95_pct']:.2f}" in md


def test_offline_tracks_are_the_smoother_s_at_the_online_rows(tmp_path):
    """static-1, 300 frames (10 s) at seed 0, the same detections online and offline: the same (frame, id) rows
    and association, the states from the whole sequence.  Measured, median speed / heading error of the moving
    vessels: 0.71 % / 0.34 deg online, 0.33 % / 0.16 deg offline; of the constant-velocity ones 0.49 % /
    0.29 deg and 0.26 % / 0.14 deg; asserted: each under two thirds of the online one."""
    import harborwatch as hw

    sdir = hw.simulate("static-1", tmp_path / "s", seed=0, frames=300, progress=False)
    on, truth, info_on = table1.track_scenario(sdir, "static-1", 0)
    off, _, info_off = table1.track_scenario(sdir, "static-1", 0, offline=True)
    assert info_on["offline"] is False and info_off["offline"] is True
    assert list(off.columns) == list(on.columns)
    pd.testing.assert_frame_equal(off[["frame", "time", "id", "class", "score"]], on[["frame", "time", "id", "class",
                                                                                       "score"]])
    assert not np.allclose(off[["vx", "vy"]].to_numpy(), on[["vx", "vy"]].to_numpy())
    assert (off["var_vx"] > 0).all() and (off["var_vy"] > 0).all()

    from harborwatch.eval.mot import mot_metrics

    def errors(tracks):
        mapping = mot_metrics(tracks, truth, name="static-1", frames=range(info_on["frames"])).mapping
        v = table1.velocity_errors(tracks, truth, mapping, "static-1", 0)
        return np.array([v[k] for k in ("median_speed_error_pct", "median_heading_error_deg",
                                        "cv_median_speed_error_pct", "cv_median_heading_error_deg")])

    e_on, e_off = errors(on), errors(off)
    print(f"online {e_on.round(2)}, offline {e_off.round(2)}")
    assert np.all(e_off < 2 / 3 * e_on)


# ------------------------------------------------------------------ --cmc-tilt sizes
def test_size_tilt_two_passes_give_the_fitted_tilt(tmp_path, monkeypatch):
    """moving-uav at seed 0, 120 frames: the first pass keeps the vessels' whole boxes and hulls and fits the
    tilt on them; the second pass is given it when worth giving.  4 s of a flying drone leave it undetermined
    at the default bound (measured: (10.18, -2.64) deg against the true (7.59, -3.85), standard errors 1.48 /
    1.09 deg; the view swept 100 px); with the bounds lifted the second pass runs with the fitted tilt, as the
    telemetry's would.  The whole 20 s of the ten moving-uav seeds fit it to within 1.4 deg where given (README)."""
    import harborwatch as hw
    from harborwatch.sim import build_scenario
    from harborwatch.track import size_tilt

    sdir = hw.simulate("moving-uav", tmp_path / "s", seed=0, frames=120, progress=False)
    _, _, info = table1.track_scenario(sdir, "moving-uav", 0, cmc_tilt="sizes")
    assert info["cmc_tilt"] == "sizes" and info["size_tilt_boxes"] > 100 and info["view_sweep_px"] > 50
    se = info["size_tilt_stderr_deg"]
    assert info["cmc_tilt_deg"] is None and max(se) > size_tilt.MAX_STDERR_DEG
    assert "standard errors" in info["size_tilt_not_given"]
    true = np.degrees(build_scenario("moving-uav", seed=0).camera.path.pose0[4:6])
    assert np.abs(np.array(info["size_tilt_deg"]) - true).max() < 3 * max(se) + 0.5
    monkeypatch.setattr(size_tilt, "MAX_STDERR_DEG", 90.0)
    monkeypatch.setattr(size_tilt, "MIN_VIEW_SWEEP", 0.0)
    tracks, _, given = table1.track_scenario(sdir, "moving-uav", 0, cmc_tilt="sizes")
    assert given["cmc_tilt_deg"] == given["size_tilt_deg"] == info["size_tilt_deg"]
    assert "size_tilt_not_given" not in given
    _, _, est = table1.track_scenario(sdir, "moving-uav", 0)
    assert given["cmc"]["median_px"] != est["cmc"]["median_px"]          # the second pass ran with it
    assert len(tracks) and json.dumps(given)
    with pytest.raises(ValueError, match="camera-motion compensation"):
        table1.track_scenario(sdir, "moving-uav", 0, cmc=False, cmc_tilt="sizes")


def test_size_tilt_settings_without_enough_boxes(tmp_path):
    from harborwatch.track import Tracker

    params: dict = {}
    first = Tracker(record_sizes=True)
    first.update(None, 0.0, image_size=(1280, 720))
    rec = table1.size_tilt_settings(first, params)
    assert rec["cmc_tilt_deg"] is None and "too few boxes" in rec["size_tilt_error"] and params == {}
