"""Velocity as output: after 1 s of track life, median speed error <= 2 % and heading error <= 1 degree on
constant-velocity vessels seen through the noisy detector simulator (issue 4)."""

import importlib.util
from pathlib import Path

import numpy as np

from harborwatch.track import Tracker
from harborwatch.track.noise import NoiseModel, detections_from_truth

_spec = importlib.util.spec_from_file_location("track_helpers", Path(__file__).with_name("helpers.py"))
helpers = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(helpers)


def _errors(truth, seed):
    trk = Tracker()
    born: dict[int, float] = {}
    speed_err, head_err = [], []
    for f, t, d in detections_from_truth(truth, seed=seed, model=NoiseModel(clutter_rate=0.0)):
        o = trk.update(d, t)
        for tid in o.ids.tolist():
            born.setdefault(tid, t)
        g = truth[truth.frame == f]
        for i, j in helpers.match_to_truth(o, g):
            if t - born[int(o.ids[i])] < 1.0:
                continue
            v, gv = o.velocities[i], g[["vx", "vy"]].to_numpy(float)[j]
            speed_err.append(abs(np.hypot(*v) / np.hypot(*gv) - 1.0))
            dh = np.arctan2(v[1], v[0]) - np.arctan2(gv[1], gv[0])
            head_err.append(abs(np.degrees((dh + np.pi) % (2 * np.pi) - np.pi)))
            assert not np.isnan(o.headings[i])
    return np.array(speed_err), np.array(head_err)


def test_speed_and_heading_after_one_second():
    # 24 vessels of all four classes, 20-50 px/s (3-7.5 m/s at 0.15 m/px), 30 fps, 3 s
    truth = helpers.cv_truth(n=24, seconds=3.0, fps=30.0, seed=11)
    se, he = _errors(truth, seed=5)
    assert len(se) > 24 * 50
    assert np.median(se) <= 0.02, np.median(se)
    assert np.median(he) <= 1.0, np.median(he)


def test_velocity_covariance_is_honest():
    # normalised velocity errors: the reported covariance is neither far too small nor far too large
    truth = helpers.cv_truth(n=8, seconds=3.0, fps=30.0, seed=4)
    trk = Tracker()
    nees = []
    for f, t, d in detections_from_truth(truth, seed=9, model=NoiseModel(clutter_rate=0.0)):
        o = trk.update(d, t)
        if t < 1.5:
            continue
        g = truth[truth.frame == f]
        for i, j in helpers.match_to_truth(o, g):
            e = o.velocities[i] - g[["vx", "vy"]].to_numpy(float)[j]
            nees.append(e @ np.linalg.solve(o.covariances[i], e))
    nees = np.array(nees)
    # chi-square with 2 dof has mean 2; the filter is tuned conservative (it must follow turns too)
    assert 0.05 < np.mean(nees) < 4.0
