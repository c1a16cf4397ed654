"""Water: the static base texture of the world canvas, and the cheap per-frame glint and shimmer layers.

The base (world space, drawn once): very dark navy/teal/olive from :class:`Environment`, large colour
gradients, mottled small waves (a periodic FFT wave tile with a wind-aligned spectrum at the scale of the
canvas), browner shallow water near land, and smooth sheltered water close to quays.

Per frame (image space, pre-generated tiles, no fresh random numbers): a scrolling speckle of sun glint
inside a broad bright patch on the sun's side of the image (the specular point of a nadir camera lies towards
the sun; shadows fall the other way), and a faint scrolling wave shimmer, both only on water pixels.

Example::

    >>> t = wave_tile(np.random.default_rng(0), 64, 8.0, 0.0)
    >>> t.shape, abs(float(t.mean())) < 1e-3
    ((64, 64), True)
"""

from __future__ import annotations

import cv2
import numpy as np

from .environment import Environment


def wave_tile(rng: np.random.Generator, size: int, wavelength_px: float, wind_dir: float,
              spread: float = 4.0) -> np.ndarray:
    """(size, size) float32 periodic wave height field, zero mean, unit std.

    Spectrum: a ring at ``1 / wavelength_px`` cycles/px (relative width 0.5) times ``cos^spread`` of the angle
    to ``wind_dir`` (rad, image/world angle from +x towards +y), so crests lie across the wind.  Wavelengths
    below 2.5 px are clamped to 2.5 px (finer waves would alias).
    """
    lam = max(float(wavelength_px), 2.5)
    fy = np.fft.fftfreq(size)[:, None]
    fx = np.fft.fftfreq(size)[None, :]
    f = np.hypot(fx, fy)
    f0 = 1.0 / lam
    ang = np.arctan2(fy, fx) - wind_dir
    spec = np.exp(-(((f - f0) / (0.5 * f0)) ** 2)) * np.abs(np.cos(ang)) ** spread
    spec[0, 0] = 0.0
    noise = rng.normal(size=(size, size)) + 1j * rng.normal(size=(size, size))
    h = np.fft.ifft2(noise * np.sqrt(spec)).real
    sd = h.std()
    return ((h - h.mean()) / (sd if sd > 0 else 1.0)).astype(np.float32)


def smooth_field(rng: np.random.Generator, shape: tuple[int, int], cells: int) -> np.ndarray:
    """(H, W) float32 smooth random field in about [-1, 1]: a ``cells``-wide random grid upsampled cubically."""
    h, w = shape
    gh = max(2, int(round(cells * h / max(h, w))) + 2)
    gw = max(2, int(round(cells * w / max(h, w))) + 2)
    g = rng.uniform(-1, 1, size=(gh, gw)).astype(np.float32)
    return np.clip(cv2.resize(g, (w, h), interpolation=cv2.INTER_CUBIC), -1.2, 1.2)


def _tiled(tile: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    reps = (shape[0] // tile.shape[0] + 1, shape[1] // tile.shape[1] + 1)
    return np.tile(tile, reps)[: shape[0], : shape[1]]


def water_base(rng: np.random.Generator, env: Environment, water: np.ndarray, res: float) -> np.ndarray:
    """Static water texture (H, W, 3) uint8 BGR for a canvas of ``res`` m/px.

    ``water`` (H, W) uint8, 255 where the canvas is water (distance to land drives shallow colour and shelter).
    """
    h, w = water.shape
    base = np.asarray(env.water_tint, np.float32)
    # large-scale colour drift: towards teal / olive / navy variants, and brightness
    var = float(env.water_variation)
    cells = int(np.clip(max(h, w) * res / 250.0, 2, 12))
    b1 = smooth_field(rng, (h, w), cells)
    b2 = smooth_field(rng, (h, w), cells)
    bright = 1.0 + 0.22 * var * b1
    alt = np.array([base[0] * 0.8, base[1] * 1.15, base[2] * 0.85], np.float32)  # greener variant
    img = base[None, None, :] * (1 - 0.5 * var * np.clip(b2, 0, 1))[..., None] \
        + alt[None, None, :] * (0.5 * var * np.clip(b2, 0, 1))[..., None]
    img *= bright[..., None]
    # shallow and sheltered water near land
    if water.min() == 0:
        dist = cv2.distanceTransform((water > 0).astype(np.uint8), cv2.DIST_L2, 5) * res  # metres to land
    else:
        dist = np.full((h, w), 1e4, np.float32)
    patch = 0.5 + 0.5 * smooth_field(rng, (h, w), cells * 2)
    brown = np.array([44, 66, 78], np.float32)
    sh = (float(env.shallow) * np.exp(-dist / 40.0) * patch)[..., None]
    img = img * (1 - sh) + brown * sh
    shelter = np.clip((dist - 8.0) / 140.0, 0.0, 1.0)
    calm = 0.35 + 0.65 * np.clip(0.6 + smooth_field(rng, (h, w), cells), 0, 1)
    amp = float(env.wave_amplitude) * (0.3 + 0.7 * shelter) * calm
    # small waves (and a longer swell) at their physical scale
    size = 512 if max(h, w) > 512 else 256
    lam = float(env.wave_length) / res
    waves = _tiled(wave_tile(rng, size, lam, env.wind_direction), (h, w))
    swell = _tiled(wave_tile(rng, size, min(lam * 7.0, size / 3), env.wind_direction + 0.3, 2.0), (h, w))
    fine = 1.0 if lam >= 2.5 else lam / 2.5                      # sub-pixel waves average out
    wv = (0.7 * fine * waves + 0.5 * swell) * amp
    img *= (1.0 + 0.16 * wv)[..., None]
    sky = np.array([95, 85, 75], np.float32)
    crest = np.clip(wv - 0.9, 0, None)[..., None] * 0.06
    img = img * (1 - crest) + sky * crest
    light = np.asarray(env.light_color, np.float32)
    return np.clip(img * light, 0, 255).astype(np.uint8)


class GlintLayer:
    """Per-frame sun glint and wave shimmer from pre-generated image-space tiles.

    ``apply(img, water, t, index, sun_dir_px, shift_px)`` adds, in place, on pixels where ``water`` > 0:
    a glint speckle (tile scrolled with time) inside a broad patch centred ``sun_dir_px`` away from the
    image centre (its strength from ``env.glint`` and the sun elevation), plus a faint shimmer.
    """

    def __init__(self, rng: np.random.Generator, env: Environment, width: int, height: int, gsd: float):
        self.w, self.h = int(width), int(height)
        self.env = env
        pad = 256                                                   # = the tiles' period: offsets wrap seamlessly
        th, tw = self.h + pad, self.w + pad
        lam = float(np.clip(2.0 / max(gsd, 1e-3), 2.5, 7.0))        # glints are small facets at any scale
        tile = wave_tile(rng, 256, lam, env.wind_direction)
        sp = _tiled(tile, (th, tw))
        thr = 1.9 if lam >= 4.0 else 2.3                           # pixel-sized glints: sparser
        speck = np.clip(sp - thr, 0, None) ** 1.5                  # only the sharpest crests glint
        self.speckle = np.clip(speck / max(float(speck.max()), 1e-6) * 255 * 1.6, 0, 255).astype(np.uint8)
        shim = _tiled(wave_tile(rng, 256, max(2.5, 3.0 / max(gsd, 1e-3)), env.wind_direction + 0.5), (th, tw))
        # only the crests brighten (one masked add per frame); the mean lift is under one grey level
        self.shimmer_pos = np.clip(shim * 3.0 * env.wave_amplitude, 0, 255).astype(np.uint8)
        self.pad = pad
        # broad patch: gaussian of ~0.45 frame widths on a canvas twice the frame, cropped per frame
        yy, xx = np.mgrid[0: 2 * self.h, 0: 2 * self.w].astype(np.float32)
        s = 0.3 * max(self.w, self.h)
        g = np.exp(-(((xx - self.w) ** 2 + (yy - self.h) ** 2) / (2 * s * s)))
        elev = float(env.sun_elevation)
        self.strength = float(env.glint) * float(np.clip((elev - 0.15) / 0.9, 0.05, 1.0))
        self.patch = (g * 255).astype(np.uint8)
        self.sheen = (g * g * 25.5 * self.strength).astype(np.uint8)      # faint broad brightening
        self.reach = 0.5 * max(self.w, self.h) * (1.6 - elev)     # glint centre further out at low sun
        self._buf = np.empty((self.h, self.w), np.uint8)

    def apply(self, img: np.ndarray, water: np.ndarray, t: float, sun_dir_px, shift_px=(0.0, 0.0)) -> None:
        """Add glint and shimmer to ``img`` (H, W, 3) uint8 in place where ``water`` (H, W) uint8 > 0."""
        p = self.pad
        wd = np.array([np.cos(self.env.wind_direction), np.sin(self.env.wind_direction)])
        drift = wd * 6.0 * t
        ox = int(np.floor((shift_px[0] + drift[0]) % p))
        oy = int(np.floor((shift_px[1] + drift[1]) % p))
        sl = (slice(oy, oy + self.h), slice(ox, ox + self.w))
        pos = self._buf
        np.copyto(pos, self.shimmer_pos[sl])
        if self.strength > 0.02:
            d = np.asarray(sun_dir_px, float)
            n = float(np.hypot(*d))
            d = d / n if n > 0 else np.zeros(2)
            cx = int(np.clip(self.w / 2 + d[0] * self.reach, 0, self.w))     # towards the sun
            cy = int(np.clip(self.h / 2 + d[1] * self.reach, 0, self.h))
            psl = (slice(self.h - cy, 2 * self.h - cy), slice(self.w - cx, 2 * self.w - cx))
            o2x = int(np.floor((shift_px[0] - 11.0 * t * wd[1] + 37) % p))     # glitter moves its own way
            o2y = int(np.floor((shift_px[1] + 11.0 * t * wd[0] + 91) % p))
            spk = self.speckle[o2y: o2y + self.h, o2x: o2x + self.w]
            cv2.add(pos, cv2.multiply(spk, self.patch[psl], scale=self.strength / 255.0), dst=pos)
            cv2.add(pos, self.sheen[psl], dst=pos)
        cv2.add(img, cv2.cvtColor(pos, cv2.COLOR_GRAY2BGR), dst=img, mask=water)
