"""Drawing the static harbor (land, quays, props and their shadows) into the world canvas, once.

A :class:`CanvasGeometry` maps world metres to canvas pixels (``px = (world - origin) / res``, integer pixel
coordinates are pixel centres).  :func:`draw_harbor` paints land (light concrete with slabs and grain, green
patches far from the water), quay edges (bright coping, a sharp line against the dark water, the wall's shadow
on the water), and every :class:`~harborwatch.sim.harbor.Prop` with its shadow cast away from the sun, lower
props first so taller ones' shadows fall on them.  None of this is ever labelled.

Example::

    >>> g = CanvasGeometry(origin=(0.0, 0.0), res=0.5, shape=(20, 30))
    >>> g.to_px(np.array([[5.0, 2.0]])).tolist()
    [[10.0, 4.0]]
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..harbor import Harbor, Prop
from .environment import Environment
from .water import smooth_field

_SHIFT = 4
_ONE = 1 << _SHIFT

#: Container colours (BGR) seen from above: red, blue, white, grey, green, orange, maroon, teal, yellow.
CONTAINER_COLORS = np.array([
    (40, 45, 170), (150, 80, 30), (225, 225, 222), (150, 150, 148), (60, 120, 50), (30, 110, 215),
    (40, 35, 110), (120, 110, 40), (40, 170, 200), (90, 90, 95), (180, 120, 60), (200, 200, 195)], np.float32)

#: Heights (m) of props, for their shadows.
PROP_HEIGHT = {"container_stack": 8.0, "warehouse": 12.0, "tank": 16.0, "crane": 50.0, "bollard": 0.8,
               "fender": 0.3, "buoy": 1.2, "pontoon": 0.5, "finger": 0.4, "road": 0.0, "rail": 0.0,
               "breakwater_rock": 2.5}


@dataclass(frozen=True)
class CanvasGeometry:
    """World -> canvas mapping: ``origin`` (x, y) m of canvas pixel (0, 0), ``res`` m/px, ``shape`` (H, W)."""

    origin: tuple[float, float]
    res: float
    shape: tuple[int, int]

    def to_px(self, pts) -> np.ndarray:
        """World (..., 2) m -> canvas (..., 2) px."""
        return (np.asarray(pts, float) - np.asarray(self.origin, float)) / self.res

    @property
    def world_to_canvas(self) -> np.ndarray:
        """(3, 3) homography world (x, y, 1) -> canvas pixel (u, v, 1)."""
        r, (x0, y0) = self.res, self.origin
        return np.array([[1 / r, 0, -x0 / r], [0, 1 / r, -y0 / r], [0, 0, 1.0]])


def _fx(px: np.ndarray) -> np.ndarray:
    return np.round(np.clip(px, -1e5, 1e5) * _ONE).astype(np.int32).reshape(-1, 1, 2)


def fill(img: np.ndarray, px: np.ndarray, color, aa: bool = True) -> None:
    """Fill one canvas-pixel polygon (K, 2), anti-aliased by default."""
    cv2.fillPoly(img, [_fx(px)], color, lineType=cv2.LINE_AA if aa else cv2.LINE_8, shift=_SHIFT)


def _hull(pts: np.ndarray) -> np.ndarray:
    return cv2.convexHull(pts.astype(np.float32)).reshape(-1, 2).astype(np.float64)


def darken_poly(img: np.ndarray, px: np.ndarray, factor: float, blur_px: float = 0.0) -> None:
    """Multiply ``img`` by ``factor`` inside polygon ``px`` (canvas px), with a soft edge, in an ROI."""
    h, w = img.shape[:2]
    pad = int(np.ceil(blur_px * 2)) + 2
    x0, y0 = np.floor(px.min(axis=0)).astype(int) - pad
    x1, y1 = np.ceil(px.max(axis=0)).astype(int) + pad
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
    if x1 <= x0 or y1 <= y0:
        return
    m = np.zeros((y1 - y0, x1 - x0), np.uint8)
    fill(m, px - [x0, y0], 255)
    if blur_px >= 0.7:
        k = int(2 * round(blur_px) + 1)
        m = cv2.GaussianBlur(m, (k, k), blur_px / 2)
    a = m.astype(np.float32) * ((1.0 - factor) / 255.0)
    roi = img[y0:y1, x0:x1]
    roi[:] = (roi.astype(np.float32) * (1.0 - a[..., None])).astype(np.uint8)


def _rect(cx, cy, ang, L, W) -> np.ndarray:
    c, s = np.cos(ang), np.sin(ang)
    e, n = np.array([c, s]) * L / 2, np.array([-s, c]) * W / 2
    p = np.array([cx, cy])
    return np.array([p - e - n, p + e - n, p + e + n, p - e + n])


def _circle(cx, cy, d, k=24) -> np.ndarray:
    a = np.linspace(0, 2 * np.pi, k, endpoint=False)
    return np.column_stack([cx + d / 2 * np.cos(a), cy + d / 2 * np.sin(a)])


class HarborPainter:
    """Paints a :class:`Harbor` into a canvas (see the module docstring)."""

    def __init__(self, harbor: Harbor, env: Environment, geom: CanvasGeometry, rng: np.random.Generator):
        self.h, self.env, self.g, self.rng = harbor, env, geom, rng
        self.shadow_dir = env.shadow_direction
        self.light = np.asarray(env.light_color, np.float32)
        # one pontoon material per harbor: light concrete, grey composite or weathered wood
        self.pontoon_color = np.array([(178, 182, 184), (150, 155, 158), (110, 140, 165)][int(rng.integers(3))],
                                      np.float32)

    # -- helpers (world metres in, canvas drawing out) ------------------------------------------------
    def px(self, pts) -> np.ndarray:
        return self.g.to_px(pts)

    def col(self, bgr) -> tuple:
        return tuple(float(v) for v in np.clip(np.asarray(bgr, np.float32) * self.light, 0, 255))

    def shadow(self, img, poly_w: np.ndarray, height: float, factor: float = 0.55, elevated: bool = False) -> None:
        """Shadow of a ``height`` m prism with footprint ``poly_w`` (world, convex) on what lies below; an
        ``elevated`` part (a crane boom, a portal beam) casts only its own outline, displaced."""
        if height <= 0:
            return
        off = self.shadow_dir * self.env.shadow_length(height)
        sh = poly_w + off if elevated else _hull(np.vstack([poly_w, poly_w + off]))
        darken_poly(img, self.px(sh), factor, blur_px=max(0.5, 0.15 * height / self.g.res * 0.1))

    # -- land ---------------------------------------------------------------------------------------
    def land_mask(self) -> np.ndarray:
        """(H, W) uint8: 255 where a land polygon covers the canvas pixel (hard, no AA)."""
        m = np.zeros(self.g.shape, np.uint8)
        for poly in self.h.land:
            fill(m, self.px(poly), 255, aa=False)
        return m

    def floating_mask(self) -> np.ndarray:
        """(H, W) uint8: 255 under pontoons, fingers, booms and buoys."""
        m = np.zeros(self.g.shape, np.uint8)
        for p in self.h.props:
            if p.kind in ("pontoon", "finger", "boom"):
                fill(m, self.px(p.corners()), 255, aa=False)
            elif p.kind == "buoy":
                fill(m, self.px(_circle(p.x, p.y, p.length, 12)), 255, aa=False)
        return m

    def draw_land(self, img: np.ndarray) -> None:
        if not self.h.land:
            return
        rng, (H, W), res = self.rng, self.g.shape, self.g.res
        alpha = np.zeros((H, W), np.uint8)
        for poly in self.h.land:
            fill(alpha, self.px(poly), 255)
        if alpha.max() == 0:
            return
        # quay walls cast a thin shadow onto the water first
        for poly in self.h.land:
            self.shadow(img, np.asarray(poly, float), 2.5, 0.6)
        grey = rng.uniform(140, 190)
        cells = int(np.clip(max(H, W) * res / 120.0, 2, 24))
        tex = grey * (1.0 + 0.07 * smooth_field(rng, (H, W), cells) + 0.04 * smooth_field(rng, (H, W), cells * 4))
        grain = rng.normal(0, 5.0, size=(min(H, 512), min(W, 512))).astype(np.float32)
        tex = tex + np.tile(grain, (H // grain.shape[0] + 1, W // grain.shape[1] + 1))[:H, :W]
        land = np.repeat(tex[..., None], 3, axis=2) * np.array([0.97, 1.0, 1.02], np.float32)
        # green patches (grass, trees) away from the water
        far = cv2.distanceTransform((alpha > 0).astype(np.uint8), cv2.DIST_L2, 3) * res
        gfield = smooth_field(rng, (H, W), cells * 2)
        green = ((gfield > 0.45) & (far > 90)).astype(np.float32)
        green = cv2.GaussianBlur(green, (0, 0), max(0.7, 0.8 / res))[..., None]
        canopy = 0.75 + 0.5 * (smooth_field(rng, (H, W), int(np.clip(max(H, W) * res / 5.0, 2, 600))) + 1) / 2
        veg = np.array([48, 88, 62], np.float32) * canopy[..., None]             # tree crowns, ~5 m
        land = land * (1 - 0.85 * green) + veg * 0.85 * green
        land *= self.light
        a = alpha.astype(np.float32)[..., None] / 255.0
        img[:] = np.clip(img * (1 - a) + land * a, 0, 255).astype(np.uint8)
        # slab joints parallel to the quays, and the bright coping along every quay edge
        for a_, b_ in self.h.quay_edges:
            d = b_ - a_
            L = float(np.hypot(*d))
            if L <= 0:
                continue
            e, n = d / L, np.array([-d[1], d[0]]) / L
            thick = max(1, int(round(0.6 / res)))
            for k, off in enumerate(np.arange(6.0, 40.0, rng.uniform(5, 9))):
                p0, p1 = self.px(a_ - n * off), self.px(b_ - n * off)
                cv2.line(img, tuple(_fx(p0)[0, 0]), tuple(_fx(p1)[0, 0]), self.col((grey * 0.9,) * 3), 1,
                         cv2.LINE_AA, _SHIFT)  # noqa: E501
            p0, p1 = self.px(a_ - n * 0.4), self.px(b_ - n * 0.4)
            cv2.line(img, tuple(_fx(p0)[0, 0]), tuple(_fx(p1)[0, 0]), self.col((min(grey + 45, 235),) * 3), thick,
                     cv2.LINE_AA, _SHIFT)

    # -- props --------------------------------------------------------------------------------------
    def draw_props(self, img: np.ndarray) -> None:
        order = {"road": 0, "rail": 1, "breakwater_rock": 2, "pontoon": 3, "finger": 3, "fender": 4,
                 "bollard": 5, "buoy": 5, "boom": 5, "parking": 2, "container_stack": 6, "warehouse": 7, "tank": 8, "crane": 9}
        for p in sorted(self.h.props, key=lambda q: order.get(q.kind, 5)):
            getattr(self, "_draw_" + p.kind, self._draw_generic)(img, p)

    def _draw_generic(self, img, p: Prop) -> None:
        self.shadow(img, p.corners(), PROP_HEIGHT.get(p.kind, 1.0))
        fill(img, self.px(p.corners()), self.col((160, 160, 160)))

    def _draw_road(self, img, p: Prop) -> None:
        r = np.random.default_rng(p.seed)
        fill(img, self.px(p.corners()), self.col((r.uniform(60, 85),) * 3))
        if p.width >= 8 and self.g.res < 0.6:
            e = np.array([np.cos(p.angle), np.sin(p.angle)])
            for s in np.arange(-p.length / 2, p.length / 2, 9.0):
                a = np.array([p.x, p.y]) + e * s
                fill(img, self.px(_rect(*(a + e * 1.5), p.angle, 3.0, 0.15)), self.col((210, 210, 210)))

    def _draw_parking(self, img, p: Prop) -> None:
        r = np.random.default_rng(p.seed)
        fill(img, self.px(p.corners()), self.col((r.uniform(62, 82),) * 3))
        e = np.array([np.cos(p.angle), np.sin(p.angle)])
        n = np.array([-e[1], e[0]])
        c0 = np.array([p.x, p.y])
        occupancy = r.uniform(0.35, 0.95)
        cars = np.array([(235, 235, 235), (30, 30, 32), (175, 175, 178), (110, 110, 115), (40, 40, 170),
                         (140, 80, 30), (60, 60, 60), (200, 200, 205)], np.float32)
        depth = 5.0
        for row_v in np.arange(-p.width / 2 + depth / 2 + 0.5, p.width / 2 - depth / 2, depth + 0.1):
            if abs(row_v) < 3.0:      # the driving aisle
                continue
            for s_ in np.arange(-p.length / 2 + 1.5, p.length / 2 - 1.5, 2.6):
                c = c0 + e * s_ + n * row_v
                if self.g.res < 0.5:
                    fill(img, self.px(_rect(*(c - e * 1.3), p.angle + np.pi / 2, depth, 0.12)),
                         self.col((200, 200, 200)))
                if r.random() < occupancy:
                    body = cars[r.integers(len(cars))] * r.uniform(0.9, 1.05)
                    car = _rect(*c, p.angle + np.pi / 2, 4.4, 1.8)
                    self.shadow(img, car, 1.4, 0.6)
                    fill(img, self.px(car), self.col(body))
                    fill(img, self.px(_rect(*(c + n * np.sign(row_v) * 0.2), p.angle + np.pi / 2, 1.6, 1.5)),
                         self.col(body * 0.55))                      # windscreen and roof read darker

    def _draw_rail(self, img, p: Prop) -> None:
        fill(img, self.px(p.corners()), self.col((95, 105, 112)))
        n = np.array([-np.sin(p.angle), np.cos(p.angle)])
        for off in (-0.72, 0.72):
            c = np.array([p.x, p.y]) + n * off
            fill(img, self.px(_rect(*c, p.angle, p.length, 0.12)), self.col((55, 55, 60)))

    def _draw_breakwater_rock(self, img, p: Prop) -> None:
        r = np.random.default_rng(p.seed)
        n = int(min(4000, p.length * p.width / 6.0))
        e = np.array([np.cos(p.angle), np.sin(p.angle)])
        nn = np.array([-e[1], e[0]])
        u = r.uniform(-p.length / 2, p.length / 2, n)
        v = r.uniform(-p.width / 2, p.width / 2, n)
        d = r.uniform(1.0, 3.0, n)
        tone = r.uniform(90, 200, n)
        c0 = np.array([p.x, p.y])
        for i in range(n):
            c = self.px(c0 + e * u[i] + nn * v[i])
            rad = max(1, int(round(d[i] / 2 / self.g.res * _ONE)))
            t = float(tone[i])
            cv2.circle(img, (int(c[0] * _ONE), int(c[1] * _ONE)), rad, self.col((t * 0.95, t, t * 1.03)), -1,
                       cv2.LINE_AA, _SHIFT)

    def _draw_pontoon(self, img, p: Prop) -> None:
        r = np.random.default_rng(p.seed)
        self.shadow(img, p.corners(), PROP_HEIGHT[p.kind], 0.5)
        base = self.pontoon_color * r.uniform(0.94, 1.04)
        fill(img, self.px(p.corners()), self.col(base))

    _draw_finger = _draw_pontoon

    def _draw_boom(self, img, p: Prop) -> None:
        e = np.array([np.cos(p.angle), np.sin(p.angle)])
        c = [(30, 170, 230), (30, 110, 230)][p.seed % 2]
        self.shadow(img, p.corners(), 0.4, 0.6)
        for s_ in np.arange(-p.length / 2, p.length / 2 - 2.0, 3.0):
            m = np.array([p.x, p.y]) + e * (s_ + 1.2)
            fill(img, self.px(_rect(*m, p.angle, 2.6, p.width)), self.col(c))

    def _draw_fender(self, img, p: Prop) -> None:
        fill(img, self.px(p.corners()), self.col((25, 25, 28)))

    def _draw_bollard(self, img, p: Prop) -> None:
        c = (30, 30, 35) if p.seed % 3 else (30, 160, 200)
        fill(img, self.px(_circle(p.x, p.y, p.length, 10)), self.col(c))

    def _draw_buoy(self, img, p: Prop) -> None:
        c = [(40, 40, 190), (60, 140, 40), (30, 190, 220)][p.seed % 3]
        circ = _circle(p.x, p.y, p.length, 14)
        self.shadow(img, circ, PROP_HEIGHT["buoy"], 0.5)
        fill(img, self.px(circ), self.col(c))
        fill(img, self.px(_circle(p.x, p.y, p.length * 0.45, 10)), self.col((220, 220, 220)))

    def _draw_container_stack(self, img, p: Prop) -> None:
        r = np.random.default_rng(p.seed)
        e = np.array([np.cos(p.angle), np.sin(p.angle)])
        n = np.array([-e[1], e[0]])
        c0 = np.array([p.x, p.y])
        rows = max(1, int(round(p.width / 2.44)))
        bay = 12.2 if (p.length / 12.2) == int(p.length / 12.2) or r.random() < 0.7 else 6.1
        bays = max(1, int(round(p.length / bay)))
        heights = r.integers(1, 6, size=(bays, rows))
        self.shadow(img, p.corners(), 2.6 * float(heights.max()), 0.55)
        fill(img, self.px(p.corners()), self.col((45, 45, 48)))          # gaps between boxes
        pal = CONTAINER_COLORS[r.choice(len(CONTAINER_COLORS), size=6)]  # a yard uses a few liveries
        for i in range(bays):
            for j in range(rows):
                col = pal[r.integers(len(pal))] * (0.85 + 0.04 * heights[i, j]) * r.uniform(0.92, 1.06)
                c = c0 + e * ((i + 0.5) * bay - p.length / 2) + n * ((j + 0.5) * 2.44 - p.width / 2)
                fill(img, self.px(_rect(*c, p.angle, bay - 0.35, 2.2)), self.col(col))

    def _draw_warehouse(self, img, p: Prop) -> None:
        r = np.random.default_rng(p.seed)
        self.shadow(img, p.corners(), r.uniform(8, 15), 0.5)
        base = np.array(r.choice([(205, 205, 200), (215, 212, 205), (180, 185, 180), (190, 170, 150),
                                  (160, 180, 165), (95, 105, 150)]), np.float32) * r.uniform(0.92, 1.05)
        e = np.array([np.cos(p.angle), np.sin(p.angle)])
        n = np.array([-e[1], e[0]])
        c0 = np.array([p.x, p.y])
        lit = 1.0 + 0.08 * float(np.sign(n @ -self.shadow_dir))        # roof half facing the sun brighter
        fill(img, self.px(_rect(*(c0 - n * p.width / 4), p.angle, p.length, p.width / 2)), self.col(base * lit))
        fill(img, self.px(_rect(*(c0 + n * p.width / 4), p.angle, p.length, p.width / 2)), self.col(base / lit))
        for s in np.arange(-p.length / 2 + 5, p.length / 2 - 2, r.uniform(6, 12)):    # roof panels/skylights
            fill(img, self.px(_rect(*(c0 + e * s), p.angle + np.pi / 2, p.width * 0.9, 0.6)),
                 self.col(base * 0.88))

    def _draw_tank(self, img, p: Prop) -> None:
        r = np.random.default_rng(p.seed)
        circ = _circle(p.x, p.y, p.length, 36)
        self.shadow(img, circ, r.uniform(10, 20), 0.5)
        tone = r.uniform(190, 230)
        fill(img, self.px(circ), self.col((tone, tone, tone * 0.98)))
        fill(img, self.px(_circle(p.x, p.y, p.length * 0.8, 36)), self.col((tone * 0.88,) * 3))
        fill(img, self.px(_circle(p.x, p.y, p.length * 0.12, 16)), self.col((tone * 0.7,) * 3))

    def _draw_crane(self, img, p: Prop) -> None:
        r = np.random.default_rng(p.seed)
        e = np.array([np.cos(p.angle), np.sin(p.angle)])
        n = np.array([-e[1], e[0]])
        c0 = np.array([p.x, p.y])
        L, span = p.length, p.width
        a_edge = -L / 2 + L / 4                      # quay edge, a quarter of the length from the landward end
        gauge = r.uniform(18, 30)
        color = np.array(r.choice([(40, 40, 180), (200, 200, 200), (160, 90, 30), (40, 160, 220), (130, 130, 130)]),
                         np.float32)
        boom_w = r.uniform(3.0, 5.0)
        legs = [c0 + e * a + n * b for a in (a_edge - 2.0, a_edge - 2.0 - gauge) for b in (-span / 2, span / 2)]
        boom = _rect(*(c0), p.angle, L, boom_w)
        sill = [_rect(*((legs[0] + legs[1]) / 2), p.angle + np.pi / 2, span, 1.6),
                _rect(*((legs[2] + legs[3]) / 2), p.angle + np.pi / 2, span, 1.6)]
        portal = [_rect(*((legs[0] + legs[2]) / 2), p.angle, gauge, 1.4),
                  _rect(*((legs[1] + legs[3]) / 2), p.angle, gauge, 1.4)]
        h_boom = r.uniform(40, 55)
        # long thin shadows on water and quay: the boom and portal beams (elevated), the legs (swept)
        self.shadow(img, boom, h_boom, 0.5, elevated=True)
        for q in portal:
            self.shadow(img, q, h_boom * 0.8, 0.55, elevated=True)
        for leg in legs:
            self.shadow(img, _rect(*leg, p.angle, 1.6, 1.6), h_boom * 0.8, 0.55)
        for q in sill:
            self.shadow(img, q, 2.0, 0.6)
        for q in sill + portal:
            fill(img, self.px(q), self.col(color * 0.85))
        for leg in legs:
            fill(img, self.px(_rect(*leg, p.angle, 1.8, 1.8)), self.col(color * 0.7))
        fill(img, self.px(boom), self.col(color))
        # trolley rails on the boom and the machinery house at its landward end
        for off in (-boom_w / 3, boom_w / 3):
            fill(img, self.px(_rect(*(c0 + n * off), p.angle, L, 0.25)), self.col(color * 0.6))
        house = c0 + e * (-L / 2 + 6.0)
        fill(img, self.px(_rect(*house, p.angle, 10.0, boom_w + 3.0)), self.col((205, 205, 205)))


def draw_harbor(harbor: Harbor, env: Environment, geom: CanvasGeometry, water_rgb: np.ndarray,
                rng: np.random.Generator) -> np.ndarray:
    """Land and props painted over the water image ``water_rgb`` (H, W, 3) uint8 (modified in place, returned)."""
    painter = HarborPainter(harbor, env, geom, rng)
    painter.draw_land(water_rgb)
    painter.draw_props(water_rgb)
    return water_rgb
