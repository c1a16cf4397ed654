"""Held-out tuning helpers of the learned detector's Table 1 post-processing (no rendering here)."""

import numpy as np
import pytest
import pandas as pd

from harborwatch.eval import table1_tune


def _truths(n=200, seed=0):
    rng = np.random.default_rng(seed)
    return rng, np.column_stack([rng.uniform(0, 500, n), rng.uniform(0, 500, n), rng.uniform(15, 60, n),
                                 rng.uniform(4, 12, n), rng.uniform(-1.5, 1.5, n)])


def test_fit_box_calibration_recovers_a_known_inflation():
    rng, truth = _truths()
    det = truth.copy()
    det[:, 3] /= 0.5                                             # beams twice too wide, 5 % too long,
    det[:, 2] *= 1.05                                            # centres off by ~1 px: no IoU >= 0.5 left
    det[:, :2] += rng.normal(0, 1.0, (200, 2))
    best, table = table1_tune.fit_box_calibration(det, truth)
    assert table[(1.0, 1.0, 0.0, 0.0)][0] < 20 and table[best][0] >= 190
    fl, fb, ml, mb = best
    assert (ml, mb) == (0.0, 0.0) and 0.45 <= fb <= 0.55 and 0.925 <= fl <= 1.0    # a factor fits a factor


def test_fit_box_calibration_recovers_a_bleed_of_so_many_px_a_side():
    """A foreground that bleeds 2 px past the hull on every side is a margin of 4 px, whatever the size: the
    fit finds it, and it fits better than any factor (which suits one size only)."""
    rng, truth = _truths(seed=1)
    det = truth.copy()
    det[:, 2:4] += 4.0
    det[:, :2] += rng.normal(0, 0.5, (200, 2))
    best, table = table1_tune.fit_box_calibration(det, truth)
    assert best[:2] == (1.0, 1.0) and 3.0 <= best[2] <= 5.0 and 3.0 <= best[3] <= 5.0
    factors_only = max((k for k in table if k[2:] == (0.0, 0.0)), key=lambda k: table[k][0] * table[k][1])
    assert table[best][1] > table[factors_only][1] + 0.03                  # mean IoU of the matches (+0.04)
    assert table[best][0] >= table[factors_only][0]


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
    margin = table1_tune.Replay(dets, 3, min_score=0.8, box_scale=(1.0, 1.0, 4.0, 2.0))(None)
    assert np.allclose(margin.boxes[0, 2:4], [16.0, 8.0])
    assert table1_tune.box_label((1.0, 1.0, 4.0, 2.0)) == "1x1-4x2px" and table1_tune.box_label((0.9, 0.8)) == "0.9x0.8"
    # a minimum aspect drops the squat boxes after the box calibration, but not those the image border cut
    # (the third one's left end lies on the border)
    squat = pd.DataFrame({"frame": [0, 0, 0], "time": [0.0] * 3, "class": ["small"] * 3, "cx": [50.0, 50, 8],
                          "cy": [50.0, 20, 50], "length": [30.0, 16, 16], "beam": [10.0, 10, 10],
                          "angle": [0.0, 0.0, 0.0], "score": [0.9] * 3, "area": [200] * 3})
    kept = table1_tune.Replay(squat, 1, min_aspect=2.0, image_size=(100, 80))(None)
    assert kept.boxes[:, 1].tolist() == [50.0, 50.0] and kept.boxes[:, 0].tolist() == [50.0, 8.0]
    shrunk = table1_tune.Replay(squat, 1, box_scale=(1.0, 1.0, 0.0, 4.0), min_aspect=2.0, image_size=(100, 80))(None)
    assert len(shrunk) == 3                          # 16 x 6 after the margin: elongated enough
    with pytest.raises(ValueError, match="image_size"):
        table1_tune.Replay(squat, 1, min_aspect=2.0)


@pytest.mark.parametrize("text, msg", [
    ("{}", "non-empty list"), ("[]", "non-empty list"), ("[[1, 2]]", "list of 7 or 8"), ("nope", "Expecting value"),
    ('[[[1, 1], 0.85, 3, 100, null, 1, null, -0.1]]', "tentative_max_age_s"),
    ('[[[1, 1], 0.85, 3, 100, null, 1, null, 4]]', "tentative_max_age_s"),
    ('[[[1, 1], 0.85, 3, 100, null, 1, null, true]]', "tentative_max_age_s"),
    ('[[[1, 1], 0.85, 3, 100, null, 1, null, 0.2, 1]]', "list of 7 or 8"),
    ('[[[1, 1], 0.85, 0, 100, null, 1, null]]', "n_init"), ('[[[1, 1], 0.85, 3, 100, null, 1, 2.5]]', "integers"),
    ('[[[1, 1], 1.5, 3, 100, null, 1, null]]', "scores"), ('[[[1, 1], 0.85, 3, 100, null, 1, 10]]', "needs a low_score"),
    ('[[[1, 1], 0.85, 5, 100, 0.7, 1, 4]]', "not below n_init"), ('[[[1], 0.85, 3, 100, null, 1, null]]', "box"),
    ('[[[1, 1], 0.85, 3, 100, null, 0.5, null]]', "min_aspect")])
def test_configs_option_names_what_is_wrong(text, msg):
    import argparse

    with pytest.raises(argparse.ArgumentTypeError, match=msg):
        table1_tune.parse_configs(text)
    with pytest.raises(SystemExit):
        table1_tune.main(["--out", "unused", "--configs", text])


@pytest.mark.parametrize("extra", [
    [],                                                                         # no --configs
    ["--configs", '[[[1, 1, 2.5, 4], 0.85, 3, 100, 0.8, 1, 10]]'],              # a box calibration on refined boxes
    ["--configs", '[[[1, 1], 0.85, 3, 100, 0.8, 2.4, 10]]'],                    # an aspect filter on refined boxes
    ["--configs", '[["fit", 0.85, 3, 100, 0.8, 1, 10]]'],
    ["--configs", '[[[1, 1], 0.85, 3, 100, 0.8, 1, 10]]', "--calibrate-box"]])
def test_refine_needs_configurations_of_the_cached_boxes(tmp_path, extra, capsys):
    """--refine caches the file's calibrated, filtered and refined boxes: a configuration that would calibrate or
    filter them again is refused before anything is rendered."""
    rc = table1_tune.main(["--out", str(tmp_path / "o"), "--refine", *extra])
    assert rc == 2 and "--refine" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
