"""Presets: listing, in view at the start, on water, moored vessels, options and bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from harborwatch.sim import build_scenario, list_presets
from harborwatch.sim.scenarios import ScenarioError
from harborwatch.sim.world import body_to_world

FIXED = ["static-1", "static-2", "occlusion", "moving-uav", "all-vs-all", "angle-1", "angle-90", "angle-179",
         "random"]


def test_list_presets_describes_each_one_line():
    p = list_presets()
    assert {"static-1", "static-2", "occlusion", "moving-uav", "all-vs-all", "angle-DEG", "random"} == set(p)
    assert all(isinstance(v, str) and v and "\n" not in v for v in p.values())


@pytest.mark.parametrize("preset", FIXED)
def test_vessels_fully_in_view_at_start_and_defaults(preset):
    sc = build_scenario(preset, seed=1)
    assert (sc.width, sc.height, sc.fps) == (1280, 720, 30.0)
    assert 10.0 <= sc.world.duration <= 60.0 and sc.frames == round(sc.world.duration * sc.fps)
    assert [v.id for v in sc.world.vessels] == list(range(1, len(sc.world.vessels) + 1))
    for v in sc.world.vessels:
        px = sc.camera.project(v.hull(0.0), 0.0)
        assert px.min() >= 0 and px[:, 0].max() <= sc.width - 1 and px[:, 1].max() <= sc.height - 1, v.id
        assert v.length >= v.beam > 0
        if v.moored:
            assert v.motion.speed0 == 0


@pytest.mark.parametrize("preset,seed", [("static-1", 0), ("static-2", 0), ("static-2", 3), ("moving-uav", 2)])
def test_traffic_stays_on_water_and_apart(preset, seed):
    sc = build_scenario(preset, seed=seed)
    harbor = sc.world.harbor
    times = np.linspace(0.0, sc.world.duration, 201)
    for v in sc.world.vessels:
        o = v.outline
        nxt = np.roll(o, -1, axis=0)
        edge = np.concatenate([o + (nxt - o) * f for f in np.linspace(0, 1, 12, endpoint=False)])
        pts = body_to_world(edge, *v.motion.pose(times)).reshape(-1, 2)
        assert harbor.water_mask_contains(pts).all(), (preset, seed, v.id)
    assert sc.contacts == []          # busy traffic, but nobody collides in the static scenarios
    assert len(sc.world.vessels) >= 5
    assert any(v.moored for v in sc.world.vessels) or preset == "moving-uav"


def test_all_vs_all_and_angle_use_a_still_nadir_camera():
    for preset in ("all-vs-all", "angle-33"):
        cam = build_scenario(preset, seed=2).camera
        p = cam.path
        assert p.pose0[3:] == (0.0, 0.0, 0.0) and not any(p.rate) and len(p.freq) == 0
        assert np.allclose(cam.homography(0.0), cam.homography(5.0))
        h = cam.homography(0.0)
        assert abs(h[0, 1]) < 1e-12 and abs(h[1, 0]) < 1e-12 and abs(h[2, 0]) + abs(h[2, 1]) < 1e-15


@pytest.mark.parametrize("deg", [1, 17, 60, 90, 135, 179])
def test_angle_preset_collides_at_the_requested_angle(deg):
    sc = build_scenario(f"angle-{deg}", seed=0)
    large, tug = sc.world.vessels
    assert large.cls == "large" and large.motion.speed0 == 0 and tug.kind == "tug"
    alpha = math.degrees(large.motion.heading0 - tug.motion.heading0) % 360
    assert abs(alpha - deg) < 1e-9
    (c,) = sc.contacts
    assert (c.a, c.b) == (1, 2) and 5.0 < c.t_hull < 8.0


def test_random_options():
    sc = build_scenario("random", seed=4, vessels=3, moored=0, camera="flying", weather="fog", harbor="open",
                        gsd=0.3, duration=12)
    assert sum(not v.moored for v in sc.world.vessels) == 3 and sc.world.duration == 12
    assert abs(sc.camera.gsd(0.0) - 0.3) < 0.05 and sc.world.environment.haze >= 0.7
    still = build_scenario("random", seed=4, vessels=2, speed=0, camera="still")
    assert all(v.motion.speed0 == 0 for v in still.world.vessels)


def test_random_moored_kinds_choose_the_moored_vessels_only():
    from collections import Counter

    moored, under_way = Counter(), Counter()
    for seed in range(6):
        sc = build_scenario("random", seed=seed, harbor="port", vessels=4, moored=5, moored_kinds="patrol=1")
        for v in sc.world.vessels:
            (moored if v.moored else under_way)[v.kind] += 1
    assert set(moored) == {"patrol"} and moored["patrol"] >= 6
    assert len(under_way) > 1                                       # the traffic under way keeps its kinds
    both = build_scenario("random", seed=3, harbor="port", moored=4, moored_kinds={"tug": 1, "small": 0})
    assert {v.kind for v in both.world.vessels if v.moored} == {"tug"}
    plain = build_scenario("random", seed=3, harbor="port", moored=4)
    assert plain.options["moored_kinds"] is None                    # default: the traffic's weights


@pytest.mark.parametrize("preset,opts", [
    ("random", {"moored_kinds": "patrol"}), ("random", {"moored_kinds": "barge=1"}),
    ("random", {"moored_kinds": "patrol=-1"}), ("random", {"moored_kinds": "patrol=0,tug=0"}),
    ("random", {"moored_kinds": "patrol=nan"}), ("random", {"moored_kinds": {}}), ("random", {"moored_kinds": 3}),
    ("random", {"moored_kinds": "patrol=1,patrol=2"}), ("random", {"moored_kinds": ","}),
    ("nope", {}), ("angle-0", {}), ("angle-180", {}), ("angle-x", {}), ("random", {"speed": -1}),
    ("angle-30", {"speed": -3}), ("angle-30", {"speed": 0}), ("random", {"max_length": 1e4}),
    ("angle-30", {"length": 800}), ("random", {"vessels": 0, "moored": 0}), ("random", {"vessels": 2.5}),
    ("static-1", {"fps": 0}), ("static-1", {"width": -5}), ("static-1", {"duration": float("inf")}),
    ("all-vs-all", {"unknown": 1}), ("random", {"weather": "snowstorm"}), ("random", {"harbor": "lake"}),
])
def test_bad_options_raise_one_line_scenario_errors(preset, opts):
    with pytest.raises(ScenarioError) as exc:
        build_scenario(preset, seed=0, **opts)
    assert "\n" not in str(exc.value) and str(exc.value)


def test_negative_seed_rejected():
    with pytest.raises(ScenarioError):
        build_scenario("static-1", seed=-1)


@pytest.mark.parametrize("preset", ["all-vs-all", "angle-20", "angle-160"])
def test_open_water_presets_keep_buoys_off_the_vessel_paths(preset):
    sc = build_scenario(preset, seed=5)
    times = np.linspace(0.0, sc.world.duration, 101)
    import shapely

    buoys = [p for p in sc.world.harbor.props if p.kind == "buoy"]
    for v in sc.world.vessels:
        pts = body_to_world(v.outline, *v.motion.pose(times)).reshape(-1, 2)
        assert sc.world.harbor.water_mask_contains(pts).all()
        hulls = shapely.polygons(body_to_world(v.outline, *v.motion.pose(times)))
        for b in buoys:  # no buoy inside or under a hull at any time
            assert (shapely.distance(hulls, shapely.Point(b.x, b.y)) > b.length / 2).all()
