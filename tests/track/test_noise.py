"""The detector simulator: miss rate, per-class jitter, visibility, false positives, determinism."""

import importlib.util
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from harborwatch.track.noise import CLASS_NOISE, NoiseModel, detections_from_truth

_spec = importlib.util.spec_from_file_location("track_helpers", Path(__file__).with_name("helpers.py"))
helpers = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(helpers)


def test_miss_rate_and_jitter_per_class():
    truth = helpers.cv_truth(n=8, seconds=10.0, fps=30.0, seed=1)
    frames = detections_from_truth(truth, seed=2, model=NoiseModel(clutter_rate=0.0, class_confusion=0.0))
    n_det = sum(len(d) for _, _, d in frames)
    assert n_det / len(truth) == pytest.approx(0.95, abs=0.01)
    errs = {c: [] for c in CLASS_NOISE}
    for f, _, d in frames:
        g = truth[truth.frame == f]
        for i in range(len(d)):
            j = np.argmin(np.hypot(g.cx - d.boxes[i, 0], g.cy - d.boxes[i, 1]))
            row = g.iloc[j]
            errs[row["class"]].append((d.boxes[i, 0] - row.cx) / row.length)
    rel = {c: np.std(e) for c, e in errs.items()}
    assert rel["small"] > rel["tug"] > rel["ferry"] > rel["large"]       # relative jitter by class


def test_low_visibility_is_never_detected_and_partial_is_noisier():
    truth = helpers.cv_truth(n=2, seconds=10.0, seed=3)
    truth.loc[truth.id == 1, "visibility"] = 0.4
    truth.loc[truth.id == 2, "visibility"] = 0.75
    frames = detections_from_truth(truth, seed=4, model=NoiseModel(clutter_rate=0.0))
    counts = sum(len(d) for _, _, d in frames)
    assert counts / (len(truth) / 2) == pytest.approx(0.95 * 0.5, abs=0.05)   # only vessel 2, half the time


def test_deterministic_and_clutter():
    truth = helpers.cv_truth(n=3, seconds=2.0, seed=5)
    a = detections_from_truth(truth, seed=9, model=NoiseModel(clutter_rate=1.0), image_size=(4000, 4000))
    b = detections_from_truth(truth, seed=9, model=NoiseModel(clutter_rate=1.0), image_size=(4000, 4000))
    assert all(np.array_equal(x[2].boxes, y[2].boxes) for x, y in zip(a, b))
    extra = sum(len(d) for _, _, d in a) - 0.95 * len(truth)
    assert extra == pytest.approx(len(a), rel=0.35)                          # ~1 clutter blob per frame
    assert all(np.all(d.boxes[:, 2] >= d.boxes[:, 3]) for _, _, d in a)


@dataclass
class Bird:
    kind: str = "bird"
    size: float = 120.0
    angle: float = 0.2

    def active(self, t):
        return 0.0 <= t <= 1.0

    def position(self, t):
        return (100.0 + 300 * t, 200.0)


def test_false_positives_on_occluders():
    truth = helpers.cv_truth(n=1, seconds=2.0, seed=6)
    frames = detections_from_truth(truth, seed=1, model=NoiseModel(clutter_rate=0.0, miss_rate=0.0,
                                                                  occluder_rate=0.5), occluders=[Bird()])
    fps = [len(d) - 1 for _, t, d in frames if t <= 1.0]
    assert 0.3 < np.mean(fps) < 0.7
    assert all(len(d) == 1 for _, t, d in frames if t > 1.0)
    on = [d for _, t, d in frames if t <= 1.0 and len(d) == 2]
    assert all(int(d.classes[np.argmin(np.abs(d.boxes[:, 1] - 200))]) == 1 for d in on)   # taken for class 1


# ------------------------------------------------------------------------------------------- hulls

from harborwatch.geometry import box_corners, convex_hull, min_area_box  # noqa: E402
from harborwatch.geometry.mask import box_at_angle  # noqa: E402
from harborwatch.geometry import move_outline  # noqa: E402
from harborwatch.track.noise import noisy_detections  # noqa: E402


def _bow_outline(box):
    """A pointed-bow outline (bow at +length/2) whose minimum-area box is ``box``."""
    cx, cy, length, beam, a = box
    local = np.array([[0.5, 0.0], [0.2, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.2, -0.5]]) * [length, beam]
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    return local @ rot.T + [cx, cy]


def _outlines(truth):
    def outlines(frame, time_s, rows):
        return [_bow_outline(r) for r in rows[["cx", "cy", "length", "beam", "angle"]].to_numpy(float)]
    return outlines


def test_hulls_move_with_their_box_noise_and_leave_the_boxes_unchanged():
    truth = helpers.cv_truth(n=4, seconds=2.0, seed=7)
    truth.loc[truth.id == 2, "visibility"] = 0.7                   # noisier, still detected
    model = NoiseModel(clutter_rate=0.5, scale=3.0)                # large jitter: the agreement must be exact
    plain = detections_from_truth(truth, seed=3, model=model, image_size=(4000, 4000))
    withh = detections_from_truth(truth, seed=3, model=model, image_size=(4000, 4000), outlines=_outlines(truth))
    n_hulls = n_fp = 0
    for (f, t, a), (_, _, b) in zip(plain, withh):
        assert a.hulls is None and b.hulls is not None and len(b.hulls) == len(b)
        np.testing.assert_array_equal(a.boxes, b.boxes)           # same draws, same boxes
        np.testing.assert_array_equal(a.scores, b.scores)
        g = truth[truth.frame == f]
        for box, hull in zip(b.boxes, b.hulls):
            if hull is None:                                       # a false positive (clutter)
                n_fp += 1
                continue
            n_hulls += 1
            np.testing.assert_allclose(box_at_angle(hull, box[4])[:4], box[:4], atol=1e-6)
            np.testing.assert_allclose(convex_hull(hull), hull)   # convex, counter-clockwise
            assert len(hull) == 5                                  # the pointed bow survives the jitter
            # the hull is the jittered truth outline, not the box: its area is 0.85 of the box's
            area = 0.5 * abs(np.sum(hull[:, 0] * np.roll(hull[:, 1], -1) - np.roll(hull[:, 0], -1) * hull[:, 1]))
            assert area == pytest.approx(0.85 * box[2] * box[3], rel=1e-6)
    detected = sum(len(a) for _, _, a in plain) - n_fp
    assert n_hulls == detected > 0.7 * len(truth) and n_fp > 0   # every vessel detection has its hull


def test_hull_bow_stays_the_bow_under_jitter():
    # one vessel heading -x (bow at the -x end): the jittered hull's bow must stay at the -x end
    truth = pd.DataFrame({"frame": [0], "time": [0.0], "id": [1], "class": ["small"], "cx": [300.0],
                          "cy": [200.0], "length": [80.0], "beam": [20.0], "angle": [0.0], "vx": [-10.0],
                          "vy": [0.0], "visibility": [1.0]})
    bow_at_minus_x = _bow_outline(np.array([300.0, 200.0, 80.0, 20.0, np.pi]))
    for seed in range(40):
        d = noisy_detections(truth, np.random.default_rng(seed), NoiseModel(miss_rate=0.0, clutter_rate=0.0,
                                                                            scale=4.0),
                             hulls=[bow_at_minus_x])
        h, box = d.hulls[0], d.boxes[0]
        u = np.array([np.cos(box[4]), np.sin(box[4])])
        along, across = (h - box[:2]) @ u, (h - box[:2]) @ [-u[1], u[0]]
        tip = np.argmax(np.abs(along) * (np.abs(across) < 1e-6))    # the one vertex on the axis: the bow
        assert np.abs(across[tip]) < 1e-6 and abs(abs(along[tip]) - box[2] / 2) < 1e-6
        assert h[tip, 0] < box[0]                                    # still at the -x end, never flipped


def test_hulls_of_bad_rows_and_wrong_lengths():
    truth = helpers.cv_truth(n=2, seconds=0.1, seed=2)
    truth = truth[truth.frame == 0]
    model = NoiseModel(miss_rate=0.0, clutter_rate=0.0)
    d = noisy_detections(truth, np.random.default_rng(0), model, hulls=[None, np.full((5, 2), np.nan)])
    assert len(d) == 2 and d.hulls == [None, None]
    with pytest.raises(ValueError, match="2 truth rows"):
        noisy_detections(truth, np.random.default_rng(0), model, hulls=[None])
    # an outlines callback answering None: every row gets no hull, the field is still there
    frames = detections_from_truth(truth, seed=0, model=model, outlines=lambda f, t, rows: None)
    assert frames[0][2].hulls == [None, None]


def test_move_outline_pose_rules():
    tri = np.array([[0.0, -1.0], [4.0, 0.0], [0.0, 1.0]])             # bow at +x in box (2, 0, 4, 2, 0)
    src = np.array([2.0, 0.0, 4.0, 2.0, 0.0])
    # a box turned by 0.2 rad and moved: rigid motion (same size), bow keeps pointing along the turn
    dst = np.array([50.0, 20.0, 4.0, 2.0, 0.2])
    out = move_outline(tri, src, dst)
    np.testing.assert_allclose(out[1], [50.0 + 2 * np.cos(0.2), 20.0 + 2 * np.sin(0.2)], atol=1e-12)
    # the same box with its angle written pi away (-2.94 rad is 0.2 rad modulo pi): the same answer
    np.testing.assert_allclose(move_outline(tri, src, np.r_[dst[:4], 0.2 - np.pi]), out, atol=1e-12)
    # angles near the +-pi/2 wrap: -1.5 -> 1.55 is a turn of -0.0916 rad, not of 3.05
    a0 = -1.5
    src2 = np.array([0.0, 0.0, 4.0, 1.0, a0])
    bow = np.array([[2 * np.cos(a0), 2 * np.sin(a0)], [0, 0.5], [0, -0.5]])
    moved = move_outline(bow, src2, np.array([0.0, 0.0, 4.0, 1.0, 1.55]))
    turn = 1.55 - a0 - np.pi
    np.testing.assert_allclose(moved[0], [2 * np.cos(a0 + turn), 2 * np.sin(a0 + turn)], atol=1e-12)
    # stretched to the destination's size, at most max_scale
    big = move_outline(tri, src, np.array([2.0, 0.0, 8.0, 6.0, 0.0]), max_scale=2.0)
    np.testing.assert_allclose(box_at_angle(big, 0.0)[2:4], [8.0, 4.0])
    assert np.array_equal(move_outline(tri, src, np.array([2.0, 0.0, 4.0, 2.0, 0.0]), scale=False), tri)
    # a nearly square source whose length and beam swapped labels: a quarter turn is a relabel, not a turn
    sq = box_corners(np.array([[0.0, 0.0, 10.0, 9.5, 0.0]]))[0]
    relabel = move_outline(sq, np.array([0.0, 0.0, 10.0, 9.5, 0.0]), np.array([0.0, 0.0, 10.0, 9.5, -np.pi / 2 + 0.01]))
    np.testing.assert_allclose(min_area_box(convex_hull(relabel))[2:4], [10.0, 9.5], atol=1e-9)
    # non-finite boxes leave the points as they are
    np.testing.assert_array_equal(move_outline(tri, np.full(5, np.nan), dst), tri)
