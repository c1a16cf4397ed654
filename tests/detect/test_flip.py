"""The test-time flip, ``Detector(flip=True)``: the mean of the frame's and its mirror image's probabilities."""

import shutil

import numpy as np
import pytest

from harborwatch.detect import DEFAULT_MODEL, Detector
from harborwatch.detect.calibration import parse_calibration, read_calibration, write_calibration
from harborwatch.detect.data import HELDOUT_SEED0, render_samples


@pytest.fixture(scope="module")
def frame():
    scene = ("random", HELDOUT_SEED0 + 90_011, {"harbor": "marina", "vessels": 5})
    return render_samples([scene], frames_per_scene=1, seed=3, progress=False, full=True)[0][0]


@pytest.mark.parametrize("scale", [None, 1.0])
def test_flip_is_the_mean_of_the_frame_and_its_mirror(frame, scale):
    plain, flipped = Detector(scale=scale, flip=False), Detector(scale=scale, flip=True)
    p, s = plain.probabilities(frame)
    m, _ = plain.probabilities(np.ascontiguousarray(frame[:, ::-1]))
    f, s_f = flipped.probabilities(frame)
    assert s_f == s and f.shape == p.shape and f.dtype == np.float32
    np.testing.assert_allclose(f, (p + m[:, :, ::-1]) / 2, atol=1e-6)
    assert not np.allclose(f, p, atol=1e-3)         # the mirror image's map is not the same map mirrored


def test_flipped_detector_is_mirror_equivariant(frame):
    det = Detector(flip=True, refine=False)         # (the box refiner is a network of its own, not mirror-symmetric)
    f, _ = det.probabilities(frame)
    g, _ = det.probabilities(np.ascontiguousarray(frame[:, ::-1]))
    np.testing.assert_allclose(g[:, :, ::-1], f, atol=1e-6)
    a, b = det(frame), det(np.ascontiguousarray(frame[:, ::-1]))
    assert len(a) == len(b) > 0
    mirrored = b.boxes.copy()
    mirrored[:, 0] = frame.shape[1] - 1 - mirrored[:, 0]
    mirrored[:, 4] = -mirrored[:, 4]
    order_a, order_b = np.argsort(a.boxes[:, 0]), np.argsort(mirrored[:, 0])
    np.testing.assert_allclose(mirrored[order_b, :4], a.boxes[order_a, :4], atol=0.05)


def test_flip_boxes_finds_the_same_instances_with_the_mean_maps_masks(frame):
    """flip="boxes": the instances, scores and classes of the frame's own map; masks from the mean map."""
    kw = dict(min_area=0, nms_iou=1.0, min_aspect=1.0, box_scale=(1.0, 1.0), score_threshold=0.5)
    plain, boxes, mean = Detector(flip=False, **kw), Detector(flip="boxes", **kw), Detector(flip=True, **kw)
    a, b = plain(frame), boxes(frame)
    # the same instances, in the same order, with the same scores and classes; one whose pixels all fall
    # below 0.5 in the mean map has no mask there and is dropped (a speck)
    j = np.searchsorted(-a.scores, -b.scores)
    assert len(a) - 2 <= len(b) <= len(a) and len(b) > 3
    np.testing.assert_array_equal(a.scores[j], b.scores)
    np.testing.assert_array_equal(a.classes[j], b.classes)
    lost = np.setdiff1d(np.arange(len(a)), j)
    assert all(a.masks[i].sum() < 60 for i in lost)
    assert not np.allclose(b.boxes, a.boxes[j], atol=0.05)
    fg_mean = mean.probabilities(frame)[0][1:3].sum(0) > 0.5
    for m, (x, y) in zip(b.masks, b.mask_origins):           # every mask pixel is foreground in the mean map
        ys, xs = np.nonzero(m)
        assert fg_mean[ys + y, xs + x].all()
    np.testing.assert_array_equal(boxes.probabilities(frame)[0], mean.probabilities(frame)[0])


def test_flip_comes_from_the_calibration_and_is_checked(tmp_path):
    assert Detector().flip == read_calibration(DEFAULT_MODEL).get("flip", False)
    assert Detector(flip=False).flip is False
    path = tmp_path / "m.onnx"
    shutil.copy(DEFAULT_MODEL, path)
    write_calibration(path, {**read_calibration(path), "flip": True})
    assert Detector(path).flip is True and Detector(path, flip=False).flip is False
    write_calibration(path, {k: v for k, v in read_calibration(path).items() if k != "flip"})
    assert Detector(path).flip is False and Detector(path, flip=True).flip is True
    assert Detector(path, flip="boxes").flip == "boxes"
    for bad in ("yes", 1, 0.0):
        with pytest.raises(ValueError, match="flip"):
            Detector(path, flip=bad)
    assert parse_calibration('{"flip": true}') == {"flip": True} and parse_calibration('{"flip": false}') == {}
    assert parse_calibration('{"flip": "boxes"}') == {"flip": "boxes"}
    for text in ('{"flip": "on"}', '{"flip": 1}'):
        with pytest.raises(ValueError, match="flip"):
            parse_calibration(text)


def test_a_sweep_cached_with_the_flip_stores_it_with_its_operating_point(tmp_path):
    from harborwatch.eval.table1_tune import calibrate, model_fingerprint

    path = tmp_path / "m.onnx"
    shutil.copy(DEFAULT_MODEL, path)
    best = ((1.0, 1.0, 2.5, 4.0), 0.8, 3, 100, 0.7, 2.4, 20)
    assert calibrate(path, best, scale=1.0, flip=True)["flip"] is True and Detector(path).flip is True
    assert calibrate(path, best, scale=1.0, flip="boxes")["flip"] == "boxes" and Detector(path).flip == "boxes"
    assert "flip" not in calibrate(path, best, scale=1.0) and Detector(path).flip is False
    # a cache made with a flip is not one made without it, nor with the other flip
    prints = {model_fingerprint(Detector(path, flip=f)) for f in (False, True, "boxes")}
    assert len(prints) == 3


def test_a_box_calibration_for_the_other_input_must_match_the_operating_points_flip(tmp_path, capsys):
    """``--calibrate-box`` fits the other input's box margins; the detections it fits them on must be made
    with the flip the operating point was chosen with (none, ``on`` or ``boxes``), else it refuses before
    rendering anything."""
    from harborwatch.eval import table1_tune

    path = tmp_path / "m.onnx"
    shutil.copy(DEFAULT_MODEL, path)
    cal = {k: v for k, v in read_calibration(path).items() if k != "flip"}
    for chosen, asked, said in ((False, ["--detector-flip"], "chosen without --detector-flip"),
                                (False, ["--detector-flip", "boxes"], "chosen without --detector-flip"),
                                (True, [], "chosen with --detector-flip on"),
                                (True, ["--detector-flip", "boxes"], "chosen with --detector-flip on"),
                                ("boxes", [], "chosen with --detector-flip boxes"),
                                ("boxes", ["--detector-flip"], "chosen with --detector-flip boxes")):
        write_calibration(path, {**cal, "flip": chosen} if chosen else cal)
        out = tmp_path / f"o-{chosen}-{len(asked)}"
        assert table1_tune.main(["--out", str(out), "--model", str(path), "--calibrate-box"] + asked) == 2
        assert said in capsys.readouterr().err
        assert not out.exists()                                    # refused before anything is rendered
    # the same flip passes that check (and here stops at the folder's cache of another model)
    for chosen, asked in ((False, []), (True, ["--detector-flip"]), ("boxes", ["--detector-flip", "boxes"])):
        write_calibration(path, {**cal, "flip": chosen} if chosen else cal)
        out = tmp_path / f"ok-{chosen}"
        out.mkdir()
        (out / "cache_model.json").write_text('{"fingerprint": "another", "model": "x.onnx"}')
        assert table1_tune.main(["--out", str(out), "--model", str(path), "--calibrate-box"] + asked) == 1
        assert "another model" in capsys.readouterr().err


def test_the_command_lines_flip_option_maps_to_the_detectors_flip():
    from harborwatch.detect.infer import flip_option

    assert [flip_option(t) for t in ("on", "boxes", "off", None)] == [True, "boxes", False, None]
    with pytest.raises(ValueError, match="--detector-flip"):
        flip_option("yes")
