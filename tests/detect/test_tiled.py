"""Tiled (full-resolution) inference: ``Detector(scale=..., tiles=..., fuse=...)``.

The small-vessel case (one frame of a fresh open-water scene at 0.45 m/px, score threshold 0.8), measured
2026-12-18 with the shipped model v9 (each input with its own calibrated box margins): the halved frame finds 5
of 8 vessels (small craft 0 of 3) and no false positive, the full-resolution tiles 7 (small craft 2 of 3) and
1 false positive.  (v8: 5 and 6, no false positive; v6, 2026-12-17: 5 and 7 with 2 false positives added; v5:
5 and 8.)  The bounds ask for at least 1 more match, more small craft, and at most 1 more false positive.
"""

import numpy as np
import pytest

from harborwatch import Detections
from harborwatch.detect import Detector
from harborwatch.detect.data import HELDOUT_SEED0, render_samples
from harborwatch.detect.train import evaluate_detector

SMALL_SCENE = ("random", HELDOUT_SEED0 + 90_005, {"harbor": "open", "vessels": 8, "gsd": 0.45})


@pytest.fixture(scope="module")
def frames():
    return render_samples([SMALL_SCENE], frames_per_scene=1, seed=5, progress=False, full=True)


@pytest.fixture(scope="module")
def tiled():
    return Detector(score_threshold=0.8, scale=1.0)


def test_tiled_finds_small_craft_the_halved_frame_misses(frames, tiled):
    half = evaluate_detector(Detector(score_threshold=0.8, scale=None), frames, progress=False)
    full = evaluate_detector(tiled, frames, progress=False)
    assert full["truths"] == half["truths"] >= 6
    assert full["tp"] >= half["tp"] + 1, (half, full)
    assert full["recall_per_class"]["small"] > half["recall_per_class"]["small"], (half, full)
    assert full["fp"] <= half["fp"] + 1, (half, full)


def test_tiled_output_contract(frames, tiled):
    image = frames[0][0]
    res = tiled(image)
    assert isinstance(res, Detections) and len(res) > 0
    assert len(res.masks) == len(res) == len(res.hulls) == len(res.mask_origins)
    assert (res.boxes[:, 2] >= res.boxes[:, 3]).all() and (res.scores >= 0.8).all()
    h, w = image.shape[:2]
    assert ((res.boxes[:, 0] >= 0) & (res.boxes[:, 0] < w) & (res.boxes[:, 1] >= 0) & (res.boxes[:, 1] < h)).all()
    for m, (x0, y0) in zip(res.masks, res.mask_origins):
        assert m.dtype == bool and m.any() and x0 >= 0 and y0 >= 0 and x0 + m.shape[1] <= w and y0 + m.shape[0] <= h
    probs, s = tiled.probabilities(image[:500, :700])                  # 2 x 2 tiles, averaged overlaps
    assert probs.shape == (7, 500, 700) and s == 1.0 and np.isfinite(probs).all()
    np.testing.assert_allclose(probs[:3].sum(0), 1.0, atol=1e-4)      # averaged softmaxes stay normalised
    cal = tiled.calibration
    assert tiled.box_scale == cal.get("box_scale_tiled", (1.0, 1.0)) and Detector(scale=None).box_scale == cal["box_scale"]
    assert tiled.box_margin == cal.get("box_margin_tiled", (0.0, 0.0))
    assert len(tiled(np.zeros((720, 1280, 3), np.uint8))) == 0


def test_one_tile_equals_the_letterboxed_path(frames):
    image = frames[0][0]                                  # 1280 x 720: at scale 0.5 exactly one 640 x 360 tile
    a, sa = Detector(scale=None).probabilities(image)
    b, sb = Detector(scale=0.5).probabilities(image)
    assert a.shape == b.shape == (7, 360, 640) and sa == sb == 0.5
    np.testing.assert_allclose(a, b, atol=1e-5)
    fused, _ = Detector(scale=0.5, fuse=True).probabilities(image)
    np.testing.assert_allclose(fused, a, atol=1e-5)


def test_tile_grid_covers_the_image():
    d = Detector(scale=1.0)
    ys, xs = d.tile_grid(720, 1280)
    assert (ys, xs) == ([0, 336], [0, 320, 640])
    assert Detector(tiles=(2, 2)).tile_grid(720, 1280) == ([0, 336], [0, 640])
    for h, w in [(1080, 1920), (385, 641), (100, 100), (2000, 700)]:
        ys, xs = d.tile_grid(h, w)
        assert ys[0] == 0 and xs[0] == 0 and ys[-1] + 384 >= h and xs[-1] + 640 >= w
        assert all(b - a <= 384 - 32 for a, b in zip(ys, ys[1:])) and all(b - a <= 640 - 32 for a, b in zip(xs, xs[1:]))
    # odd sizes and a small image (one padded tile) keep the contract
    rng = np.random.default_rng(0)
    for shape, sc in [((37, 53), 1.5), ((500, 300), 1.0)]:
        res = Detector(scale=sc)(rng.integers(0, 256, shape + (3,), dtype=np.uint8))
        assert isinstance(res, Detections) and np.isfinite(res.boxes).all()


def test_blend_weights_sum_to_one_at_every_pixel():
    d = Detector(scale=1.0)
    for h, w in [(720, 1280), (1080, 1920), (385, 641), (100, 100)]:
        total = np.zeros((h, w))
        for y, x, wt in d._blend_weights(h, w):
            assert wt.min() > 0                          # every tile counts wherever it lies
            total[y:y + wt.shape[0], x:x + wt.shape[1]] += wt
        np.testing.assert_allclose(total, 1.0, rtol=1e-6)


@pytest.mark.parametrize("kw, msg", [({"scale": 0}, "scale"), ({"scale": -1.0}, "scale"), ({"scale": "big"}, "scale"),
                                     ({"scale": float("nan")}, "scale"), ({"scale": 10}, "scale"),
                                     ({"tiles": (0, 2)}, "tiles"), ({"tiles": (2,)}, "tiles"),
                                     ({"tiles": (1.5, 2)}, "tiles"), ({"tiles": 3}, "tiles"),
                                     ({"fuse": True, "scale": None}, "fuse")])
def test_bad_options_are_value_errors(kw, msg):
    with pytest.raises(ValueError, match=msg):
        Detector(**kw)
