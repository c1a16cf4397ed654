"""A model file carries its own operating point; a file without one runs uncalibrated; a damaged one is refused."""

import json
import shutil

import numpy as np
import pytest

from harborwatch.detect import DEFAULT_MODEL, Detector, ModelError
from harborwatch.detect.calibration import (FALLBACK_SCORE_THRESHOLD, METADATA_KEY, parse_calibration,
                                            read_calibration)


@pytest.mark.parametrize("text, msg", [
    ("[1, 2]", "JSON object"), ("{nope", "not JSON"), ('{"box_scale": [1.0]}', "box_scale"),
    ('{"box_scale_tiled": [1.0, -0.5]}', "box_scale_tiled"), ('{"box_scale": [1.0, NaN]}', "box_scale"),
    ('{"score_threshold": 1.5}', "score_threshold"), ('{"n_init": 0}', "n_init"), ('{"n_init": 2.5}', "n_init"),
    ('{"n_init": true}', "n_init"), ('{"score_threshold": true}', "score_threshold"),
    ('{"min_area": -3}', "min_area"), ('{"min_area": "big"}', "min_area"),
    ('{"box_scale_tiled": [1, 1], "scale": 0}', "scale"), ('{"box_scale_tiled": [1, 1], "scale": "full"}', "scale"),
    ('{"scale": 1.0}', "box_scale_tiled"), ('{"box_margin": [1.0, -2]}', "box_margin"),
    ('{"box_margin_tiled": [3]}', "box_margin_tiled"), ('{"box_margin": [1, "x"]}', "box_margin"),
    ('{"min_aspect": 0.5}', "min_aspect"), ('{"min_aspect": "long"}', "min_aspect"), ('{"min_aspect": true}', "min_aspect"),
    ('{"score_threshold": 0.8, "low_score": 0.6, "low_n_init": 0}', "low_n_init"),
    ('{"score_threshold": 0.8, "low_score": 0.6, "low_n_init": 7.5}', "low_n_init"),
    ('{"score_threshold": 0.8, "low_score": 0.6, "low_n_init": true}', "low_n_init"),
    ('{"n_init": 5, "score_threshold": 0.8, "low_score": 0.6, "low_n_init": 4}', "not below n_init"),
    ('{"low_n_init": 10}', "needs the low_score"), ('{"merge_px": -1}', "merge_px"), ('{"merge_px": 2.5}', "merge_px"),
    ('{"merge_px": true}', "merge_px"), ('{"tentative_max_age_s": -0.1}', "tentative_max_age_s"),
    ('{"tentative_max_age_s": 3.5}', "tentative_max_age_s"), ('{"tentative_max_age_s": "0.2"}', "tentative_max_age_s"),
    ('{"tentative_max_age_s": true}', "tentative_max_age_s"), ('{"tentative_max_age_s": NaN}', "tentative_max_age_s"),
    ('{"confirm_first_frame": 1}', "confirm_first_frame"), ('{"confirm_first_frame": "yes"}', "confirm_first_frame"),
    ('{"refine": 1}', "refine"), ('{"refine": "on"}', "refine")])
def test_bad_calibrations_name_their_key(text, msg):
    with pytest.raises(ValueError, match=msg):
        parse_calibration(text)


def test_shipped_model_carries_a_complete_operating_point():
    cal = read_calibration(DEFAULT_MODEL)
    assert set(cal) >= {"box_scale", "score_threshold", "n_init", "chosen_on"}
    det = Detector()
    assert det.calibration == cal and det.score_threshold == cal["score_threshold"]
    assert det.scale == cal.get("scale")                            # tiled at the calibration's scale, if any
    assert det.box_scale == cal["box_scale_tiled" if "scale" in cal else "box_scale"]
    assert Detector(scale=None).box_scale == cal["box_scale"]
    assert Detector(scale=1.0).box_scale == cal.get("box_scale_tiled", (1, 1))
    tiled = "box_margin_tiled" if "scale" in cal else "box_margin"
    assert det.box_margin == cal.get(tiled, (0.0, 0.0)) and Detector(scale=None).box_margin == cal.get("box_margin", (0.0, 0.0))
    # explicit arguments win
    assert Detector(score_threshold=0.3, box_scale=(1, 1)).score_threshold == 0.3


def _copy_with(tmp_path, value):
    onnx = pytest.importorskip("onnx")
    model = onnx.load(str(DEFAULT_MODEL))
    props = [p for p in model.metadata_props if p.key != METADATA_KEY]
    del model.metadata_props[:]
    model.metadata_props.extend(props)
    if value is not None:
        model.metadata_props.add(key=METADATA_KEY, value=value)
    path = tmp_path / "m.onnx"
    onnx.save(model, str(path))
    return path


def test_a_model_without_calibration_runs_raw(tmp_path):
    det = Detector(_copy_with(tmp_path, None))
    assert det.calibration == {} and det.box_scale == (1.0, 1.0)
    assert det.score_threshold == FALLBACK_SCORE_THRESHOLD and Detector(det.path, scale=1.0).box_scale == (1.0, 1.0)
    from harborwatch.detect.calibration import tracker_params

    shipped = Detector().calibration
    assert tracker_params(det) == {} and tracker_params(Detector()) == {
        "n_init": shipped["n_init"], **{k: shipped[k] for k in ("tentative_max_age_s", "confirm_first_frame")
                                        if k in shipped}}


def test_a_damaged_calibration_is_a_model_error(tmp_path):
    with pytest.raises(ModelError, match="calibration.*score_threshold"):
        Detector(_copy_with(tmp_path, json.dumps({"score_threshold": "high"})))


def test_write_calibration_replaces_the_old_one_and_keeps_the_graph(tmp_path):
    pytest.importorskip("onnx")
    from harborwatch.detect.calibration import write_calibration

    path = tmp_path / "m.onnx"
    shutil.copy(DEFAULT_MODEL, path)
    stored = write_calibration(path, {"box_scale": (1.0, 0.75), "score_threshold": 0.7, "n_init": 4})
    assert stored == {"box_scale": (1.0, 0.75), "score_threshold": 0.7, "n_init": 4}
    assert read_calibration(path) == stored                    # replaced, not merged with the shipped one
    image = np.random.default_rng(0).integers(0, 255, (360, 640, 3), dtype=np.uint8)
    a, _ = Detector(path).probabilities(image)
    b, _ = Detector(flip=False).probabilities(image)         # (the copy's calibration has no flip)
    assert np.array_equal(a, b)
    with pytest.raises(ValueError, match="n_init"):
        write_calibration(path, {"n_init": -1})
    assert read_calibration(path) == stored                    # a refused write leaves the file as it was


def test_table1_tune_calibrate_writes_the_sweeps_best_into_the_model(tmp_path):
    pytest.importorskip("onnx")
    from harborwatch.detect.calibration import write_calibration
    from harborwatch.eval.table1_tune import calibrate

    path = tmp_path / "m.onnx"
    shutil.copy(DEFAULT_MODEL, path)
    write_calibration(path, {**read_calibration(path), "box_scale_tiled": (0.9, 0.8)})
    stored = calibrate(path, ((1.05, 0.65), 0.75, 4, 40, None), chosen_on="seeds 1-2")
    assert stored["box_scale"] == (1.05, 0.65) and stored["score_threshold"] == 0.75
    assert stored["n_init"] == 4 and stored["min_area"] == 40 and stored["chosen_on"] == "seeds 1-2"
    assert stored["box_scale_tiled"] == (0.9, 0.8)                          # other keys kept
    det = Detector(path)
    assert (det.box_scale, det.score_threshold, det.min_area) == ((1.05, 0.65), 0.75, 40)
    assert "low_score" not in stored and det.low_score is None
    # a tiled sweep stores its input scale with the tiled box scale and its operating point: a Detector then
    # runs tiled at that scale by default; scale=None still letterboxes, with the letterboxed box scale
    again = calibrate(path, ((0.9, 0.85), 0.5, 3, 12, 0.4), scale=0.75)
    assert again["box_scale_tiled"] == (0.9, 0.85) and again["scale"] == 0.75
    assert again["box_scale"] == (1.05, 0.65) and again["score_threshold"] == 0.5 and again["low_score"] == 0.4
    tiled = Detector(path)
    assert (tiled.scale, tiled.box_scale, tiled.score_threshold) == (0.75, (0.9, 0.85), 0.5)
    assert (Detector(path, scale=None).scale, Detector(path, scale=None).box_scale) == (None, (1.05, 0.65))
    assert Detector(path, scale=1.0).scale == 1.0 and Detector(path, tiles=(2, 2)).scale == 0.75   # tiles keep it
    with pytest.raises(ValueError, match="scale"):
        Detector(path, scale="auto")
    assert "scale" not in calibrate(path, ((1.05, 0.65), 0.75, 4, 40, None))       # a letterboxed sweep: off
    # the sweep's detections were cached merging small parts: the setting goes with the operating point
    assert calibrate(path, ((1.05, 0.65), 0.75, 4, 40, None), merge_px=120)["merge_px"] == 120
    assert Detector(path).merge_px == 120 and Detector(path, merge_px=0).merge_px == 0
    assert "merge_px" not in calibrate(path, ((1.05, 0.65), 0.75, 4, 40, None))
    assert Detector(path).merge_px == 0
    for bad in (-1, 2.5, True, "100"):
        with pytest.raises(ValueError, match="merge_px"):
            Detector(path, merge_px=bad)
    assert Detector(path).scale is None
    # a box calibration with margins stores them beside the factors, for the input it was chosen at; one
    # without margins removes them again
    m = calibrate(path, ((1.0, 1.0, 3.0, 4.5), 0.85, 4, 100, None), scale=1.0)
    assert m["box_scale_tiled"] == (1.0, 1.0) and m["box_margin_tiled"] == (3.0, 4.5) and "box_margin" not in m
    assert (Detector(path).box_scale, Detector(path).box_margin) == ((1.0, 1.0), (3.0, 4.5))
    assert Detector(path, scale=None).box_margin == (0.0, 0.0)              # the letterboxed input has none
    assert Detector(path, box_scale=(1.0, 1.0)).box_margin == (0.0, 0.0)    # explicit box_scale: raw boxes
    assert Detector(path, box_margin=(1, 2)).box_margin == (1.0, 2.0)
    # a bleed is network px: tiled at half the calibrated scale, a frame px holds half as many of them
    assert Detector(path, scale=0.5).box_margin == (6.0, 9.0)
    for bad in ((1.0, -1.0), (1.0,), (np.nan, 0), "wide"):
        with pytest.raises(ValueError, match="box_margin"):
            Detector(path, box_margin=bad)
    assert "box_margin_tiled" not in calibrate(path, ((0.9, 0.8, 0.0, 0.0), 0.85, 4, 100, None), scale=1.0)
    # --calibrate-box: only the box calibration of one input, the rest kept
    from harborwatch.eval.table1_tune import calibrate_box

    before = read_calibration(path)
    boxed = calibrate_box(path, (1.0, 1.0, 2.0, 5.0), None)
    assert boxed["box_scale"] == (1.0, 1.0) and boxed["box_margin"] == (2.0, 5.0)
    assert {k: v for k, v in boxed.items() if k not in ("box_scale", "box_margin")} == \
        {k: v for k, v in before.items() if k not in ("box_scale", "box_margin")}
    assert Detector(path, scale=None).box_margin == (2.0, 5.0)
    # a second stage is written, and removed again by a best without one
    assert calibrate(path, ((1.0, 0.8), 0.8, 5, 12, 0.6))["low_score"] == 0.6
    assert "low_score" not in calibrate(path, ((1.0, 0.8), 0.8, 5, 12, None))
    # a minimum aspect is written with the rest, read by the detector, and removed by a best without one (1)
    asp = calibrate(path, ((1.0, 0.8), 0.8, 5, 12, None, 2.2))
    assert asp["min_aspect"] == 2.2 and Detector(path).min_aspect == 2.2 and Detector(path, min_aspect=1).min_aspect == 1
    assert "min_aspect" not in calibrate(path, ((1.0, 0.8), 0.8, 5, 12, None, 1.0)) and Detector(path).min_aspect == 1
    assert "min_aspect" not in calibrate(path, ((1.0, 0.8), 0.8, 5, 12, None, None))
    # track births by the second stage: written with a floor, removed by a best without them or without a floor
    assert calibrate(path, ((1.0, 0.8), 0.8, 5, 12, 0.6, 2.2, 10))["low_n_init"] == 10
    assert "low_n_init" not in calibrate(path, ((1.0, 0.8), 0.8, 5, 12, 0.6, 2.2, None))
    assert "low_n_init" not in calibrate(path, ((1.0, 0.8), 0.8, 5, 12, None, 2.2, 10))
    assert "low_n_init" not in calibrate(path, ((1.0, 0.8), 0.8, 5, 12, 0.6, 2.2))
    # a tentative track's gap tolerance: written when above 0, read back for the tracker, removed by 0 or absence
    aged = calibrate(path, ((1.0, 0.8), 0.8, 5, 12, 0.6, 2.2, 10, 0.2))
    assert aged["tentative_max_age_s"] == 0.2 and Detector(path).calibration["tentative_max_age_s"] == 0.2
    assert "tentative_max_age_s" not in calibrate(path, ((1.0, 0.8), 0.8, 5, 12, 0.6, 2.2, 10, 0.0))
    calibrate(path, ((1.0, 0.8), 0.8, 5, 12, 0.6, 2.2, 10, 0.3))
    assert "tentative_max_age_s" not in calibrate(path, ((1.0, 0.8), 0.8, 5, 12, 0.6, 2.2, 10))
    # the tracker's first-frame rule the sweep scored with: stored when on, removed when off
    assert calibrate(path, ((1.0, 0.8), 0.8, 5, 12, 0.6), confirm_first_frame=True)["confirm_first_frame"] is True
    assert "confirm_first_frame" not in calibrate(path, ((1.0, 0.8), 0.8, 5, 12, 0.6))
    for bad in (0.9, 25, np.nan, "x"):
        with pytest.raises(ValueError, match="min_aspect"):
            Detector(path, min_aspect=bad)
    # a sweep of the refined boxes (--refine): the file's box calibration and aspect limit are kept (the sweep's
    # configurations hold (1, 1) and 1), refine is stored and a Detector runs the refiner by default
    calibrate(path, ((1.0, 1.0, 2.5, 4.0), 0.85, 3, 100, 0.8, 2.4, 10), scale=1.0)
    ref = calibrate(path, ((1.0, 1.0), 0.8, 4, 100, 0.75, 1.0, 12), scale=1.0, refine=True)
    assert ref["refine"] is True and ref["box_margin_tiled"] == (2.5, 4.0) and ref["min_aspect"] == 2.4
    assert (ref["score_threshold"], ref["n_init"], ref["low_score"], ref["low_n_init"]) == (0.8, 4, 0.75, 12)
    det = Detector(path)
    assert det.refiner is not None and det.box_margin == (2.5, 4.0) and det.min_aspect == 2.4
    assert Detector(path, refine=False).refiner is None
    assert "refine" not in calibrate(path, ((1.0, 1.0, 2.5, 4.0), 0.85, 3, 100, 0.8, 2.4, 10), scale=1.0)
    assert Detector(path).refiner is None


def test_low_score_second_stage_from_the_calibration(tmp_path):
    """``low_score`` in the calibration: off in a plain Detector; use_second_stage makes the detector also
    return the instances in [low_score, threshold) (the ones at or above it unchanged) and the tracker
    parameters carry it."""
    pytest.importorskip("onnx")
    from harborwatch.detect.calibration import tracker_params, use_second_stage, write_calibration
    from harborwatch.detect.data import HELDOUT_SEED0, render_samples

    path = tmp_path / "m.onnx"
    shutil.copy(DEFAULT_MODEL, path)
    cal = {k: v for k, v in read_calibration(path).items()          # the second stage's keys alone
           if k not in ("low_n_init", "tentative_max_age_s", "confirm_first_frame")}
    write_calibration(path, {**cal, "score_threshold": 0.85, "low_score": 0.5})
    image = render_samples([("static-2", HELDOUT_SEED0 + 7, {})], 1, seed=3, progress=False, full=True)[0][0]
    plain = Detector(path)
    assert plain.low_score is None and "low_score" not in tracker_params(plain)
    hi = plain(image)
    both = use_second_stage(Detector(path))(image)
    assert both.scores.min() >= 0.5 and (both.scores < 0.85).any()      # a marina gives some under 0.85
    assert np.allclose(np.sort(both.scores[both.scores >= 0.85]), np.sort(hi.scores))
    assert tracker_params(use_second_stage(Detector(path))) == {"n_init": read_calibration(path)["n_init"],
                                                                "low_score": 0.5}
    # track births by the second stage (low_n_init) travel with it, and only with it
    write_calibration(path, {**read_calibration(path), "low_n_init": 12})
    assert tracker_params(use_second_stage(Detector(path)))["low_n_init"] == 12
    assert tracker_params(Detector(path)) == {"n_init": read_calibration(path)["n_init"]}
    from harborwatch.track import Tracker

    Tracker(**tracker_params(use_second_stage(Detector(path))), min_score=0.85)     # a valid tracker setting
    # a threshold given at or under the floor leaves no second stage; an explicit floor is kept
    assert use_second_stage(Detector(path, score_threshold=0.5)).low_score is None
    assert use_second_stage(Detector(path, low_score=0.6)).low_score == 0.6
    lowered = Detector(path, low_score=0.6)
    lowered.score_threshold = 0.4                  # changed after the floor: nothing in [0.4, 0.6) is lost
    assert lowered._floor == 0.4 and "low_score" not in tracker_params(lowered)
    for bad in ({"score_threshold": 0.6, "low_score": 0.7}, {"low_score": 1.5}):
        with pytest.raises(ValueError, match="low_score"):
            write_calibration(path, bad)
    with pytest.raises(ValueError, match="low_score"):
        Detector(path, low_score=float("nan"))


def test_a_tuning_folder_cached_by_another_model_is_refused(tmp_path):
    from harborwatch.eval.table1_tune import check_cache_model, model_fingerprint

    # as the tuner caches (no --detector-flip, no --refine: neither, whatever the file's calibration says)
    shipped = Detector(score_threshold=0.3, box_scale=(1, 1), scale=None, min_area=12, flip=False, refine=False)
    check_cache_model(tmp_path, shipped)                     # first use: recorded
    check_cache_model(tmp_path, shipped)                     # same network: fine
    # the calibration written into the file does not change the fingerprint, other weights or settings do
    (tmp_path / "a").mkdir()
    bare = _copy_with(tmp_path / "a", None)
    assert model_fingerprint(Detector(bare, score_threshold=0.3, box_scale=(1, 1), min_area=12)) == \
        model_fingerprint(shipped)
    # (the bare copy letterboxes: it has no calibrated scale; a calibrated tiled scale is a setting of its own)
    assert Detector(bare).scale is None
    with pytest.raises(ValueError, match="another model"):
        check_cache_model(tmp_path, Detector(score_threshold=0.3, scale=1.0, flip=False, refine=False))
    with pytest.raises(ValueError, match="another model"):        # the flip changes the detections too
        check_cache_model(tmp_path, Detector(score_threshold=0.3, box_scale=(1, 1), scale=None, min_area=12,
                                             flip="boxes"))
    with pytest.raises(ValueError, match="another model"):        # merging small parts changes the detections
        check_cache_model(tmp_path, Detector(score_threshold=0.3, box_scale=(1, 1), scale=None, min_area=12,
                                             merge_px=100, flip=False, refine=False))
    with pytest.raises(ValueError, match="another model"):        # so do refined boxes (table1_tune --refine)
        check_cache_model(tmp_path, Detector(score_threshold=0.3, box_scale=(1, 1), scale=None, min_area=12,
                                             flip=False, refine=True))
    stale = tmp_path / "old"
    (stale / "static-1-s1").mkdir(parents=True)
    (stale / "static-1-s1" / "detections.csv").write_text("frame\n")
    with pytest.raises(ValueError, match="unrecorded"):
        check_cache_model(stale, shipped)


def test_tracking_settings_ready_a_detector_for_the_tracker():
    from harborwatch.detect.calibration import tracking_settings

    det = Detector()
    cal = det.calibration
    assert det.low_score is None                        # detections alone: no second stage
    got = tracking_settings(det)
    want = {"min_score": cal["score_threshold"], "n_init": cal["n_init"]}
    if "low_score" in cal:
        want["low_score"] = cal["low_score"]
        if "low_n_init" in cal:
            want["low_n_init"] = cal["low_n_init"]
    for key in ("tentative_max_age_s", "confirm_first_frame"):
        if key in cal:
            want[key] = cal[key]
    assert got == want and det.low_score == cal.get("low_score")


def test_tentative_max_age_from_the_calibration_reaches_the_tracker():
    from harborwatch.detect.calibration import tracker_params
    from harborwatch.track import Tracker

    class D:
        calibration = parse_calibration('{"n_init": 3, "score_threshold": 0.85, "low_score": 0.7, '
                                        '"low_n_init": 20, "tentative_max_age_s": 0.2, "confirm_first_frame": true}')
        low_score, score_threshold = 0.7, 0.85

    got = tracker_params(D())
    assert got == {"n_init": 3, "low_score": 0.7, "low_n_init": 20, "tentative_max_age_s": 0.2,
                   "confirm_first_frame": True}
    trk = Tracker(min_score=0.85, **got)
    assert trk.params.tentative_max_age_s == 0.2 and trk.params.confirm_first_frame is True
    assert "confirm_first_frame" not in parse_calibration('{"confirm_first_frame": false}')
    assert "tentative_max_age_s" not in parse_calibration('{"tentative_max_age_s": 0}')   # 0: the default
