"""Things between the drone and the water, in image space: birds, another drone, cloud shadows.

Birds and drones OCCLUDE: the renderer zeroes the labels under their hard silhouette.  Cloud shadows only
darken the scene (labels kept).  Each occluder moves on a straight image-space path from ``(x0, y0)`` at
``t_start`` to ``(x1, y1)`` at ``t_end`` (px, s) and is absent outside that interval.

Example::

    >>> occ = make_occluders(np.random.default_rng(1), 60.0, 640, 360, rate_per_s=0.2)
    >>> all(o.kind in OCCLUDER_KINDS for o in occ)
    True
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

OCCLUDER_KINDS = ("bird", "drone", "cloud_shadow")
#: Kinds whose silhouette hides the vessels under them (labels become 0 there).
OCCLUDING_KINDS = ("bird", "drone")


@dataclass(frozen=True)
class OccluderSpec:
    """One occluder. ``kind`` in :data:`OCCLUDER_KINDS`; path ``(x0, y0) -> (x1, y1)`` px over
    ``[t_start, t_end]`` s; ``size`` px (wing span, rotor span, or cloud diameter); ``angle`` rad of the body
    axis in the image; ``blur`` px (defocus: it is close to the lens); ``strength`` 0..1 (darkening of a cloud
    shadow, opacity of a bird/drone); ``seed`` for its shape (wing beat phase, cloud lobes)."""

    kind: str
    x0: float
    y0: float
    x1: float
    y1: float
    t_start: float
    t_end: float
    size: float
    angle: float = 0.0
    blur: float = 0.0
    strength: float = 1.0
    seed: int = 0

    def active(self, t: float) -> bool:
        """True while the occluder is in the scene at time ``t`` (s)."""
        return self.t_start <= t <= self.t_end

    def position(self, t: float) -> tuple[float, float]:
        """Image position (px) at time ``t`` (s), linear along the path (clamped to its ends)."""
        span = self.t_end - self.t_start
        f = 0.0 if span <= 0 else float(np.clip((t - self.t_start) / span, 0.0, 1.0))
        return (self.x0 + f * (self.x1 - self.x0), self.y0 + f * (self.y1 - self.y0))


def _crossing(rng, width: int, height: int, margin: float) -> tuple[float, float, float, float]:
    """A straight path entering on one random side of the frame and leaving on another (px)."""
    def on_side(side: int) -> tuple[float, float]:
        if side == 0:
            return (-margin, rng.uniform(0, height))
        if side == 1:
            return (width + margin, rng.uniform(0, height))
        if side == 2:
            return (rng.uniform(0, width), -margin)
        return (rng.uniform(0, width), height + margin)
    a = int(rng.integers(4))
    b = (a ^ 1) if rng.random() < 0.6 else int((a + 2 + rng.integers(2)) % 4)
    return (*on_side(a), *on_side(b))


def make_occluders(rng: np.random.Generator, duration_s: float, width: int, height: int,
                   rate_per_s: float = 0.03, kinds=OCCLUDER_KINDS) -> list[OccluderSpec]:
    """Random occluders over a clip of ``duration_s`` seconds of ``width`` x ``height`` px frames.

    The number is Poisson with mean ``rate_per_s * duration_s``; ``kinds`` restricts the kinds drawn (birds
    most often, then cloud shadows, then drones).  Birds cross in 0.6-2.5 s at 40-220 px span; drones in
    1.5-5 s at 160-520 px, blurred by 2-7 % of their size; cloud shadows drift slowly (4-20 px/s), 500-1800 px across, and
    darken by 12-35 %.  Returns [] for a non-positive duration or rate.  Deterministic given ``rng``.
    """
    kinds = tuple(kinds)
    bad = [k for k in kinds if k not in OCCLUDER_KINDS]
    if bad:
        raise ValueError(f"unknown occluder kind(s) {bad}; expected {', '.join(OCCLUDER_KINDS)}")
    if not (np.isfinite(duration_s) and duration_s > 0 and np.isfinite(rate_per_s) and rate_per_s > 0) or not kinds:
        return []
    weight = {"bird": 0.55, "drone": 0.15, "cloud_shadow": 0.3}
    p = np.array([weight[k] for k in kinds])
    p /= p.sum()
    n = int(rng.poisson(rate_per_s * duration_s))
    out: list[OccluderSpec] = []
    scale = max(width, height) / 1280.0
    for _ in range(n):
        kind = str(kinds[int(rng.choice(len(kinds), p=p))])
        if kind == "bird":
            size = rng.uniform(40, 220) * scale
            dur = rng.uniform(0.6, 2.5)
            blur = rng.uniform(0.02, 0.12) * size
            strength = rng.uniform(0.85, 1.0)
        elif kind == "drone":
            size = rng.uniform(160, 520) * scale
            dur = rng.uniform(1.5, 5.0)
            blur = rng.uniform(0.02, 0.07) * size
            strength = rng.uniform(0.8, 1.0)
        else:
            size = rng.uniform(500, 1800) * scale
            speed = rng.uniform(4, 20) * scale
            blur = size * 0.25
            strength = rng.uniform(0.12, 0.35)
        x0, y0, x1, y1 = _crossing(rng, width, height, margin=size * 0.6)
        if kind == "cloud_shadow":
            dur = float(np.hypot(x1 - x0, y1 - y0) / speed)
        t0 = float(rng.uniform(-0.5 * dur, duration_s))
        ang = float(np.arctan2(y1 - y0, x1 - x0))
        out.append(OccluderSpec(kind, float(x0), float(y0), float(x1), float(y1), t0, t0 + float(dur), float(size),
                                ang, float(blur), float(strength), int(rng.integers(1 << 31))))
    return out


# ------------------------------------------------------------------------------------------------- drawing

class OccluderSprites:
    """Pre-rendered sprites of one occluder: BGR image + alpha (uint8, blurred, opacity included).

    ``frame(t)`` returns ``(image, alpha)`` for time ``t`` (birds flap through 8 pre-made wing phases).
    A pixel is OCCLUDED (its label becomes 0) where ``alpha >= 128``, i.e. where the blurred occluder hides
    at least half of what is behind it.
    """

    N_PHASES = 8

    def __init__(self, spec: OccluderSpec):
        import cv2  # noqa: F401  (kept local: the spec part of this module stays OpenCV-free)

        self.spec = spec
        r = np.random.default_rng(spec.seed)
        self.flap_hz = float(r.uniform(2.5, 5.0)) if spec.kind == "bird" else 0.0
        self.phase0 = float(r.uniform(0, 1))
        if spec.kind == "bird":
            gull = r.random() < 0.5
            self.color = (215, 218, 222) if gull else tuple(float(v) for v in r.uniform(35, 70, 3))
            self.tip = (40, 40, 45) if gull else self.color
            self.frames = [self._bird(k / self.N_PHASES) for k in range(self.N_PHASES)]
        elif spec.kind == "drone":
            self.color = [(228, 228, 226), (52, 52, 56), (40, 60, 190)][int(r.choice(3, p=[0.5, 0.35, 0.15]))]
            self.frames = [self._drone(r)]
        else:
            self.color = (0, 0, 0)
            self.frames = [self._cloud(r)]

    def _canvas(self, extent: float):
        s = int(np.ceil(extent + 4 * self.spec.blur + 4))
        s += (s + 1) % 2
        img = np.empty((s, s, 3), np.uint8)
        img[:] = np.asarray(self.color, np.float64).astype(np.uint8)   # the blurred fringe takes the body colour
        return s, np.zeros((s, s), np.uint8), img

    def _blurred_image(self, img: np.ndarray) -> np.ndarray:
        import cv2
        return cv2.GaussianBlur(img, (0, 0), self.spec.blur) if self.spec.blur >= 0.5 else img

    def _blurred(self, alpha: np.ndarray) -> np.ndarray:
        import cv2
        b = self.spec.blur
        if b >= 0.5:
            alpha = cv2.GaussianBlur(alpha, (0, 0), b)
        return (alpha.astype(np.float32) * float(np.clip(self.spec.strength, 0, 1))).astype(np.uint8)

    def _rot(self, pts: np.ndarray, c: float) -> np.ndarray:
        a = self.spec.angle
        ca, sa = np.cos(a), np.sin(a)
        return np.column_stack([c + pts[:, 0] * ca - pts[:, 1] * sa, c + pts[:, 0] * sa + pts[:, 1] * ca])

    def _poly(self, img, pts, c, val) -> None:
        import cv2
        q = np.round(self._rot(np.asarray(pts, float), c) * 16).astype(np.int32).reshape(-1, 1, 2)
        cv2.fillPoly(img, [q], val, cv2.LINE_AA, 4)

    def _bird(self, phase: float):
        S = self.spec.size
        s, alpha, img = self._canvas(S)
        c = (s - 1) / 2
        span = S * (0.45 + 0.55 * abs(np.cos(np.pi * phase)))
        sweep = S * 0.08 * np.sin(2 * np.pi * phase)
        body = np.column_stack([np.cos(np.linspace(0, 2 * np.pi, 20)) * S * 0.18,
                                np.sin(np.linspace(0, 2 * np.pi, 20)) * S * 0.045])
        wing = np.array([[S * 0.06, 0], [S * 0.0 - sweep, span / 2], [-S * 0.1 - sweep, span / 2 * 0.95],
                         [-S * 0.06, 0]])
        tail = np.array([[-S * 0.14, 0], [-S * 0.26, S * 0.05], [-S * 0.26, -S * 0.05]])
        for part in (body, wing, wing * [1, -1], tail):
            self._poly(alpha, part, c, 255)
            self._poly(img, part, c, self.color)
        for w in (wing, wing * [1, -1]):                                   # darker wing tips
            tip = w.copy()
            tip[[0, 3]] = w[[1, 2]] * 0.75 + w[[0, 3]] * 0.25
            self._poly(img, tip, c, self.tip)
        return self._blurred_image(img), self._blurred(alpha)

    def _drone(self, r):
        S = self.spec.size
        s, alpha, img = self._canvas(S)
        c = (s - 1) / 2
        arm = S * 0.34
        for k in range(4):
            a = np.pi / 4 + k * np.pi / 2
            d = np.array([np.cos(a), np.sin(a)])
            nrm = np.array([-d[1], d[0]]) * S * 0.04
            armp = np.array([nrm, d * arm + nrm, d * arm - nrm, -nrm])
            self._poly(alpha, armp, c, 255)
            self._poly(img, armp, c, self.color)
            rot = d * arm + np.column_stack([np.cos(np.linspace(0, 2 * np.pi, 24)),
                                             np.sin(np.linspace(0, 2 * np.pi, 24))]) * S * 0.15
            self._poly(alpha, rot, c, 80)                                  # spinning rotor: translucent
            self._poly(img, rot, c, (90, 90, 95))
            mot = d * arm + np.column_stack([np.cos(np.linspace(0, 2 * np.pi, 12)),
                                             np.sin(np.linspace(0, 2 * np.pi, 12))]) * S * 0.035
            self._poly(alpha, mot, c, 255)
            self._poly(img, mot, c, (30, 30, 30))
        body = np.array([[-1, -0.6], [1, -0.6], [1.2, 0], [1, 0.6], [-1, 0.6]]) * S * 0.15
        self._poly(alpha, body, c, 255)
        self._poly(img, body, c, self.color)
        return self._blurred_image(img), self._blurred(alpha)

    def _cloud(self, r):
        import cv2
        S = self.spec.size
        f = 4.0                                                          # drawn at 1/4 scale, upsampled
        n = int(np.ceil(S / f)) + 2
        small = np.zeros((n, n), np.float32)
        yy, xx = np.mgrid[0:n, 0:n].astype(np.float32)
        for _ in range(int(r.integers(4, 9))):
            cx, cy = r.uniform(0.3, 0.7, 2) * n
            rad = r.uniform(0.12, 0.25) * n
            small += np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2 * rad * rad)).astype(np.float32)
        small = np.clip(small / max(float(small.max()), 1e-6) * 1.6 - 0.3, 0, 1)
        alpha = cv2.resize((small * 255).astype(np.uint8), (int(S), int(S)), interpolation=cv2.INTER_LINEAR)
        return None, alpha

    def frame(self, t: float):
        """``(image or None, alpha)`` at time ``t``: None image for cloud shadows (they only darken)."""
        if len(self.frames) == 1:
            return self.frames[0]
        k = int(((t * self.flap_hz + self.phase0) % 1.0) * self.N_PHASES) % self.N_PHASES
        return self.frames[k]


def paint_occluders(img: np.ndarray, labels: np.ndarray | None, sprites: list, t: float) -> None:
    """Draw every active occluder at time ``t`` into ``img`` (H, W, 3) uint8 in place; zero ``labels``
    (H, W) under birds and drones where their alpha >= 128.  Cloud shadows only darken, labels untouched."""
    from .compose import blend_image, darken
    hh, ww = img.shape[:2]
    for sp in sprites:
        o = sp.spec
        if not o.active(t):
            continue
        image, alpha = sp.frame(t)
        cx, cy = o.position(t)
        sh, sw = alpha.shape
        x0, y0 = int(round(cx - (sw - 1) / 2)), int(round(cy - (sh - 1) / 2))
        fx0, fy0, fx1, fy1 = max(x0, 0), max(y0, 0), min(x0 + sw, ww), min(y0 + sh, hh)
        if fx1 <= fx0 or fy1 <= fy0:
            continue
        sl = (slice(fy0 - y0, fy1 - y0), slice(fx0 - x0, fx1 - x0))
        a = alpha[sl]
        roi = img[fy0:fy1, fx0:fx1]
        if image is None:
            darken(roi, a, o.strength)
            continue
        blend_image(roi, a, image[sl])
        if labels is not None and o.kind in OCCLUDING_KINDS:
            labels[fy0:fy1, fx0:fx1][a >= 128] = 0
