"""Occluder specs and their drawing: birds and drones hide labels, cloud shadows only darken."""

from __future__ import annotations

import numpy as np
import pytest

from harborwatch.sim.render import OCCLUDER_KINDS, OccluderSpec, make_occluders
from harborwatch.sim.render.occluders import OccluderSprites, paint_occluders


def test_make_occluders_deterministic_kinds_and_timing():
    a = make_occluders(np.random.default_rng(3), 60.0, 640, 360, rate_per_s=0.3)
    b = make_occluders(np.random.default_rng(3), 60.0, 640, 360, rate_per_s=0.3)
    assert a == b and len(a) > 3
    assert {o.kind for o in a} <= set(OCCLUDER_KINDS)
    for o in a:
        assert o.t_end > o.t_start and o.size > 0 and o.t_start < 60.0
    only = make_occluders(np.random.default_rng(3), 60.0, 640, 360, rate_per_s=0.3, kinds=("bird",))
    assert only and all(o.kind == "bird" for o in only)


def test_make_occluders_edge_cases():
    assert make_occluders(np.random.default_rng(0), 0.0, 640, 360) == []
    assert make_occluders(np.random.default_rng(0), 10.0, 640, 360, rate_per_s=0.0) == []
    with pytest.raises(ValueError, match="kind"):
        make_occluders(np.random.default_rng(0), 10.0, 640, 360, kinds=("plane",))


def test_paths_cross_the_frame():
    o = OccluderSpec("bird", -10.0, 50.0, 110.0, 50.0, 1.0, 3.0, 30.0)
    assert not o.active(0.5) and o.active(2.0) and not o.active(3.5)
    assert o.position(2.0) == (50.0, 50.0)
    assert o.position(-5.0) == (-10.0, 50.0)


@pytest.mark.parametrize("kind", ["bird", "drone"])
def test_occluding_kinds_zero_labels_under_their_opaque_part(kind):
    o = OccluderSpec(kind, 50.0, 40.0, 51.0, 40.0, 0.0, 1.0, 60.0, blur=3.0, strength=1.0, seed=4)
    img = np.full((80, 100, 3), 77, np.uint8)
    labels = np.full((80, 100), 9, np.uint16)
    sp = OccluderSprites(o)
    paint_occluders(img, labels, [sp], 0.5)
    hidden = labels == 0
    assert hidden.sum() > 40 and labels[40, 50] == 0
    assert (labels[~hidden] == 9).all()
    assert (img != 77).any(axis=2)[hidden].all()           # hidden pixels are drawn over
    _, alpha = sp.frame(0.5)
    assert int((alpha >= 128).sum()) >= int(hidden.sum())  # hidden == opaque part (clipped to the frame)


def test_cloud_shadow_only_darkens():
    o = OccluderSpec("cloud_shadow", 50.0, 40.0, 51.0, 40.0, 0.0, 1.0, 120.0, blur=20.0, strength=0.3, seed=1)
    img = np.full((80, 100, 3), 100, np.uint8)
    labels = np.full((80, 100), 3, np.uint16)
    paint_occluders(img, labels, [OccluderSprites(o)], 0.5)
    assert (labels == 3).all()
    assert img.max() <= 100 and img[40, 50, 0] < 90


def test_bird_flaps():
    o = OccluderSpec("bird", 0, 0, 1, 0, 0.0, 10.0, 80.0, blur=1.0, seed=2)
    sp = OccluderSprites(o)
    areas = {int((sp.frame(t)[1] >= 128).sum()) for t in np.linspace(0, 1, 20)}
    assert len(areas) > 2
