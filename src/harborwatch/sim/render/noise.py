"""The drone camera's imperfections, per frame, from pre-generated tiles (no fresh full-frame random numbers).

Sensor noise (a Gaussian tile cropped at a random offset each frame), auto-exposure (slow drift plus a gentle
response to the scene's brightness),
vignetting, atmospheric haze rising at low sun, motion blur in gusts (a smooth pseudo-random gust signal
over time; a line kernel along the gust direction), and optional JPEG compression (blocks in flat dark
water).  Everything is deterministic given the seed and the frame index.

Example::

    >>> cam = SensorModel(np.random.default_rng(0), 64, 48, haze=0.2, noise=0.02)
    >>> out = cam.apply(np.full((48, 64, 3), 40, np.uint8), 0.0, 0)
    >>> out.shape, out.dtype.name
    ((48, 64, 3), 'uint8')
"""

from __future__ import annotations

import cv2
import numpy as np


class SensorModel:
    """Per-frame camera effects for ``width`` x ``height`` frames.

    ``noise``: sensor noise std as a fraction of 255; ``vignette``: corner darkening 0..1; ``haze`` 0..1;
    ``haze_color`` BGR; ``exposure`` base gain; ``exposure_drift``: scale of the slow gain wander (1 = +-7 %);
    ``motion_blur``: scale of gust blur (1 = up to ~9 px at 1280 px width; 0 = never); ``jpeg_quality``:
    None or 1..100; ``seed`` for the per-frame offsets.
    """

    def __init__(self, rng: np.random.Generator, width: int, height: int, noise: float = 0.015,
                 vignette: float = 0.25, haze: float = 0.0, haze_color=(205, 200, 195), exposure: float = 1.0,
                 exposure_drift: float = 1.0, motion_blur: float = 1.0, jpeg_quality: int | None = None,
                 seed: int = 0):
        self.w, self.h = int(width), int(height)
        self.seed = int(seed)
        self.pad = 48
        sd = float(noise) * 255.0
        self.noise_on = sd > 0.05
        if self.noise_on:
            tile = rng.normal(0.0, sd, size=(self.h + self.pad, self.w + self.pad, 3)).astype(np.float32)
            self.npos = np.clip(tile, 0, 255).astype(np.uint8)
            self.nneg = np.clip(-tile, 0, 255).astype(np.uint8)
        yy, xx = np.mgrid[0:self.h, 0:self.w].astype(np.float32)
        r2 = ((xx - (self.w - 1) / 2) / (self.w / 2)) ** 2 + ((yy - (self.h - 1) / 2) / (self.h / 2)) ** 2
        vig = np.clip(1.0 - float(vignette) * r2 / 2.0, 0.0, 1.0)
        self.vig = cv2.merge([(vig * 255).astype(np.uint8)] * 3)
        self.haze = float(np.clip(haze, 0, 0.95))
        # integer Scalars: cv2.add with a float Scalar is some 50x slower than with an integer one
        self.haze_color = tuple(int(round(float(c) * self.haze)) for c in haze_color) + (0,)
        if self.noise_on and self.haze > 0:        # fold the constant haze into the positive noise tile
            self.npos = cv2.add(self.npos, self.haze_color)
        self.exposure = float(exposure)
        self.drift = float(exposure_drift)
        self.phase = rng.uniform(0, 2 * np.pi, 6)
        self.blur = float(motion_blur)
        self.jpeg = None if jpeg_quality is None else int(np.clip(jpeg_quality, 1, 100))

    def gain(self, t: float) -> float:
        """Auto-exposure gain at ``t`` s (slow wander around ``exposure``)."""
        p = self.phase
        return self.exposure * (1.0 + self.drift * (0.045 * np.sin(2 * np.pi * t / 13.0 + p[0])
                                                    + 0.025 * np.sin(2 * np.pi * t / 4.3 + p[1])))

    def metering(self, img: np.ndarray) -> float:
        """Auto-exposure response to the scene: a gain in [0.82, 1.2] pulling the mean level (sampled on an
        8 px grid) towards 70, gently (power 0.2): dark open water is lifted, bright quays pull it down.
        1.0 when ``exposure_drift`` is 0."""
        if self.drift <= 0:
            return 1.0
        m = float(img[::8, ::8].mean())
        return float(np.clip((70.0 / max(m, 1.0)) ** 0.2, 0.82, 1.2))

    def gust(self, t: float) -> tuple[float, float]:
        """``(blur length px, direction rad)`` of motion blur at ``t`` s; length 0 outside gusts."""
        p = self.phase
        g = (np.sin(2 * np.pi * t / 7.1 + p[2]) + np.sin(2 * np.pi * t / 2.9 + p[3]) * 0.7
             + np.sin(2 * np.pi * t / 1.3 + p[4]) * 0.4) / 2.1
        thr = 0.72
        if self.blur <= 0 or g <= thr:
            return 0.0, 0.0
        length = self.blur * 9.0 * (g - thr) / (1 - thr) * self.w / 1280.0
        return float(length), float(p[5] + 0.6 * np.sin(2 * np.pi * t / 5.0))

    def apply(self, img: np.ndarray, t: float, index: int) -> np.ndarray:
        """Camera effects on ``img`` (H, W, 3) uint8 (modified in place when possible); returns the frame."""
        length, ang = self.gust(t)
        if length >= 1.5:
            k = int(np.ceil(length)) | 1
            ker = np.zeros((k, k), np.float32)
            c = (k - 1) / 2
            d = np.array([np.cos(ang), np.sin(ang)]) * c
            cv2.line(ker, (int(round(c - d[0])), int(round(c - d[1]))), (int(round(c + d[0])), int(round(c + d[1]))),
                     1.0, 1, cv2.LINE_AA)
            ker /= max(float(ker.sum()), 1e-6)
            img = cv2.filter2D(img, -1, ker, borderType=cv2.BORDER_REPLICATE)
        g = self.gain(t) * (1.0 - self.haze) * self.metering(img)
        cv2.multiply(img, self.vig, dst=img, scale=g / 255.0)
        if self.haze > 0 and not self.noise_on:
            cv2.add(img, self.haze_color, dst=img)
        if self.noise_on:
            r = np.random.default_rng([self.seed, int(index) & 0x7FFFFFFF])
            ox, oy = (int(v) for v in r.integers(0, self.pad, 2))
            ox2, oy2 = (int(v) for v in r.integers(0, self.pad, 2))
            cv2.add(img, self.npos[oy:oy + self.h, ox:ox + self.w], dst=img)
            cv2.subtract(img, self.nneg[oy2:oy2 + self.h, ox2:ox2 + self.w], dst=img)
        if self.jpeg is not None:
            ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, self.jpeg])
            if ok:
                img = cv2.imdecode(buf, cv2.IMREAD_COLOR)
        return img
