"""Rendered labels vs truth, the files of a scenario directory, determinism and atomic writes."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from harborwatch.geometry import box_from_mask
from harborwatch.sim import simulate
from harborwatch.sim.export import frame_truth
from harborwatch.sim.render import Renderer, RenderOptions
from harborwatch.sim.scenarios import ALL_VS_ALL_PAIRS, build_scenario


def _angle_diff(a, b):
    d = (a - b + math.pi / 2) % math.pi - math.pi / 2
    return abs(d)


def _near_minimal_boxes(points, rel=None):
    """Every edge-aligned enclosing rectangle (centre, angle) whose area is within ``rel`` of the minimum.

    A hull seen in perspective has two long sides that are not parallel; their rectangles can differ in
    area by 0.01-0.1 % and a rasterised mask may pick either (their centres can be ~2 px apart on a 570 px
    ship).  The truth is the exact minimum; a mask box must match one of these near-ties.  What counts as a
    tie is tied to the rasterisation: by default a tenth of the relative area that one pixel of mask
    growth adds to the box, 0.1 * (1/length + 1/beam), so thin or small boxes admit wider ties."""
    q = points - points.mean(axis=0)
    e = np.roll(q, -1, axis=0) - q
    u = e / np.hypot(e[:, 0], e[:, 1])[:, None]
    v = np.column_stack([-u[:, 1], u[:, 0]])
    pu, pv = q @ u.T, q @ v.T
    area = (pu.max(0) - pu.min(0)) * (pv.max(0) - pv.min(0))
    if rel is None:
        k0 = int(np.argmin(area))
        sides = sorted([pu[:, k0].max() - pu[:, k0].min(), pv[:, k0].max() - pv[:, k0].min()])
        rel = 0.1 * (1.0 / max(sides[1], 1.0) + 1.0 / max(sides[0], 1.0))
    out = []
    for k in np.flatnonzero(area <= area.min() * (1 + rel)):
        c = points.mean(axis=0) + u[k] * (pu[:, k].max() + pu[:, k].min()) / 2 + v[k] * (pv[:, k].max() + pv[:, k].min()) / 2
        out.append((c, math.atan2(u[k, 1], u[k, 0])))
    return out


@pytest.mark.parametrize("preset,seed,times", [("all-vs-all", 0, (0.0, 2.0)), ("moving-uav", 1, (0.0, 4.0)),
                                               ("static-2", 2, (1.0,))])
def test_box_fitted_to_rendered_mask_matches_truth(preset, seed, times):
    sc = build_scenario(preset, seed=seed)
    r = Renderer(sc.world, sc.camera, seed=seed, options=RenderOptions.clean())
    checked = checked_angle = 0
    for t in times:
        f = r.render(t, 0)
        ft = frame_truth(sc, t, f.labels)
        for i, vid in enumerate(ft.ids):
            if ft.visibility[i] < 1.0 or ft.boxes[i, 2] < 25:
                continue
            box, _ = box_from_mask(f.labels == vid)
            # A pixel at the end of a vessel L px long tilts its mask box by up to atan(1 / L): the angle is
            # checked to 1 deg where that is below 1 deg (L >= 60 px), the centre to 1 px for all.
            tol_angle = math.radians(1.0) if ft.boxes[i, 2] >= 60 else math.inf
            ok = [np.hypot(*(box[:2] - c)) < 1.0 and _angle_diff(box[4], a) < tol_angle
                  for c, a in _near_minimal_boxes(ft.outlines[i])]
            assert any(ok), (preset, t, vid, box, ft.boxes[i])
            if len(ok) == 1:  # no near-tie: the truth box itself
                assert np.hypot(*(box[:2] - ft.boxes[i, :2])) < 1.0
                assert _angle_diff(box[4], ft.boxes[i, 4]) < tol_angle
            checked_angle += tol_angle < 1
            # the mask's pixel squares add 1 px, cv2.fillPoly's inclusive boundary up to ~1.5 px more
            assert 0.0 <= box[2] - ft.boxes[i, 2] <= 3.2 and 0.0 <= box[3] - ft.boxes[i, 3] <= 3.2
            checked += 1
    assert checked >= 3 and checked_angle >= 1


def test_visibility_counts_labels_and_frame_edges():
    sc = build_scenario("all-vs-all", seed=0, width=640, height=360)
    r = Renderer(sc.world, sc.camera, seed=0, options=RenderOptions.clean())
    f = r.render(0.0, 0)
    ft = frame_truth(sc, 0.0, f.labels)
    assert np.all(ft.visibility == 1.0)            # all in view at the start, no occluders, no overlap
    for i, vid in enumerate(ft.ids):
        assert ft.visible_px[i] == np.count_nonzero(f.labels == vid) == ft.full_px[i]
    # shift the camera so that part of the scene leaves the frame: visibility drops below 1 there
    from harborwatch.sim.camera import Camera

    cam = Camera.nadir(640, 360, centre=(60.0, 0.0), gsd=sc.camera.gsd(0.0))
    sc2 = build_scenario("all-vs-all", seed=0, width=640, height=360)
    sc2.camera = cam
    f2 = Renderer(sc2.world, cam, seed=0, options=RenderOptions.clean()).render(0.0, 0)
    ft2 = frame_truth(sc2, 0.0, f2.labels)
    assert (ft2.visibility < 1.0).any() and (ft2.visibility == 1.0).any()
    cut = ft2.visibility < 1.0
    assert np.all(ft2.visible_px[cut] < ft2.full_px[cut])


@pytest.fixture(scope="module")
def ava_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim") / "ava"
    return simulate("all-vs-all", out, seed=3, frames=12, preview=True, coco=True, progress=False,
                    width=640, height=360)


def test_scenario_files_and_columns(ava_dir):
    meta = json.loads((ava_dir / "scenario.json").read_text())
    for key in ("name", "seed", "fps", "width", "height", "frames", "gsd", "vessels", "camera"):
        assert key in meta
    assert meta["frames"] == 12 and meta["width"] == 640 and len(meta["vessels"]) == 7
    obj = pd.read_csv(ava_dir / "truth" / "objects.csv")
    assert list(obj.columns) == ["frame", "time", "id", "class", "cx", "cy", "length", "beam", "angle", "vx",
                                 "vy", "visibility"]
    assert len(obj) == 12 * 7 and (obj["length"] >= obj["beam"]).all()
    assert ((obj["angle"] >= -math.pi / 2) & (obj["angle"] < math.pi / 2)).all()
    ttc = pd.read_csv(ava_dir / "truth" / "ttc.csv")
    assert list(ttc.columns) == ["frame", "time", "a", "b", "ttc", "ttc_box"]
    assert sorted(set(zip(ttc["a"], ttc["b"]))) == sorted(ALL_VS_ALL_PAIRS) and len(ttc) == 12 * 4
    assert (ttc["ttc_box"] <= ttc["ttc"] + 1e-9).all()
    gt = np.loadtxt(ava_dir / "truth" / "gt.txt", delimiter=",")
    assert gt.shape == (12 * 7, 9) and gt[:, 0].min() == 1 and (gt[:, 6] == 1).all()
    coco = json.loads((ava_dir / "truth" / "instances.json").read_text())
    assert len(coco["images"]) == 12 and len(coco["annotations"]) == 12 * 7
    a = coco["annotations"][0]
    counts = np.array(a["segmentation"]["counts"])
    h, w = a["segmentation"]["size"]
    assert counts.sum() == h * w and counts[1::2].sum() == a["area"]
    # the COCO box is the MOT box shifted to 0-based pixels
    row = gt[(gt[:, 0] == 1) & (gt[:, 1] == a["track_id"])][0]
    assert a["bbox"] == [row[2] - 1, row[3] - 1, row[4], row[5]]
    assert (ava_dir / "preview.png").stat().st_size > 1000 and (ava_dir / "video.mp4").stat().st_size > 1000


def test_truth_files_are_world_truth_scaled_for_the_still_nadir_camera(ava_dir):
    meta = json.loads((ava_dir / "scenario.json").read_text())
    obj = pd.read_csv(ava_dir / "truth" / "objects.csv")
    g = meta["gsd"]
    cx0, cy0 = meta["camera"]["path"]["pose0"][:2]
    assert meta["camera"]["path"]["jitter"] == [] and not any(meta["camera"]["path"]["rate"])
    w, h = meta["width"], meta["height"]
    for v in meta["vessels"]:
        m = v["motion"]
        rows = obj[obj["id"] == v["id"]]
        t = rows["time"].to_numpy()
        x = m["x0"] + m["speed0"] * math.cos(m["heading0"]) * t
        y = m["y0"] + m["speed0"] * math.sin(m["heading0"]) * t
        assert np.allclose(rows["cx"], (x - cx0) / g + (w - 1) / 2, atol=2e-4)
        assert np.allclose(rows["cy"], (y - cy0) / g + (h - 1) / 2, atol=2e-4)
        assert np.allclose(rows["length"], v["length"] / g, atol=2e-4)
        assert np.allclose(rows["beam"], v["beam"] / g, atol=2e-4)
        assert np.allclose(rows["vx"], m["speed0"] * math.cos(m["heading0"]) / g, atol=1e-3)
        assert np.allclose(rows["vy"], m["speed0"] * math.sin(m["heading0"]) / g, atol=1e-3)
    ttc = pd.read_csv(ava_dir / "truth" / "ttc.csv")
    for c in meta["contacts"]:
        rows = ttc[(ttc["a"] == c["a"]) & (ttc["b"] == c["b"])]
        assert np.allclose(rows["ttc"] + rows["time"], c["t_hull"], atol=2e-9)


def test_truth_velocities_equal_finite_differences_of_truth_positions(tmp_path):
    out = simulate("moving-uav", tmp_path / "mu", seed=2, frames=9, progress=False, width=640, height=360)
    obj = pd.read_csv(out / "truth" / "objects.csv")
    fps = json.loads((out / "scenario.json").read_text())["fps"]
    for vid, rows in obj.groupby("id"):
        cx, cy = rows["cx"].to_numpy(), rows["cy"].to_numpy()
        fdx = (cx[2:] - cx[:-2]) * fps / 2
        fdy = (cy[2:] - cy[:-2]) * fps / 2
        assert np.allclose(rows["vx"].to_numpy()[1:-1], fdx, atol=0.1, rtol=1e-3), vid
        assert np.allclose(rows["vy"].to_numpy()[1:-1], fdy, atol=0.1, rtol=1e-3), vid


def test_same_inputs_give_byte_identical_truth(tmp_path):
    kw = dict(seed=5, frames=4, progress=False, width=320, height=180)
    a = simulate("occlusion", tmp_path / "a", **kw)
    b = simulate("occlusion", tmp_path / "b", **kw)
    for name in ("truth/objects.csv", "truth/ttc.csv", "truth/gt.txt", "scenario.json"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    c = simulate("occlusion", tmp_path / "c", **{**kw, "seed": 6})
    assert (a / "truth/objects.csv").read_bytes() != (c / "truth/objects.csv").read_bytes()


def test_failure_midway_leaves_no_scenario_folder(tmp_path, monkeypatch):
    calls = {"n": 0}
    orig = Renderer.render

    def broken(self, t, index=0):
        calls["n"] += 1
        if calls["n"] == 3:
            raise RuntimeError("renderer broke")
        return orig(self, t, index)

    monkeypatch.setattr(Renderer, "render", broken)
    with pytest.raises(RuntimeError):
        simulate("all-vs-all", tmp_path / "x", frames=6, progress=False, width=320, height=180)
    assert list(tmp_path.iterdir()) == []


def test_vessels_off_frame_or_beyond_the_horizon_have_defined_truth():
    from harborwatch.sim.camera import Camera, CameraPath
    from harborwatch.sim.hulls import hull_outline
    from harborwatch.sim.scenarios import Scenario
    from harborwatch.sim.world import Motion, VesselSpec, World

    # camera 100 m up, tilted 30 deg so that it looks towards -y: water far out at +y lies behind the
    # camera (homogeneous w < 0) and must give a NaN box, not garbage
    cam = Camera(320, 180, 70.0, CameraPath((0.0, 0.0, 100.0, 0.0, math.radians(30), 0.0)))
    o = hull_outline("tug", 25.0, 8.0)
    near = VesselSpec(1, "tug", "tug", 25.0, 8.0, o, (0, 0, 200), 1, Motion(*cam.unproject([[160, 90]], 0.0)[0], 0.0))
    aside = VesselSpec(2, "tug", "tug", 25.0, 8.0, o, (0, 0, 200), 2, Motion(400.0, 0.0, 0.0, speed0=2.0))
    behind = VesselSpec(3, "tug", "tug", 25.0, 8.0, o, (0, 0, 200), 3, Motion(0.0, 5000.0, 0.0, speed0=2.0))
    world = World(vessels=[near, aside, behind], duration=2.0)
    sc = Scenario("t", "t", 0, 30.0, 320, 180, 3, world, cam, "test")
    labels = np.zeros((180, 320), np.uint16)
    ft = frame_truth(sc, 0.0, labels)
    assert np.isfinite(ft.boxes[:2]).all() and np.isnan(ft.boxes[2]).all() and np.isnan(ft.velocities[2]).all()
    assert ft.full_px[0] > 0 and ft.full_px[1] > 0 and ft.full_px[2] == 0
    assert np.all(ft.visibility == 0.0) and np.isnan(ft.aabb).all()
