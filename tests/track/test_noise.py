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
