"""Appearance descriptor: rotated crops, the ONNX Runtime encoder, bad model files."""

from __future__ import annotations

import numpy as np
import pytest

from harborwatch.track.appearance import (
    CROP_SIZE,
    DEFAULT_MODEL,
    AppearanceEncoder,
    ModelError,
    cosine_distance,
    extract_crops,
)
from harborwatch.track.appearance_train import _draw_vessel, _vessel_identity


def _wrap(a: float) -> float:
    return (a + np.pi / 2) % np.pi - np.pi / 2


def _scene(seed: int = 0, angle: float = 0.4):
    rng = np.random.default_rng(seed)
    img = _draw_vessel(_vessel_identity(rng), 90.0, 24.0, angle, 201, rng)
    return img, np.array([[100.0, 100.0, 90.0, 24.0, _wrap(angle)]])


def _same_up_to_turn(a: np.ndarray, b: np.ndarray) -> float:
    """Mean absolute difference of two crops, allowing a 180 degree turn (bow and stern are not told apart)."""
    a, b = a.astype(float), b.astype(float)
    return min(np.abs(a - b).mean(), np.abs(a - b[::-1, ::-1]).mean())


@pytest.mark.parametrize("angle", [0.4, -1.2, 1.5, 0.0])
def test_crop_is_invariant_to_rotating_the_frame_by_90_degrees(angle):
    img, box = _scene(1, angle)
    crop = extract_crops(img, box)[0]
    # np.rot90 turns pixel (x, y) of a W-wide image into (y, W - 1 - x); directions (dx, dy) into (dy, -dx)
    rot = np.ascontiguousarray(np.rot90(img))
    cx, cy, length, beam, a = box[0]
    rbox = np.array([[cy, img.shape[1] - 1 - cx, length, beam, _wrap(a - np.pi / 2)]])
    rcrop = extract_crops(rot, rbox)[0]
    assert rcrop.shape == (*CROP_SIZE, 3)
    assert _same_up_to_turn(crop, rcrop) < 3.0     # up to interpolation, on a 0-255 scale
    # and it is not trivially so: a crop of the wrong orientation differs a lot
    wrong = extract_crops(rot, rbox + [0, 0, 0, 0, np.pi / 2])[0]
    assert _same_up_to_turn(crop, wrong) > 10.0


def test_crop_puts_long_axis_horizontal():
    img = np.zeros((120, 120, 3), np.uint8)
    img[20:100, 50:70] = 255                        # a vertical 80 x 20 bright bar
    crop = extract_crops(img, np.array([[59.5, 59.5, 80.0, 20.0, -np.pi / 2]]), size=(8, 32), margin=0.0)[0]
    assert crop.min() == 255                        # the whole crop lies on the bar


def test_crops_of_bad_and_edge_boxes():
    img = np.full((50, 60, 3), 200, np.uint8)
    boxes = np.array([[np.nan, 10, 10, 5, 0],       # non-finite: black
                      [30, 25, 0, 0, 0],            # zero size: sampled as 1 px, inside: bright
                      [0, 0, 20, 10, 0.3],          # partly outside: padded with black
                      [500, 500, 10, 5, 0]])        # fully outside: black
    crops = extract_crops(img, boxes)
    assert crops.shape == (4, *CROP_SIZE, 3) and crops.dtype == np.uint8
    assert crops[0].max() == 0 and crops[3].max() == 0
    assert crops[1].min() == 200
    assert crops[2].min() == 0 and crops[2].max() == 200
    assert extract_crops(img, np.zeros((0, 5))).shape == (0, *CROP_SIZE, 3)
    with pytest.raises(ValueError, match="uint8"):
        extract_crops(img.astype(np.float32), boxes)


def test_missing_and_damaged_model_files(tmp_path):
    with pytest.raises(ModelError, match="not found"):
        AppearanceEncoder(tmp_path / "none.onnx")
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"\x08\x07this is not an onnx model" * 10)
    with pytest.raises(ModelError, match="cannot be loaded"):
        AppearanceEncoder(bad)
    if DEFAULT_MODEL.is_file():                     # a truncated copy of the real model
        cut = tmp_path / "cut.onnx"
        cut.write_bytes(DEFAULT_MODEL.read_bytes()[:5000])
        with pytest.raises(ModelError, match="cannot be loaded"):
            AppearanceEncoder(cut)


def test_shipped_model_loads_and_embeds():
    enc = AppearanceEncoder()
    img, box = _scene(2)
    emb = enc(img, np.concatenate([box, box + [3, -2, 0, 0, 0.05]]))
    assert emb.shape == (2, 128) and emb.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(emb, axis=1), 1.0, atol=1e-5)
    assert enc(img, np.zeros((0, 5))).shape == (0, 128)
    part = enc(img, np.concatenate([box, [[np.nan, 1, 2, 3, 0]], [[5, 5, 0, 0, 0]]]))
    np.testing.assert_allclose(part[0], emb[0], atol=1e-6)       # batching does not change a descriptor
    assert np.isnan(part[1]).all()                              # no box, no descriptor
    assert np.linalg.norm(part[2]) == pytest.approx(1.0, abs=1e-5)  # a zero-size box still gets one
    d = cosine_distance(emb, emb)
    assert d.shape == (2, 2) and d[0, 0] < 1e-5
