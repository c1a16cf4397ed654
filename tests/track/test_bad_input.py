"""Bad input: empty frames, bursts, duplicates, NaN boxes, repeated and backwards time; tracks stay sane."""

import warnings

import numpy as np
import pytest

import harborwatch as hw
from harborwatch.track import Tracker


def det(boxes, scores=None):
    boxes = np.asarray(boxes, float).reshape(-1, 5)
    return hw.Detections(boxes=boxes, scores=np.full(len(boxes), 0.9) if scores is None else scores,
                         classes=np.zeros(len(boxes), int))


def _run(trk, k0, k1, fps=10.0, extra=None):
    o = None
    for k in range(k0, k1):
        boxes = [[100 + 2 * k, 50, 80, 20, 0.0]] + ([] if extra is None else extra(k))
        o = trk.update(det(boxes), k / fps)
    return o


def test_no_detections_and_none():
    trk = Tracker()
    for k in range(5):
        o = trk.update(hw.Detections.empty(), k * 0.1)
        assert len(o) == 0 and o.boxes.shape == (0, 5) and o.covariances.shape == (0, 2, 2)
    assert len(trk.update(None, 0.6)) == 0


def test_nan_inf_and_zero_size_boxes_are_dropped_and_counted():
    trk = Tracker(n_init=1)
    bad = [[np.nan, 0, 10, 3, 0], [0, np.inf, 10, 3, 0], [5, 5, 0.0, 3, 0], [9, 9, 10, -1, 0]]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        o = trk.update(det([[100, 50, 80, 20, 0.0]] + bad), 0.0)
    assert len(o) == 1 and trk.warnings["bad_boxes"] == 4
    assert np.all(np.isfinite(o.boxes))


def test_duplicate_boxes_make_one_track():
    trk = Tracker(n_init=2)
    for k in range(6):
        b = [100 + k, 50, 80, 20, 0.0]
        o = trk.update(det([b, b, [b[0] + 0.5, 50, 80, 20, 0.0]], scores=np.array([0.9, 0.8, 0.7])), k * 0.1)
    assert len(o) == 1 and len(trk) == 1
    assert trk.warnings["duplicates"] == 12


def test_burst_of_hundreds_of_detections():
    rng = np.random.default_rng(0)
    trk = Tracker(n_init=2)
    _run(trk, 0, 10)
    burst = np.column_stack([rng.uniform(0, 4000, 400), rng.uniform(0, 4000, 400), rng.uniform(10, 40, 400),
                             rng.uniform(3, 9, 400), rng.uniform(-1.5, 1.5, 400)])
    o = trk.update(det(np.vstack([[[120, 50, 80, 20, 0.0]], burst])), 1.0)
    assert 1 in o.ids.tolist()
    o = _run(trk, 11, 20)          # the burst's one-frame tracks die as tentatives
    assert o.ids.tolist() == [1]
    assert len(trk) == 1


def test_repeated_timestamp_does_not_predict():
    trk = Tracker(n_init=1)
    _run(trk, 0, 10)
    before = trk.means.copy()
    o = trk.update(hw.Detections.empty(), 0.9)     # same time as the last frame (k = 9)
    assert trk.warnings["repeated_time"] == 1
    np.testing.assert_allclose(trk.means[:, :5], before[:, :5])
    assert o.ids.tolist() == [1]


def test_time_going_backwards_is_absorbed():
    trk = Tracker(n_init=1)
    _run(trk, 0, 10)
    v_before = trk.means[0, 5:7].copy()
    # the clock jumps back 5 s (a stream restarted); the vessel goes on moving at the same pace
    for k in range(10, 20):
        o = trk.update(det([[100 + 2 * k, 50, 80, 20, 0.0]]), k / 10 - 5.0)
    assert trk.warnings["time_backwards"] == 1
    assert o.ids.tolist() == [1]
    assert np.all(np.isfinite(o.boxes)) and np.all(np.isfinite(o.velocities))
    # the jump frame's interval is unknown (taken as 0 s), which disturbs the velocity a little, briefly
    assert o.velocities[0] == pytest.approx(v_before, abs=0.1 * np.hypot(*v_before))
    assert trk.time == pytest.approx(19 / 10 - 5.0)


def test_non_finite_time_is_a_clear_error():
    with pytest.raises(ValueError, match="finite"):
        Tracker().update(hw.Detections.empty(), float("nan"))


def test_nan_embeddings_do_not_poison_gallery():
    e = np.ones((1, 128), np.float32) / np.sqrt(128)
    trk = Tracker(n_init=1)
    for k in range(5):
        emb = e if k % 2 == 0 else np.full((1, 128), np.nan, np.float32)
        o = trk.update(hw.Detections(boxes=[[100 + k, 50, 80, 20, 0.0]], scores=[0.9], classes=[0],
                                     embeddings=emb), k * 0.1)
    assert o.ids.tolist() == [1]
    assert all(np.all(np.isfinite(g)) for g in trk.galleries[0])


class _TiltedDrift:
    """Camera motion for the tracker: a drifting camera seen in perspective (current <- first image)."""

    def __init__(self):
        self.k = 0

    def step(self, image, boxes=None, wake_boxes=None):
        self.k += 1
        return np.array([[1.0, 0.0, 0.5 * self.k], [0.0, 1.0, -0.3 * self.k], [2e-5, 1e-5, 1.0]]), True


def _degenerate_hull_run(outline_centres: bool):
    trk = Tracker(border_px=None, outline_centres=outline_centres)
    trk._cmc = _TiltedDrift()
    image = np.zeros((720, 1280, 3), np.uint8)
    hulls = [np.array([[80.0, 150.0], [100.0, 150.0], [120.0, 150.0]]),        # collinear
             np.array([[300.0, 200.0]] * 4),                                   # one point
             np.array([[500.0, 300.0], [np.nan, 310.0], [520.0, 320.0]]),      # NaN
             np.array([[700.0, 400.0], [740.0, 400.0]]),                       # too short
             None]
    for k in range(30):
        boxes = np.array([[100.0 + k, 150.0, 40.0, 8.0, 0.0], [300.0, 200.0, 20.0, 6.0, 0.3],
                          [510.0 - k, 310.0, 30.0, 10.0, 1.0], [720.0, 400.0 + k, 40.0, 12.0, 0.0],
                          [900.0, 600.0, 60.0, 15.0, -0.5]])
        d = hw.Detections(boxes=boxes, scores=np.full(5, 0.9), classes=np.zeros(5, int), hulls=hulls)
        o = trk.update(d, k / 10.0, image_bgr=image)
    return o


def test_degenerate_hulls_under_a_moving_perspective_camera():
    """Hulls that are a line, one repeated point, NaN, too short or missing: boxes still go into the
    stabilised frame (the corners stand in, or nothing moves) and the tracks stay finite and where they
    are without the outlines."""
    o, plain = _degenerate_hull_run(True), _degenerate_hull_run(False)
    assert len(o) == len(plain) == 5
    assert np.isfinite(o.boxes).all() and np.isfinite(o.velocities).all()
    np.testing.assert_allclose(o.boxes[:, :2], plain.boxes[:, :2], atol=2.0)
