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


def test_a_scene_that_cannot_be_laid_out_is_skipped_with_a_warning():
    ok = ("static-2", TRAIN_SEED0 + 4, {})
    with pytest.warns(UserWarning, match="1 of 2 scenes could not be laid out.*seed 1013"):
        s = render_samples([UNFITTABLE, ok], frames_per_scene=1, seed=0, progress=False)
    assert len(s) == 1 and s.frames[0][1] == ok[1]
    assert s.images.shape == (1, 384, 640, 3) and set(np.unique(s.sem)) <= {0, 1, 2}


def test_many_unfittable_scenes_are_an_error_not_a_warning():
    with pytest.raises(ValueError, match="2 of 2 scenes could not be laid out"):
        render_samples([UNFITTABLE, UNFITTABLE], frames_per_scene=1, seed=0, progress=False)
