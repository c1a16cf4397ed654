"""The detector's box calibration (post-processing step 6): boxes scaled about their centres, hulls moved
with them, masks, scores and classes untouched; (1, 1) gives the raw rotating-calipers boxes."""

import numpy as np
import pytest

from harborwatch.detect import Detector
from harborwatch.detect.infer import scale_boxes, vessel_shaped


def test_scale_boxes_keeps_centres_and_convention():
    boxes = np.array([[10.0, 5, 20, 10, 0.3], [50.0, 40, 12, 11, -1.2]])
    hull = np.array([[0.0, 0], [20, 10], [5, 5]])
    out, hulls = scale_boxes(boxes, [hull, hull], (1.0, 0.5))
    assert np.allclose(out[:, :2], boxes[:, :2]) and np.allclose(out[:, 2], boxes[:, 2])
    assert np.allclose(out[:, 3], boxes[:, 3] * 0.5) and (out[:, 2] >= out[:, 3]).all()
    assert len(hulls) == 2 and hulls[0].shape == hull.shape
    same, h = scale_boxes(boxes, [hull], (1.0, 1.0))
    assert np.array_equal(same, boxes) and h[0] is hull
    swapped, _ = scale_boxes(np.array([[0.0, 0, 10, 8, 0.0]]), None, (0.5, 1.0))   # beam now longer: renormalised
    assert swapped[0, 2] == 8 and swapped[0, 3] == 5 and swapped[0, 4] == pytest.approx(-np.pi / 2)


def test_box_margins_take_px_off_after_the_factors_never_below_half():
    boxes = np.array([[10.0, 5, 40, 10, 0.3], [50.0, 40, 6, 3, -1.2]])
    out, _ = scale_boxes(boxes, None, (0.5, 1.0), (4.0, 2.0))
    assert np.allclose(out[0, :5], [10, 5, 16, 8, 0.3])                    # 40 * 0.5 - 4, 10 - 2
    assert np.allclose(out[1, 2:4], [1.5, 1.5])                            # both clamped at half of 3 x 3
    same, _ = scale_boxes(boxes, None, (1.0, 1.0), (0.0, 0.0))
    assert np.array_equal(same, boxes)
    # a margin that leaves the beam longer than the length stretches the hull, it does not turn it
    bow = np.array([[-5.0, -3.75], [5.0, 0.0], [-5.0, 3.75]])
    out, (hull,) = scale_boxes(np.array([[0.0, 0, 10, 7.5, 0]]), [bow], (1.0, 1.0), (6.0, 1.5))
    assert np.allclose(out[0, 2:4], [6.0, 5.0]) and abs(abs(out[0, 4]) - np.pi / 2) < 1e-9   # renormalised box
    assert np.allclose(hull, [[-2.5, -3.0], [2.5, 0.0], [-2.5, 3.0]])                       # bow still at +x


def test_detector_applies_the_calibration_after_nms():
    from harborwatch.detect.data import HELDOUT_SEED0, render_samples

    image = render_samples([("static-2", HELDOUT_SEED0 + 90_004, {})], frames_per_scene=1, seed=3,
                           progress=False, full=True)[0][0]
    calibrated = Detector(scale=None, min_aspect=1.0, refine=False)   # the box calibration alone (no aspect filter,
                                                                      # no refiner)
    cal = calibrated.calibration                                                      # the shipped file's own
    assert (calibrated.box_scale, calibrated.box_margin) == (cal["box_scale"], cal.get("box_margin", (0.0, 0.0)))
    assert (calibrated.box_scale, calibrated.box_margin) != ((1.0, 1.0), (0.0, 0.0))
    raw, cal = Detector(box_scale=(1.0, 1.0), scale=None, min_aspect=1.0, refine=False)(image), calibrated(image)
    assert len(raw) == len(cal) > 0
    assert np.array_equal(raw.scores, cal.scores) and np.array_equal(raw.classes, cal.classes)
    assert all(np.array_equal(a, b) for a, b in zip(raw.masks, cal.masks))
    expect, _ = scale_boxes(raw.boxes, None, calibrated.box_scale, calibrated.box_margin)
    assert np.allclose(cal.boxes, expect)
    with pytest.raises(ValueError, match="box_scale"):
        Detector(box_scale=(1.0, 0.0))
    margin = Detector(box_scale=(1.0, 1.0), box_margin=(3.0, 4.0), scale=None, min_aspect=1.0, refine=False)(image)
    assert np.allclose(margin.boxes, scale_boxes(raw.boxes, None, (1.0, 1.0), (3.0, 4.0))[0])


def test_vessel_shaped_keeps_long_boxes_and_those_the_border_cut():
    size = (200, 100)
    boxes = np.array([[100.0, 50, 30, 10, 0.4],     # 3 x its beam
                      [100.0, 50, 20, 10, 1.0],     # exactly 2 x
                      [100.0, 50, 19, 10, 1.0],     # just under
                      [100.0, 50, 14, 12, 0.0],     # squat, in the middle
                      [6.5, 50, 14, 12, 0.0],       # squat, its left end on the border (cut): kept
                      [195.0, 95, 8, 7, 0.3],       # squat, in the bottom-right corner: kept
                      [30.0, 50, 14, 12, 0.0],      # squat, near but not on the border
                      [np.nan, 50, 30, 10, 0.0]])
    assert vessel_shaped(boxes, 2.0, size).tolist() == [True, True, False, False, True, True, False, False]
    assert vessel_shaped(boxes, 1.0, size)[:7].all()                      # 1: every box passes
    assert vessel_shaped(np.zeros((0, 5)), 2.0, size).shape == (0,)
    # the border test reads the boxes given, with the tracker's 3 px: an end 3.5 px inside is not cut
    inside = np.array([[9.5, 50, 13, 11, 0.0], [8.5, 50, 13, 11, 0.0]])      # left ends 3.5 and 2.5 px in
    assert vessel_shaped(inside, 2.0, size).tolist() == [False, True]
    for bad in (0.5, np.nan, 25.0, True):
        with pytest.raises(ValueError, match="min_aspect"):
            vessel_shaped(boxes, bad, size)


def test_the_aspect_filters_border_distance_is_the_trackers():
    from harborwatch.detect.infer import ASPECT_BORDER_PX
    from harborwatch.track import TrackerParams

    assert ASPECT_BORDER_PX == TrackerParams().border_px


def test_detector_min_aspect_drops_squat_boxes_after_the_calibration():
    from harborwatch.detect.data import HELDOUT_SEED0, render_samples

    image = render_samples([("static-2", HELDOUT_SEED0 + 90_004, {})], frames_per_scene=1, seed=3,
                           progress=False, full=True)[0][0]
    base = Detector(scale=None, min_aspect=1.0, score_threshold=0.3, refine=False)(image)
    assert len(base) > 2
    aspect = base.boxes[:, 2] / base.boxes[:, 3]
    # the border test reads the calibrated boxes, as the tracker's completion of cut boxes does
    cut = np.array([vessel_shaped(b[None], 20.0, image.shape[1::-1])[0] for b in base.boxes])
    ordered = np.sort(aspect)
    mid = len(ordered) // 2
    limit = float(0.5 * (ordered[mid - 1] + ordered[mid]))    # between two boxes: drops some, keeps some
    filtered = Detector(scale=None, min_aspect=limit, score_threshold=0.3, refine=False)(image)
    keep = (aspect >= limit) | cut
    assert 0 < len(filtered) == int(keep.sum()) < len(base)
    assert np.allclose(filtered.boxes, base.boxes[keep]) and np.array_equal(filtered.scores, base.scores[keep])
    assert len(filtered.masks) == len(filtered.hulls) == len(filtered)
    # with the box refiner the filter still decides on the calibrated boxes: the same detections, refined after
    refined = Detector(scale=None, min_aspect=limit, score_threshold=0.3, refine=True)(image)
    assert np.array_equal(refined.scores, filtered.scores)
    assert np.allclose(refined.boxes, Detector(refine=True).refiner(image, filtered.boxes))
    det = Detector(scale=None)
    det.min_aspect = 3                                 # settable, checked
    assert det.min_aspect == 3.0
    for bad in (0.5, True, np.nan):
        with pytest.raises(ValueError, match="min_aspect"):
            det.min_aspect = bad
