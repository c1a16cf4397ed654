"""The box refiner (:mod:`harborwatch.detect.refine`): patch geometry, offsets, the shipped model's effect."""

import shutil

import cv2
import numpy as np
import pytest

from harborwatch.detect import Detector, ModelError
from harborwatch.detect.data import HELDOUT_SEED0, render_samples
from harborwatch.detect.refine import (DEFAULT_MODEL, MAX_STEP, PATCH_SIZE, BoxRefiner, RefinerError, decode,
                                       encode, extract_patches, patch_spans, patch_transforms, refinable)
from harborwatch.detect.refine_train import perturb
from harborwatch.geometry import box_corners, rotated_iou_pairs
from harborwatch.sim import build_scenario
from harborwatch.sim.export import frame_truth


def _boxes(rng, n):
    beam = rng.uniform(4, 30, n)
    return np.column_stack([rng.uniform(50, 600, n), rng.uniform(50, 400, n), beam * rng.uniform(2.6, 8, n), beam,
                            rng.uniform(-np.pi / 2, np.pi / 2, n)])


def test_encode_decode_round_trip():
    rng = np.random.default_rng(0)
    truth = _boxes(rng, 200)
    ref = perturb(truth, rng, scale=2.0)
    back = decode(ref, encode(ref, truth))
    np.testing.assert_allclose(back[:, :4], truth[:, :4], atol=1e-9)
    turn = (back[:, 4] - truth[:, 4] + np.pi / 2) % np.pi - np.pi / 2
    np.testing.assert_allclose(turn, 0, atol=1e-9)


def test_encode_swaps_sides_of_a_box_turned_by_more_than_a_quarter():
    ref = np.array([[10.0, 10, 20, 5, 0.0]])
    truth = np.array([[10.0, 10, 20, 5, np.pi / 2 - 0.05]])      # the truth's length lies across the ref
    o = encode(ref, truth)
    assert abs(o[0, 4]) == pytest.approx(0.05) and o[0, 2] == pytest.approx(np.log(5 / 20))
    np.testing.assert_allclose(decode(ref, o)[0, :4], truth[0, :4])


def test_patch_maps_the_box_onto_the_middle_of_the_patch():
    """A bright rotated rectangle drawn into a dark frame: its ends and sides lie where the spans say."""
    box = np.array([[200.0, 150.0, 80.0, 16.0, 0.4]])
    big = np.zeros((300 * 8, 400 * 8), np.uint8)                # drawn 8x finer (pixel centres at 8 x + 3.5)
    cv2.fillPoly(big, [np.round(box_corners(box)[0] * 8 + 3.5).astype(np.int32)], 255)
    img = np.repeat(cv2.resize(big, (400, 300), interpolation=cv2.INTER_AREA)[:, :, None], 3, axis=2)
    patch = extract_patches(img, box)[0, :, :, 0].astype(float) / 255
    h, w = PATCH_SIZE
    along, across = patch_spans(box)
    # fraction of the patch's width / height the box covers, from the mean profile through its middle
    assert patch[h // 2].sum() == pytest.approx(80 / along[0] * w, abs=0.2)
    assert patch[:, w // 2].sum() == pytest.approx(16 / across[0] * h, abs=0.2)
    m = patch_transforms(box)[0]
    np.testing.assert_allclose(m @ [(w - 1) / 2, (h - 1) / 2, 1.0], box[0, :2], atol=1e-9)


def test_refinable_boxes():
    b = np.array([[50.0, 40, 30, 8, 0], [17.0, 40, 30, 8, 0], [50, 40, 250, 8, 0], [50, 40, np.nan, 8, 0],
                  [50, 40, 30, 1.0, 0], [50, 40, 30, 8, 1.2]])
    assert refinable(b, (200, 80)).tolist() == [True, False, False, False, False, True]
    assert refinable(b[2:3] + [100, 0, 0, 0, 0], (400, 80), max_length_px=300).tolist() == [True]
    assert refinable(np.zeros((0, 5)), (10, 10)).shape == (0,)


@pytest.fixture(scope="module")
def scene_frame():
    """A held-out marina frame (never in the refiner's training scenes) with its truth boxes."""
    opts = {"harbor": "marina", "vessels": 8, "moored": 6}
    seed = HELDOUT_SEED0 + 90_021
    (img, labels, _, (preset, s, o, t)), = render_samples([("random", seed, opts)], frames_per_scene=1, seed=4,
                                                          progress=False, full=True)
    tr = frame_truth(build_scenario(preset, seed=s, **o), t, labels)
    keep = (tr.visibility >= 0.95) & refinable(tr.boxes, (img.shape[1], img.shape[0]))
    assert keep.sum() >= 6
    return img, tr.boxes[keep]


def test_shipped_refiner_brings_perturbed_boxes_back_to_the_hulls(scene_frame):
    img, truth = scene_frame
    rng = np.random.default_rng(5)
    truth = np.repeat(truth, 8, axis=0)
    moved = perturb(truth, rng)
    refined = BoxRefiner()(img, moved)
    before, after = rotated_iou_pairs(truth, moved), rotated_iou_pairs(truth, refined)
    # measured: about 0.80 -> 0.90 (models/box_refiner.md has the held-out offsets)
    assert after.mean() > before.mean() + 0.05
    assert np.median(after) > 0.88
    assert (after > before).mean() > 0.75


def test_refiner_leaves_what_it_cannot_refine(scene_frame):
    img, truth = scene_frame
    ref = BoxRefiner()
    weird = np.array([[np.nan, 10, 20, 5, 0], [5.0, 5, 20, 5, 0], [300.0, 300, 0.5, 0.2, 0], [640, 360, 400, 40, 0]])
    out = ref(img, weird)
    np.testing.assert_array_equal(np.isnan(out), np.isnan(weird))
    np.testing.assert_array_equal(out[1:], weird[1:])
    assert ref(img, np.zeros((0, 5))).shape == (0, 5)
    masked = ref(img, truth[:2], mask=np.array([False, True]))
    np.testing.assert_array_equal(masked[0], truth[0])
    assert not np.array_equal(masked[1], truth[1])
    with pytest.raises(ValueError, match="uint8"):
        ref(img.astype(np.float32), truth)


def test_each_pass_is_bounded(scene_frame):
    """On a patch unlike any vessel (noise), one pass moves a box by at most MAX_STEP."""
    rng = np.random.default_rng(1)
    noise = rng.integers(0, 256, (200, 300, 3), dtype=np.uint8)
    box = np.array([[150.0, 100, 40, 10, 0.3]])
    o = BoxRefiner().offsets(noise, box)
    assert o.shape == (1, 5) and np.all(np.abs(o) <= MAX_STEP + 1e-12)


def test_refiner_model_errors(tmp_path):
    with pytest.raises(RefinerError, match="cannot be read"):
        BoxRefiner(tmp_path / "missing.onnx")
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not an onnx file")
    with pytest.raises(RefinerError, match="not a readable ONNX"):
        BoxRefiner(bad)
    foreign = tmp_path / "appearance.onnx"
    shutil.copy(DEFAULT_MODEL.parent / "appearance.onnx", foreign)
    with pytest.raises(RefinerError, match="not a box-refinement model"):
        BoxRefiner(foreign)
    with pytest.raises(ValueError, match="iters"):
        BoxRefiner(iters=0)
    with pytest.raises(ModelError, match="cannot be read"):
        Detector(refine=tmp_path / "missing.onnx")
    with pytest.raises(ValueError, match="refine must be"):
        Detector(refine=3)


def test_detector_refines_the_boxes_it_kept(scene_frame):
    img, _ = scene_frame
    plain, refined = Detector(refine=False), Detector(refine=True)
    assert plain.refiner is None and refined.refiner is not None
    a, b = plain(img), refined(img)
    assert len(a) == len(b) > 3                           # the same detections (the filter ran before)
    np.testing.assert_array_equal(a.scores, b.scores)
    moved = refinable(a.boxes, (img.shape[1], img.shape[0]))
    assert moved.any()
    np.testing.assert_array_equal(b.boxes[~moved], a.boxes[~moved])
    assert (np.abs(b.boxes[moved] - a.boxes[moved]).max(axis=1) > 1e-3).all()
    np.testing.assert_allclose(b.boxes, refined.refiner(img, a.boxes))
    # the hulls follow their boxes: each refined hull's centre of extent moved with its box
    for h, box in zip(b.hulls, b.boxes):
        assert np.linalg.norm(h.mean(axis=0) - box[:2]) < 0.5 * box[2]
