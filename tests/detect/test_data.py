"""Training data: seeds stay clear of the evaluation scenes; scenes the simulator cannot lay out are skipped."""

import numpy as np
import pytest

from harborwatch.detect.data import HELDOUT_SEED0, TRAIN_SEED0, render_samples, scene_list

#: A drawn combination the simulator cannot lay out (two colliding pairs among 8 vessels in a small marina).
UNFITTABLE = ("random", 1013, {"harbor": "marina", "gsd": 0.174, "weather": "haze", "camera": "still",
                               "vessels": 8, "occluders": False, "collisions": 2, "moored": 6})


def test_training_scenes_never_use_the_evaluation_seeds():
    # Table 1 is scored at preset seed 0, the detector is tuned on seeds 1-2, TTC on seeds 0-4
    for seed in (0, 1, 7):
        seeds = [s for _, s, _ in scene_list(300, seed)]
        assert min(seeds) >= TRAIN_SEED0 and max(seeds) < HELDOUT_SEED0
        held = [s for _, s, _ in scene_list(50, seed, heldout=True)]
        assert min(held) >= HELDOUT_SEED0
    assert scene_list(40, 0) == scene_list(40, 0)


def test_scene_weights_choose_the_kinds_drawn():
    from collections import Counter

    kind = lambda p: "angle" if p.startswith("angle-") else p  # noqa: E731
    assert scene_list(60, 2, weights=None) == scene_list(60, 2)           # None means the default weights
    only = Counter(kind(p) for p, _, _ in scene_list(200, 5, weights={"static-1": 1, "static-2": 3}))
    assert set(only) == {"static-1", "static-2"} and 110 < only["static-2"] < 190
    seeds = [s for _, s, _ in scene_list(200, 5, weights={"static-1": 1})]
    assert min(seeds) >= TRAIN_SEED0 and len(set(seeds)) == 200              # still clear of evaluation seeds
    for bad, msg in (({"harbour": 1}, "unknown scene kind"), ({"random": -1}, "finite"),
                     ({"random": 0}, "not all zero"), ({"random": float("nan")}, "finite")):
        with pytest.raises(ValueError, match=msg):
            scene_list(3, 0, weights=bad)


def test_quay_scenes_are_ports_that_moor_grey_patrol_boats():
    from harborwatch.detect.data import QUAY_MOORED_KINDS
    from harborwatch.sim.scenarios import build_scenario

    scenes = scene_list(12, 3, weights={"quay": 1})
    assert all(p == "random" and o["harbor"] == "port" and o["moored_kinds"] == QUAY_MOORED_KINDS
               and 3 <= o["moored"] <= 6 and o["camera"] in ("still", "hover") for p, _, o in scenes)
    moored = [v.kind for p, s, o in scenes[:6] for v in build_scenario(p, seed=s, **o).world.vessels if v.moored]
    assert moored.count("patrol") >= 3
    # a kind of no weight by default: adding it left every earlier scene list as it was
    assert all("moored_kinds" not in o for _, _, o in scene_list(300, 0))


def test_a_scene_that_cannot_be_laid_out_is_skipped_with_a_warning():
    ok = ("static-2", TRAIN_SEED0 + 4, {})
    with pytest.warns(UserWarning, match="1 of 2 scenes could not be laid out.*seed 1013"):
        s = render_samples([UNFITTABLE, ok], frames_per_scene=1, seed=0, progress=False)
    assert len(s) == 1 and s.frames[0][1] == ok[1]
    assert s.images.shape == (1, 384, 640, 3) and set(np.unique(s.sem)) <= {0, 1, 2}


def test_many_unfittable_scenes_are_an_error_not_a_warning():
    with pytest.raises(ValueError, match="2 of 2 scenes could not be laid out"):
        render_samples([UNFITTABLE, UNFITTABLE], frames_per_scene=1, seed=0, progress=False)


@pytest.fixture(scope="module")
def both_scales():
    """One marina frame stored at model scale and at full resolution (same scene, same time)."""
    scene = [("static-2", TRAIN_SEED0 + 4, {})]
    return (render_samples(scene, frames_per_scene=1, seed=0, progress=False),
            render_samples(scene, frames_per_scene=1, seed=0, progress=False, image_scale=1.0))


def test_full_resolution_samples_keep_their_label_maps(both_scales):
    small, full = both_scales
    assert small.image_scale == 0.5 and small.labels is None
    assert full.image_scale == 1.0 and full.images.shape == (1, 768, 1280, 3) and full.labels.shape == (1, 768, 1280)
    assert ((full.labels > 0) == (full.sem > 0)).all()
    with pytest.raises(ValueError, match="image_scale"):
        render_samples([("static-2", TRAIN_SEED0 + 4, {})], 1, progress=False, image_scale=2.0)


def test_a_crop_zoomed_to_half_matches_the_model_scale_sample(both_scales):
    """A full-resolution crop halved is the model-scale sample's crop: same picture, same targets, and the
    boundary band recomputed one px wide (not the full-resolution band thinned by the resize)."""
    from harborwatch.detect.data import crop_resized

    small, full = both_scales
    for y0, x0 in ((0, 0), (64, 320)):
        im, se, cl = crop_resized(full, 0, 2 * y0, 2 * x0, 512, 256)
        ref = (small.images[0, y0:y0 + 256, x0:x0 + 256], small.sem[0, y0:y0 + 256, x0:x0 + 256],
               small.cls[0, y0:y0 + 256, x0:x0 + 256])
        assert np.abs(im.astype(int) - ref[0]).mean() < 1.0
        fg = (se > 0) | (ref[1] > 0)
        assert fg.sum() > 100 and (se == ref[1])[fg].mean() > 0.9
        band = (se == 2).sum() / max(1, (se > 0).sum())
        assert abs(band - (ref[1] == 2).sum() / (ref[1] > 0).sum()) < 0.05
        assert ((cl != 255) == (se > 0)).mean() > 0.99


def test_zoomed_random_crops_and_their_limits(both_scales):
    from harborwatch.detect.data import random_crops

    small, full = both_scales
    rng = np.random.default_rng(0)
    im, se, cl = random_crops(full, 6, 128, rng, zoom=(0.5, 1.0))
    assert im.shape == (6, 128, 128, 3) and se.shape == cl.shape == (6, 128, 128) and set(np.unique(se)) <= {0, 1, 2}
    with pytest.raises(ValueError, match="zoom"):
        random_crops(full, 1, 128, rng, zoom=(0.5, 1.5))          # would upsample
    with pytest.raises(ValueError, match="label maps"):
        random_crops(small, 1, 128, rng, zoom=(0.25, 0.5))
    random_crops(small, 1, 128, rng, zoom=(0.5, 0.5))             # no resize: fine without label maps


def test_random_crops_centred_where_asked_and_their_label_crops(both_scales):
    """``centres`` puts the asked pixel's vessel in that crop (at any zoom, turned and flipped); ``with_labels``
    returns the crops' vessel ids, aligned with their targets, and each crop's sample; without either the draws
    are those of before (same generator state, same crops)."""
    from harborwatch.detect.data import random_crops

    _, full = both_scales
    ids, counts = np.unique(full.labels[0], return_counts=True)
    vid = int(ids[1:][np.argmin(counts[1:])])                     # the smallest vessel of the frame
    ys, xs = np.nonzero(full.labels[0] == vid)
    centres = [(0, int(ys[k]), int(xs[k])) for k in range(0, len(ys), max(1, len(ys) // 6))][:6]
    im, se, cl, lab, frames = random_crops(full, len(centres), 128, np.random.default_rng(1), zoom=(0.5, 1.0),
                                           centres=centres, with_labels=True)
    assert lab.dtype == np.uint16 and lab.shape == se.shape and (frames == 0).all()
    assert all((lab[j] == vid).any() for j in range(len(centres)))
    assert ((lab > 0) == (se > 0)).all()
    mixed = [None, centres[0]]
    _, _, _, lab2, _ = random_crops(full, 2, 128, np.random.default_rng(2), zoom=(0.5, 1.0), centres=mixed,
                                    with_labels=True)
    assert (lab2[1] == vid).any()
    a = random_crops(full, 3, 128, np.random.default_rng(5), zoom=(0.5, 1.0))
    b = random_crops(full, 3, 128, np.random.default_rng(5), zoom=(0.5, 1.0), centres=[None] * 3)
    assert len(a) == 3 and all((x == y).all() for x, y in zip(a, b))
    with pytest.raises(ValueError, match="one entry per crop"):
        random_crops(full, 2, 128, np.random.default_rng(0), zoom=(0.5, 1.0), centres=[None])
