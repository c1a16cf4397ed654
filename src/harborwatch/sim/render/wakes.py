"""Wakes from the closed-form past poses of each moving vessel (``Motion.pose(t - age)``), drawn per frame.

For a vessel moving at time ``t`` the wake is sampled at K past times: the turbulent white-green wash astern
(a band along the stern's past track, widening and fading with age over a few ship lengths), the two thin
bright Kelvin arms (half-angle 19.5 degrees) and short bow waves.  Tugs leave a short, wide, very white wash;
moored or stopped vessels none (intensity scales with the speed the vessel had at each past time).  Drawing
happens for all vessels at once in a third-resolution layer that is blurred, upsampled, textured with a pre-made
foam tile (fixed to the world) and added only onto water pixels, so the water's colour tints the foam.

Example::

    >>> import types
    >>> from harborwatch.sim.world import Motion
    >>> v = types.SimpleNamespace(kind="tug", length=30.0, beam=9.0, moored=False, motion=Motion(0, 0, 0, 4.0))
    >>> len(wake_geometry(v, 10.0)[0]) > 0
    True
"""

from __future__ import annotations

import cv2
import numpy as np

from .compose import add_gray

KELVIN = np.tan(np.deg2rad(19.47))


def _speed(motion, t: np.ndarray) -> np.ndarray:
    if hasattr(motion, "speed"):
        return np.asarray(motion.speed(t), float)
    vx, vy = motion.velocity(t)
    return np.hypot(vx, vy)


def wake_geometry(v, t: float, k: int = 16):
    """World-space wake primitives of vessel ``v`` at time ``t`` (s).

    Returns ``(segments, strength)``: ``segments`` a list of ``(p0 (2,), p1 (2,), width_m, intensity 0..1)``
    world line segments, empty when the vessel is moored or has not moved recently; ``strength`` overall 0..1.
    """
    if getattr(v, "moored", False):
        return [], 0.0
    m = v.motion
    L, B = float(v.length), float(v.beam)
    kind = getattr(v, "kind", "small")
    sp_now = float(_speed(m, np.array([t]))[0])
    tug = kind == "tug"
    length_mult = 1.6 if tug else (4.0 if kind in ("small", "yacht") else 2.6)
    span = float(np.clip(length_mult * L, 25.0, 900.0))
    sp_ref = max(sp_now, float(_speed(m, np.array([t - 5.0]))[0]), 0.5)
    tw = span / sp_ref
    ages = np.linspace(0.0, tw, k + 1)
    ts = t - ages
    sp = _speed(m, ts)
    if sp.max() < 0.25:
        return [], 0.0
    x, y, h = m.pose(ts)
    x, y, h = np.asarray(x, float), np.asarray(y, float), np.asarray(h, float)
    e = np.stack([np.cos(h), np.sin(h)], axis=1)
    n = np.stack([-np.sin(h), np.cos(h)], axis=1)
    c = np.stack([x, y], axis=1)
    stern = c - e * (L / 2)
    bow = c + e * (L / 2)
    step = np.r_[0.0, np.hypot(*np.diff(stern, axis=0).T)]
    dist = np.cumsum(step)
    fade = np.exp(-3.5 * ages / tw)
    energy = np.clip(sp / (2.5 if L < 40 else 5.0), 0.0, 1.0) ** 0.7
    inten = fade * energy
    segs = []
    w0, w1 = (1.0 * B, 2.2 * B) if tug else (0.5 * B, 1.2 * B)
    wash_i = 0.95 if tug else 0.6
    for i in range(k):
        if step[i + 1] <= 1e-6:
            continue
        f = ages[i] / tw
        segs.append((stern[i], stern[i + 1], w0 + (w1 - w0) * f, wash_i * inten[i]))
    arm_w = max(0.25, 0.06 * B)
    for sgn in (-1.0, 1.0):
        arm = stern + n * sgn * (dist[:, None] * KELVIN + B / 2)
        for i in range(k):
            if step[i + 1] > 1e-6:
                segs.append((arm[i], arm[i + 1], arm_w * (1 + 2 * ages[i] / tw), 0.5 * inten[i]))
        # bow wave: from the stem along the hull side, diverging
        s = np.linspace(0.0, 0.45 * L, 6)
        pts = bow[0] - e[0] * s[:, None] + n[0] * sgn * (np.minimum(1.0, s / (0.25 * L))[:, None] * B / 2
                                                       + s[:, None] * 0.25)
        for i in range(5):
            segs.append((pts[i], pts[i + 1], max(0.3, 0.08 * B), 0.9 * energy[0]))
    return segs, float(energy[0])


class WakePainter:
    """Draws all wakes of a frame into one third-resolution layer, then adds it (textured with a pre-made foam
    tile, only on water) to the frame: one blend per frame whatever the number of vessels."""

    def __init__(self, rng: np.random.Generator, width: int, height: int, scale: int = 3):
        self.w, self.h, self.f = int(width), int(height), int(scale)
        s = 256
        g = cv2.resize(rng.random((s // 8, s // 8)).astype(np.float32), (s, s), interpolation=cv2.INTER_CUBIC)
        fine = cv2.GaussianBlur(rng.random((s, s)).astype(np.float32), (0, 0), 1.2)
        foam = np.clip(0.5 + 0.6 * (g - 0.5) + 1.8 * (fine - 0.5), 0.08, 1.0)
        reps = (self.h + s) // s + 1, (self.w + s) // s + 1
        self.foam = np.tile((foam * 255).astype(np.uint8), reps)
        self.period = s
        self.small = np.zeros(((self.h + self.f - 1) // self.f, (self.w + self.f - 1) // self.f), np.uint8)

    def paint(self, img: np.ndarray, water: np.ndarray, vessels, t: float, H: np.ndarray,
              shift_px=(0.0, 0.0)) -> None:
        """Add the wakes of ``vessels`` at time ``t`` to ``img`` (H, W, 3) in place (world->pixel ``H``)."""
        layer = self.small
        layer[:] = 0
        drawn = False
        one, f = 16, float(self.f)
        for v in vessels:
            segs, _ = wake_geometry(v, t)
            if not segs:
                continue
            pts = np.array([p for s in segs for p in (s[0], s[1])])
            q = pts @ H[:2, :2].T + H[:2, 2]
            wq = pts @ H[2, :2] + H[2, 2]
            if (wq <= 1e-9).any():
                continue
            q = q / wq[:, None] / f
            lo, hi = q.min(axis=0), q.max(axis=0)
            if hi[0] < -50 or hi[1] < -50 or lo[0] > layer.shape[1] + 50 or lo[1] > layer.shape[0] + 50:
                continue
            q = np.clip(q, -1e4, 1e4)
            gsd = 1.0 / max(np.sqrt(abs(np.linalg.det(H[:2, :2] / wq.mean()))), 1e-9)
            for i, (_, _, width, inten) in enumerate(segs):
                val = int(np.clip(255 * inten, 0, 255))
                if val < 4:
                    continue
                a, b = q[2 * i], q[2 * i + 1]
                th = int(max(1, round(width / gsd / f)))
                cv2.line(layer, (int(a[0] * one), int(a[1] * one)), (int(b[0] * one), int(b[1] * one)), val, th,
                         cv2.LINE_8, 4)
                drawn = True
        if not drawn:
            return
        layer = cv2.GaussianBlur(layer, (0, 0), 1.0)
        alpha = cv2.resize(layer, (self.w, self.h), interpolation=cv2.INTER_LINEAR)
        ox = int(np.floor(-shift_px[0] % self.period))
        oy = int(np.floor(-shift_px[1] % self.period))
        cv2.multiply(alpha, self.foam[oy: oy + self.h, ox: ox + self.w], dst=alpha, scale=1.0 / 255.0)
        cv2.multiply(alpha, water, dst=alpha, scale=1.0 / 255.0)
        add_gray(img, alpha)
