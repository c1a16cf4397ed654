"""A tiny training run end to end: simulated data, 2 steps, ONNX export matching torch, evaluation, card."""

import numpy as np
import pytest

pytest.importorskip("torch")

from harborwatch.detect import Detector  # noqa: E402
from harborwatch.detect.train import TrainConfig, main, run  # noqa: E402


def test_two_step_training_exports_an_onnx_that_matches_torch(tmp_path):
    out = tmp_path / "m" / "tiny.onnx"
    cfg = TrainConfig(out=str(out), seed=3, scenes=2, frames_per_scene=1, steps=2, batch=2, crop=64,
                      heldout_scenes=1, heldout_frames=1)
    info = run(cfg, "test", progress=False)
    assert out.is_file() and out.with_suffix(".md").is_file()
    assert info["steps"] == 2 and info["train_frames"] == 2
    assert info["ort_max_abs_diff"] < 1e-4
    ev = info["heldout"]
    assert ev["frames"] == 1 and ev["truths"] == ev["tp"] + ev["fn"] and ev["truths"] > 0
    card = out.with_suffix(".md").read_text()
    assert "seed 3" in card and "2 Adam steps" in card and "| recall |" in card
    det = Detector(out)
    assert (det.height, det.width) == (384, 640)
    res = det(np.random.default_rng(0).integers(0, 255, (100, 150, 3), dtype=np.uint8))
    assert res.boxes.shape[1] == 5


@pytest.mark.parametrize("args, msg", [(["--crop", "50"], "--crop"), (["--steps", "0"], "--steps"),
                                       (["--seed", "-1"], "--seed")])
def test_bad_arguments_are_one_line_errors(args, msg, capsys):
    with pytest.raises(SystemExit) as e:
        main(args)
    assert e.value.code == 2 and msg in capsys.readouterr().err
