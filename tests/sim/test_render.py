"""Renderer: exact labels, image/label alignment, occluders, determinism, variety, extreme scales."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from harborwatch.sim.camera import Camera, CameraPath
from harborwatch.sim.harbor import Harbor, berth_centre, make_harbor
from harborwatch.sim.hulls import KIND_CLASS, hull_outline
from harborwatch.sim.render import (Environment, OccluderSpec, RenderOptions, Renderer, make_occluders,
                                    random_environment)
from harborwatch.sim.world import Motion, VesselSpec, World

W, H = 320, 180


def _vessel(i, kind, L, B, x, y, h, speed=0.0, moored=False, color=(40, 40, 150)):
    return VesselSpec(i, KIND_CLASS[kind], kind, L, B, hull_outline(kind, L, B), color, 1000 + i,
                      Motion(x, y, h, speed, turn_rate=0.01 if speed else 0.0), moored=moored)


def _tilted_camera(gsd=0.4, w=W, h=H, centre=(0.0, 0.0), yaw=0.3):
    alt = Camera.altitude_for_gsd(w, 70.0, gsd)
    return Camera(w, h, 70.0, CameraPath((centre[0], centre[1], alt, yaw, 0.03, -0.02),
                                         rate=(0.8, -0.4, 0.0, 0.01, 0.0, 0.0)))


def _world(vessels, harbor=None, occluders=(), env=None, duration=10.0):
    return World(vessels=list(vessels), harbor=harbor if harbor is not None else Harbor(),
                 environment=env or Environment(), occluders=list(occluders), duration=duration)


def _crowd():
    """Overlapping vessels, one partly out of frame, one moving fast (wakes), one moored."""
    return [_vessel(1, "container", 90.0, 13.0, -5.0, 0.0, 0.2, speed=4.0),
            _vessel(2, "tug", 25.0, 8.0, 10.0, 4.0, 1.4, speed=3.0),          # overlaps vessel 1
            _vessel(3, "yacht", 12.0, 3.5, -20.0, -25.0, -0.7, moored=True),
            _vessel(4, "ferry", 60.0, 12.0, 60.0, 30.0, 2.5, speed=2.0)]       # partly outside the frame


def _independent_labels(world, camera, t, shape):
    """Labels by an independent rasterisation: cv2.fillPoly of each projected outline, ascending id."""
    lab = np.zeros(shape, np.uint16)
    for v in sorted(world.vessels, key=lambda q: q.id):
        x, y, hd = (float(a) for a in v.motion.pose(t))
        c, s = np.cos(hd), np.sin(hd)
        world_pts = v.outline @ np.array([[c, -s], [s, c]]).T + [x, y]
        px = camera.project(world_pts, t)
        pts = np.round(px * 16).astype(np.int32).reshape(-1, 1, 2)
        cv2.fillPoly(lab, [pts], int(v.id), lineType=cv2.LINE_8, shift=4)
    return lab


@pytest.mark.parametrize("t", [0.0, 3.7])
def test_labels_equal_independent_fillpoly(t):
    world, cam = _world(_crowd()), _tilted_camera()
    r = Renderer(world, cam, seed=1)
    f = r.render(t, 0)
    expected = _independent_labels(world, cam, t, (H, W))
    assert (f.labels == expected).all()
    assert set(np.unique(f.labels)) >= {1, 2}     # the overlap: vessel 2 (higher id) drawn on top
    assert (f.labels == 2).sum() == (expected == 2).sum() > 0


def test_image_and_labels_shape_dtype():
    f = Renderer(_world(_crowd()), _tilted_camera(), seed=0).render(1.0, 3)
    assert f.image.shape == (H, W, 3) and f.image.dtype == np.uint8
    assert f.labels.shape == (H, W) and f.labels.dtype == np.uint16
    assert f.image.flags["C_CONTIGUOUS"]


def test_vessel_pixels_are_exactly_the_label_pixels():
    """Without wakes, shadows and camera effects the image differs from the empty scene only on labels."""
    opts = RenderOptions.clean()
    opts.wakes = opts.shadows = opts.glint = False
    cam = _tilted_camera()
    vessels = _crowd()
    full = Renderer(_world(vessels), cam, seed=5, options=opts).render(2.0, 0)
    empty = Renderer(_world([]), cam, seed=5, options=opts).render(2.0, 0)
    on = full.labels > 0
    diff = (full.image.astype(int) - empty.image.astype(int)).any(axis=2)
    assert not diff[~on].any()                    # nothing of a vessel leaks outside its label
    assert diff[on].mean() > 0.9                  # and the hull pixels are really painted


def test_shadows_and_wakes_never_labelled():
    """Shadows, wakes and glint change the image around vessels but never the labels."""
    cam = _tilted_camera()
    a = Renderer(_world(_crowd()), cam, seed=2).render(2.0, 0)
    opts = RenderOptions()
    opts.wakes = opts.shadows = False
    b = Renderer(_world(_crowd()), cam, seed=2, options=opts).render(2.0, 0)
    assert (a.labels == b.labels).all()
    assert (a.image != b.image).any(axis=2)[a.labels == 0].mean() > 0.01


def test_birds_and_drones_zero_labels_cloud_shadows_do_not():
    cam = _tilted_camera()
    vessels = _crowd()
    base = Renderer(_world(vessels), cam, seed=3, options=RenderOptions.clean()).render(2.0, 0)
    ys, xs = np.nonzero(base.labels == 1)
    cx, cy = float(xs.mean()), float(ys.mean())
    bird = OccluderSpec("bird", cx - 1, cy, cx + 1, cy, 0.0, 4.0, size=60.0, angle=0.3, blur=2.0, seed=7)
    drone = OccluderSpec("drone", 20.0, 20.0, 21.0, 20.0, 0.0, 4.0, size=70.0, blur=3.0, seed=8)
    cloud = OccluderSpec("cloud_shadow", cx, cy, cx + 1, cy, 0.0, 4.0, size=300.0, blur=50, strength=0.3, seed=9)
    occ = Renderer(_world(vessels, occluders=[bird, drone]), cam, seed=3, options=RenderOptions.clean()).render(2.0, 0)
    hidden = (base.labels > 0) & (occ.labels == 0)
    assert hidden.sum() > 50                                   # the bird hides part of vessel 1
    assert ((occ.labels == base.labels) | (occ.labels == 0)).all()   # occluders only remove labels
    assert occ.labels[int(cy), int(cx)] == 0
    # outside the birds' and drones' reach the labels are untouched
    far = np.ones((H, W), bool)
    far[max(0, int(cy) - 45): int(cy) + 45, max(0, int(cx) - 45): int(cx) + 45] = False
    far[0:70, 0:70] = False
    assert (occ.labels[far] == base.labels[far]).all()
    # cloud shadows darken but keep every label
    cl = Renderer(_world(vessels, occluders=[cloud]), cam, seed=3, options=RenderOptions.clean()).render(2.0, 0)
    assert (cl.labels == base.labels).all()
    assert cl.image.astype(int).sum() < base.image.astype(int).sum() * 0.97
    # and an occluder outside its time interval does nothing
    late = Renderer(_world(vessels, occluders=[bird]), cam, seed=3, options=RenderOptions.clean()).render(5.0, 0)
    ref = Renderer(_world(vessels), cam, seed=3, options=RenderOptions.clean()).render(5.0, 0)
    assert (late.labels == ref.labels).all() and (late.image == ref.image).all()


def test_deterministic_bytes_and_seed_variety():
    rng = np.random.default_rng(11)
    cam = _tilted_camera()
    harbor = make_harbor(np.random.default_rng(4), (-90, -60, 90, 60), "port")
    env = random_environment(rng)
    occ = make_occluders(np.random.default_rng(5), 10.0, W, H, rate_per_s=1.0)
    world = _world(_crowd(), harbor=harbor, occluders=occ, env=env)
    a = Renderer(world, cam, seed=21).render(2.5, 7)
    b = Renderer(world, cam, seed=21).render(2.5, 7)
    assert a.image.tobytes() == b.image.tobytes() and a.labels.tobytes() == b.labels.tobytes()
    c = Renderer(world, cam, seed=22).render(2.5, 7)
    assert a.image.tobytes() != c.image.tobytes()
    assert (a.labels == c.labels).all()           # the seed changes the look, never the truth


def test_seeds_give_varied_scenes():
    """Different environments and harbors (as scenarios draw them per seed) give clearly different images."""
    cam = _tilted_camera(gsd=0.6)
    imgs = []
    for s in range(4):
        rng = np.random.default_rng(100 + s)
        harbor = make_harbor(rng, (-130, -80, 130, 80), ["port", "marina", "port", "open"][s])
        world = _world(_crowd(), harbor=harbor, env=random_environment(rng))
        imgs.append(Renderer(world, cam, seed=s).render(1.0, 0).image.astype(np.int16))
    pair_diff = [np.abs(imgs[i] - imgs[j]).mean() for i in range(4) for j in range(i + 1, 4)]
    assert min(pair_diff) > 5.0                  # every pair differs clearly, pixel by pixel
    means = np.array([im.reshape(-1, 3).mean(axis=0) for im in imgs])
    assert np.abs(means[:, None] - means[None]).sum(axis=2).max() > 10.0   # and the palettes vary


def test_water_is_dark_and_land_is_light():
    rng = np.random.default_rng(3)
    harbor = make_harbor(rng, (-130, -80, 130, 80), "port")
    cam = Camera.nadir(W, H, (0.0, 0.0), 0.8)
    f = Renderer(_world([], harbor=harbor), cam, seed=0, options=RenderOptions.clean()).render(0.0, 0)
    grid = np.stack(np.meshgrid(np.arange(0, W, 8), np.arange(0, H, 8)), axis=-1).reshape(-1, 2)
    wpts = cam.unproject(grid.astype(float), 0.0)
    wet = harbor.water_mask_contains(wpts)
    lum = f.image[grid[:, 1], grid[:, 0]].astype(float).mean(axis=1)
    assert wet.any() and (~wet).any()
    assert np.median(lum[wet]) < 90 < np.median(lum[~wet])
    assert f.labels.max() == 0                    # quays, cranes, stacks, roofs, buoys: never vessels


def test_camera_effects_change_pixels_not_labels():
    """JPEG compression and gust blur are applied to the image only; the labels stay exact."""
    world, cam = _world(_crowd()), _tilted_camera()
    clean = Renderer(world, cam, seed=6, options=RenderOptions.clean()).render(1.0, 2)
    opts = RenderOptions(jpeg_quality=40, motion_blur=40.0, noise=0.03)
    r = Renderer(world, cam, seed=6, options=opts)
    gusty = [t for t in np.linspace(0, 10, 101) if r.sensor.gust(t)[0] >= 1.5]
    assert gusty, "a strong gust setting must blur some frames"
    t = float(gusty[0])
    a, b = r.render(t, 2), Renderer(world, cam, seed=6, options=RenderOptions.clean()).render(t, 2)
    assert (a.labels == b.labels).all() and a.image.shape == b.image.shape
    assert np.abs(a.image.astype(int) - b.image.astype(int)).mean() > 1.0
    assert clean.image.dtype == np.uint8


@pytest.mark.parametrize("gsd", [0.05, 1.0])
def test_extreme_gsd(gsd):
    """A yacht 200+ px long at 0.05 m/px and ~12 px at 1 m/px: labels exact, image sane."""
    vessels = [_vessel(1, "yacht", 12.0, 3.6, 0.0, 0.0, 0.4, speed=3.0),
               _vessel(2, "container", 200.0, 30.0, 0.0, 60.0, -0.2, speed=5.0)]
    cam = _tilted_camera(gsd=gsd, centre=(0.0, 0.0))
    world = _world(vessels, harbor=make_harbor(np.random.default_rng(0), (-300, -200, 300, 200), "port"))
    r = Renderer(world, cam, seed=4)
    f = r.render(0.5, 0)
    exp = _independent_labels(world, cam, 0.5, (H, W))
    assert (f.labels == exp).all()
    n = int((f.labels == 1).sum())
    length_px = 12.0 / gsd
    assert n > 0.3 * length_px * (3.6 / gsd) * 0.5 or length_px > 2 * W
    assert f.image.dtype == np.uint8 and f.image.std() > 1.0


def test_vessel_behind_camera_or_out_of_view_is_not_labelled():
    v = [_vessel(1, "tug", 25.0, 8.0, 5000.0, 0.0, 0.0)]
    f = Renderer(_world(v), _tilted_camera(), seed=0).render(0.0, 0)
    assert f.labels.max() == 0


def test_render_rejects_non_finite_time():
    r = Renderer(_world([]), _tilted_camera(), seed=0)
    with pytest.raises(ValueError):
        r.render(float("nan"), 0)


def test_moored_vessel_at_berth_renders_without_wake():
    harbor = make_harbor(np.random.default_rng(2), (-150, -90, 150, 90), "port")
    b = harbor.berths()[0]
    x, y, h = berth_centre(b, 10.0)
    v = _vessel(1, "tug", 28.0, 10.0, x, y, h, moored=True)
    cam = Camera.nadir(W, H, (x, y), 0.3)
    opts = RenderOptions.clean()
    a = Renderer(_world([v], harbor=harbor), cam, seed=1, options=opts).render(1.0, 0)
    opts2 = RenderOptions.clean()
    opts2.wakes = False
    b2 = Renderer(_world([v], harbor=harbor), cam, seed=1, options=opts2).render(1.0, 0)
    assert (a.image == b2.image).all()            # a moored vessel has no wake
    assert (a.labels == 1).sum() > 100


def test_frame_does_not_depend_on_render_order():
    """Wake caches must not make a frame depend on which frames were rendered before it."""
    world, cam = _world(_crowd()), _tilted_camera()
    seq = Renderer(world, cam, seed=8)
    for k, t in enumerate(np.arange(0.0, 3.0, 0.25)):
        last = seq.render(float(t), k)
    fresh = Renderer(world, cam, seed=8).render(float(t), k)
    assert last.image.tobytes() == fresh.image.tobytes()


def test_cast_shadow_covers_the_union_of_casters():
    """A vessel's shadow on the water darkens the whole union of its casters' swept outlines (no holes where
    the hull's and the superstructure's shadows overlap) and nothing beyond it."""
    env = Environment(sun_azimuth=0.5, sun_elevation=0.6)
    v = [_vessel(1, "ferry", 60.0, 12.0, 0.0, 0.0, 0.3)]
    cam = Camera.nadir(W, H, (0.0, 0.0), 0.4)
    on = RenderOptions.clean()
    on.glint = on.wakes = False
    off = RenderOptions.clean()
    off.glint = off.wakes = off.shadows = False
    r = Renderer(_world(v, env=env), cam, seed=3, options=on)
    a = r.render(0.0, 0)
    b = Renderer(_world(v, env=env), cam, seed=3, options=off).render(0.0, 0)
    dark = (a.image.astype(int) < b.image.astype(int)).any(axis=2)
    expected = np.zeros((H, W), np.uint8)
    x, y, hd = (float(q) for q in v[0].motion.pose(0.0))
    rot = np.array([[np.cos(hd), -np.sin(hd)], [np.sin(hd), np.cos(hd)]])
    for poly, height in r.textures[1].water_shadows():
        wp = poly @ rot.T + [x, y]
        sh = cv2.convexHull(np.vstack([wp, wp + env.shadow_direction * env.shadow_length(height)])
                            .astype(np.float32)).reshape(-1, 2)
        px = cam.project(sh.astype(float), 0.0)
        cv2.fillPoly(expected, [np.round(px * 16).astype(np.int32).reshape(-1, 1, 2)], 1, cv2.LINE_8, 4)
    inside = (expected > 0) & (a.labels == 0)
    ring = cv2.dilate(expected, np.ones((5, 5), np.uint8)) > 0
    assert inside.sum() > 100
    assert dark[inside].mean() > 0.97               # no holes
    assert not dark[~ring & (a.labels == 0)].any()  # nothing darkened far from the shadow
