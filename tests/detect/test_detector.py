"""The shipped detector: finds the vessels of fresh held-out renders; bad models, black and odd frames.

Accuracy bounds (measured on the shipped model v9, 2026-12-18, at score threshold 0.65 and its calibrated input,
tiles at full resolution with its box margins, on the 3 FRESH frames below: 28 required vessels, 25 matched at
rotated IoU >= 0.5 — recall 0.89 —, 9 false positives — precision 0.74 —, mask IoU 0.83; letterboxed it gives
22 / 13 / 0.71; v8 gave 24 / 10 / 0.82 tiled with its box factors; v6 gave 19 matched, 28 false positives,
mask IoU 0.76).  The bounds leave room for a few matches flipping
under other ONNX Runtime builds / CPUs (recall 0.75 allows 3 fewer matches of 28) and still fail for a
model no better than v6 (precision 0.40), a broken model (an untrained one scores 0) or a broken instance
extraction / box step.
"""

import numpy as np
import pytest

from harborwatch import Detections
from harborwatch.detect import DEFAULT_MODEL, Detector, ModelError
from harborwatch.detect.data import HELDOUT_SEED0, render_samples
from harborwatch.detect.train import evaluate_detector

RECALL_MIN = 0.75
PRECISION_MIN = 0.55

#: Scene seeds far from the training seeds (< HELDOUT_SEED0) and from the card's held-out seeds.
FRESH = [("random", HELDOUT_SEED0 + 90_001, {"harbor": "marina", "moored": 6, "vessels": 4, "gsd": 0.25}),
         ("random", HELDOUT_SEED0 + 90_002, {"harbor": "port", "vessels": 6, "gsd": 0.35, "collisions": 1}),
         ("static-2", HELDOUT_SEED0 + 90_003, {})]


#: The score threshold the bounds were measured at (the model's calibrated operating point is tuned for
#: tracking, where a higher threshold pays; see models/detector.md).
MEASURED_AT = 0.65


@pytest.fixture(scope="module")
def det():
    return Detector(score_threshold=MEASURED_AT)


def test_shipped_model_is_small_and_documented():
    assert DEFAULT_MODEL.is_file() and DEFAULT_MODEL.stat().st_size < 10e6
    card = DEFAULT_MODEL.with_suffix(".md").read_text()
    assert "seed" in card and "| recall |" in card and "ms per 1280 x 720 frame" in card


def test_shipped_model_finds_the_vessels_of_fresh_frames(det):
    frames = render_samples(FRESH, frames_per_scene=1, seed=5, progress=False, full=True)
    ev = evaluate_detector(det, frames, progress=False)
    assert ev["truths"] >= 10
    # bounds: see the module docstring (measured recall 0.86, precision 0.71)
    assert ev["recall"] >= RECALL_MIN, ev
    assert ev["precision"] >= PRECISION_MIN, ev
    assert ev["mask_iou"] >= 0.7, ev
    # the records are well formed: boxes inside the frame, masks and hulls per detection
    image = frames[0][0]
    res = det(image)
    assert isinstance(res, Detections) and len(res) > 0
    assert len(res.masks) == len(res) == len(res.hulls) == len(res.mask_origins)
    assert (res.boxes[:, 2] >= res.boxes[:, 3]).all() and (res.scores >= 0.5).all()
    assert ((res.boxes[:, 4] >= -np.pi / 2) & (res.boxes[:, 4] < np.pi / 2)).all()
    h, w = image.shape[:2]
    assert ((res.boxes[:, 0] >= 0) & (res.boxes[:, 0] < w) & (res.boxes[:, 1] >= 0) & (res.boxes[:, 1] < h)).all()
    for m, (x0, y0) in zip(res.masks, res.mask_origins):
        assert m.dtype == bool and m.any() and x0 >= 0 and y0 >= 0 and x0 + m.shape[1] <= w and y0 + m.shape[0] <= h


def test_pipeline_call_signature(det):
    import harborwatch as hw

    img = np.zeros((72, 128, 3), np.uint8)
    assert len(det(img, hw.Frame(index=0, time=0.0, image=img))) == 0


@pytest.mark.parametrize("shape", [(720, 1280), (1, 1), (37, 53), (480, 640), (1080, 1920), (900, 300)])
def test_black_and_odd_frames(det, shape):
    black = np.zeros(shape + (3,), np.uint8)
    assert len(det(black)) == 0
    rng = np.random.default_rng(shape[0])
    img = rng.integers(0, 256, shape + (3,), dtype=np.uint8)
    res = det(img)
    assert isinstance(res, Detections)
    if len(res):
        assert np.isfinite(res.boxes).all()
        assert (res.mask_origins[:, 0] + np.array([m.shape[1] for m in res.masks]) <= shape[1]).all()


def test_bad_images(det):
    for bad in (np.zeros((10, 10), np.uint8), np.zeros((10, 10, 3), np.float32), np.zeros((10, 10, 4), np.uint8)):
        with pytest.raises(ValueError, match="H x W x 3 uint8"):
            det(bad)


def test_missing_damaged_and_foreign_model_files(tmp_path):
    with pytest.raises(ModelError, match="not found"):
        Detector(tmp_path / "nope.onnx")
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(np.random.default_rng(0).bytes(5000))
    with pytest.raises(ModelError, match="could not be loaded"):
        Detector(junk)
    empty = tmp_path / "empty.onnx"
    empty.write_bytes(b"")
    with pytest.raises(ModelError):
        Detector(empty)
    cut = tmp_path / "cut.onnx"
    cut.write_bytes(DEFAULT_MODEL.read_bytes()[: DEFAULT_MODEL.stat().st_size // 2])
    with pytest.raises(ModelError):
        Detector(cut)
    foreign = DEFAULT_MODEL.parent / "appearance.onnx"      # a valid ONNX file of another model
    with pytest.raises(ModelError, match="not a vessel segmenter"):
        Detector(foreign)
    with pytest.raises(ModelError):
        Detector(tmp_path)                                   # a folder


@pytest.mark.parametrize("scale, merge_px, part", [(None, 100, 25), (1.0, 100, 100), (None, 0, 0), (1.0, 7, 7)])
def test_merge_px_is_given_to_the_instance_step_in_network_px(monkeypatch, scale, merge_px, part):
    import harborwatch.detect.infer as infer

    seen = []
    real = infer.extract_instances

    def spy(probs, *a, **kw):
        seen.append(kw.get("min_part_px", 0))
        return real(probs, *a, **kw)

    monkeypatch.setattr(infer, "extract_instances", spy)
    d = Detector(scale=scale, merge_px=merge_px)
    img = np.random.default_rng(0).integers(0, 255, (720, 1280, 3), dtype=np.uint8)
    d(img)
    assert seen == [part]          # 1280 x 720 letterboxed is halved: a quarter of the px
