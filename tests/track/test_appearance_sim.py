"""The shipped appearance model on freshly simulated frames (seeds never used in its training)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import harborwatch as hw
from harborwatch.track.appearance import AppearanceEncoder, cosine_distance
from harborwatch.track.appearance_train import read_video_frames


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    # 8 s of random traffic at 1 fps; training used seeds 0-39 and 10000-10007
    scen = hw.simulate("random", tmp_path_factory.mktemp("appearance") / "s", seed=777, frames=9, fps=1.0)
    truth = pd.read_csv(scen / "truth" / "objects.csv")
    return truth, read_video_frames(scen / "video.mp4", {0, 8})


def test_shipped_model_tells_vessels_apart_across_time(scene):
    truth, images = scene
    enc = AppearanceEncoder()
    cols = ["cx", "cy", "length", "beam", "angle"]
    seen = []
    for f in (0, 8):
        rows = truth[(truth["frame"] == f) & (truth["visibility"] >= 0.7) & (truth["length"] >= 8)]
        seen.append(rows.set_index("id"))
    ids = sorted(set(seen[0].index) & set(seen[1].index))
    assert len(ids) >= 4, "the scene should show several vessels in both frames"
    a = enc(images[0], seen[0].loc[ids, cols].to_numpy(float))
    b = enc(images[8], seen[1].loc[ids, cols].to_numpy(float))
    d = cosine_distance(b, a)                       # rows: vessels 8 s later, columns: the same ids at 0 s
    same = np.diag(d)
    different = d[~np.eye(len(ids), dtype=bool)]
    assert same.mean() < different.mean()
    # the tracker's appearance gate (max cosine distance 0.3 by default) lies between the two
    assert np.median(same) < 0.3 < np.median(different)
    # re-identification after 8 s: the nearest earlier descriptor is the same vessel for most vessels
    assert np.mean(np.argmin(d, axis=1) == np.arange(len(ids))) >= 0.75
