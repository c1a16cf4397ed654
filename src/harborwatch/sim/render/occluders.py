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
    1.5-5 s at 160-520 px, heavily blurred; cloud shadows drift slowly (4-20 px/s), 500-1800 px across, and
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
            blur = rng.uniform(0.05, 0.2) * size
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
