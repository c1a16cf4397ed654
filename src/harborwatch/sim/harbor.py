"""Static harbor geometry: land polygons (quays, piers, breakwaters) and props (stacks, cranes, roofs, pontoons).

Everything is in world metres on the water plane (x east, y down/south, see ``sim_contract.md``).  The harbor
is pure geometry: :mod:`harborwatch.sim.render` draws it.  Nothing here is ever a vessel; the renderer never
labels land or props.

Berth convention (agreed in the contract: ``berths() -> list[(x, y, heading, max_length)]``): ``(x, y)`` is the
middle of the berth ON the quay/pontoon edge line, ``heading`` points along the edge, and the open water lies on
the vessel's starboard side, ``n = (-sin heading, cos heading)``.  A vessel of beam ``b`` moored there has its
centre at ``(x, y) + (b / 2 + gap) * n``; :func:`berth_centre` computes it.

Example::

    >>> h = make_harbor(np.random.default_rng(0), (0.0, 0.0, 600.0, 400.0), "port")
    >>> bool(h.water_mask_contains(np.array([[300.0, 200.0]]))[0]) in (True, False)
    True
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import shapely

STYLES = ("port", "marina", "open")

#: Prop kinds that float on the water (a hull cannot occupy them; they are not land).
FLOATING_KINDS = ("pontoon", "finger", "buoy", "boom")


@dataclass(frozen=True)
class Prop:
    """One static object, a rotated rectangle (or disc for ``tank``/``buoy``) in world metres.

    ``(x, y)`` centre, ``angle`` (rad, from +x towards +y) of the ``length`` axis, ``width`` across it.
    Kinds: ``container_stack`` (a block of containers, ``length`` along the rows), ``crane`` (quay gantry crane;
    ``angle`` points along the boom towards the water, ``length`` = whole boom, of which the landward quarter
    is over the quay, ``width`` = gantry span along the quay),
    ``warehouse``, ``tank`` (round, ``length`` = diameter), ``road``, ``rail``, ``bollard``, ``fender``, ``buoy``,
    ``parking`` (a car park: asphalt, stall lines and rows of parked cars),
    ``pontoon``, ``finger`` (finger pontoon), ``boom`` (a floating oil boom: a chain of floats, ``length`` long),
    ``breakwater_rock`` (texture only).  ``seed`` drives its look.
    """

    kind: str
    x: float
    y: float
    angle: float
    length: float
    width: float
    seed: int

    def corners(self) -> np.ndarray:
        """(4, 2) corners of the footprint in world metres (CCW in the y-down frame)."""
        c, s = np.cos(self.angle), np.sin(self.angle)
        e = np.array([c, s]) * self.length / 2
        n = np.array([-s, c]) * self.width / 2
        p = np.array([self.x, self.y])
        return np.array([p - e - n, p + e - n, p + e + n, p - e + n])


class Berth(NamedTuple):
    """A mooring place: ``(x, y)`` middle of the berth on the edge line (m), ``heading`` (rad) along the edge
    with the water on the starboard side (+n), ``max_length`` (m) of a vessel that fits."""

    x: float
    y: float
    heading: float
    max_length: float


def berth_centre(berth, beam: float, gap: float = 0.5) -> tuple[float, float, float]:
    """Centre pose ``(x, y, heading)`` of a vessel of ``beam`` metres moored at ``berth``, ``gap`` metres off
    the edge (fenders).  Example: ``berth_centre(Berth(0, 0, 0, 100), 20)`` -> ``(0.0, 10.5, 0.0)``."""
    x, y, h = float(berth[0]), float(berth[1]), float(berth[2])
    d = beam / 2.0 + gap
    return (x - np.sin(h) * d, y + np.cos(h) * d, h)


@dataclass
class Harbor:
    """Land polygons and props of one harbor (world metres).

    ``land``: list of (P, 2) polygons (quays, piers, breakwaters, shore); ``props``: list of :class:`Prop`;
    ``quay_edges``: (E, 2, 2) edge segments (start, end) with the water on the right-hand (+n) side when going
    from start to end, used for berths, bollards and fenders; ``style`` as given to :func:`make_harbor`;
    ``extent`` the (x0, y0, x1, y1) it was made for.
    """

    land: list[np.ndarray] = field(default_factory=list)
    props: list[Prop] = field(default_factory=list)
    quay_edges: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 2)))
    berth_list: list[Berth] = field(default_factory=list)
    style: str = "open"
    extent: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        self._blocked = None

    def _blocked_geom(self):
        if self._blocked is None:
            polys = [shapely.Polygon(np.asarray(p, float)) for p in self.land if len(p) >= 3]
            polys += [shapely.Polygon(p.corners()) for p in self.props if p.kind in ("pontoon", "finger", "boom")]
            polys += [shapely.Point(p.x, p.y).buffer(p.length / 2, 8) for p in self.props if p.kind == "buoy"]
            polys = [p if p.is_valid else p.buffer(0) for p in polys]
            self._blocked = shapely.union_all(polys) if polys else shapely.Polygon()
            shapely.prepare(self._blocked)
        return self._blocked

    def water_mask_contains(self, pts) -> np.ndarray:
        """(M,) bool: True where a world point (m) is open water: not on land, a pontoon or a buoy.

        ``pts`` is (M, 2) or (2,); non-finite points are reported as not water (False).  Example:
        ``Harbor().water_mask_contains([[0, 0]])`` -> ``array([ True])`` (no land at all).
        """
        p = np.asarray(pts, dtype=float).reshape(-1, 2)
        ok = np.isfinite(p).all(axis=1)
        out = np.zeros(len(p), dtype=bool)
        if not ok.any():
            return out
        geom = self._blocked_geom()
        if geom.is_empty:
            out[ok] = True
            return out
        out[ok] = ~shapely.contains_xy(geom, p[ok, 0], p[ok, 1])
        return out

    def polygon_on_water(self, poly) -> bool:
        """True if the whole polygon (K, 2) world m (e.g. a hull outline) lies on open water: it overlaps no
        land, pontoon, boom or buoy.  Unlike testing its vertices with :meth:`water_mask_contains`, this also
        catches a long hull crossing a narrow pier.  Degenerate or non-finite polygons give False."""
        p = np.asarray(poly, dtype=float).reshape(-1, 2)
        if len(p) < 3 or not np.isfinite(p).all():
            return False
        geom = self._blocked_geom()
        if geom.is_empty:
            return True
        shape = shapely.Polygon(p)
        if not shape.is_valid:
            shape = shape.buffer(0)
        return not geom.intersects(shape)

    def berths(self) -> list[Berth]:
        """Places along quays and pontoons to moor vessels (see the module docstring for the convention)."""
        return list(self.berth_list)


# ----------------------------------------------------------------------------------------------- generation

class _Frame:
    """Local harbor frame: ``u`` along the shore, ``v`` from the shore line into the water (v < 0 is land)."""

    def __init__(self, origin: np.ndarray, water_dir: float):
        self.o = origin
        self.w = np.array([np.cos(water_dir), np.sin(water_dir)])  # +v, into the water
        self.t = np.array([np.sin(water_dir), -np.cos(water_dir)])  # +u; (t, w) right-handed like (x, y)

    def to_world(self, u, v) -> np.ndarray:
        u = np.asarray(u, float)[..., None]
        v = np.asarray(v, float)[..., None]
        return self.o + u * self.t + v * self.w

    def to_local(self, pts) -> tuple[np.ndarray, np.ndarray]:
        d = np.asarray(pts, float) - self.o
        return d @ self.t, d @ self.w

    def angle(self, du: float, dv: float) -> float:
        d = du * self.t + dv * self.w
        return float(np.arctan2(d[1], d[0]))

    def rect(self, u0, u1, v0, v1) -> np.ndarray:
        return self.to_world(np.array([u0, u1, u1, u0]), np.array([v0, v0, v1, v1]))


def _uni(rng, a: float, b: float) -> float:
    """Uniform in [min(a, b), max(a, b)] (NumPy refuses reversed bounds)."""
    return float(rng.uniform(min(a, b), max(a, b)))


def _prop(fr: _Frame, rng, kind, u, v, along_u: bool, length, width) -> Prop:
    p = fr.to_world(u, v)
    ang = fr.angle(1.0, 0.0) if along_u else fr.angle(0.0, 1.0)
    return Prop(kind, float(p[0]), float(p[1]), ang, float(length), float(width), int(rng.integers(1 << 31)))


def _edge(fr: _Frame, u0, v0, u1, v1) -> np.ndarray:
    return np.stack([fr.to_world(u0, v0), fr.to_world(u1, v1)])


def _berths_on_edge(seg: np.ndarray, rng, lo: float, hi: float, spacing: float = 8.0) -> list[Berth]:
    """Split one edge (water on its right) into consecutive berths of random length in [lo, hi] m."""
    a, b = seg
    d = b - a
    L = float(np.hypot(*d))
    if L < lo:
        return []
    e = d / L
    heading = float(np.arctan2(e[1], e[0]))
    out, s = [], spacing / 2
    while s + lo <= L:
        bl = float(min(rng.uniform(lo, hi), L - s))
        mid = a + e * (s + bl / 2)
        out.append(Berth(float(mid[0]), float(mid[1]), heading, bl))
        s += bl + spacing
    return out


def _edge_details(fr_edges: np.ndarray, rng, props: list[Prop], every: float, fender_every: float) -> None:
    """Bollards (on the quay, 1.5 m in from the edge) and fenders (on the edge) along every quay edge."""
    for a, b in fr_edges:
        d = b - a
        L = float(np.hypot(*d))
        if L < 1:
            continue
        e = d / L
        n = np.array([-e[1], e[0]])  # towards the water
        ang = float(np.arctan2(e[1], e[0]))
        for s in np.arange(every / 2, L, every):
            p = a + e * s - n * 1.5
            props.append(Prop("bollard", float(p[0]), float(p[1]), ang, 0.8, 0.8, int(rng.integers(1 << 31))))
        for s in np.arange(fender_every / 2, L, fender_every):
            p = a + e * s + n * 0.4
            props.append(Prop("fender", float(p[0]), float(p[1]), ang, 2.5, 0.8, int(rng.integers(1 << 31))))


def _orient_edges(edges: list[np.ndarray], land: list[np.ndarray]) -> list[np.ndarray]:
    """Flip each edge segment so that the water lies on its right-hand (+n) side (probe 3 m off its middle)."""
    geom = shapely.union_all([shapely.Polygon(p) for p in land])
    out = []
    for seg in edges:
        a, b = seg
        e = (b - a) / max(float(np.hypot(*(b - a))), 1e-9)
        probe = (a + b) / 2 + np.array([-e[1], e[0]]) * 3.0
        out.append(seg if not geom.contains(shapely.Point(probe)) else seg[::-1].copy())
    return out


def _visible_u_range(fr: _Frame, extent, margin: float) -> tuple[float, float, float, float]:
    x0, y0, x1, y1 = extent
    corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)
    u, v = fr.to_local(corners)
    return float(u.min() - margin), float(u.max() + margin), float(v.min() - margin), float(v.max() + margin)


def _yard(fr: _Frame, rng, props: list[Prop], u0, u1, v_top, v_bottom) -> None:
    """Container yard between v_top (nearer the water, v < 0) and v_bottom (< v_top), rows along u."""
    v = v_top
    while v - 20 > v_bottom and len(props) < 1500:
        rows = int(rng.integers(4, 9))
        w = rows * 2.44
        u = u0 + rng.uniform(0, 15)
        while u + 30 < u1:
            bays = int(rng.integers(4, 14))
            bay = 12.2 if rng.random() < 0.7 else 6.1
            L = bays * bay
            if u + L > u1:
                break
            if rng.random() < 0.85:
                props.append(_prop(fr, rng, "container_stack", u + L / 2, v - w / 2, True, L, w))
            u += L + rng.uniform(4, 25)
        v -= w + rng.uniform(5, 18)


def _warehouses(fr: _Frame, rng, props: list[Prop], u0, u1, v_top, v_bottom, n: int) -> None:
    """``n`` warehouses on the shore land between ``v_top`` (nearest the water, < 0) and ``v_bottom``; where
    that band is too shallow they go further inland (the shore polygon extends far beyond the view)."""
    for _ in range(n):
        L, W = rng.uniform(40, 140), rng.uniform(20, 60)
        u = _uni(rng, u0 + L / 2, u1 - L / 2)
        v = _uni(rng, min(v_bottom, v_top - W) + W / 2, v_top - W / 2)
        props.append(_prop(fr, rng, "warehouse", u, v, True, L, W))


def _pier_shed(fr: _Frame, rng, props: list[Prop], a: float, b: float, pl: float) -> None:
    """A transit shed on the pier from u = a to b reaching pl into the water: long axis along the pier, clear
    of its edges by 6-10 m on each side (cranes and berths run along them)."""
    width = (b - a) - 2 * rng.uniform(6, 10)
    length = rng.uniform(0.4, 0.8) * (pl - 20)
    if width < 12 or length < 20:
        return
    v = _uni(rng, 10 + length / 2, pl - 10 - length / 2)
    props.append(_prop(fr, rng, "warehouse", (a + b) / 2, v, False, length, width))


def _shore_setup(fr: _Frame, umin, umax, vmin, vmax) -> tuple[float, float, list[np.ndarray]]:
    """Shared start of the port and marina builders: ``R`` (m, how far the land runs beyond the view, three
    view sizes), ``span`` (m, visible shore length ``umax - umin``) and the land list holding the shore
    (everything with ``v < 0``, reaching ``R`` beyond the view on the other three sides)."""
    R = 3.0 * max(umax - umin, vmax - vmin)
    return R, umax - umin, [fr.rect(umin - R, umax + R, -R, 0.0)]


def _make_port(rng, extent, fr: _Frame, umin, umax, vmin, vmax) -> Harbor:
    R, span, land = _shore_setup(fr, umin, umax, vmin, vmax)
    props: list[Prop] = []
    edges: list[np.ndarray] = []
    berths: list[Berth] = []
    # piers sticking out into the water
    n_piers = int(rng.integers(0, 3)) if span > 250 else 0
    piers = []
    if n_piers:
        slots = np.sort([_uni(rng, umin + 0.15 * span, umax - 0.15 * span) for _ in range(n_piers)])
        for uc in slots:
            pw = rng.uniform(35, 70)
            if piers and uc - pw / 2 < piers[-1][1] + 120:
                continue
            pl = rng.uniform(0.25, 0.55) * (vmax - max(vmin, 0) + 1)
            piers.append((uc - pw / 2, uc + pw / 2, pl))
    for a, b, pl in piers:
        land.append(fr.rect(a, b, -1.0, pl))
        edges.append(_edge(fr, a, pl, a, 0.0))      # the two sides and the head; directions fixed below
        edges.append(_edge(fr, b, 0.0, b, pl))
        edges.append(_edge(fr, b, pl, a, pl))
    # main quay edge, minus pier roots
    cuts = [umin - 50.0] + [x for a, b, _ in piers for x in (a, b)] + [umax + 50.0]
    for i in range(0, len(cuts), 2):
        if cuts[i + 1] - cuts[i] > 20:
            edges.append(_edge(fr, cuts[i + 1], 0.0, cuts[i], 0.0))
    edges = _orient_edges(edges, land)
    for seg in edges:
        berths += _berths_on_edge(seg, rng, 90.0, 320.0)
    # cranes along the main quay and pier sides (gantry on the apron, boom over the water)
    for seg in edges:
        a, b = seg
        L = float(np.hypot(*(b - a)))
        e = (b - a) / max(L, 1e-9)
        n = np.array([-e[1], e[0]])
        if L < 80 or rng.random() < 0.35:
            continue
        s = rng.uniform(20, 60)
        while s < L - 20:
            boom = rng.uniform(45, 75)
            back = boom / 3.0  # the quay edge lies a quarter of the crane's length from its landward end
            c = a + e * s + n * (boom - back) / 2 - n * 0.0
            ang = float(np.arctan2(n[1], n[0]))
            props.append(Prop("crane", float(c[0]), float(c[1]), ang, boom + back, rng.uniform(18, 28),
                              int(rng.integers(1 << 31))))
            s += rng.uniform(45, 110)
    # landside: apron, road, rail, yard, warehouses, tanks
    apron = rng.uniform(30, 55)
    v_land_end = vmin
    props.append(_prop(fr, rng, "rail", (umin + umax) / 2, -apron + 4, True, R, 5.0))
    props.append(_prop(fr, rng, "road", (umin + umax) / 2, -apron - 8, True, R, 12.0))
    if v_land_end < -apron - 30:
        split = rng.uniform(umin, umax) if rng.random() < 0.6 else umax
        _yard(fr, rng, props, umin, split, -apron - 20, v_land_end)
        if split < umax:
            if rng.random() < 0.5:
                _warehouses(fr, rng, props, split + 10, umax, -apron - 20, v_land_end, int(rng.integers(1, 5)))
            else:
                for _ in range(int(rng.integers(2, 8))):
                    d = rng.uniform(20, 45)
                    props.append(_prop(fr, rng, "tank", _uni(rng, split + d, umax - d),
                                       _uni(rng, min(v_land_end, -apron - 20 - 2 * d) + d, -apron - 20 - d),
                                       True, d, d))
    for a, b, pl in piers:
        if rng.random() < 0.5:
            _pier_shed(fr, rng, props, a, b, pl)
    for _ in range(int(rng.integers(0, 3))):                       # car parks beyond the road
        L, W = rng.uniform(40, 110), rng.uniform(24, 36)
        props.append(_prop(fr, rng, "parking", _uni(rng, umin + L / 2, umax - L / 2),
                           _uni(rng, v_land_end + W / 2, -apron - 30 - W / 2), True, L, W))
    # breakwater offshore sometimes (a long thin stone strip: a classic ship look-alike)
    if rng.random() < 0.4:
        bl, bw = rng.uniform(0.4, 0.8) * span, rng.uniform(8, 18)
        bu = _uni(rng, umin, umax - bl)
        bv = rng.uniform(0.55, 0.85) * vmax
        land.append(fr.rect(bu, bu + bl, bv, bv + bw))
        props.append(_prop(fr, rng, "breakwater_rock", bu + bl / 2, bv + bw / 2, True, bl, bw))
    _edge_details(np.array(edges), rng, props, every=rng.uniform(18, 30), fender_every=rng.uniform(12, 25))
    _buoys(rng, fr, props, umin, umax, 0.2 * vmax, vmax, int(rng.integers(0, 5)))
    if rng.random() < 0.3 and vmax > 120:   # a floating oil boom parallel to the quay: a ship look-alike
        bl = rng.uniform(60, 200)
        props.append(_prop(fr, rng, "boom", _uni(rng, umin + bl / 2, umax - bl / 2), rng.uniform(70, 0.8 * vmax),
                           True, bl, 0.8))
    return Harbor(land=land, props=props, quay_edges=np.array(edges).reshape(-1, 2, 2), berth_list=berths,
                  style="port", extent=tuple(map(float, extent)))


def _buoys(rng, fr, props, u0, u1, v0, v1, n) -> None:
    for _ in range(n):
        d = rng.uniform(1.5, 3.0)
        props.append(_prop(fr, rng, "buoy", _uni(rng, u0, u1), _uni(rng, v0, v1), True, d, d))


def _make_marina(rng, extent, fr: _Frame, umin, umax, vmin, vmax) -> Harbor:
    R, span, land = _shore_setup(fr, umin, umax, vmin, vmax)
    props: list[Prop] = []
    edges: list[np.ndarray] = []
    berths: list[Berth] = []
    gap = rng.uniform(28, 45)
    # pontoons along part of the shore only, leaving open water for the larger traffic
    width = min(rng.uniform(0.35, 0.7) * span, 700.0)          # real marinas: a few hundred metres of shore
    p0 = _uni(rng, umin, umax - width)
    u = p0 + rng.uniform(5, gap)
    reach = float(np.clip(vmax, 40.0, 260.0))
    while u < p0 + width:
        pl = rng.uniform(0.4, 0.8) * reach
        pw = rng.uniform(2.2, 3.5)
        props.append(_prop(fr, rng, "pontoon", u, pl / 2 - 1.0, False, pl + 2.0, pw))   # rooted on the shore
        fl = rng.uniform(7, 12)
        fw = rng.uniform(0.7, 1.1)
        pitch = rng.uniform(6.5, 9.0)  # two boats of ~3.2 m beam plus the finger
        for side in (-1, 1):
            uf = u + side * (pw / 2 + fl / 2)
            v = rng.uniform(2, 6)
            while v < pl - 3:
                props.append(_prop(fr, rng, "finger", uf, v, True, fl, fw))
                # berths alongside the finger (boats lie along the finger, bow towards the main pontoon)
                root, tip = u + side * pw / 2, u + side * (pw / 2 + fl)
                for fv, sgn in ((v - fw / 2, -1), (v + fw / 2, 1)):
                    seg = _edge(fr, tip, fv, root, fv) if side * sgn > 0 else _edge(fr, root, fv, tip, fv)
                    a, b = seg
                    e = (b - a) / np.hypot(*(b - a))
                    n = np.array([-e[1], e[0]])
                    # water must be on the right: away from the finger's centre line
                    centre = fr.to_world(uf, v)
                    if np.dot((a + b) / 2 - centre, n) < 0:
                        seg = seg[::-1].copy()
                    mid = seg.mean(axis=0)
                    d = seg[1] - seg[0]
                    berths.append(Berth(float(mid[0]), float(mid[1]), float(np.arctan2(d[1], d[0])), fl + 2.0))
                v += pitch
        u += gap + pw
    edges.append(_edge(fr, umax + 50, 0.0, umin - 50, 0.0))
    edges = _orient_edges(edges, land)
    # quay wall berths for larger yachts / tour boats
    for bth in _berths_on_edge(edges[0], rng, 15.0, 40.0, spacing=3.0):
        if not any(abs(fr.to_local(np.array([bth.x, bth.y]))[0] - fr.to_local(np.array([p.x, p.y]))[0]) < 25
                   for p in props if p.kind == "pontoon"):
            berths.append(bth)
    road_v = -rng.uniform(15, 30)
    props.append(_prop(fr, rng, "road", (umin + umax) / 2, road_v, True, R, 9.0))
    _warehouses(fr, rng, props, umin, umax, -45, vmin, int(rng.integers(1, 5)))
    for _ in range(int(rng.integers(1, 4))):                       # marina car parks along the road
        L, W = rng.uniform(40, 120), rng.uniform(24, 34)
        props.append(_prop(fr, rng, "parking", _uni(rng, umin + L / 2, umax - L / 2), road_v - 5.5 - W / 2,
                           True, L, W))
    if rng.random() < 0.7:  # a breakwater closing the marina
        bw = rng.uniform(10, 20)
        bv = reach * rng.uniform(0.85, 1.0) + 10
        bu0 = rng.uniform(umin - 100, umin + 0.3 * span)
        land.append(fr.rect(bu0, bu0 + 0.7 * span + 100, bv, bv + bw))
        props.append(_prop(fr, rng, "breakwater_rock", bu0 + (0.7 * span + 100) / 2, bv + bw / 2, True,
                           0.7 * span + 100, bw))
    _edge_details(np.array(edges), rng, props, every=12.0, fender_every=30.0)
    _buoys(rng, fr, props, umin, umax, 0.3 * vmax, vmax, int(rng.integers(0, 6)))
    return Harbor(land=land, props=props, quay_edges=np.array(edges).reshape(-1, 2, 2), berth_list=berths,
                  style="marina", extent=tuple(map(float, extent)))


def make_harbor(rng: np.random.Generator, extent, style: str = "port") -> Harbor:
    """A random harbor covering ``extent = (x0, y0, x1, y1)`` world metres.

    ``style``: ``"port"`` (straight quays with bollards and fenders, piers, gantry cranes, road and rail, a
    container yard, warehouses or tanks, car parks, maybe a breakwater or a floating oil boom), ``"marina"``
    (shore, road, car parks, buildings, pontoons with finger berths, maybe a breakwater) or ``"open"`` (no
    land, a few buoys).
    The land occupies one side of the extent (15-35 % of it) at a random orientation, and extends well past the
    extent so a moving camera never sees its end.  Deterministic given ``rng``.  Raises ``ValueError`` on an
    unknown style or an empty/non-finite extent.
    """
    if style not in STYLES:
        raise ValueError(f"unknown harbor style {style!r}; expected one of {', '.join(STYLES)}")
    ext = np.asarray(extent, dtype=float)
    if ext.shape != (4,) or not np.isfinite(ext).all() or ext[2] <= ext[0] or ext[3] <= ext[1]:
        raise ValueError(f"extent must be finite (x0, y0, x1, y1) with x1 > x0 and y1 > y0, got {extent!r}")
    x0, y0, x1, y1 = ext
    centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
    if style == "open":
        props: list[Prop] = []
        fr = _Frame(centre, 0.0)
        hw, hh = (x1 - x0) / 2, (y1 - y0) / 2
        _buoys(rng, fr, props, -hw, hw, -hh, hh, int(rng.integers(0, 4)))
        return Harbor(props=props, style="open", extent=tuple(map(float, ext)))
    side = int(rng.integers(4))
    water_dir = side * np.pi / 2 + rng.uniform(-0.45, 0.45)   # direction from land into the water
    wdir = np.array([np.cos(water_dir), np.sin(water_dir)])
    half = np.array([(x1 - x0) / 2, (y1 - y0) / 2])
    reach = float(np.abs(wdir) @ half)                       # half-depth of the extent along wdir
    frac = rng.uniform(0.15, 0.35)
    origin = centre - wdir * reach * (1 - 2 * frac)          # shore line: frac of the depth is land
    fr = _Frame(origin, water_dir)
    umin, umax, vmin, vmax = _visible_u_range(fr, ext, margin=0.0)
    maker = _make_port if style == "port" else _make_marina
    return maker(rng, ext, fr, umin, umax, vmin, vmax)
