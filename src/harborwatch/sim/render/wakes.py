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
    >>> wake_batch([v, v], 10.0)["arms"].shape
    (2, 2, 13, 2)
"""

from __future__ import annotations

import cv2
import numpy as np


KELVIN = np.tan(np.deg2rad(19.47))
_FOAM_TINT = (0.86, 1.0, 0.82, 0.0)    # BGR gains of the added foam


def _speed(motion, t: np.ndarray) -> np.ndarray:
    if hasattr(motion, "speed"):
        return np.asarray(motion.speed(t), float)
    vx, vy = motion.velocity(t)
    return np.hypot(vx, vy)


def _sample(m, ts: np.ndarray):
    x, y, h = (np.asarray(a, float) for a in m.pose(ts))
    return np.stack([x, y, h, _speed(m, ts)], axis=1)


def _past_states(v, t: float, k: int, cache: dict | None):
    """``(states (k+1, 4) [x, y, heading, speed], ages (k+1,) s, wake duration s)`` or None.

    The past poses are sampled at ``t`` and at k fixed grid times ``j * dt`` before it (``dt`` a power of two
    of seconds chosen from the speed), so the wake stays put on the water between frames; with a ``cache``
    dict (grid time -> state) each frame only evaluates the closed-form pose at ``t`` and at new grid times.
    """
    if getattr(v, "moored", False):
        return None
    m = v.motion
    L = float(v.length)
    kind = getattr(v, "kind", "small")
    length_mult = 1.6 if kind == "tug" else (4.0 if kind in ("small", "yacht") else 2.6)
    span = float(np.clip(length_mult * L, 25.0, 900.0))
    sp3 = _speed(m, np.array([t, t - 5.0, t - span / 0.5]))
    if sp3.max() < 0.25:
        return None
    tw = span / max(float(sp3[:2].max()), 0.5)
    dt = float(2.0 ** np.round(np.log2(tw / k)))
    j0 = int(np.floor(t / dt))
    js = range(j0, j0 - k, -1)
    # every grid pose is evaluated on its own (a length-1 array), so cached and fresh values are bit-identical
    # whatever order frames are rendered in (vectorised transcendental ufuncs may differ in the last ulp)
    if cache is None:
        cache = {}
    rows = [_sample(m, np.array([t]))[0]]
    for j in js:
        row = cache.get((dt, j))
        if row is None:
            row = cache[(dt, j)] = _sample(m, np.array([j * dt]))[0]
        rows.append(row)
    if len(cache) > 8 * k:                                           # forget what has left the wake
        for key in [q for q in cache if q[0] != dt or q[1] <= j0 - k]:
            del cache[key]
    st = np.array(rows)
    if st[:, 3].max() < 0.25:
        return None
    ages = t - np.r_[t, np.arange(j0, j0 - k, -1) * dt]
    return st, ages, tw


def wake_batch(vessels, t: float, k: int = 12, caches: dict | None = None):
    """Wake polylines of all moving ``vessels`` at time ``t`` at once (world metres), or None if none moves.

    Returns a dict: ``index`` (V,) positions in ``vessels`` of the V vessels with a wake; ``wash`` (V, k+1, 2)
    the sterns' past tracks with ``wash_w``/``wash_i`` (V, k) segment widths (m) and intensities 0..1;
    ``arms`` (V, 2, k+1, 2) Kelvin arms (half-angle 19.5 deg) with ``arm_w``/``arm_i`` (V, k); ``bow``
    (V, 2, 6, 2) bow waves with ``bow_w``/``bow_i`` (V,).  ``caches``: per-vessel-id pose caches (see
    :func:`_past_states`).
    """
    idx, sts, ags, tws, Ls, Bs, tugs = [], [], [], [], [], [], []
    for i, v in enumerate(vessels):
        got = _past_states(v, t, k, None if caches is None else caches.setdefault(int(v.id), {}))
        if got is None:
            continue
        idx.append(i)
        sts.append(got[0])
        ags.append(got[1])
        tws.append(got[2])
        Ls.append(float(v.length))
        Bs.append(float(v.beam))
        tugs.append(getattr(v, "kind", "") == "tug")
    if not idx:
        return None
    st = np.stack(sts)                                                 # (V, k+1, 4)
    ages = np.stack(ags)
    tw = np.array(tws)[:, None]
    L = np.array(Ls)[:, None]
    B = np.array(Bs)[:, None]
    tug = np.array(tugs)[:, None]
    h = st[..., 2]
    e = np.stack([np.cos(h), np.sin(h)], axis=-1)
    n = np.stack([-e[..., 1], e[..., 0]], axis=-1)
    stern = st[..., :2] - e * (L[..., None] / 2)
    bow = st[:, 0, :2] + e[:, 0] * (L / 2)
    step = np.concatenate([np.zeros((len(idx), 1)), np.hypot(*np.moveaxis(np.diff(stern, axis=1), -1, 0))], axis=1)
    dist = np.cumsum(step, axis=1)
    f = np.clip(ages / tw, 0.0, 1.0)
    energy = np.clip(st[..., 3] / np.where(L < 40, 2.5, 5.0), 0.0, 1.0) ** 0.7
    inten = (np.exp(-3.5 * f) * energy)[:, :-1] * (step[:, 1:] > 1e-6)
    w0, w1 = np.where(tug, 1.0, 0.5) * B, np.where(tug, 2.2, 1.2) * B
    arm_off = (dist * KELVIN + B / 2)[..., None]
    arms = np.stack([stern - n * arm_off, stern + n * arm_off], axis=1)
    sb = np.linspace(0.0, 0.45, 6)[None, :] * L                          # (V, 6) m back from the stem
    side = (np.minimum(1.0, sb / (0.25 * L)) * B / 2 + sb * 0.25)[..., None]
    back = bow[:, None, :] - e[:, 0][:, None, :] * sb[..., None]
    n0 = n[:, 0][:, None, :]
    bows = np.stack([back - n0 * side, back + n0 * side], axis=1)
    return {"index": np.array(idx), "wash": stern, "wash_w": w0 + (w1 - w0) * f[:, :-1],
            "wash_i": np.where(tug, 0.95, 0.6) * inten, "arms": arms,
            "arm_w": np.maximum(0.25, 0.06 * B) * (1 + 2 * f[:, :-1]), "arm_i": 0.38 * inten,
            "bow": bows, "bow_i": 0.9 * energy[:, 0], "bow_w": np.maximum(0.3, 0.08 * B[:, 0])}


def wake_geometry(v, t: float, k: int = 12, cache: dict | None = None):
    """The wake of one vessel (see :func:`wake_batch`; arrays without the leading vessel axis), or None."""
    caches = None if cache is None else {int(v.id): cache}
    g = wake_batch([v], t, k, caches)
    return None if g is None else {key: val[0] for key, val in g.items() if key != "index"}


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
        g = wake_batch(vessels, t, caches=self.caches)
        if g is None:
            return
        layer = self.small
        layer[:] = 0
        drawn = False
        box = [np.inf, np.inf, -np.inf, -np.inf]
        f = float(self.f)
        lh, lw = layer.shape
        V, k1 = g["wash"].shape[:2]
        k = k1 - 1
        pts = np.concatenate([g["wash"], g["arms"].reshape(V, -1, 2), g["bow"].reshape(V, -1, 2)], axis=1)
        q = pts @ H[:2, :2].T + H[:2, 2]
        wq = pts @ H[2, :2] + H[2, 2]
        behind = (wq <= 1e-9).any(axis=1)
        wq = np.where(wq <= 1e-9, 1.0, wq)
        q = q / wq[..., None] / f
        gsd = 1.0 / np.maximum(np.sqrt(np.abs(np.linalg.det(H[:2, :2][None] / wq.mean(axis=1)[:, None, None]))),
                               1e-9)
        lo, hi = q.min(axis=1), q.max(axis=1)
        fx = np.round(np.clip(q, -1e4, 1e4) * 16).astype(np.int32)
        wv = np.clip(g["wash_i"] * 255, 0, 255).astype(int)
        wt = np.maximum(1, np.round(g["wash_w"] / gsd[:, None] / f)).astype(int)
        chunks = [(0, k // 3), (k // 3, 2 * k // 3), (2 * k // 3, k - 1)]
        arm_v = np.stack([g["arm_i"][:, a: b + 1].mean(axis=1) for a, b in chunks], axis=1) * 255
        arm_t = np.stack([g["arm_w"][:, a: b + 1].mean(axis=1) for a, b in chunks], axis=1) / gsd[:, None] / f
        bow_v = np.clip(255 * g["bow_i"], 0, 255).astype(int)
        bow_t = np.maximum(1, np.round(g["bow_w"] / gsd / f)).astype(int)
        for vi in range(V):
            if behind[vi] or hi[vi, 0] < -20 or hi[vi, 1] < -20 or lo[vi, 0] > lw + 20 or lo[vi, 1] > lh + 20:
                continue
            pad = float(max(g["wash_w"][vi].max(), 1.0) / gsd[vi] / f) + 4
            box = [min(box[0], lo[vi, 0] - pad), min(box[1], lo[vi, 1] - pad), max(box[2], hi[vi, 0] + pad),
                   max(box[3], hi[vi, 1] + pad)]
            wash = fx[vi, :k1]
            arms = fx[vi, k1: 3 * k1].reshape(2, k1, 2)
            bows = fx[vi, 3 * k1:].reshape(2, -1, 2)
            for i in np.flatnonzero(wv[vi] >= 4):
                cv2.line(layer, tuple(wash[i]), tuple(wash[i + 1]), int(wv[vi, i]), int(wt[vi, i]), cv2.LINE_8, 4)
                drawn = True
            for c, (a, b) in enumerate(chunks):         # Kelvin arms: 3 chunks of constant intensity and width
                if b > a and arm_v[vi, c] >= 4:
                    cv2.polylines(layer, [arms[0, a: b + 1], arms[1, a: b + 1]], False, int(min(arm_v[vi, c], 255)),
                                  int(max(1, round(arm_t[vi, c]))), cv2.LINE_8, 4)
                    drawn = True
            if bow_v[vi] >= 4:
                cv2.polylines(layer, list(bows), False, int(bow_v[vi]), int(bow_t[vi]), cv2.LINE_8, 4)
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
        # white-green foam: a little less blue and red (per-channel scales of the single-channel alpha; an
        # array-times-float-Scalar cv2.multiply would be ten times slower)
        a3 = cv2.merge([cv2.convertScaleAbs(alpha, alpha=_FOAM_TINT[0]), alpha,
                        cv2.convertScaleAbs(alpha, alpha=_FOAM_TINT[2])])
        roi = img[Y0:Y1, X0:X1]
        cv2.add(roi, a3, dst=roi)
