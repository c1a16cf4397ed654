"""Scenario presets: the paper's test scenes (Table 1 scenarios 1-4, the all-vs-all and collision-angle tests)
and random harbor traffic.

Every preset is deterministic given ``(preset, seed, options)``; a seed changes looks and small offsets.
Vessels never react to each other: after first contact two vessels pass through each other and keep
moving (the truth records the first contact only).  Moored vessels are vessels with zero speed.

Common options (all presets): ``width`` (1280), ``height`` (720) px, ``fps`` (30), ``duration`` s.
Preset options are listed in :func:`list_presets` and in each builder's docstring.

>>> sc = build_scenario("angle-60", seed=0)
>>> len(sc.world.vessels), sc.width, sc.height, sc.fps
(2, 1280, 720, 30.0)
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import shapely

from .._weights import parse_weights
from .camera import Camera, CameraPath
from .hulls import KIND_CLASS, SHAPES, hull_outline, random_dimensions
from .truth import Contact, first_contact, pair_contacts
from .world import Motion, VesselSpec, World, body_to_world
from .harbor import Harbor, berth_centre, make_harbor
from .render import make_occluders, random_environment

__all__ = ["Scenario", "ScenarioError", "build_scenario", "list_presets", "PRESETS", "ALL_VS_ALL_PAIRS"]

#: The designed collisions of ``all-vs-all`` (truth ids).
ALL_VS_ALL_PAIRS: tuple[tuple[int, int], ...] = ((1, 3), (2, 7), (4, 7), (5, 6))


class ScenarioError(ValueError):
    """Parameters that make no scene (one-line message)."""


@dataclass
class Scenario:
    """A built scenario: the :class:`World`, the :class:`Camera`, and the video's timing.

    ``frames`` at ``fps`` (frame k is at ``k / fps`` s); ``contacts`` the pairwise first contacts within the
    horizon ``max(world.duration, frames / fps)`` (computed once, lazily).
    """

    name: str
    preset: str
    seed: int
    fps: float
    width: int
    height: int
    frames: int
    world: World
    camera: Camera
    description: str
    options: dict = field(default_factory=dict)
    _contacts: list | None = field(default=None, repr=False)

    @property
    def times(self) -> np.ndarray:
        """(frames,) timestamps in seconds."""
        return np.arange(self.frames, dtype=np.float64) / self.fps

    @property
    def horizon(self) -> float:
        return max(self.world.duration, self.frames / self.fps)

    @property
    def contacts(self) -> list[Contact]:
        if self._contacts is None:
            self._contacts = pair_contacts(self.world.vessels, 0.0, self.horizon)
        return self._contacts

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "preset": self.preset, "seed": int(self.seed), "fps": float(self.fps),
                "width": int(self.width), "height": int(self.height), "frames": int(self.frames),
                "duration": float(self.world.duration), "gsd": self.camera.gsd(0.0),
                "description": self.description, "options": dict(self.options),
                "after_contact": "vessels pass through each other and keep moving; truth keeps the first contact",
                "world_frame": "metres on the water, x east, y south (down), heading from +x towards +y",
                "vessels": [v.to_dict() for v in self.world.vessels], "camera": self.camera.to_dict(),
                "harbor_style": getattr(self.world.harbor, "style", None),
                "occluders": [getattr(o, "__dict__", str(o)) for o in self.world.occluders]}


# ----------------------------------------------------------------------------------------------- options

_COMMON = {"width": 1280, "height": 720, "fps": 30.0, "duration": None}


def _number(name: str, value, lo: float | None = None, hi: float | None = None, integer: bool = False,
            strict_lo: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ScenarioError(f"option {name}={value!r} is not a number") from None
    if not math.isfinite(v):
        raise ScenarioError(f"option {name}={value!r} must be finite")
    if integer:
        if v != int(v):
            raise ScenarioError(f"option {name}={value!r} must be a whole number")
        v = int(v)
    if lo is not None and (v <= lo if strict_lo else v < lo):
        raise ScenarioError(f"option {name}={value!r} must be {'>' if strict_lo else '>='} {lo:g}")
    if hi is not None and v > hi:
        raise ScenarioError(f"option {name}={value!r} must be <= {hi:g}")
    return v


def _options(preset: str, given: dict, defaults: dict) -> dict:
    allowed = {**_COMMON, **defaults}
    unknown = sorted(set(given) - set(allowed))
    if unknown:
        raise ScenarioError(f"unknown option(s) {', '.join(unknown)} for preset {preset!r}; "
                            f"valid: {', '.join(sorted(allowed))}")
    opts = {**allowed, **{k: v for k, v in given.items() if v is not None}}
    opts["width"] = int(_number("width", opts["width"], 64, 8192, integer=True))
    opts["height"] = int(_number("height", opts["height"], 64, 8192, integer=True))
    opts["fps"] = _number("fps", opts["fps"], 0, 240, strict_lo=True)
    if opts["duration"] is not None:
        opts["duration"] = _number("duration", opts["duration"], 0, 600, strict_lo=True)
    return opts


# ----------------------------------------------------------------------------------------------- vessels

_HULL_COLORS = {  # BGR
    "large": [(30, 30, 30), (30, 30, 120), (90, 40, 20), (40, 70, 40), (60, 60, 60), (20, 20, 150)],
    "ferry": [(235, 235, 235), (200, 120, 40), (220, 220, 220), (40, 40, 160)],
    "tug": [(30, 30, 170), (20, 20, 20), (20, 110, 220), (40, 40, 40)],
    "small": [(240, 240, 240), (200, 200, 200), (160, 90, 30), (40, 40, 190), (40, 160, 230), (60, 60, 60)],
}
_PATROL_COLORS = [(120, 120, 115), (140, 135, 130)]


def _make_vessel(vid: int, kind: str, rng: np.random.Generator, motion: Motion, length: float | None = None,
                 beam: float | None = None, moored: bool = False) -> VesselSpec:
    if length is None or beam is None:
        length, beam = random_dimensions(kind, rng)
    cls = KIND_CLASS[kind]
    palette = _PATROL_COLORS if kind == "patrol" else _HULL_COLORS[cls]
    color = tuple(int(c) for c in palette[int(rng.integers(len(palette)))])
    return VesselSpec(id=vid, cls=cls, kind=kind, length=float(length), beam=float(beam),
                      outline=hull_outline(kind, length, beam), hull_color=color,
                      seed=int(rng.integers(1 << 31)), motion=motion, moored=moored)


def _with_motion(v: VesselSpec, motion: Motion) -> VesselSpec:
    return VesselSpec(v.id, v.cls, v.kind, v.length, v.beam, v.outline, v.hull_color, v.seed, motion, v.moored)


def _in_view(camera: Camera, pts: np.ndarray, t: float, margin_px: float = 2.0) -> bool:
    px = camera.project(pts, t)
    return bool((px[:, 0] >= margin_px).all() and (px[:, 0] <= camera.width - 1 - margin_px).all()
                and (px[:, 1] >= margin_px).all() and (px[:, 1] <= camera.height - 1 - margin_px).all())


def _view_size_m(camera: Camera) -> float:
    """Shorter side of the image footprint on the water at t = 0 (m)."""
    return min(camera.width, camera.height) * camera.gsd(0.0)


def _check_fits(camera: Camera, length: float, what: str) -> None:
    view = _view_size_m(camera)
    if length > 0.9 * view:
        raise ScenarioError(f"{what} of {length:.1f} m does not fit in the view ({view:.1f} m across at "
                            f"{camera.gsd(0.0):.3f} m/px); lower it or raise gsd")


def _touching_centre(target: shapely.Polygon, outline: np.ndarray, heading: float, aim: np.ndarray,
                     normal: np.ndarray) -> np.ndarray:
    """Centre of a vessel (body ``outline``, ``heading``) whose bow tip starts at ``aim`` and which is moved
    along ``normal`` until it just touches ``target`` from outside (bisection to 1e-13 m)."""
    e = np.array([math.cos(heading), math.sin(heading)])
    c0 = aim - e * outline[:, 0].max()

    def hit(s: float) -> bool:
        c = c0 + s * normal
        return bool(shapely.intersects(target, shapely.Polygon(body_to_world(outline, c[0], c[1], heading))))

    lo, hi = -0.5, 1.0
    if not hit(lo):
        raise ScenarioError("internal: designed contact does not overlap its target")
    while hit(hi):
        hi *= 2
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if hit(mid):
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-13:
            break
    return c0 + hi * normal


@dataclass(frozen=True)
class _Collision:
    """A designed first contact at ``tc``: vessel ``b`` (bow first) touches ``a``'s side at body x ``aim_x``
    on side ``side`` (+1 starboard, -1 port)."""

    a: int
    b: int
    tc: float
    aim_x: float
    side: int


def _design_collisions(vessels: dict[int, VesselSpec], poses_tc: dict[int, tuple], headings: dict[int, float],
                       speeds: dict[int, float], plan: list[_Collision]) -> dict[int, Motion]:
    """Solve backwards: given each ``a``'s pose at its contact time and every vessel's heading and speed,
    place each ``b`` touching ``a`` at ``tc`` and return every vessel's constant-velocity :class:`Motion`.

    For convex hulls in pure translation the polygon distance is a convex function of time, so a pair that
    touches at ``tc`` while approaching has its first contact exactly at ``tc``.
    """
    motions: dict[int, Motion] = {}

    def motion_from(vid: int, centre_at: np.ndarray, t: float) -> Motion:
        h, sp = headings[vid], speeds[vid]
        e = np.array([math.cos(h), math.sin(h)])
        c0 = centre_at - sp * t * e
        return Motion(float(c0[0]), float(c0[1]), float(h), speed0=float(sp))

    for vid, (x, y, tc) in poses_tc.items():
        motions[vid] = motion_from(vid, np.array([x, y]), tc)
    for c in plan:
        a = vessels[c.a]
        ma = motions[c.a]
        ax, ay, ah = (float(v) for v in ma.pose(c.tc))
        target = shapely.Polygon(body_to_world(a.outline, ax, ay, ah))
        ea, na = np.array([math.cos(ah), math.sin(ah)]), np.array([-math.sin(ah), math.cos(ah)])
        half_beam = float(np.abs(a.outline[:, 1]).max())
        aim = np.array([ax, ay]) + c.aim_x * ea + c.side * half_beam * na
        b = vessels[c.b]
        centre = _touching_centre(target, b.outline, headings[c.b], aim, c.side * na)
        motions[c.b] = motion_from(c.b, centre, c.tc)
    return motions


# ----------------------------------------------------------------------------------------------- cameras

def _hover_path(rng: np.random.Generator, x: float, y: float, alt: float, yaw: float = 0.0,
                pitch: float = 0.0, roll: float = 0.0, scale: float = 1.0) -> CameraPath:
    """Hovering: a few slow sinusoids in position (<~1 m), altitude, yaw and tilt (<~0.4 deg)."""
    j = 4
    amp = np.column_stack([rng.uniform(0.2, 0.6, j), rng.uniform(0.2, 0.6, j), rng.uniform(0.1, 0.3, j),
                           np.deg2rad(rng.uniform(0.03, 0.12, j)), np.deg2rad(rng.uniform(0.03, 0.1, j)),
                           np.deg2rad(rng.uniform(0.03, 0.1, j))]) * scale
    freq = rng.uniform(0.05, 0.6, j)
    phase = rng.uniform(0, 2 * np.pi, (j, 6))
    return CameraPath((x, y, alt, yaw, pitch, roll), (0.0,) * 6, tuple(map(tuple, amp)), tuple(freq),
                      tuple(map(tuple, phase)))


def _camera(kind: str, rng: np.random.Generator, width: int, height: int, centre: tuple[float, float],
            gsd: float, duration: float, fov: float = 70.0) -> Camera:
    """``still`` (nadir, no jitter), ``hover`` (nadir with jitter) or ``flying`` (translation, yaw, altitude
    change, tilt of 6-12 deg, with jitter)."""
    alt = Camera.altitude_for_gsd(width, fov, gsd)
    x, y = centre
    if kind == "still":
        path = CameraPath((x, y, alt, 0.0, 0.0, 0.0))
    elif kind == "hover":
        path = _hover_path(rng, x, y, alt)
    elif kind == "flying":
        pitch = np.deg2rad(rng.uniform(6, 12)) * rng.choice([-1, 1])
        roll = np.deg2rad(rng.uniform(2, 5)) * rng.choice([-1, 1])
        base = _hover_path(rng, x, y, alt, yaw=float(rng.uniform(-0.3, 0.3)), pitch=float(pitch),
                           roll=float(roll), scale=1.5)
        speed = rng.uniform(2.0, 5.0) * gsd / 0.3
        direction = rng.uniform(0, 2 * np.pi)
        rate = (speed * math.cos(direction), speed * math.sin(direction), float(rng.uniform(0.02, 0.06) * rng.choice([-1, 1]) * alt / 10),
                float(np.deg2rad(rng.uniform(1.0, 2.5)) * rng.choice([-1, 1])), 0.0, 0.0)
        path = CameraPath(base.pose0, rate, base.jitter, base.freq, base.phase)
    else:
        raise ScenarioError(f"unknown camera motion {kind!r}; expected still, hover or flying")
    return Camera(width, height, fov, path, meta={"motion": kind})


def _footprint_extent(camera: Camera, duration: float, grow: float = 0.35) -> tuple[float, float, float, float]:
    pts = np.concatenate([camera.footprint(t) for t in np.linspace(0, duration, 9)])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = (hi - lo) * grow
    return (float(lo[0] - pad[0]), float(lo[1] - pad[1]), float(hi[0] + pad[0]), float(hi[1] + pad[1]))


# ----------------------------------------------------------------------------------------------- traffic

_SPEEDS = {"large": (1.0, 4.0), "ferry": (3.0, 7.0), "tug": (2.0, 5.0), "small": (3.0, 8.0)}  # m/s


def _densify(outline: np.ndarray, step: float) -> np.ndarray:
    """The polygon's boundary sampled every ``step`` metres or closer (vertices included)."""
    nxt = np.roll(outline, -1, axis=0)
    seg = np.hypot(*(nxt - outline).T)
    pts = [outline[i] + (nxt[i] - outline[i]) * f
           for i in range(len(outline)) for f in np.arange(0.0, 1.0, step / max(seg[i], 1e-9))]
    return np.array(pts)


def _on_water(harbor: Harbor, v: VesselSpec, times: np.ndarray) -> bool:
    """Whether the hull stays on open water at all ``times``: its boundary is sampled every 0.4 m, so a
    pontoon finger (>= 1 m wide) or a quay corner cutting into the hull is caught, and it keeps 0.5 m off
    every buoy."""
    times = np.asarray(times, dtype=np.float64)
    coarse = times[:: max(1, len(times) // 8)]
    x, y, h = v.motion.pose(coarse)                        # cheap rejection first: vertices, few times
    if not harbor.water_mask_contains(body_to_world(v.outline, x, y, h).reshape(-1, 2)).all():
        return False
    edge = _densify(v.outline, 0.4)
    x, y, h = v.motion.pose(times)
    pts = body_to_world(edge, x, y, h).reshape(-1, 2)
    if not harbor.water_mask_contains(pts).all():
        return False
    # buoys (discs of 1.5-3 m) could sit wholly inside a hull, between boundary samples
    buoys = [p for p in getattr(harbor, "props", []) if p.kind == "buoy"]
    if not buoys:
        return True
    hulls = shapely.polygons(body_to_world(v.outline, x, y, h))
    centres = shapely.points(np.array([[b.x, b.y] for b in buoys]))
    radii = np.array([b.length / 2 for b in buoys])
    return bool((shapely.distance(hulls[:, None], centres[None, :]) > radii[None, :] + 0.5).all())


def _clear_of(v: VesselSpec, others: list[VesselSpec], t1: float, clearance: float) -> bool:
    for o in others:
        if math.isfinite(first_contact(v.box_outline(), v.motion, o.box_outline(), o.motion, 0.0, t1, clearance)):
            return False
    return True


def _traffic(rng: np.random.Generator, camera: Camera, harbor: Harbor, duration: float, n_moving: int,
             n_moored: int, kind_weights: dict[str, float], speed_scale: float = 1.0,
             max_length: float | None = None, turning: float = 0.3, clearance: float = 4.0,
             n_collisions: int = 0, moored_weights: dict[str, float] | None = None) -> list[VesselSpec]:
    """Harbor traffic: ``n_moored`` vessels at the harbor's berths (zero speed; their kinds drawn by
    ``moored_weights``, default ``kind_weights``), ``n_collisions`` designed
    colliding pairs (constant velocity, first contact between 25 % and 80 % of ``duration``), ``n_moving``
    more under way (some turning or braking), all fully in view at t = 0, on water all along, and no two
    closer than ``clearance`` m during ``duration`` s except the designed pairs.  Placement by rejection
    sampling; fewer vessels if a dense scene leaves no room (fewer collisions raise ``ScenarioError``)."""
    view_max = _view_size_m(camera) * 0.8
    cap = min(view_max, max_length) if max_length else view_max
    times = np.linspace(0.0, duration, 81)
    placed: list[VesselSpec] = []

    def draw_kind(max_len: float, weights: dict[str, float] = kind_weights) -> str | None:
        ok = [k for k in weights if SHAPES[k].length[0] <= max_len and weights[k] > 0]
        if not ok:
            return None
        q = np.array([weights[k] for k in ok], float)
        return ok[int(rng.choice(len(ok), p=q / q.sum()))]

    def dims(kind: str, max_len: float) -> tuple[float, float]:
        length, beam = random_dimensions(kind, rng)
        if length > max_len:
            s = SHAPES[kind]
            length = float(rng.uniform(s.length[0], max(s.length[0], max_len)))
            beam = length / float(rng.uniform(*s.ratio))
        return length, beam

    berths = list(harbor.berths()) if harbor is not None else []
    order = rng.permutation(len(berths)) if berths else []
    for bi in order:
        if sum(v.moored for v in placed) >= n_moored:
            break
        b = berths[int(bi)]
        for _ in range(12):  # several vessels per long berth, each slid along it to a place in view
            if sum(v.moored for v in placed) >= n_moored:
                break
            kind = draw_kind(min(b.max_length, cap), moored_weights or kind_weights)
            if kind is None:
                break
            length, beam = dims(kind, min(b.max_length, cap))
            x, y, h = berth_centre(b, beam)
            slide = float(rng.uniform(-0.5, 0.5)) * (b.max_length - length)
            x, y = x + slide * math.cos(h), y + slide * math.sin(h)
            if rng.random() < 0.5:
                h += math.pi
            v = _make_vessel(len(placed) + 1, kind, rng, Motion(x, y, h), length, beam, moored=True)
            if not _in_view(camera, v.hull(0.0), 0.0) or not _on_water(harbor, v, np.zeros(1)):
                continue
            if not _clear_of(v, placed, 0.0, 1.0):
                continue
            placed.append(v)
    foot = camera.footprint(0.0, margin_px=20)
    lo, hi = foot.min(axis=0), foot.max(axis=0)
    for _pair in range(n_collisions):
        for _attempt in range(300):
            pair = _collision_pair(rng, len(placed) + 1, camera, lo, hi, duration, cap, draw_kind, dims,
                                   speed_scale)
            if pair is None:
                continue
            if not all(_in_view(camera, v.hull(0.0), 0.0) and _on_water(harbor, v, times) for v in pair):
                continue
            if not all(_clear_of(v, placed, duration, clearance) for v in pair):
                continue
            placed.extend(pair)
            break
        else:
            raise ScenarioError(f"could not fit {n_collisions} colliding pairs into this scene; ask for fewer "
                                "collisions or vessels, or a larger gsd")
    # Traffic runs mostly along the quays (the harbor's main direction), some of it across.
    edges = getattr(harbor, "quay_edges", np.zeros((0, 2, 2)))
    axis = None
    if len(edges):
        d = edges[:, 1] - edges[:, 0]
        k = int(np.argmax(np.hypot(d[:, 0], d[:, 1])))
        axis = math.atan2(d[k, 1], d[k, 0])
    for _slot in range(n_moving):
        kind = draw_kind(cap)
        for attempt in range(120):
            if kind is None:
                break
            if attempt and attempt % 40 == 0:  # this kind finds no room: try a smaller one
                kind = draw_kind(SHAPES[kind].length[0] * 0.99)
                if kind is None:
                    break
            length, beam = dims(kind, cap)
            x, y = rng.uniform(lo, hi)
            if axis is not None and rng.random() < 0.7:
                h = axis + float(rng.choice([0.0, math.pi])) + float(rng.normal(0.0, 0.15))
            else:
                h = float(rng.uniform(-math.pi, math.pi))
            sp = float(rng.uniform(*_SPEEDS[KIND_CLASS[kind]])) * speed_scale
            turn = float(rng.uniform(-0.03, 0.03)) if rng.random() < turning else 0.0
            acc = float(-sp / rng.uniform(duration, 3 * duration)) if rng.random() < 0.15 else 0.0
            v = _make_vessel(len(placed) + 1, kind, rng, Motion(x, y, h, speed0=sp, accel=acc, turn_rate=turn),
                             length, beam)
            if not _in_view(camera, v.hull(0.0), 0.0) or not _on_water(harbor, v, times):
                continue
            if not _clear_of(v, placed, duration, clearance):
                continue
            placed.append(v)
            break
    return placed


def _collision_pair(rng, first_id: int, camera: Camera, lo, hi, duration: float, cap: float, draw_kind, dims,
                    speed_scale: float) -> list[VesselSpec] | None:
    """Two vessels designed to first touch at a random time: ``b`` (bow first) meets ``a``'s side."""
    ka, kb = draw_kind(cap), draw_kind(cap)
    if ka is None or kb is None:
        return None
    (la, ba), (lb, bb) = dims(ka, cap), dims(kb, cap)
    a = _make_vessel(first_id, ka, rng, Motion(0.0, 0.0, 0.0), la, ba)
    b = _make_vessel(first_id + 1, kb, rng, Motion(0.0, 0.0, 0.0), lb, bb)
    tc = float(rng.uniform(0.25, 0.8)) * duration
    ha = float(rng.uniform(-math.pi, math.pi))
    hb = ha + float(rng.choice([-1, 1])) * math.radians(float(rng.uniform(25, 155)))
    va = 0.0 if rng.random() < 0.3 else float(rng.uniform(*_SPEEDS[a.cls])) * speed_scale
    vb = float(rng.uniform(*_SPEEDS[b.cls])) * max(speed_scale, 1e-3)
    w = vb * np.array([math.cos(hb), math.sin(hb)]) - va * np.array([math.cos(ha), math.sin(ha)])
    na = np.array([-math.sin(ha), math.cos(ha)])
    closing = float(w @ na)
    if abs(closing) < 0.5:
        return None
    side = 1 if closing < 0 else -1          # b comes from the side it is moving away from
    x, y = rng.uniform(lo, hi)
    aim = float(rng.uniform(-0.3, 0.3)) * la
    motions = _design_collisions({1: a, 2: b}, {1: (float(x), float(y), tc)}, {1: ha, 2: hb}, {1: va, 2: vb},
                                 [_Collision(1, 2, tc, aim, side)])
    a, b = _with_motion(a, motions[1]), _with_motion(b, motions[2])
    t = first_contact(a.outline, a.motion, b.outline, b.motion, 0.0, duration)
    return [a, b] if abs(t - tc) < 1e-6 else None


def _renumber(vessels: list[VesselSpec]) -> list[VesselSpec]:
    """Ids 1..N in order of first appearance."""
    return [VesselSpec(i + 1, v.cls, v.kind, v.length, v.beam, v.outline, v.hull_color, v.seed, v.motion,
                       v.moored) for i, v in enumerate(vessels)]


# ----------------------------------------------------------------------------------------------- presets

_TRAFFIC_WEIGHTS = {"container": 1.0, "tanker": 0.6, "bulk": 0.4, "ferry": 1.0, "patrol": 0.5, "tug": 1.5,
                    "yacht": 1.2, "small": 1.5}


def _traffic_scenario(name: str, seed: int, opts: dict, *, gsd: float, style: str, camera_kind: str,
                      n_moving: int, n_moored: int, weights: dict, occluders: bool, description: str,
                      default_duration: float, weather: str | None = None, speed_scale: float = 1.0,
                      max_length: float | None = None, n_collisions: int = 0,
                      moored_weights: dict[str, float] | None = None) -> Scenario:
    rng = np.random.default_rng([seed, _stable_hash(name)])
    duration = opts["duration"] or default_duration
    w, h, fps = opts["width"], opts["height"], opts["fps"]
    camera = _camera(camera_kind, rng, w, h, (0.0, 0.0), gsd, duration)
    if max_length is not None:
        _check_fits(camera, max_length, "max_length")
    harbor = make_harbor(rng, _footprint_extent(camera, duration), style)
    env = _environment(rng, weather)
    vessels = _traffic(rng, camera, harbor, duration, n_moving, n_moored, weights, speed_scale=speed_scale,
                       max_length=max_length, n_collisions=n_collisions, moored_weights=moored_weights)
    if not vessels:
        raise ScenarioError(f"{name}: no vessel fits in this scene (seed {seed}); try another seed or options")
    occ = make_occluders(rng, duration, w, h, rate_per_s=0.3, kinds=("bird", "drone")) if occluders else []
    if occluders:
        while len([o for o in occ if o.t_start < duration and o.t_end > 0]) < max(2, int(duration / 6)):
            occ = occ + make_occluders(rng, duration, w, h, rate_per_s=0.3, kinds=("bird", "drone"))
        occ = sorted(occ, key=lambda o: o.t_start)
    world = World(vessels=_renumber(vessels), harbor=harbor, environment=env, occluders=occ, duration=duration)
    frames = int(round(duration * fps))
    return Scenario(name, name, seed, fps, w, h, frames, world, camera, description, opts)


def _environment(rng: np.random.Generator, weather: str | None):
    from dataclasses import replace

    env = random_environment(rng)
    if weather in (None, "random"):
        return env
    table = {"clear": dict(haze=0.03), "haze": dict(haze=0.45), "fog": dict(haze=0.75, glint=0.05),
             "dusk": dict(haze=0.25, sun_elevation=math.radians(6.0), time_of_day=18.3,
                          light_color=(0.75, 0.92, 1.2))}
    if weather not in table:
        raise ScenarioError(f"unknown weather {weather!r}; expected one of random, {', '.join(table)}")
    return replace(env, **table[weather])


def _stable_hash(s: str) -> int:
    return int.from_bytes(s.encode()[:16].ljust(16, b"\0"), "little") % (1 << 63)


def _static_1(seed: int, **options) -> Scenario:
    opts = _options("static-1", options, {})
    return _traffic_scenario("static-1", seed, opts, gsd=0.38, style="port", camera_kind="hover", n_moving=6,
                             n_moored=4, weights=_TRAFFIC_WEIGHTS, occluders=False, default_duration=20.0,
                             description="hovering drone over a container port, busy traffic, no occlusion")


def _static_2(seed: int, **options) -> Scenario:
    opts = _options("static-2", options, {})
    weights = {"ferry": 0.6, "patrol": 0.4, "tug": 1.0, "yacht": 2.0, "small": 2.5}
    return _traffic_scenario("static-2", seed, opts, gsd=0.22, style="marina", camera_kind="hover", n_moving=6,
                             n_moored=5, weights=weights, occluders=False, default_duration=20.0,
                             description="hovering drone over a marina, small craft and ferries, no occlusion")


def _occlusion(seed: int, **options) -> Scenario:
    opts = _options("occlusion", options, {})
    return _traffic_scenario("occlusion", seed, opts, gsd=0.32, style="port", camera_kind="hover", n_moving=5,
                             n_moored=3, weights=_TRAFFIC_WEIGHTS, occluders=True, default_duration=20.0,
                             description="as static, with birds/drones repeatedly flying across the view "
                                         "(never labelled as vessels)")


def _moving_uav(seed: int, **options) -> Scenario:
    opts = _options("moving-uav", options, {})
    return _traffic_scenario("moving-uav", seed, opts, gsd=0.34, style="port", camera_kind="flying",
                             n_moving=5, n_moored=3, weights=_TRAFFIC_WEIGHTS, occluders=False,
                             default_duration=20.0,
                             description="the drone flies, yaws, changes altitude and is tilted (image plane "
                                         "not parallel to the water)")


_RANDOM_DEFAULTS = {"vessels": None, "density": None, "moored": None, "gsd": None, "camera": "hover",
                    "weather": "random", "harbor": None, "speed": 1.0, "max_length": None, "occluders": False,
                    "collisions": 0, "moored_kinds": None}


def _kind_weights(name: str, value) -> dict[str, float]:
    """Kind weights from a dict or a ``"kind=weight,kind=weight"`` string: known kinds (:data:`SHAPES`),
    finite weights >= 0, not all zero."""
    if isinstance(value, str):
        try:
            value = parse_weights(value)
        except ValueError as e:
            raise ScenarioError(f"option {name}: {e}") from None
    if not isinstance(value, dict) or not value:
        raise ScenarioError(f"option {name}={value!r} must be kind=weight pairs (e.g. 'patrol=2,tug=1')")
    unknown = sorted(set(value) - set(SHAPES))
    if unknown:
        raise ScenarioError(f"option {name}: unknown kind(s) {', '.join(unknown)}; expected among "
                            f"{', '.join(SHAPES)}")
    out = {k: float(_number(f"{name}[{k}]", w, 0)) for k, w in value.items()}
    if not any(out.values()):
        raise ScenarioError(f"option {name}={value!r}: the weights are all zero")
    return out


def _random(seed: int, **options) -> Scenario:
    """Random harbor traffic. Options: ``vessels`` (moving count) or ``density`` (moving vessels per km² of
    view), ``moored`` count, ``gsd`` m/px, ``camera`` still|hover|flying, ``weather``
    random|clear|haze|fog|dusk, ``harbor`` port|marina|open, ``speed`` (speed scale >= 0), ``max_length`` m,
    ``occluders`` (bool), ``collisions`` (number of designed colliding pairs, in addition to the vessels),
    ``moored_kinds`` (kind weights of the moored vessels, ``"kind=weight,..."`` or a dict; default those of
    the traffic under way)."""
    opts = _options("random", options, _RANDOM_DEFAULTS)
    rng = np.random.default_rng([seed, 7])
    gsd = _number("gsd", opts["gsd"], 0, 20, strict_lo=True) if opts["gsd"] is not None else float(rng.uniform(0.2, 0.5))
    speed = _number("speed", opts["speed"], 0.0, 10.0)
    style = opts["harbor"] or str(rng.choice(["port", "marina", "open"], p=[0.5, 0.3, 0.2]))
    if style not in ("port", "marina", "open"):
        raise ScenarioError(f"unknown harbor style {style!r}; expected port, marina or open")
    view_km2 = opts["width"] * opts["height"] * gsd**2 / 1e6
    if opts["vessels"] is not None and opts["density"] is not None:
        raise ScenarioError("give either vessels or density, not both")
    if opts["density"] is not None:
        n_moving = int(round(_number("density", opts["density"], 0) * view_km2))
    elif opts["vessels"] is not None:
        n_moving = int(_number("vessels", opts["vessels"], 0, 60, integer=True))
    else:
        n_moving = int(rng.integers(3, 9))
    n_moored = (int(_number("moored", opts["moored"], 0, 60, integer=True)) if opts["moored"] is not None
                else int(rng.integers(0, 4)) if style != "open" else 0)
    n_collisions = int(_number("collisions", opts["collisions"], 0, 10, integer=True))
    if n_moving + n_moored + n_collisions == 0:
        raise ScenarioError("random: zero vessels requested")
    max_length = _number("max_length", opts["max_length"], 0, strict_lo=True) if opts["max_length"] else None
    occluders = str(opts["occluders"]).lower() in ("1", "true", "yes", "on")
    moored_weights = (_kind_weights("moored_kinds", opts["moored_kinds"]) if opts["moored_kinds"] is not None
                      else None)
    return _traffic_scenario("random", seed, opts, gsd=gsd, style=style, camera_kind=str(opts["camera"]),
                             n_moving=n_moving, n_moored=n_moored, weights=_TRAFFIC_WEIGHTS,
                             occluders=occluders, default_duration=15.0, weather=str(opts["weather"]),
                             speed_scale=speed, max_length=max_length, n_collisions=n_collisions,
                             moored_weights=moored_weights,
                             description=f"random {style} traffic ({n_moving} under way, {n_moored} moored, "
                                         f"{n_collisions} colliding pairs), "
                                         f"{opts['camera']} camera, {opts['weather']} weather")


def _all_vs_all(seed: int, **options) -> Scenario:
    """Seven vessels, id 7 stationary, 1-6 at constant speed on fixed headings; first contacts exactly
    between 1-3, 2-7, 4-7 and 5-6 at about 2.9, 5.0, 6.8 and 8.35 s; no other pair comes within 1.5 m (true
    boxes) during the scenario.  Still nadir camera (image truth = world truth scaled)."""
    opts = _options("all-vs-all", options, {})
    duration = opts["duration"] or 10.0
    w, h, fps = opts["width"], opts["height"], opts["fps"]
    gsd = 0.2 * 1280 / w
    last_error = "no attempt"
    for attempt in range(40):
        rng = np.random.default_rng([seed, 1, attempt])
        try:
            world = _all_vs_all_world(rng, duration)
            camera = _camera("still", rng, w, h, (0.0, 0.0), gsd, duration)
            _verify_design(world, camera, duration, ALL_VS_ALL_PAIRS)
        except _Reject as exc:
            last_error = str(exc)
            continue
        world.environment = random_environment(rng)
        world.harbor = _open_water(rng, camera, world, duration)
        frames = int(round(duration * fps))
        return Scenario("all-vs-all", "all-vs-all", seed, fps, w, h, frames, world, camera,
                        "seven vessels (one stationary), exactly four collisions 1-3, 2-7, 4-7, 5-6", opts)
    raise ScenarioError(f"all-vs-all: no valid layout for seed {seed} ({last_error})")


class _Reject(Exception):
    pass


def _open_water(rng: np.random.Generator, camera: Camera, world: World, duration: float) -> Harbor:
    """An ``open`` harbor (a few buoys) whose buoys no vessel's path crosses (else no buoys at all)."""
    times = np.linspace(0.0, duration, 81)
    for _ in range(10):
        harbor = make_harbor(rng, _footprint_extent(camera, duration, 0.2), "open")
        if all(_on_water(harbor, v, times) for v in world.vessels):
            return harbor
    return Harbor(style="open", extent=_footprint_extent(camera, duration, 0.2))


def _all_vs_all_world(rng: np.random.Generator, duration: float) -> World:
    j = lambda s: float(rng.uniform(-s, s))  # noqa: E731
    deg = math.radians
    spec = {  # id: kind, length range (m), heading (rad), speed (m/s)
        1: ("yacht", (9.0, 13.0), deg(0 + j(3)), 3.0 * (1 + j(0.07))),
        2: ("tug", (20.0, 26.0), deg(95 + j(3)), 3.0 * (1 + j(0.07))),
        3: ("small", (7.0, 10.0), deg(-80 + j(3)), 3.5 * (1 + j(0.07))),
        4: ("small", (8.0, 11.0), deg(212 + j(3)), 4.0 * (1 + j(0.07))),
        5: ("tug", (20.0, 25.0), deg(-30 + j(3)), 2.0 * (1 + j(0.07))),
        6: ("yacht", (9.0, 13.0), deg(180 + j(3)), 3.5 * (1 + j(0.07))),
        7: ("ferry", (40.0, 50.0), deg(5 + j(3)), 0.0),
    }
    vessels = {}
    for vid, (kind, lr, _, _) in spec.items():
        s = SHAPES[kind]
        length = float(rng.uniform(*lr))
        beam = length / float(rng.uniform(*s.ratio))
        vessels[vid] = _make_vessel(vid, kind, rng, Motion(0.0, 0.0, 0.0), length, beam)
    headings = {vid: s[2] for vid, s in spec.items()}
    speeds = {vid: s[3] for vid, s in spec.items()}
    tc = {13: 2.9 + j(0.1), 27: 5.0 + j(0.1), 47: 6.8 + j(0.1), 56: 8.35 + j(0.1)}
    poses_tc = {1: (-75 + j(2), -38 + j(2), tc[13]), 7: (15 + j(2), 8 + j(2), 0.0),
                5: (-60 + j(2), 40 + j(2), tc[56])}
    plan = [_Collision(1, 3, tc[13], 1.0 + j(1.5), +1), _Collision(7, 2, tc[27], -8.0 + j(2), -1),
            _Collision(7, 4, tc[47], 16.0 + j(2), +1), _Collision(5, 6, tc[56], 3.0 + j(1.5), +1)]
    motions = _design_collisions(vessels, poses_tc, headings, speeds, plan)
    out = [_with_motion(vessels[vid], motions[vid]) for vid in sorted(vessels)]
    return World(vessels=out, duration=duration)


def _verify_design(world: World, camera: Camera, duration: float, pairs, clearance: float = 1.5,
                   tcs: dict | None = None) -> None:
    """Raise ``_Reject`` unless exactly ``pairs`` touch (hulls) within ``duration``, every other pair's true
    boxes stay ``clearance`` m apart, and every vessel is fully in view at t = 0."""
    want = {tuple(sorted(p)) for p in pairs}
    vs = {v.id: v for v in world.vessels}
    for v in world.vessels:
        if not _in_view(camera, v.hull(0.0), 0.0, margin_px=4):
            raise _Reject(f"vessel {v.id} not fully in view at t=0")
    ids = sorted(vs)
    for i, a in enumerate(ids):
        for b in ids[i + 1:]:
            va, vb = vs[a], vs[b]
            if (a, b) in want:
                th = first_contact(va.outline, va.motion, vb.outline, vb.motion, 0.0, duration)
                if not math.isfinite(th):
                    raise _Reject(f"designed pair {a}-{b} does not touch")
            else:
                t = first_contact(va.box_outline(), va.motion, vb.box_outline(), vb.motion, 0.0, duration,
                                  clearance)
                if math.isfinite(t):
                    raise _Reject(f"extra contact {a}-{b} at {t:.2f} s")


def _angle(seed: int, deg: int, **options) -> Scenario:
    """A stationary large vessel and a tug approaching its side at collision angle ``deg`` (the angle between
    the two headings, alpha = theta_large - theta_tug), first contact at about 7 s.  Options: ``speed`` (tug,
    m/s, default 3), ``length`` (large vessel, m, default 130-160).  Still nadir camera."""
    opts = _options(f"angle-{deg}", options, {"speed": 3.0, "length": None})
    speed = _number("speed", opts["speed"], 0, 30, strict_lo=True)
    duration = opts["duration"] or 10.0
    w, h, fps = opts["width"], opts["height"], opts["fps"]
    rng = np.random.default_rng([seed, 2, deg])
    gsd = 0.2 * 1280 / w
    camera = _camera("still", rng, w, h, (0.0, 0.0), gsd, duration)
    kind = str(rng.choice(["container", "tanker", "bulk"]))
    if opts["length"] is not None:
        length = _number("length", opts["length"], 0, strict_lo=True)
        _check_fits(camera, length * 1.15, "the large vessel (with room for the tug)")
    else:
        length = float(rng.uniform(130.0, 160.0))
    beam = length / float(rng.uniform(*SHAPES[kind].ratio))
    heading_l = math.radians(float(rng.uniform(-4, 4)))
    large = _make_vessel(1, kind, rng, Motion(float(rng.uniform(-3, 3)), float(rng.uniform(-3, 3)), heading_l),
                         length, beam)
    tug_len = float(rng.uniform(24.0, 30.0))
    tug = _make_vessel(2, "tug", rng, Motion(0.0, 0.0, 0.0), tug_len, tug_len / float(rng.uniform(3.0, 3.5)))
    tc = 7.0 + float(rng.uniform(-0.2, 0.2))
    # Longer approaches at steep angles need the contact shifted so the tug starts in view; at shallow
    # angles the tug runs alongside, so aim near the middle of the parallel midbody.
    alpha = math.radians(deg)
    travel = speed * tc
    aim_x = float(np.clip(-0.5 * travel * math.cos(alpha), -0.25 * length, 0.25 * length)) + float(rng.uniform(-3, 3))
    headings = {1: heading_l, 2: heading_l - alpha}
    speeds = {1: 0.0, 2: speed}
    motions = _design_collisions({1: large, 2: tug}, {1: (large.motion.x0, large.motion.y0, 0.0)}, headings,
                                 speeds, [_Collision(1, 2, tc, aim_x, +1)])
    world = World(vessels=[_with_motion(large, motions[1]), _with_motion(tug, motions[2])], duration=duration)
    # Frame the scene: centre the camera between the large vessel and the tug's start.
    pts = np.concatenate([v.hull(0.0) for v in world.vessels])
    centre = (pts.min(axis=0) + pts.max(axis=0)) / 2
    camera = _camera("still", rng, w, h, (float(centre[0]), float(centre[1])), gsd, duration)
    try:
        _verify_design(world, camera, duration, [(1, 2)])
    except _Reject as exc:
        raise ScenarioError(f"angle-{deg}: {exc} (try a lower speed or a smaller length)") from None
    world.environment = random_environment(rng)
    world.harbor = _open_water(rng, camera, world, duration)
    frames = int(round(duration * fps))
    return Scenario(f"angle-{deg}", f"angle-{deg}", seed, fps, w, h, frames, world, camera,
                    f"stationary large vessel, tug approaching at a collision angle of {deg} deg", opts)


PRESETS: dict[str, tuple[Callable[..., Scenario], str]] = {
    "static-1": (_static_1, "hovering drone (jitter) over a container port, busy traffic, no occlusion "
                            "(paper Table 1, scenario 1)"),
    "static-2": (_static_2, "hovering drone over a marina with small craft and ferries, no occlusion "
                            "(paper Table 1, scenario 2)"),
    "occlusion": (_occlusion, "as static, with birds and drones repeatedly flying across the view, never "
                              "vessels (paper Table 1, scenario 3)"),
    "moving-uav": (_moving_uav, "the drone flies, yaws, changes altitude and is tilted (paper Table 1, "
                                "scenario 4)"),
    "all-vs-all": (_all_vs_all, "seven vessels, one stationary, exactly four collisions (1-3, 2-7, 4-7, 5-6) "
                                "at 2.9-8.4 s; still nadir camera; vessels pass through after contact"),
    "angle-DEG": (_angle, "a stationary large vessel and a tug approaching at collision angle DEG (1..179), "
                          "contact at ~7 s; still nadir camera; options speed, length"),
    "random": (_random, "random harbor traffic; options vessels|density, moored, collisions, gsd, camera "
                        "(still|hover|flying), weather, harbor (port|marina|open), speed, max_length, occluders"),
}


def list_presets() -> dict[str, str]:
    """Preset name -> one-line description (``angle-DEG`` stands for ``angle-1`` .. ``angle-179``).

    In every preset vessels pass through each other after first contact and keep moving."""
    return {k: v[1] for k, v in PRESETS.items()}


def build_scenario(preset: str, seed: int = 0, **options) -> Scenario:
    """Build ``preset`` for ``seed`` with ``options``; raises :class:`ScenarioError` on bad input."""
    try:
        seed = int(seed)
    except (TypeError, ValueError):
        raise ScenarioError(f"seed must be an integer, got {seed!r}") from None
    if seed < 0:
        raise ScenarioError(f"seed must be >= 0, got {seed}")
    if not isinstance(preset, str):
        raise ScenarioError(f"preset must be a name, got {preset!r}")
    m = re.fullmatch(r"angle-(\d+)", preset)
    if m:
        deg = int(m.group(1))
        if not 1 <= deg <= 179:
            raise ScenarioError(f"collision angle must be a whole degree in 1..179, got {deg}")
        return _angle(seed, deg, **options)
    if preset not in PRESETS or preset == "angle-DEG":
        raise ScenarioError(f"unknown scenario {preset!r}; presets: {', '.join(PRESETS)}")
    return PRESETS[preset][0](seed, **options)
