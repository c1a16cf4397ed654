"""Held-out tuning helpers of the learned detector's Table 1 post-processing (no rendering here)."""

import numpy as np
import pandas as pd

from harborwatch.eval import table1_tune


def test_fit_box_scale_recovers_a_known_inflation():
    rng = np.random.default_rng(0)
    truth = np.column_stack([rng.uniform(0, 500, 200), rng.uniform(0, 500, 200), rng.uniform(15, 60, 200),
                             rng.uniform(4, 12, 200), rng.uniform(-1.5, 1.5, 200)])
    det = truth.copy()
    det[:, 3] /= 0.5                                             # beams twice too wide, 5 % too long,
    det[:, 2] *= 1.05                                            # centres off by ~1 px: no IoU >= 0.5 left
    det[:, :2] += rng.normal(0, 1.0, (200, 2))
    (fl, fb), counts = table1_tune.fit_box_scale(det, truth)
    assert counts[(1.0, 1.0)] < 20 and counts[(fl, fb)] >= 190     # the least shrink that matches (almost) all
    assert fb < 0.9 and fl <= 1.0


def test_replay_filters_and_scales():
    dets = pd.DataFrame({"frame": [0, 0, 2], "time": [0, 0, 0.1], "class": ["small", "tug", "large"],
                         "cx": [10.0, 50, 90], "cy": [10.0, 50, 90], "length": [20.0, 40, 80],
                         "beam": [10.0, 10, 20], "angle": [0.0, 0.5, -0.5], "score": [0.9, 0.7, 0.95],
                         "area": [150, 300, 1000]})
    rep = table1_tune.Replay(dets, 3, min_score=0.8, box_scale=(1.0, 0.5))
    frames = [rep(None) for _ in range(3)]
    assert [len(f) for f in frames] == [1, 0, 1]
    assert frames[0].boxes[0, 3] == 5.0 and frames[2].classes[0] == 0 and frames[2].scores[0] == 0.95
    assert len(table1_tune.Replay(dets, 3, min_area=500)(None)) == 0
