"""`harborwatch run` with the learned detector (the default on plain image folders / videos) and `train`."""

import json

import cv2
import numpy as np
import pandas as pd
import pytest

from harborwatch.cli import MODEL_IS_DEFAULT, MODEL_LABEL, NO_DEFAULT_MESSAGE
from harborwatch.pipeline import TRUTH_NOISE_LABEL
from harborwatch.sim import build_scenario, simulate
from harborwatch.sim.render import Renderer


def test_image_folder_runs_with_the_learned_detector(tmp_path, cli):
    sc = build_scenario("random", seed=777_001, harbor="port", vessels=4, camera="still", gsd=0.3)
    r = Renderer(sc.world, sc.camera, seed=777_001)
    folder = tmp_path / "frames"
    folder.mkdir()
    for k in range(6):
        cv2.imwrite(str(folder / f"f{k:03d}.png"), r.render(k / 5.0, k).image)
    out = tmp_path / "run"
    default = [] if MODEL_IS_DEFAULT else ["--detector", "model"]
    rc, text, err = cli(["run", str(folder), "--fps", "5", "--out", str(out), "--no-video", *default])
    assert rc == 0, err
    assert MODEL_LABEL in text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == 6 and summary["detector"] == MODEL_LABEL
    # the learned model's operating point (its file's calibration, eval.table1_tune), not the truth-noise one
    from harborwatch.detect import Detector

    cal = Detector().calibration
    assert summary["tracker_min_score"] == cal["score_threshold"] and summary["tracker_n_init"] == cal["n_init"]
    assert summary.get("tracker_low_score") == cal.get("low_score")              # its second stage, if any
    tracks = pd.read_csv(out / "tracks.csv")
    assert len(tracks) > 0 and tracks["id"].nunique() >= 2


def test_scenario_folder_keeps_truth_noise_default_and_accepts_model(tmp_path, cli):
    scen = simulate("all-vs-all", tmp_path / "s", seed=0, frames=4, fps=15, width=640, height=360, progress=False)
    rc, text, _ = cli(["run", str(scen), "--out", str(tmp_path / "r1"), "--no-video"])
    assert rc == 0 and TRUTH_NOISE_LABEL in text
    rc, text, _ = cli(["run", str(scen), "--detector", "model", "--out", str(tmp_path / "r2"), "--no-video"])
    assert rc == 0 and MODEL_LABEL in text
    assert json.loads((tmp_path / "r2" / "summary.json").read_text())["detector"] == MODEL_LABEL


def test_default_detector_of_plain_sources(tmp_path, cli):
    folder = tmp_path / "imgs"
    folder.mkdir()
    cv2.imwrite(str(folder / "a.png"), np.full((40, 60, 3), 90, np.uint8))
    rc, text, err = cli(["run", str(folder), "--fps", "5", "--out", str(tmp_path / "r"), "--no-video"])
    if MODEL_IS_DEFAULT:
        assert rc == 0 and MODEL_LABEL in text
    else:
        assert rc == 2 and err.strip() == f"harborwatch: error: {NO_DEFAULT_MESSAGE}"


def test_model_missing_is_a_one_line_error(tmp_path, cli, monkeypatch):
    import harborwatch.detect.infer as infer

    monkeypatch.setattr(infer, "DEFAULT_MODEL", tmp_path / "gone.onnx")
    folder = tmp_path / "imgs"
    folder.mkdir()
    cv2.imwrite(str(folder / "a.png"), np.full((40, 60, 3), 90, np.uint8))
    rc, _, err = cli(["run", str(folder), "--fps", "5", "--out", str(tmp_path / "r"), "--detector", "model"])
    assert rc == 2 and "detector model not found" in err and len(err.strip().splitlines()) == 1


def test_train_subcommand_validates_and_documents(cli):
    rc, _, err = cli(["train", "--crop", "33"])
    assert rc == 2 and "--crop" in err and len(err.strip().splitlines()) == 1
    rc, text, _ = cli(["train", "--help"])
    assert rc == 0 and "--seed" in text and "--out" in text


def test_detector_scale_option_reaches_the_detector(tmp_path, cli):
    """--detector-scale: letterboxed or tiled input for --detector model, recorded in summary.json; bad values
    and other detectors are one-line errors."""
    from harborwatch.detect import Detector

    folder = tmp_path / "imgs"
    folder.mkdir()
    for k in range(2):
        cv2.imwrite(str(folder / f"a{k}.png"), np.full((120, 200, 3), 90, np.uint8))
    base = ["run", str(folder), "--fps", "5", "--no-video", "--detector", "model"]
    for opt, want in (([], Detector().scale), (["--detector-scale", "letterbox"], None),
                      (["--detector-scale", "0.75"], 0.75)):
        out = tmp_path / f"r{len(opt)}{want}"
        rc, _, err = cli(base + ["--out", str(out)] + opt)
        assert rc == 0, err
        assert json.loads((out / "summary.json").read_text())["detector_scale"] == want
    for bad in ("0", "big"):
        rc, _, err = cli(base + ["--out", str(tmp_path / "bad"), "--detector-scale", bad])
        assert rc == 2 and "--detector-scale" in err and len(err.strip().splitlines()) <= 2
    scen = simulate("all-vs-all", tmp_path / "s", seed=0, frames=2, fps=15, width=320, height=180, progress=False)
    rc, _, err = cli(["run", str(scen), "--out", str(tmp_path / "tn"), "--no-video", "--detector-scale", "1"])
    assert rc == 2 and "--detector-scale needs --detector model" in err


def test_detector_min_aspect_option_reaches_the_detector(tmp_path, cli):
    """--detector-min-aspect: the box-aspect filter of --detector model (1: off), recorded in summary.json; bad
    values and other detectors are one-line errors."""
    from harborwatch.detect import Detector

    folder = tmp_path / "imgs"
    folder.mkdir()
    cv2.imwrite(str(folder / "a0.png"), np.full((120, 200, 3), 90, np.uint8))
    base = ["run", str(folder), "--fps", "5", "--no-video", "--detector", "model", "--detector-scale", "letterbox"]
    for opt, want in (([], Detector().min_aspect), (["--detector-min-aspect", "1"], 1.0),
                      (["--detector-min-aspect", "3.5"], 3.5)):
        out = tmp_path / f"r{len(opt)}{want}"
        rc, _, err = cli(base + ["--out", str(out)] + opt)
        assert rc == 0, err
        assert json.loads((out / "summary.json").read_text())["detector_min_aspect"] == want
    for bad in ("0.5", "long", "nan"):
        rc, _, err = cli(base + ["--out", str(tmp_path / "bad"), "--detector-min-aspect", bad])
        assert rc == 2 and "--detector-min-aspect" in err and len(err.strip().splitlines()) <= 2
    scen = simulate("all-vs-all", tmp_path / "s", seed=0, frames=2, fps=15, width=320, height=180, progress=False)
    rc, _, err = cli(["run", str(scen), "--out", str(tmp_path / "tn"), "--no-video", "--detector-min-aspect", "2"])
    assert rc == 2 and "--detector-min-aspect needs --detector model" in err


@pytest.mark.parametrize("option, key, cases", [
    ("--detector-flip", "detector_flip", [("on", True), ("off", False), ("boxes", "boxes")]),
    ("--detector-refine", "detector_refine", [("on", True), ("off", False)])])
def test_detector_flip_and_refine_options_reach_the_detector(tmp_path, cli, option, key, cases):
    """--detector-flip on|boxes|off (the test-time flip) and --detector-refine on|off (the box refiner) of
    --detector model, default the model file's: recorded in summary.json; a bad value or another detector is
    a one-line error."""
    from harborwatch.detect import Detector

    folder = tmp_path / "imgs"
    folder.mkdir()
    cv2.imwrite(str(folder / "a0.png"), np.full((120, 200, 3), 90, np.uint8))
    base = ["run", str(folder), "--fps", "5", "--no-video", "--detector", "model", "--detector-scale", "letterbox"]
    shipped = Detector()
    default = shipped.flip if key == "detector_flip" else shipped.refiner is not None
    for opt, want in [([], default)] + [([option, v], w) for v, w in cases]:
        out = tmp_path / f"r{len(opt)}{want}"
        rc, _, err = cli(base + ["--out", str(out)] + opt)
        assert rc == 0, err
        got = json.loads((out / "summary.json").read_text())[key]
        assert got == want and type(got) is type(want)
    rc, _, err = cli(base + ["--out", str(tmp_path / "bad"), option, "yes"])
    assert rc == 2 and option in err
    scen = simulate("all-vs-all", tmp_path / "s", seed=0, frames=2, fps=15, width=320, height=180, progress=False)
    rc, _, err = cli(["run", str(scen), "--out", str(tmp_path / "tn"), "--no-video", option, "on"])
    assert rc == 2 and f"{option} needs --detector model" in err


def test_detector_backend_option_reaches_the_detector(tmp_path, cli):
    """--detector-backend: recorded in summary.json; an unknown name or another detector is a one-line error."""
    folder = tmp_path / "imgs"
    folder.mkdir()
    # a textured frame, so that the network runs (a uniform one is answered before inference)
    cv2.imwrite(str(folder / "a0.png"), np.random.default_rng(0).integers(0, 255, (120, 200, 3), dtype=np.uint8))
    base = ["run", str(folder), "--fps", "5", "--no-video", "--detector", "model", "--detector-scale", "letterbox"]
    for backend in ("openvino-bf16", None):
        out = tmp_path / f"r-{backend}"
        rc, _, err = cli(base + ["--out", str(out)] + (["--detector-backend", backend] if backend else []))
        assert rc == 0, err
        assert json.loads((out / "summary.json").read_text())["detector_backend"] == (backend or "onnxruntime")
    rc, _, err = cli(base + ["--out", str(tmp_path / "bad"), "--detector-backend", "tensorrt"])
    assert rc == 2 and "--detector-backend" in err and "openvino-bf16" in err and len(err.strip().splitlines()) <= 2
    scen = simulate("all-vs-all", tmp_path / "s", seed=0, frames=2, fps=15, width=320, height=180, progress=False)
    rc, _, err = cli(["run", str(scen), "--out", str(tmp_path / "tn"), "--no-video", "--detector-backend", "openvino"])
    assert rc == 2 and "--detector-backend needs --detector model" in err
