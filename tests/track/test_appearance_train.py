"""A tiny training run (2 steps, synthetic crops) exports an ONNX model that ONNX Runtime runs like torch."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("onnx")

from harborwatch.track.appearance import AppearanceEncoder  # noqa: E402
from harborwatch.track.appearance_train import (  # noqa: E402
    TrainConfig,
    embed,
    evaluate_model,
    main,
    retrieval_metrics,
    run,
    synthetic_crops,
)


def test_tiny_training_run_exports_matching_onnx(tmp_path):
    out = tmp_path / "tiny.onnx"
    res = run(TrainConfig(out=str(out), source="synthetic", scenes=1, test_scenes=1, max_steps=2, batch=16,
                          card=False, progress=False))
    assert out.is_file() and res["history"]["steps"] == 2
    assert res["onnx_max_abs_diff"] < 1e-4
    enc = AppearanceEncoder(out, threads=1)
    crops = res["test_set"].crops
    got = enc.embed_crops(crops)
    ref = embed(res["net"], crops)
    assert got.shape == (len(crops), 128)
    np.testing.assert_allclose(got, ref, atol=1e-4)
    np.testing.assert_allclose(np.linalg.norm(got, axis=1), 1.0, atol=1e-5)
    assert not (tmp_path / "tiny.md").exists()
    # evaluating the exported file through ONNX Runtime rebuilds the same held-out set and gives the same figures
    ev = evaluate_model(out, TrainConfig(source="synthetic", test_scenes=1, progress=False))
    assert ev["crops"] == len(crops)
    for key in ("rank1", "mAP", "gap"):
        assert ev["heldout"][key] == pytest.approx(res["heldout"][key], abs=1e-4)


def test_training_is_deterministic_given_the_seed(tmp_path):
    cfg = dict(source="synthetic", scenes=1, test_scenes=1, max_steps=2, batch=16, card=False, progress=False)
    a = run(TrainConfig(out=str(tmp_path / "a.onnx"), seed=4, **cfg))
    b = run(TrainConfig(out=str(tmp_path / "b.onnx"), seed=4, **cfg))
    crops = a["test_set"].crops
    np.testing.assert_array_equal(crops, b["test_set"].crops)
    np.testing.assert_allclose(AppearanceEncoder(tmp_path / "a.onnx").embed_crops(crops),
                               AppearanceEncoder(tmp_path / "b.onnx").embed_crops(crops), atol=1e-6)


def test_cli_writes_model_card(tmp_path):
    out = tmp_path / "m.onnx"
    rc = main(["--out", str(out), "--source", "synthetic", "--scenes", "1", "--test-scenes", "1", "--max-steps",
               "2", "--batch", "16", "--seed", "3"])
    assert rc == 0 and out.is_file()
    card = (tmp_path / "m.md").read_text()
    assert "--seed 3" in card and "rank-1" in card and "mAP" in card
    with pytest.raises(SystemExit):
        main(["--out", str(out), "--epochs", "0"])


def test_retrieval_metrics_on_hand_made_embeddings():
    # two vessels, three frames each: perfect descriptors give rank-1 = mAP = 1, random labels do not
    e = np.array([[1, 0], [1, 0], [1, 0], [0, 1], [0, 1], [0, 1]], np.float32)
    lab = np.array([0, 0, 0, 1, 1, 1])
    fr = np.array([0, 1, 2, 0, 1, 2])
    m = retrieval_metrics(e, lab, np.zeros(6, int), fr)
    assert m["rank1"] == 1.0 and m["mAP"] == 1.0 and m["gap"] == pytest.approx(1.0)
    m = retrieval_metrics(e, np.array([0, 1, 0, 1, 0, 1]), np.zeros(6, int), fr)
    assert m["rank1"] < 1.0 and m["gap"] < 0.5
    # only frames >= 2 apart: each vessel's frame 0 and frame 2 see each other, frame 1 has no candidate
    m = retrieval_metrics(e, lab, np.zeros(6, int), fr, min_frame_gap=2)
    assert m["queries"] == 4 and m["rank1"] == 1.0
    # two scenes are never compared with each other
    m = retrieval_metrics(e, lab, np.array([0, 0, 0, 1, 1, 1]), fr)
    assert m["queries"] == 0 and np.isnan(m["rank1"])


def test_synthetic_data_is_deterministic():
    a = synthetic_crops(2, 3, np.random.default_rng(5))
    b = synthetic_crops(2, 3, np.random.default_rng(5))
    assert np.array_equal(a.crops, b.crops) and a.labels.tolist() == [0, 0, 0, 1, 1, 1]
