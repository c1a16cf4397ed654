"""TTC-vs-truth plot (harborwatch.viz.plots), like the paper's Figure 7."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from matplotlib import image as mpimg

from harborwatch.eval.ttc import match_estimates
from harborwatch.viz import plot_ttc_vs_truth, ttc_series


def table() -> pd.DataFrame:
    truth = pd.DataFrame({"frame": [0, 1, 2, 3, 5, 0, 1], "time": [0, .1, .2, .3, .5, 0, .1],
                          "a": [1, 1, 1, 1, 1, 3, 3], "b": [2, 2, 2, 2, 2, 4, 4],
                          "ttc": [.5, .4, .3, .2, 0., 2., 1.9], "ttc_box": [.5, .4, .3, .2, 0., 2., 1.9]})
    est = pd.DataFrame({"frame": [0, 1, 3, 5, 1], "a": [1, 2, 1, 1, 4], "b": [2, 1, 2, 2, 3],
                        "ttc": [.55, .38, .25, .05, 2.2]})
    return match_estimates(est, truth)


def test_series_gaps_where_missed_or_frames_skip():
    s = ttc_series(table())
    assert set(s) == {(1, 2), (3, 4)}
    p = s[(1, 2)]
    # frames 0 1 2 3 _ 5: a NaN row is inserted for the skipped frame 4; frame 2 was missed
    np.testing.assert_allclose(p["time"], [0, .1, .2, .3, np.nan, .5])
    np.testing.assert_allclose(p["estimate"], [.55, .38, np.nan, .25, np.nan, .05])
    np.testing.assert_allclose(p["truth"], [.5, .4, .3, .2, np.nan, 0.])
    np.testing.assert_allclose(s[(3, 4)]["estimate"], [np.nan, 2.2])


def test_plot_writes_a_png(tmp_path):
    path = plot_ttc_vs_truth(table(), tmp_path / "ttc_vs_truth.png", title="test")
    img = mpimg.imread(path)
    assert img.shape[0] > 300 and img.shape[1] > 600
    assert img[..., :3].std() > 0.05  # something is drawn
    empty = plot_ttc_vs_truth(table().iloc[:0], tmp_path / "empty.png")
    assert empty.stat().st_size > 1000
    many = pd.concat([table().assign(truth_a=k, truth_b=k + 100) for k in range(1, 16)])
    assert plot_ttc_vs_truth(many, tmp_path / "many.png", max_pairs=5).is_file()


def test_bad_table():
    with pytest.raises(ValueError, match="lacks column"):
        ttc_series(pd.DataFrame({"frame": [0]}))
