"""Exact truth: first contact (TTC) against brute force, all-vs-all design, boxes and velocities."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from harborwatch.sim.hulls import KINDS, hull_outline, random_dimensions
from harborwatch.sim.scenarios import ALL_VS_ALL_PAIRS, build_scenario
from harborwatch.sim.truth import box_velocities, first_contact, pair_contacts, projected_boxes, ttc_table
from harborwatch.sim.world import Motion, VesselSpec, World, body_to_world


def _brute_first_contact(outline_a, ma, outline_b, mb, t1, dt=1e-3):
    """First 1 ms step at which the polygons intersect (shapely), or inf."""
    ts = np.arange(0.0, t1 + dt / 2, dt)
    a = shapely.polygons(body_to_world(outline_a, *ma.pose(ts)))
    b = shapely.polygons(body_to_world(outline_b, *mb.pose(ts)))
    hit = shapely.intersects(a, b)
    return float(ts[np.argmax(hit)]) if hit.any() else math.inf


def _random_pair(rng):
    kinds = rng.choice(KINDS, 2)
    outs = []
    for k in kinds:
        length, beam = random_dimensions(str(k), rng)
        outs.append(hull_outline(str(k), length, beam))
    # b heads roughly at a, with turning and braking/accelerating on either
    ma = Motion(0.0, 0.0, rng.uniform(-np.pi, np.pi), speed0=rng.uniform(0, 4), accel=rng.uniform(-0.3, 0.2),
                turn_rate=rng.uniform(-0.08, 0.08))
    d = rng.uniform(60, 250)
    bearing = rng.uniform(-np.pi, np.pi)
    bx, by = d * math.cos(bearing), d * math.sin(bearing)
    mb = Motion(bx, by, bearing + math.pi + rng.normal(0, 0.25), speed0=rng.uniform(3, 15),
                accel=rng.uniform(-0.3, 0.3), turn_rate=rng.uniform(-0.05, 0.05))
    return outs[0], ma, outs[1], mb


def test_first_contact_matches_brute_force_on_random_scenes():
    rng = np.random.default_rng(2024)
    touched = 0
    for _ in range(30):
        oa, ma, ob, mb = _random_pair(rng)
        horizon = 20.0
        exact = first_contact(oa, ma, ob, mb, 0.0, horizon)
        # every 1 ms step up to just past the exact answer (all of the horizon when it says "never")
        brute = _brute_first_contact(oa, ma, ob, mb, min(horizon, exact + 0.01))
        pa = lambda t: shapely.Polygon(body_to_world(oa, *ma.pose(t)))  # noqa: E731
        pb = lambda t: shapely.Polygon(body_to_world(ob, *mb.pose(t)))  # noqa: E731
        if brute == 0.0:          # overlapping from the start: exact says 0 too
            assert exact == 0.0
            continue
        if math.isinf(brute):     # no 1 ms sample overlaps: none, or a graze shorter than a step
            assert math.isinf(exact) or shapely.distance(pa(exact), pb(exact)) < 1e-8
            continue
        touched += 1
        assert exact <= brute + 1e-9 and brute - exact <= 1e-3 + 1e-9
        # exact: just before it they are apart, just after they overlap (a genuine first contact)
        assert shapely.distance(pa(exact - 1e-6), pb(exact - 1e-6)) > 0
        assert shapely.intersects(pa(exact + 1e-5), pb(exact + 1e-5))
    assert touched >= 12


def test_first_contact_exact_for_translating_squares():
    sq = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    t = first_contact(sq, Motion(0, 0, 0), sq, Motion(10.0, 0.3, math.pi, speed0=2.5), 0.0, 10.0)
    assert abs(t - 8.0 / 2.5) < 1e-9
    assert first_contact(sq, Motion(0, 0, 0), sq, Motion(10.0, 3.0, math.pi, speed0=2.5), 0.0, 10.0) == math.inf
    assert first_contact(sq, Motion(0, 0, 0), sq, Motion(1.0, 0.0, 0.0), 0.0, 10.0) == 0.0


@pytest.mark.parametrize("seed", range(20))
def test_all_vs_all_has_exactly_the_four_designed_collisions(seed):
    sc = build_scenario("all-vs-all", seed=seed)
    assert len(sc.world.vessels) == 7
    speeds = {v.id: v.motion.speed0 for v in sc.world.vessels}
    assert sum(1 for s in speeds.values() if s == 0) == 1 and speeds[7] == 0
    assert all(v.motion.turn_rate == 0 and v.motion.accel == 0 for v in sc.world.vessels)
    contacts = pair_contacts(sc.world.vessels, 0.0, sc.world.duration)
    assert sorted((c.a, c.b) for c in contacts) == sorted(ALL_VS_ALL_PAIRS)
    times = sorted(c.t_hull for c in contacts)
    assert all(math.isfinite(t) for t in times)
    assert 81 / 30 <= times[0] and times[-1] * 30 <= 256 and times[-1] - times[0] > 4.0
    assert all(c.t_box <= c.t_hull for c in contacts)


def test_ttc_table_counts_down_in_physical_time():
    sc = build_scenario("angle-45", seed=1)
    rows = ttc_table(sc.contacts, sc.times)
    (c,) = sc.contacts
    assert len(rows) == int(np.sum(sc.times < c.t_hull))
    assert np.allclose(rows[:, 4], c.t_hull - rows[:, 1], atol=1e-12)
    assert np.all(np.diff(rows[:, 4]) < 0) and np.all(rows[:, 5] <= rows[:, 4] + 1e-12)


def test_box_velocities_are_derivatives_of_box_centres_on_a_flying_camera():
    sc = build_scenario("moving-uav", seed=0)
    for t in (0.5, 3.0):
        v = box_velocities(sc.world, sc.camera, t)
        d = 1e-3
        fd = (projected_boxes(sc.world, sc.camera, t + d)[:, :2] - projected_boxes(sc.world, sc.camera, t - d)[:, :2]) / (2 * d)
        assert np.allclose(v, fd, atol=2e-3)


def test_nadir_world_truth_is_scaled_image_truth():
    sc = build_scenario("all-vs-all", seed=4)
    g = sc.camera.gsd(0.0)
    boxes = projected_boxes(sc.world, sc.camera, 2.0)
    for v, b in zip(sc.world.vessels, boxes):
        assert abs(b[2] * g - v.length) < 1e-9 and abs(b[3] * g - v.beam) < 1e-9
        x, y, _ = v.motion.pose(2.0)
        assert np.allclose(b[:2], sc.camera.project(np.array([[x, y]]), 2.0)[0], atol=1e-9)


def test_contacts_respect_turning_world():
    # one vessel turning onto a stationary one: the exact solver and brute force agree
    o = hull_outline("tug", 25.0, 8.0)
    big = hull_outline("ferry", 60.0, 12.0)
    ma = Motion(0.0, 0.0, 0.0)
    mb = Motion(-80.0, -60.0, 0.2, speed0=6.0, turn_rate=0.06)
    exact = first_contact(big, ma, o, mb, 0.0, 40.0)
    brute = _brute_first_contact(big, ma, o, mb, 40.0)
    assert math.isfinite(exact) and 0 <= brute - exact <= 1e-3 + 1e-9
    w = World(vessels=[VesselSpec(1, "ferry", "ferry", 60.0, 12.0, big, (0, 0, 0), 0, ma),
                       VesselSpec(2, "tug", "tug", 25.0, 8.0, o, (0, 0, 0), 0, mb)], duration=40.0)
    (c,) = pair_contacts(w.vessels, 0.0, 40.0)
    assert abs(c.t_hull - exact) < 1e-9 and c.t_box <= c.t_hull


@pytest.mark.parametrize("seed", [0, 1])
def test_random_scene_contacts_agree_with_brute_force(seed):
    sc = build_scenario("random", seed=seed, collisions=2, vessels=2, moored=0, duration=12)
    vs = {v.id: v for v in sc.world.vessels}
    contacts = {(c.a, c.b): c for c in sc.contacts}
    assert sum(math.isfinite(c.t_hull) for c in contacts.values()) >= 2
    ids = sorted(vs)
    for i, a in enumerate(ids):
        for b in ids[i + 1:]:
            va, vb = vs[a], vs[b]
            c = contacts.get((a, b))
            if c is not None and math.isfinite(c.t_hull):
                brute = _brute_first_contact(va.outline, va.motion, vb.outline, vb.motion, c.t_hull + 0.01)
                assert 0 <= brute - c.t_hull <= 1e-3 + 1e-9
                brute_box = _brute_first_contact(va.box_outline(), va.motion, vb.box_outline(), vb.motion,
                                                 c.t_box + 0.01)
                assert 0 <= brute_box - c.t_box <= 1e-3 + 1e-9
            else:  # never touching: no 5 ms step overlaps either
                assert math.isinf(_brute_first_contact(va.outline, va.motion, vb.outline, vb.motion,
                                                       sc.horizon, dt=5e-3))
