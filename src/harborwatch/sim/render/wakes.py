"""Wakes from the closed-form past poses of each moving vessel (``Motion.pose(t - age)``), drawn per frame.

For a vessel moving at time ``t`` the wake is sampled at K past times: the turbulent white-green wash astern
(a band along the stern's past track, widening and fading with age over a few ship lengths), the two thin
bright Kelvin arms (half-angle 19.5 degrees) and short bow waves.  Tugs leave a short, wide, very white wash;
moored or stopped vessels none (intensity scales with the speed the vessel had at each past time).  Drawing
happens for all vessels at once in a half-resolution layer that is blurred, upsampled, textured with a pre-made
foam tile (fixed to the world) and added only onto water pixels, so the water's colour tints the foam.

Example::

    >>> import types
    >>> from harborwatch.sim.world import Motion
    >>> v = types.SimpleNamespace(kind="tug", length=30.0, beam=9.0, moored=False, motion=Motion(0, 0, 0, 4.0))
    >>> wake_geometry(v, 10.0)["wash"].shape
    (13, 2)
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


def _sample(m, ts: np.ndarray):
    x, y, h = (np.asarray(a, float) for a in m.pose(ts))
    return np.stack([x, y, h, _speed(m, ts)], axis=1)


def wake_geometry(v, t: float, k: int = 12, cache: dict | None = None):
    """World-space wake polylines of vessel ``v`` at time ``t`` (s), or None (moored / not moving recently).

    The past poses are sampled at ``t`` and at k fixed grid times ``j * dt`` before it (``dt`` a power of two
    of seconds chosen from the speed), so the wake stays put on the water between frames and, with a
    ``cache`` dict (grid time -> pose), each frame only evaluates the closed-form pose at ``t`` and at the
    grid times that are new.  Returns a dict of arrays: ``wash`` (k+1, 2) the stern's past track with
    ``wash_w`` (k,) widths m and ``wash_i`` (k,) intensities 0..1 per segment; ``arms`` (2, k+1, 2) the Kelvin
    arms with ``arm_w`` m and ``arm_i`` (k,); ``bow`` (2, 6, 2) the bow waves (intensity ``bow_i``, width
    ``bow_w`` m).
    """
    if getattr(v, "moored", False):
        return None
    m = v.motion
    L, B = float(v.length), float(v.beam)
    kind = getattr(v, "kind", "small")
    tug = kind == "tug"
    length_mult = 1.6 if tug else (4.0 if kind in ("small", "yacht") else 2.6)
    span = float(np.clip(length_mult * L, 25.0, 900.0))
    sp3 = _speed(m, np.array([t, t - 5.0, t - span / 0.5]))
    if sp3.max() < 0.25:
        return None
    tw = span / max(float(sp3[:2].max()), 0.5)
    dt = float(2.0 ** np.round(np.log2(tw / k)))
    j0 = int(np.floor(t / dt))
    js = j0 - np.arange(k)
    # every grid pose is evaluated on its own (a length-1 array), so cached and fresh values are bit-identical
    # whatever order frames are rendered in (vectorised transcendental ufuncs may differ in the last ulp)
    if cache is None:
        grid = np.vstack([_sample(m, np.array([j * dt])) for j in js])
    else:
        missing = [int(j) for j in js if (dt, int(j)) not in cache]
        if missing:
            for j in missing:
                cache[(dt, j)] = _sample(m, np.array([j * dt]))[0]
            if len(cache) > 8 * k:                                   # forget what has left the wake
                for key in [q for q in cache if q[0] != dt or q[1] < js[-1]]:
                    del cache[key]
        grid = np.array([cache[(dt, int(j))] for j in js])
    st = np.vstack([_sample(m, np.array([t])), grid])
    x, y, h, sp = st.T
    ages = t - np.r_[t, js * dt]
    if sp.max() < 0.25:
        return None
    e = np.stack([np.cos(h), np.sin(h)], axis=1)
    n = np.stack([-np.sin(h), np.cos(h)], axis=1)
    c = np.stack([x, y], axis=1)
    stern = c - e * (L / 2)
    bow = c[0] + e[0] * (L / 2)
    step = np.r_[0.0, np.hypot(*np.diff(stern, axis=0).T)]
    dist = np.cumsum(step)
    f = np.clip(ages / tw, 0.0, 1.0)
    energy = np.clip(sp / (2.5 if L < 40 else 5.0), 0.0, 1.0) ** 0.7
    inten = (np.exp(-3.5 * f) * energy)[:-1] * (step[1:] > 1e-6)
    w0, w1 = (1.0 * B, 2.2 * B) if tug else (0.5 * B, 1.2 * B)
    arm_off = dist[:, None] * KELVIN + B / 2
    arms = np.stack([stern - n * arm_off, stern + n * arm_off])
    sb = np.linspace(0.0, 0.45 * L, 6)[:, None]
    side = np.minimum(1.0, sb / (0.25 * L)) * B / 2 + sb * 0.25
    bows = np.stack([bow - e[0] * sb - n[0] * side, bow - e[0] * sb + n[0] * side])
    return {"wash": stern, "wash_w": w0 + (w1 - w0) * f[:-1], "wash_i": (0.95 if tug else 0.6) * inten,
            "arms": arms, "arm_w": max(0.25, 0.06 * B) * (1 + 2 * f[:-1]), "arm_i": 0.38 * inten,
            "bow": bows, "bow_i": 0.9 * float(energy[0]), "bow_w": max(0.3, 0.08 * B)}


class WakePainter:
    """Draws all wakes of a frame into one half-resolution layer, then adds it (textured with a pre-made foam
    tile, only on water) to the frame: one blend per frame whatever the number of vessels."""

    def __init__(self, rng: np.random.Generator, width: int, height: int, scale: int = 2):
        self.w, self.h, self.f = int(width), int(height), int(scale)
        s = 256
        g = cv2.resize(rng.random((s // 8, s // 8)).astype(np.float32), (s, s), interpolation=cv2.INTER_CUBIC)
        fine = cv2.GaussianBlur(rng.random((s, s)).astype(np.float32), (0, 0), 1.2)
        foam = np.clip(0.5 + 0.6 * (g - 0.5) + 1.8 * (fine - 0.5), 0.08, 1.0)
        reps = (self.h + 2 * s) // s + 1, (self.w + 2 * s) // s + 1
        self.foam = np.tile((foam * 255).astype(np.uint8), reps)
        self.period = s
        self.small = np.zeros(((self.h + self.f - 1) // self.f, (self.w + self.f - 1) // self.f), np.uint8)
        self.caches: dict[int, dict] = {}

    def paint(self, img: np.ndarray, water: np.ndarray, vessels, t: float, H: np.ndarray,
              shift_px=(0.0, 0.0)) -> None:
        """Add the wakes of ``vessels`` at time ``t`` to ``img`` (H, W, 3) in place (world->pixel ``H``)."""
        layer = self.small
        layer[:] = 0
        drawn = False
        box = [np.inf, np.inf, -np.inf, -np.inf]
        f = float(self.f)
        lh, lw = layer.shape
        for v in vessels:
            g = wake_geometry(v, t, cache=self.caches.setdefault(int(v.id), {}))
            if g is None:
                continue
            k = len(g["wash"])
            pts = np.vstack([g["wash"], g["arms"].reshape(-1, 2), g["bow"].reshape(-1, 2)])
            q = pts @ H[:2, :2].T + H[:2, 2]
            wq = pts @ H[2, :2] + H[2, 2]
            if (wq <= 1e-9).any():
                continue
            q = q / wq[:, None] / f
            lo, hi = q.min(axis=0), q.max(axis=0)
            if hi[0] < -20 or hi[1] < -20 or lo[0] > lw + 20 or lo[1] > lh + 20:
                continue
            gsd = gsd_of(H, wq)
            pad = float(max(g["wash_w"].max(), 1.0) / gsd / f) + 4
            box = [min(box[0], lo[0] - pad), min(box[1], lo[1] - pad), max(box[2], hi[0] + pad),
                   max(box[3], hi[1] + pad)]
            fx = np.round(np.clip(q, -1e4, 1e4) * 16).astype(np.int32)
            wash, arms, bows = fx[:k], fx[k: 3 * k].reshape(2, k, 2), fx[3 * k:].reshape(2, -1, 2)
            wv = np.clip(g["wash_i"] * 255, 0, 255).astype(int)
            wt = np.maximum(1, np.round(g["wash_w"] / gsd / f)).astype(int)
            for i in np.flatnonzero(wv >= 4):
                cv2.line(layer, tuple(wash[i]), tuple(wash[i + 1]), int(wv[i]), int(wt[i]), cv2.LINE_8, 4)
                drawn = True
            # Kelvin arms: polylines in 3 chunks of constant intensity/width (cheap, fading with age)
            ai, aw = g["arm_i"].tolist(), g["arm_w"].tolist()
            for lo_i, hi_i in ((0, k // 3), (k // 3, 2 * k // 3), (2 * k // 3, k - 1)):
                if hi_i <= lo_i:
                    continue
                cnt = hi_i + 1 - lo_i
                val = int(min(255.0, 255.0 * sum(ai[lo_i: hi_i + 1]) / cnt))
                if val < 4:
                    continue
                th = int(max(1, round(sum(aw[lo_i: hi_i + 1]) / cnt / gsd / f)))
                cv2.polylines(layer, [arms[0, lo_i: hi_i + 1], arms[1, lo_i: hi_i + 1]], False, val, th, cv2.LINE_8, 4)
                drawn = True
            bv = int(np.clip(255 * g["bow_i"], 0, 255))
            if bv >= 4:
                cv2.polylines(layer, list(bows), False, bv, int(max(1, round(g["bow_w"] / gsd / f))), cv2.LINE_8, 4)
                drawn = True
        if not drawn:
            return
        # composite only over the layer's drawn box (blur margin included), mapped to full resolution
        lx0, ly0 = int(max(0, np.floor(box[0]))), int(max(0, np.floor(box[1])))
        lx1, ly1 = int(min(lw, np.ceil(box[2]))), int(min(lh, np.ceil(box[3])))
        if lx1 <= lx0 or ly1 <= ly0:
            return
        sub = cv2.GaussianBlur(layer[ly0:ly1, lx0:lx1], (0, 0), 0.9)
        fi = self.f
        big = cv2.resize(sub, ((lx1 - lx0) * fi, (ly1 - ly0) * fi), interpolation=cv2.INTER_LINEAR)
        X0, Y0 = lx0 * fi, ly0 * fi
        X1, Y1 = min(self.w, lx1 * fi), min(self.h, ly1 * fi)
        alpha = np.ascontiguousarray(big[: Y1 - Y0, : X1 - X0])
        ox = int(np.floor(-shift_px[0] % self.period)) + X0
        oy = int(np.floor(-shift_px[1] % self.period)) + Y0
        cv2.multiply(alpha, self.foam[oy: oy + (Y1 - Y0), ox: ox + (X1 - X0)], dst=alpha, scale=1.0 / 255.0)
        cv2.multiply(alpha, water[Y0:Y1, X0:X1], dst=alpha, scale=1.0 / 255.0)
        add_gray(img[Y0:Y1, X0:X1], alpha)


def gsd_of(H: np.ndarray, wq: np.ndarray) -> float:
    """Approximate m/px of the homography ``H`` near points whose projective weights are ``wq``."""
    return 1.0 / max(float(np.sqrt(abs(np.linalg.det(H[:2, :2] / wq.mean())))), 1e-9)
