"""The box refiner's training script: a small run writes a model the runtime loads, and its card."""

import numpy as np
import pytest

from harborwatch.detect.refine import BoxRefiner, encode
from harborwatch.detect.refine_train import TrainConfig, main, offset_errors, perturb, px_errors, run

pytest.importorskip("torch")
pytest.importorskip("onnx")


def test_perturbations_spread_as_documented():
    rng = np.random.default_rng(0)
    truth = np.tile([[300.0, 200, 40, 10, 0.2]], (20000, 1))
    moved = perturb(truth, rng)
    t = encode(moved, truth)
    e = np.array([np.cos(0.2), np.sin(0.2)])
    along = (moved[:, :2] - truth[:, :2]) @ e
    # 80 % at sigma, 20 % at 2.5 sigma: std = sigma * sqrt(0.8 + 0.2 * 6.25)
    k = np.sqrt(0.8 + 0.2 * 6.25)
    assert np.std(along) == pytest.approx(k * (0.6 + 0.03 * 40), rel=0.05)
    assert np.std(np.log(moved[:, 2] / 40)) == pytest.approx(k * 0.07, rel=0.05)
    assert np.degrees(np.std(t[:, 4])) == pytest.approx(k * 2.5, rel=0.05)


def test_offset_and_px_errors():
    target = np.array([[0.1, -0.05, 0.0, np.log(1.25), 0.01]])
    errs = offset_errors(np.zeros((1, 5)), target)
    assert errs["along"] == pytest.approx((0.1, 0.1)) and errs["log_beam"][1] == pytest.approx(np.log(1.25))
    px = px_errors(target.copy(), target, np.array([[40.0, 10.0]]))
    assert all(e == pytest.approx(0.0, abs=1e-12) for e, _ in px)
    # the moved box is 10 / 1.25 = 8 px wide: left as it is, its beam is 2 px off
    assert px_errors(np.zeros((1, 5)), target, np.array([[40.0, 10.0]]))[3] == pytest.approx((2.0, 2.0))


def test_a_small_run_writes_a_loadable_model_and_card(tmp_path):
    out = tmp_path / "r.onnx"
    cfg = TrainConfig(out=str(out), scenes=3, frames_per_scene=1, test_scenes=2, steps=15, batch=16, jobs=1, seed=23)
    res = run(cfg, command="test", progress=False)
    assert res["hist"]["steps"] == 15 and res["max_diff"] < 1e-4
    ref = BoxRefiner(out)
    assert ref.info["kind"] == "box_refiner"
    card = out.with_suffix(".md").read_text()
    assert "Held-out error" in card and "python -m harborwatch.detect.refine_train" not in card   # the given command
    assert "    test" in card and any(f"| {c} |" in card for c in ("large", "ferry", "tug", "small"))
    img = np.zeros((100, 160, 3), np.uint8)
    assert ref(img, np.array([[80.0, 50, 30, 8, 0.1]])).shape == (1, 5)


def test_cli_refuses_bad_counts(capsys):
    assert main(["--scenes", "0"]) == 2 and "--scenes" in capsys.readouterr().err
