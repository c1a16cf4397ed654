"""The virtual harbor's world: vessels with closed-form kinematics on the water plane.

World coordinates (sim contract): metres on the water plane, x east (right), y south (DOWN), so a nadir
camera with zero yaw maps world to image by a scale and an offset.  A heading is measured from +x towards
+y.  Body frame of a vessel: +x to the bow along ``e = (cos h, sin h)``, +y along ``n = (-sin h, cos h)``
(starboard on screen); ``world = centre + x_body * e + y_body * n``.

Kinematics are exact at any time (no integration): constant acceleration along the heading and a constant
turn rate give a closed-form path (see :class:`Motion`).  Vessels never react to each other: after first
contact two vessels pass through each other and keep moving.

>>> m = Motion(0.0, 0.0, 0.0, speed0=2.0)
>>> [round(float(v), 9) for v in m.pose(3.0)]
[6.0, 0.0, 0.0]
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["Motion", "VesselSpec", "World", "body_to_world"]


def _E1(w: float, tau: np.ndarray) -> np.ndarray:
    """∫_0^tau exp(i w s) ds, complex, exact without cancellation for small ``w tau``."""
    x = w * tau
    small = np.abs(x) < 1e-3
    xs = np.where(small, x, 0.0)
    series = tau * (1 + 1j * xs / 2 - xs**2 / 6 - 1j * xs**3 / 24 + xs**4 / 120)
    wsafe = w if w != 0 else 1.0
    # (exp(ix) - 1) / (i w) with exp(ix) - 1 = -2 sin^2(x/2) + i sin(x)
    closed = (-2 * np.sin(x / 2) ** 2 + 1j * np.sin(x)) / (1j * wsafe)
    return np.where(small, series, closed)


def _E2(w: float, tau: np.ndarray) -> np.ndarray:
    """∫_0^tau s exp(i w s) ds, complex, exact without cancellation for small ``w tau``."""
    x = w * tau
    small = np.abs(x) < 1e-3
    xs = np.where(small, x, 0.0)
    series = tau**2 * (0.5 + 1j * xs / 3 - xs**2 / 8 - 1j * xs**3 / 30 + xs**4 / 144)
    wsafe = w if w != 0 else 1.0
    em1 = -2 * np.sin(x / 2) ** 2 + 1j * np.sin(x)
    closed = tau * np.exp(1j * x) / (1j * wsafe) + em1 / wsafe**2
    return np.where(small, series, closed)


@dataclass(frozen=True)
class Motion:
    """Closed-form kinematics of one vessel: exact pose at any time ``t`` (s), no per-frame integration.

    ``x0, y0`` m and ``heading0`` rad at t = 0; ``speed0`` m/s along the heading (0: stationary / moored);
    ``accel`` m/s² along the heading; ``turn_rate`` rad/s (constant-turn arcs).  Braking (``accel < 0``)
    clamps at speed 0: from the stopping time ``t_stop = speed0 / -accel`` on, the vessel stays where it
    stopped, heading included (it does not turn on the spot).  Times may be negative (the path extends
    backwards with the same formulas, clamped likewise at speed 0).

    >>> float(Motion(0.0, 0.0, 0.0, speed0=2.0, accel=-1.0).pose(5.0)[0])  # stops after 2 s and 2 m
    2.0
    """

    x0: float
    y0: float
    heading0: float
    speed0: float = 0.0
    accel: float = 0.0
    turn_rate: float = 0.0

    def __post_init__(self) -> None:
        for name in ("x0", "y0", "heading0", "speed0", "accel", "turn_rate"):
            v = getattr(self, name)
            if not math.isfinite(float(v)):
                raise ValueError(f"Motion.{name} must be finite, got {v}")
        if self.speed0 < 0:
            raise ValueError(f"Motion.speed0 must be >= 0 m/s (heading gives the direction), got {self.speed0}")

    def _tau(self, t) -> np.ndarray:
        """Effective time: t clamped to the interval where the speed is >= 0."""
        t = np.asarray(t, dtype=np.float64)
        if self.accel < 0:
            t = np.minimum(t, self.speed0 / -self.accel)
        elif self.accel > 0:
            t = np.maximum(t, -self.speed0 / self.accel)
        return t

    def speed(self, t) -> np.ndarray:
        """Speed (m/s) at ``t`` (scalar or array), >= 0."""
        return np.maximum(self.speed0 + self.accel * self._tau(t), 0.0)

    def pose(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(x, y, heading)`` in m, m, rad at ``t`` (s, scalar or array; outputs have its shape)."""
        tau = self._tau(t)
        z = self.speed0 * _E1(self.turn_rate, tau) + self.accel * _E2(self.turn_rate, tau)
        z = z * np.exp(1j * self.heading0)
        return self.x0 + z.real, self.y0 + z.imag, self.heading0 + self.turn_rate * tau

    def velocity(self, t) -> tuple[np.ndarray, np.ndarray]:
        """``(vx, vy)`` in m/s at ``t`` (s, scalar or array)."""
        tau = self._tau(t)
        h = self.heading0 + self.turn_rate * tau
        sp = np.maximum(self.speed0 + self.accel * tau, 0.0)
        return sp * np.cos(h), sp * np.sin(h)

    def angular_velocity(self, t) -> np.ndarray:
        """Heading rate (rad/s) at ``t``: ``turn_rate`` while moving, 0 once stopped."""
        tau = self._tau(t)
        return np.where(np.asarray(tau) == np.asarray(t, dtype=np.float64), self.turn_rate, 0.0)

    def max_speed(self, t0: float, t1: float) -> float:
        """Largest speed (m/s) over ``[t0, t1]`` (speed is monotone in time)."""
        return float(max(self.speed(t0), self.speed(t1)))

    def to_dict(self) -> dict[str, float]:
        return {k: float(getattr(self, k)) for k in ("x0", "y0", "heading0", "speed0", "accel", "turn_rate")}


def body_to_world(outline: np.ndarray, x, y, heading) -> np.ndarray:
    """Body-frame points (K, 2) m -> world (..., K, 2) m for poses of any matching shape ``(...)``."""
    x, y, h = (np.asarray(a, dtype=np.float64) for a in (x, y, heading))
    c, s = np.cos(h)[..., None], np.sin(h)[..., None]
    bx, by = outline[:, 0], outline[:, 1]
    wx = x[..., None] + bx * c - by * s
    wy = y[..., None] + bx * s + by * c
    return np.stack([wx, wy], axis=-1)


@dataclass(frozen=True)
class VesselSpec:
    """One vessel: truth ``id`` (1..N), ``cls`` (one of :data:`harborwatch.CLASSES`), ``kind`` (a
    :data:`harborwatch.sim.hulls.KINDS` name), ``length`` x ``beam`` m (the outline's min-area box),
    ``outline`` (K, 2) convex, body frame, metres, CCW in (x, y) numbers (positive shoelace), the
    renderer's ``hull_color`` (BGR) and livery ``seed``, its :class:`Motion`, ``moored`` flag."""

    id: int
    cls: str
    kind: str
    length: float
    beam: float
    outline: np.ndarray
    hull_color: tuple
    seed: int
    motion: Motion
    moored: bool = False

    def __post_init__(self) -> None:
        from ..types import CLASSES

        if int(self.id) <= 0:
            raise ValueError(f"vessel id must be a positive integer, got {self.id}")
        if self.cls not in CLASSES:
            raise ValueError(f"vessel {self.id}: unknown class {self.cls!r}; expected one of {', '.join(CLASSES)}")
        if not (self.length > 0 and self.beam > 0 and self.length >= self.beam):
            raise ValueError(f"vessel {self.id}: need length >= beam > 0 m, got {self.length} x {self.beam}")
        o = np.asarray(self.outline, dtype=np.float64)
        if o.ndim != 2 or o.shape[1] != 2 or len(o) < 3 or not np.isfinite(o).all():
            raise ValueError(f"vessel {self.id}: outline must be a finite (K>=3, 2) array, got {o.shape}")
        object.__setattr__(self, "outline", o)

    def hull(self, t) -> np.ndarray:
        """World outline at ``t``: (K, 2) m for scalar t, (T, K, 2) for an array of T times."""
        x, y, h = self.motion.pose(t)
        return body_to_world(self.outline, x, y, h)

    def box_outline(self) -> np.ndarray:
        """The true ``length x beam`` box as a body-frame polygon (4, 2), CCW in (x, y) numbers."""
        hl, hb = self.length / 2, self.beam / 2
        return np.array([[-hl, -hb], [hl, -hb], [hl, hb], [-hl, hb]])

    @property
    def radius(self) -> float:
        """Largest distance (m) of an outline point from the vessel's centre (the reference point)."""
        return float(np.hypot(self.outline[:, 0], self.outline[:, 1]).max())

    def to_dict(self) -> dict[str, Any]:
        return {"id": int(self.id), "class": self.cls, "kind": self.kind, "length": float(self.length),
                "beam": float(self.beam), "moored": bool(self.moored), "seed": int(self.seed),
                "hull_color": [int(c) for c in self.hull_color], "motion": self.motion.to_dict(),
                "outline": np.round(self.outline, 6).tolist()}


@dataclass
class World:
    """Vessels plus B2's harbor, environment and occluders, over ``duration`` seconds.

    ``harbor``: a :class:`harborwatch.sim.harbor.Harbor` (land polygons and props, world metres; may be
    empty); ``environment``: a :class:`harborwatch.sim.render.Environment`; ``occluders``: image-space
    ``OccluderSpec`` list (may be empty).
    """

    vessels: list[VesselSpec]
    harbor: Any = None
    environment: Any = None
    occluders: list = field(default_factory=list)
    duration: float = 10.0

    def __post_init__(self) -> None:
        ids = [v.id for v in self.vessels]
        if len(set(ids)) != len(ids):
            raise ValueError(f"vessel ids must be unique, got {ids}")
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"world duration must be a positive number of seconds, got {self.duration}")

    @property
    def ids(self) -> np.ndarray:
        return np.array([v.id for v in self.vessels], dtype=np.int64)

    def poses(self, t: float) -> np.ndarray:
        """(N, 3): x m, y m, heading rad of every vessel at ``t`` s."""
        if not self.vessels:
            return np.zeros((0, 3))
        return np.array([[float(a) for a in v.motion.pose(t)] for v in self.vessels])

    def velocities(self, t: float) -> np.ndarray:
        """(N, 2): vx, vy in m/s at ``t`` s."""
        if not self.vessels:
            return np.zeros((0, 2))
        return np.array([[float(a) for a in v.motion.velocity(t)] for v in self.vessels])

    def hulls(self, t: float) -> list[np.ndarray]:
        """N world outlines (K_i, 2) m at ``t`` s, in the order of :attr:`vessels`."""
        return [v.hull(t) for v in self.vessels]
