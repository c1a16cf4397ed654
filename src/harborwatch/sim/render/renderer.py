"""The renderer: world + camera -> (image, exact labels) for any time ``t``.

Strategy (fast on one core):

1. ``__init__`` pre-renders the static world once into a world-space canvas at the finest gsd the camera will
   see (capped in size): water base texture, land, quays, props and their shadows.  It also pre-renders each
   vessel's body-frame texture, the glint/shimmer/noise tiles and the occluder sprites.
2. ``render(t, index)``: one ``cv2.warpPerspective`` of the canvas with ``camera.homography(t)`` (handles the
   drifting, tilted, yawing drone; the canvas has mip levels for higher altitudes), glint and shimmer from
   scrolled tiles on water pixels, all wakes in one half-resolution layer, vessel shadows on the water in one
   mask, each vessel's texture warped only into its ROI (in strips for diagonal hulls) and pasted through
   its label mask, occluders, then the sensor model (blur, exposure, vignette, haze, noise, JPEG).

Labels (the contract): a vessel's label region is :func:`~harborwatch.sim.render.labels.fill_label` of its
outline ``VesselSpec.hull(t)`` projected through ``camera.homography(t)``, written in increasing id order (a
higher id covers a lower one), then zeroed under birds/drones (``alpha >= 128``), clipped to the frame.  The
vessel's image pixels are exactly its label pixels (before blur/noise; with ``soft_edges`` its outermost
label pixels are a 50 % mix with the background, still inside the label), so a detector learns exact masks.
Vessels any of whose outline points project behind the camera are not drawn and not labelled.

Example::

    >>> from harborwatch.sim.camera import Camera
    >>> from harborwatch.sim.world import World
    >>> r = Renderer(World(vessels=[], duration=1.0), Camera.nadir(64, 48, (0.0, 0.0), 0.5), seed=0)
    >>> f = r.render(0.0, 0)
    >>> f.image.shape, f.labels.dtype.name
    ((48, 64, 3), 'uint16')
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..harbor import Harbor
from .compose import darken
from .environment import Environment
from .labels import fill_label
from .land import CanvasGeometry, HarborPainter, fill
from .noise import SensorModel
from .occluders import OccluderSprites, paint_occluders
from .vessels import VesselTexture
from .wakes import WakePainter
from .water import GlintLayer, water_base


_CROSS = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))


@dataclass
class RenderOptions:
    """Switches and strengths of the rendering effects.

    ``noise``: sensor noise std (fraction of 255, scaled per seed by 0.6-1.6); ``motion_blur``: gust blur
    scale (0 off); ``jpeg_quality``: None (off) or 1..100; ``vignette`` 0..1 (scaled per seed by 0.6-1.4);
    ``exposure_drift``: scale of the auto-exposure wander and metering (0 off); ``haze``/``glint``/``wakes``/
    ``shadows``/``occluders``: on/off; ``soft_edges``: hull boundary pixels (inside the label) mixed half with the
    background; ``max_canvas_px``: cap on the static canvas size (the canvas gets
    coarser beyond it); ``texture_max_px``: longest side of a vessel texture.  ``RenderOptions.clean()``
    turns every camera imperfection off (for tests and label checks).
    """

    noise: float = 0.015
    motion_blur: float = 1.0
    jpeg_quality: int | None = None
    vignette: float = 0.25
    exposure_drift: float = 1.0
    haze: bool = True
    glint: bool = True
    wakes: bool = True
    shadows: bool = True
    occluders: bool = True
    soft_edges: bool = True
    max_canvas_px: int = 8_000_000
    texture_max_px: int = 2400

    @classmethod
    def clean(cls) -> "RenderOptions":
        return cls(noise=0.0, motion_blur=0.0, jpeg_quality=None, vignette=0.0, exposure_drift=0.0, haze=False)


@dataclass
class RenderedFrame:
    """``image`` (H, W, 3) uint8 BGR; ``labels`` (H, W) uint16 truth id per pixel, 0 = none."""

    image: np.ndarray
    labels: np.ndarray


def _sample_times(duration: float, n: int = 33) -> np.ndarray:
    return np.linspace(0.0, max(float(duration), 0.0), n)


class Renderer:
    """Renders ``world`` through ``camera`` (see the module docstring).  Deterministic given ``seed``:
    the same world, camera, seed and options give identical image bytes for the same ``(t, index)``."""

    def __init__(self, world, camera, seed: int, options: RenderOptions | None = None):
        self.world, self.camera, self.seed = world, camera, int(seed)
        self.opt = options or RenderOptions()
        self.env: Environment = world.environment if world.environment is not None else Environment()
        self.harbor: Harbor = world.harbor if world.harbor is not None else Harbor()
        self.vessels = sorted(world.vessels, key=lambda v: v.id)
        self.w, self.h = int(camera.width), int(camera.height)
        rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(self.seed).spawn(7)]
        times = _sample_times(world.duration)
        gsds = np.array([camera.gsd(float(t)) for t in times])
        gsds = gsds[np.isfinite(gsds) & (gsds > 0)]
        if len(gsds) == 0:
            raise ValueError("camera gsd is not finite/positive at any time of the world's duration")
        self.gsd_min = float(gsds.min())
        self._build_canvas(times, rngs[0], rngs[1])
        light, elev = self.env.light_color, self.env.sun_elevation
        self.textures = {}
        for v in self.vessels:
            res = max(self.gsd_min * 0.7, max(v.length, v.beam) / self.opt.texture_max_px, 1e-3)
            self.textures[v.id] = VesselTexture(v, res, light, elev)
        self.glint = GlintLayer(rngs[2], self.env, self.w, self.h, self.gsd_min)
        self.wakes = WakePainter(rngs[3], self.w, self.h)
        haze_col = np.array([210, 200, 190], np.float32) * np.asarray(self.env.light_color, np.float32)
        # the camera differs per seed too: noise level and lens fall-off vary around the options' values
        noise_scale, vig_scale = (float(v) for v in rngs[5].uniform([0.6, 0.6], [1.6, 1.4]))
        self.sensor = SensorModel(rngs[4], self.w, self.h, noise=self.opt.noise * noise_scale,
                                  vignette=min(1.0, self.opt.vignette * vig_scale),
                                  haze=self.env.haze if self.opt.haze else 0.0, haze_color=tuple(haze_col),
                                  exposure=self.env.exposure if self.opt.exposure_drift > 0 else 1.0,
                                  exposure_drift=self.opt.exposure_drift, motion_blur=self.opt.motion_blur,
                                  jpeg_quality=self.opt.jpeg_quality, seed=self.seed)
        occ = world.occluders if (self.opt.occluders and world.occluders) else []
        self.sprites = [OccluderSprites(o) for o in occ]
        self.shadow_dir = self.env.shadow_direction

    # -- static world ------------------------------------------------------------------------------
    def _build_canvas(self, times, rng_water, rng_land) -> None:
        cam, pad = self.camera, 48.0
        corners = []
        for t in times:
            c = cam.footprint(float(t), margin_px=-pad)
            if np.isfinite(c).all():
                corners.append(c)
        if not corners:
            raise ValueError("the camera footprint on the water is not finite")
        c = np.vstack(corners)
        x0, y0 = c.min(axis=0)
        x1, y1 = c.max(axis=0)
        res = self.gsd_min
        n_px = (x1 - x0) / res * (y1 - y0) / res
        if n_px > self.opt.max_canvas_px:
            res *= float(np.sqrt(n_px / self.opt.max_canvas_px))
        shape = (int(np.ceil((y1 - y0) / res)) + 1, int(np.ceil((x1 - x0) / res)) + 1)
        self.geom = CanvasGeometry((float(x0), float(y0)), float(res), shape)
        painter = HarborPainter(self.harbor, self.env, self.geom, rng_land)
        land = painter.land_mask()
        floating = painter.floating_mask()
        canvas = water_base(rng_water, self.env, 255 - land, res)
        painter.draw_land(canvas)
        painter.draw_props(canvas)
        water = np.where((land == 0) & (floating == 0), 255, 0).astype(np.uint8)
        # BGRA: the alpha channel carries the water mask, so one warp moves both (and 4 channels warp faster)
        self.canvas = cv2.merge([*cv2.split(canvas), water])
        self.canvas_to_world = np.linalg.inv(self.geom.world_to_canvas)
        # mip levels for frames seen from higher up: a warp that minifies reads scattered memory and aliases
        self.levels = [(self.canvas, self.canvas_to_world, float(res))]
        gsd_max = max(float(self.camera.gsd(float(t))) for t in times)
        while self.levels[-1][2] * 2.0 <= gsd_max * 1.05 and min(self.levels[-1][0].shape[:2]) > 64:
            img = cv2.pyrDown(self.levels[-1][0])
            r2 = self.levels[-1][2] * 2.0
            c2w = np.array([[r2, 0, x0], [0, r2, y0], [0, 0, 1.0]])
            self.levels.append((img, c2w, r2))

    # -- per frame ---------------------------------------------------------------------------------
    def _warp_static(self, H: np.ndarray, gsd: float) -> tuple[np.ndarray, np.ndarray]:
        """(image (H, W, 3) uint8, water (H, W) uint8 soft mask) of the static world through ``H``, from the
        coarsest canvas level that is still at least as fine as the frame's ``gsd``."""
        canvas, c2w, _ = self.levels[0]
        for lv in self.levels[1:]:
            if lv[2] <= gsd * 1.05:
                canvas, c2w, _ = lv
        M = H @ c2w
        size = (self.w, self.h)
        if abs(M[2, 0]) < 1e-12 and abs(M[2, 1]) < 1e-12:
            img4 = cv2.warpAffine(canvas, M[:2] / M[2, 2], size, flags=cv2.INTER_LINEAR,
                                  borderMode=cv2.BORDER_REPLICATE)
        else:
            img4 = cv2.warpPerspective(canvas, M, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return cv2.cvtColor(img4, cv2.COLOR_BGRA2BGR), cv2.extractChannel(img4, 3)

    @staticmethod
    def _project(H: np.ndarray, pts: np.ndarray) -> np.ndarray | None:
        q = pts @ H[:2, :2].T + H[:2, 2]
        w = pts @ H[2, :2] + H[2, 2]
        if (w <= 1e-9).any():
            return None
        return q / w[:, None]

    def _roi(self, px: np.ndarray, pad: int = 1):
        x0 = int(max(0, np.floor(px[:, 0].min()) - pad))
        y0 = int(max(0, np.floor(px[:, 1].min()) - pad))
        x1 = int(min(self.w, np.ceil(px[:, 0].max()) + pad + 1))
        y1 = int(min(self.h, np.ceil(px[:, 1].max()) + pad + 1))
        return (x0, y0, x1, y1) if (x1 > x0 and y1 > y0) else None

    def _water_shadows(self, img: np.ndarray, H: np.ndarray, poses) -> None:
        """Darken the water (and whatever lies there) under every vessel's cast shadows, in one pass: all
        shadow polygons (each caster swept along the sun offset) are filled into one mask, darkened once."""
        polys = []
        for v, (x, y, hd) in zip(self.vessels, poses):
            c, s = np.cos(hd), np.sin(hd)
            rot = np.array([[c, -s], [s, c]])
            for poly, height in self.textures[v.id].water_shadows():
                wp = poly @ rot.T + [x, y]
                off = self.shadow_dir * self.env.shadow_length(height)
                sh = cv2.convexHull(np.vstack([wp, wp + off]).astype(np.float32)).reshape(-1, 2).astype(float)
                px = self._project(H, sh)
                if px is not None:
                    polys.append(px)
        if not polys:
            return
        allp = np.vstack(polys)
        roi = self._roi(allp, 2)
        if roi is None:
            return
        x0, y0, x1, y1 = roi
        mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
        off = np.array([x0, y0], float)
        pts = [np.round(np.clip(p - off, -1e5, 1e5) * 16).astype(np.int32).reshape(-1, 1, 2) for p in polys]
        for q in pts:     # one call per polygon: a multi-polygon fillPoly is even-odd (overlaps would punch holes)
            cv2.fillPoly(mask, [q], 255, lineType=cv2.LINE_AA, shift=4)
        darken(img[y0:y1, x0:x1], mask, 0.24)

    @staticmethod
    def _affine_if_flat(M: np.ndarray, tex_shape, w: int, h: int) -> np.ndarray | None:
        """A 2x3 affine equal to the homography ``M`` to within 0.05 px over the texture, or None."""
        th, tw = tex_shape[:2]
        corners = np.array([[0, 0, 1], [tw, 0, 1], [tw, th, 1], [0, th, 1], [tw / 2, th / 2, 1]], float)
        q = corners @ M.T
        if (q[:, 2] <= 1e-12).any():
            return None
        exact = q[:, :2] / q[:, 2:3]
        A = M[:2] / q[4, 2]
        A = A.copy()
        # first-order expansion about the texture centre: x' = exact_c + J (x - c)
        c = corners[4, :2]
        wc = q[4, 2]
        J = (M[:2, :2] * wc - np.outer(q[4, :2], M[2, :2])) / wc ** 2
        A[:, :2] = J
        A[:, 2] = exact[4] - J @ c
        approx = corners[:, :2] @ A[:, :2].T + A[:, 2]
        return A if float(np.abs(approx - exact).max()) < 0.05 else None

    def _paste(self, img: np.ndarray, tex: np.ndarray, M: np.ndarray, mask: np.ndarray, x0: int, y0: int) -> None:
        """Warp texture ``tex`` through ``M`` (texture px -> frame px) onto ``img`` where ``mask`` (the vessel's
        label pixels in the ROI at ``(x0, y0)``) is set.  Long diagonal hulls are done in horizontal strips,
        each warped only over its own masked columns; near-affine warps use ``warpAffine``."""
        h, w = mask.shape
        dense = cv2.countNonZero(mask) > 0.45 * h * w
        n = 1 if (h < 48 or dense) else int(min(10, h // 32))
        bounds = np.linspace(0, h, n + 1).astype(int)
        for ys, ye in zip(bounds[:-1], bounds[1:]):
            sub = mask[ys:ye]
            bx, by, bw, bh = cv2.boundingRect(sub)
            if bw == 0 or bh == 0:
                continue
            ox, oy = x0 + bx, y0 + ys + by
            Ms = np.array([[1, 0, -ox], [0, 1, -oy], [0, 0, 1.0]]) @ M
            A = self._affine_if_flat(Ms, tex.shape, bw, bh)
            if A is not None:
                warped = cv2.warpAffine(tex, A, (bw, bh), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            else:
                warped = cv2.warpPerspective(tex, Ms, (bw, bh), flags=cv2.INTER_LINEAR,
                                             borderMode=cv2.BORDER_REPLICATE)
            cv2.copyTo(warped, sub[by:by + bh, bx:bx + bw], dst=img[oy:oy + bh, ox:ox + bw])

    def render(self, t: float, index: int = 0) -> RenderedFrame:
        """The frame at time ``t`` (s); ``index`` (frame number) seeds the per-frame noise offsets."""
        t = float(t)
        if not np.isfinite(t):
            raise ValueError(f"render time must be finite, got {t}")
        H = self.camera.homography(t)
        img, water = self._warp_static(H, self.camera.gsd(t))
        labels = np.zeros((self.h, self.w), np.uint16)
        c = self.camera.project(np.array([[0.0, 0.0]]), t)[0]       # the world origin in the image
        if self.opt.glint:
            cw = self.camera.unproject(np.array([[(self.w - 1) / 2, (self.h - 1) / 2]]), t)[0]
            sp = self.camera.project(np.array([cw, cw - self.shadow_dir * 10.0]), t)
            self.glint.apply(img, water, t, sp[1] - sp[0], shift_px=(-c[0], -c[1]))
        poses = [tuple(float(a) for a in v.motion.pose(t)) for v in self.vessels]
        if self.opt.wakes:
            self.wakes.paint(img, water, self.vessels, t, H, shift_px=(-c[0], -c[1]))
        if self.opt.shadows:
            self._water_shadows(img, H, poses)
        shadow_ang = float(np.arctan2(self.shadow_dir[1], self.shadow_dir[0]))
        for v, (x, y, hd) in zip(self.vessels, poses):
            c, s = np.cos(hd), np.sin(hd)
            outline = v.outline @ np.array([[c, -s], [s, c]]).T + [x, y]
            px = self._project(H, outline)
            if px is None:
                continue
            roi = self._roi(px)
            if roi is None:
                continue
            fill_label(labels, px, int(v.id))
            x0, y0, x1, y1 = roi
            mask = (labels[y0:y1, x0:x1] == v.id).view(np.uint8)
            if not mask.any():
                continue
            tex = self.textures[v.id]
            body = np.array([[c, -s, x], [s, c, y], [0.0, 0.0, 1.0]])
            M = H @ body @ tex.tex_to_body                           # texture px -> frame px
            roi = img[y0:y1, x0:x1]
            behind = roi.copy() if self.opt.soft_edges else None
            self._paste(img, tex.image(shadow_ang - hd), M, mask, x0, y0)
            if behind is not None:
                # the hull's outermost label pixels mix half with what lies behind (optics never give a
                # stair-stepped edge); the mix stays inside the label region, so labels and pixels still agree
                edge = cv2.subtract(mask, cv2.erode(mask, _CROSS))
                cv2.copyTo(cv2.addWeighted(roi, 0.5, behind, 0.5, 0.0), edge, dst=roi)
        if self.sprites:
            paint_occluders(img, labels, self.sprites, t)
        img = self.sensor.apply(img, t, index)
        return RenderedFrame(image=np.ascontiguousarray(img), labels=labels)
