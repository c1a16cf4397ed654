"""Detector inference backends: OpenVINO gives ONNX Runtime's probabilities (float32) or close to them
(bfloat16), the same vessels, and a clear error when it is missing or the name is wrong."""

import sys

import numpy as np
import pytest

from harborwatch.detect import Detector, ModelError
from harborwatch.detect.backends import BACKENDS
from harborwatch.detect.data import HELDOUT_SEED0, render_samples
from harborwatch.geometry import rotated_iou


@pytest.fixture(scope="module")
def frame():
    scenes = [("random", HELDOUT_SEED0 + 90_011, {"harbor": "marina", "moored": 5, "vessels": 4, "gsd": 0.25})]
    return render_samples(scenes, frames_per_scene=1, seed=2, progress=False, full=True)[0][0]


@pytest.fixture(scope="module")
def reference(frame):
    det = Detector(scale=None, score_threshold=0.65)
    return det.probabilities(frame)[0], det(frame)


def _matched(a, b, iou: float) -> int:
    """Boxes of ``a`` with a box of ``b`` at rotated IoU >= ``iou``."""
    if len(a) == 0 or len(b) == 0:
        return 0
    return int((rotated_iou(a.boxes, b.boxes).max(axis=1) >= iou).sum())


def test_openvino_float32_matches_onnxruntime(frame, reference):
    probs_ref, det_ref = reference
    det = Detector(scale=None, score_threshold=0.65, backend="openvino")
    probs = det.probabilities(frame)[0]
    assert probs.shape == probs_ref.shape and probs.dtype == np.float32
    assert np.abs(probs - probs_ref).max() < 1e-4
    found = det(frame)
    assert len(det_ref) >= 3
    assert len(found) == len(det_ref) and _matched(found, det_ref, 0.99) == len(det_ref)



def test_openvino_runner_hands_out_its_own_arrays():
    # a full-size input (no crop copies it downstream): the first result must survive the second call
    from harborwatch.detect.backends import make_runner
    from harborwatch.detect.infer import DEFAULT_MODEL

    det = Detector(scale=None)
    run = make_runner("openvino", DEFAULT_MODEL.read_bytes(), det.session, det.input_name, 2)
    rng = np.random.default_rng(0)
    x1 = rng.integers(0, 255, (1, det.height, det.width, 3), dtype=np.uint8)
    first = run(x1)
    kept = first.copy()
    second = run(np.ascontiguousarray(x1[:, ::-1]))
    assert not np.array_equal(second, kept)                  # a different input: a different output
    np.testing.assert_array_equal(first, kept)


def test_openvino_bf16_stays_close(frame, reference):
    probs_ref, det_ref = reference
    det = Detector(scale=None, score_threshold=0.65, backend="openvino-bf16")
    probs = det.probabilities(frame)[0]
    # bfloat16 keeps 8 bits of mantissa: probabilities move by up to a few 0.01, the labels barely
    assert np.abs(probs - probs_ref).mean() < 0.01
    assert (probs[:3].argmax(0) == probs_ref[:3].argmax(0)).mean() > 0.99
    # the same vessels (measured: all 10, 8 of them at IoU > 0.96; a 20 x 12 px craft moves to IoU 0.57)
    found = det(frame)
    assert _matched(found, det_ref, 0.5) >= len(det_ref) - 1
    assert len(found) <= len(det_ref) + 1


def test_unknown_backend_is_a_value_error():
    with pytest.raises(ValueError, match="backend must be one of"):
        Detector(backend="tensorrt")
    with pytest.raises(ValueError, match="backend must be one of"):
        Detector(model="/nonexistent/model.onnx", backend="tensorrt")     # the name is checked first
    assert BACKENDS[0] == "onnxruntime"


def test_missing_openvino_is_a_model_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "openvino", None)       # import openvino now raises ImportError
    with pytest.raises(ModelError, match="pip install openvino"):
        Detector(backend="openvino")
    Detector()                                               # the default backend needs no OpenVINO
