"""Class-specific top-view vessel textures, pre-rendered in each vessel's body frame from its VesselSpec.

A :class:`VesselTexture` holds one vessel's deck drawing at ``res`` m/px in body coordinates (bow at +x,
starboard at +y): hull colour outside the deck, then kind-specific decks (container bays of 6.1 m x 2.44 m in
mixed colours, tanker pipe run and catwalk, bulk hatch covers and deck cranes, ferry superstructure, grey
patrol boat with gun and helideck, tug fenders and wheelhouse, white yachts with teak decks and dark cockpits,
small boats with a console and outboard).  Raised parts are kept as (polygon, height, colour) and painted with
their shadows for the sun direction in the body frame, quantised to 16 bins and cached, so a turning ship's
deck shadows follow the sun.  :meth:`water_shadows` gives the body-frame casters (hull at freeboard height,
superstructure, masts) whose shadows the renderer casts on the water each frame.

Example::

    >>> from harborwatch.sim.hulls import hull_outline
    >>> import types
    >>> spec = types.SimpleNamespace(kind="tug", length=28.0, beam=9.0, outline=hull_outline("tug", 28.0, 9.0),
    ...                              hull_color=(30, 30, 160), seed=3, id=1)
    >>> tex = VesselTexture(spec, res=0.1)
    >>> tex.image(0.0).shape[2]
    3
"""

from __future__ import annotations

import cv2
import numpy as np

from .land import CONTAINER_COLORS, _SHIFT, fill

N_SUN_BINS = 16


def _rect(x0, x1, y0, y1) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)


def _disc(cx, cy, d, k=20) -> np.ndarray:
    a = np.linspace(0, 2 * np.pi, k, endpoint=False)
    return np.column_stack([cx + d / 2 * np.cos(a), cy + d / 2 * np.sin(a)])


def _inset(outline: np.ndarray, d: float) -> np.ndarray:
    """Convex outline shrunk by about ``d`` metres (scaled towards its centre, per axis)."""
    lo, hi = outline.min(axis=0), outline.max(axis=0)
    c = (lo + hi) / 2
    half = np.maximum((hi - lo) / 2, 1e-6)
    s = np.maximum(half - d, half * 0.3) / half
    return c + (outline - c) * s


def _clip_to(poly: np.ndarray, hull: np.ndarray) -> np.ndarray:
    """Intersection of a convex polygon with the convex hull (both (K, 2)); empty (0, 2) if none."""
    ok, inter = cv2.intersectConvexConvex(poly.astype(np.float32), hull.astype(np.float32))
    return inter.reshape(-1, 2).astype(float) if ok > 0 else np.zeros((0, 2))


class VesselTexture:
    """Body-frame texture of one vessel (see the module docstring).

    ``res`` m/px; ``body_to_tex`` (3, 3) maps body metres to texture pixels.  ``image(shadow_angle_body)``
    returns the (Ht, Wt, 3) uint8 BGR texture lit for a shadow direction (rad, body frame).
    """

    def __init__(self, spec, res: float, light=(1.0, 1.0, 1.0), sun_elevation: float = 0.8):
        self.spec = spec
        self.res = float(res)
        self.light = np.asarray(light, np.float32)
        self.elev = float(sun_elevation)
        o = np.asarray(spec.outline, float)
        self.outline = o
        lo, hi = o.min(axis=0), o.max(axis=0)
        self.pad = 3
        self.lo = lo
        w = int(np.ceil((hi[0] - lo[0]) / self.res)) + 2 * self.pad + 1
        h = int(np.ceil((hi[1] - lo[1]) / self.res)) + 2 * self.pad + 1
        self.shape = (h, w)
        r = 1.0 / self.res
        self.body_to_tex = np.array([[r, 0, -lo[0] * r + self.pad], [0, r, -lo[1] * r + self.pad], [0, 0, 1.0]])
        self.tex_to_body = np.linalg.inv(self.body_to_tex)
        self.rng = np.random.default_rng(int(spec.seed) & 0xFFFFFFFF)
        self.base = np.zeros((h, w, 3), np.uint8)
        self.raised: list[tuple[np.ndarray, float, tuple]] = []   # (body polygon, height m, BGR)
        self.casters: list[tuple[np.ndarray, float]] = []        # water-shadow casters (body polygon, height m)
        self._cache: dict[int, np.ndarray] = {}
        self._paint()
        self.grain = self._grain(h, w)

    # -- drawing helpers (body metres) --------------------------------------------------------------
    def px(self, pts) -> np.ndarray:
        p = np.asarray(pts, float)
        return (p - self.lo) / self.res + self.pad

    def col(self, bgr) -> tuple:
        return tuple(float(v) for v in np.clip(np.asarray(bgr, np.float32) * self.light, 0, 255))

    def draw(self, poly, bgr, img=None) -> None:
        if len(poly) >= 3:
            fill(self.base if img is None else img, self.px(poly), self.col(bgr))

    def raise_(self, poly, height, bgr) -> None:
        """A raised part (drawn later with its shadow), clipped to the hull."""
        p = _clip_to(np.asarray(poly, float), self.outline)
        if len(p) >= 3:
            self.raised.append((p, float(height), tuple(float(c) for c in bgr)))

    # -- painting -----------------------------------------------------------------------------------
    def _paint(self) -> None:
        s, r = self.spec, self.rng
        hull = np.asarray(s.hull_color, np.float32)
        self.base[:] = self.col(hull)
        L, B = float(s.length), float(s.beam)
        self.L, self.B = L, B
        x0, x1 = float(self.outline[:, 0].min()), float(self.outline[:, 0].max())
        self.x0, self.x1 = x0, x1
        kind = getattr(s, "kind", "small")
        painter = getattr(self, "_paint_" + kind, self._paint_small)
        painter(L, B, hull, r)
        self.raised.sort(key=lambda q: q[1])
        self._base = self._support_heights()

    def _support_heights(self) -> list[float]:
        """Height (m) of the surface each raised part stands on: the tallest lower part under its centre."""
        base = []
        for i, (poly, h, _) in enumerate(self.raised):
            c = poly.mean(axis=0).astype(np.float32)
            below = [hj for pj, hj, _ in self.raised[:i]
                     if hj < h and cv2.pointPolygonTest(pj.astype(np.float32).reshape(-1, 1, 2),
                                                        (float(c[0]), float(c[1])), False) >= 0]
            base.append(max(below, default=0.0))
        return base

    def _grain(self, h: int, w: int) -> np.ndarray:
        """(h, w, 3) float32 multiplier: weathering patches (metres scale) and fine paint grain."""
        r = self.rng
        cells = max(2, int(max(h, w) * self.res / 6.0))              # patches of ~6 m
        gh, gw = max(2, int(cells * h / max(h, w)) + 2), max(2, int(cells * w / max(h, w)) + 2)
        low = cv2.resize(r.uniform(-1, 1, (gh, gw)).astype(np.float32), (w, h), interpolation=cv2.INTER_CUBIC)
        fine = r.normal(0, 1, (h, w)).astype(np.float32)
        g = 1.0 + 0.06 * low + 0.025 * fine
        return np.repeat(g[..., None], 3, axis=2)

    def _deck(self, bulwark: float, bgr) -> np.ndarray:
        d = _inset(self.outline, bulwark)
        self.draw(d, bgr)
        return d

    def _superstructure(self, xa, xb, width, height, bgr, r, funnel=True, windows=True) -> None:
        B = self.B
        blk = _rect(xa, xb, -width / 2, width / 2)
        self.raise_(blk, height, bgr)
        # bridge wings stick out to the sides near the front of the block
        wing = _rect(xb - 0.25 * (xb - xa), xb, -B * 0.49, B * 0.49)
        self.raise_(wing, height, np.asarray(bgr) * 0.96)
        if windows:
            self.raise_(_rect(xb - 0.05 * (xb - xa) - 0.3, xb, -width * 0.4, width * 0.4), height + 0.01,
                        (70, 60, 50))
        for side in (-1.0, 1.0):                                          # lifeboats / rescue boat
            yb = side * min(B * 0.47, width / 2 + 1.6)
            xl = xa + 0.15 * (xb - xa)
            self.raise_(_rect(xl, xl + min(8.0, 0.5 * (xb - xa)), yb - 1.3, yb + 1.3), height * 0.55, (30, 110, 235))
        if funnel:
            fw = width * r.uniform(0.25, 0.4)
            fc = np.array(r.choice([(30, 30, 30), (40, 40, 170), (160, 100, 30), (200, 200, 200), (30, 150, 220)]))
            self.raise_(_rect(xa + 0.05 * (xb - xa), xa + 0.05 * (xb - xa) + fw * 1.3, -fw / 2, fw / 2),
                        height + 6, fc)
        self.casters.append((blk, height * 0.7))
        # radar mast on the bridge and a foremast: long thin shadows on the water
        mx = xa + 0.6 * (xb - xa)
        self.raise_(_disc(mx, 0.0, 1.2, 10), height + 10.0, (200, 200, 200))
        self.casters.append((_disc(mx, 0.0, 0.8, 8), height * 0.7 + 10.0))
        fm = self.x1 - 0.06 * self.L
        self.raise_(_disc(fm, 0.0, 1.0, 10), 14.0, (60, 160, 220))
        self.casters.append((_disc(fm, 0.0, 0.7, 8), 14.0))

    def _paint_container(self, L, B, hull, r) -> None:
        deck = np.array(r.choice([(60, 60, 62), (40, 40, 100), (50, 80, 50), (90, 90, 88)]), np.float32)
        self._deck(max(0.35, 0.03 * B), deck)
        x0, x1 = self.x0, self.x1
        fore = x1 - r.uniform(0.09, 0.13) * L
        stern_house = r.random() < 0.75
        if stern_house:
            xa, xb = x0 + 0.06 * L, x0 + 0.06 * L + r.uniform(0.05, 0.07) * L
            bay_lo, bay_hi, gap = xb + 1.0, fore, None
        else:  # bridge forward of midships, engine room and funnel aft
            xa = x0 + r.uniform(0.55, 0.65) * L
            xb = xa + 0.05 * L
            bay_lo, bay_hi, gap = x0 + 0.08 * L, fore, (xa - 1, xb + 1)
            self.raise_(_rect(x0 + 0.05 * L, x0 + 0.08 * L, -B * 0.15, B * 0.15), 22.0, (30, 30, 30))
        self._superstructure(xa, xb, B * r.uniform(0.7, 0.9), 30.0, r.choice([(235, 235, 235), (205, 205, 200)]),
                             r, funnel=stern_house)
        # forecastle with mooring gear
        self.raise_(_rect(fore, x1, -B / 2, B / 2), 3.0, deck * 1.1)
        for k in range(2):
            self.raise_(_disc(fore + 4 + 3 * k, (k - 0.5) * B * 0.4, 1.6), 4.0, (50, 50, 50))
        rows = max(1, int(B * r.uniform(0.86, 0.94) / 2.44))
        yw = rows * 2.44
        pal = CONTAINER_COLORS[r.choice(len(CONTAINER_COLORS), size=int(r.integers(4, 9)))]
        fill_ratio = r.uniform(0.6, 1.0)
        hatch = np.array(r.choice([(70, 70, 72), (50, 90, 60), (60, 50, 120)]), np.float32)
        x = bay_lo
        bay = 0
        while x + 6.1 <= bay_hi:
            if gap is not None and gap[0] < x + 6.1 and x < gap[1]:
                x = gap[1]
                continue
            if bay % 2 == 0:
                self.draw(_rect(x, x + 12.2, -yw / 2, yw / 2), hatch)   # hatch cover under the stacks
            loaded = r.random() < fill_ratio
            tiers = r.integers(1, 8, size=rows) if loaded else np.zeros(rows, int)
            for j in range(rows):
                if tiers[j] == 0:
                    continue
                y = -yw / 2 + j * 2.44
                c = pal[r.integers(len(pal))] * (0.88 + 0.025 * tiers[j]) * r.uniform(0.93, 1.05)
                self.raise_(_rect(x + 0.15, x + 6.0, y + 0.12, y + 2.32), 2.6 * tiers[j] + 1.0, c)
            x += 6.1 + (0.9 if bay % 2 == 1 else 0.15)                # lashing bridge every 40 ft
            bay += 1
        self.casters.append((self.outline, r.uniform(6, 11)))

    def _paint_tanker(self, L, B, hull, r) -> None:
        deck = np.array(r.choice([(40, 50, 120), (60, 100, 60), (90, 95, 95), (50, 60, 140)]), np.float32)
        self._deck(max(0.35, 0.03 * B), deck)
        x0, x1 = self.x0, self.x1
        xa = x0 + 0.05 * L
        xb = xa + r.uniform(0.08, 0.11) * L
        self._superstructure(xa, xb, B * 0.8, 26.0, (235, 235, 232), r)
        fore = x1 - 0.08 * L
        self.raise_(_rect(fore, x1, -B / 2, B / 2), 3.0, deck * 1.15)
        pipe = (175, 175, 170)
        pw = max(0.8, 0.025 * B)
        for off in (-1.0, 0.0, 1.0):                                   # central pipe run
            self.raise_(_rect(xb, fore, off * pw * 1.2 - pw / 2, off * pw * 1.2 + pw / 2), 1.5, pipe)
        cw = r.uniform(-0.25, 0.25) * B                                # catwalk
        self.raise_(_rect(xb, fore, cw - 0.6, cw + 0.6), 3.5, (200, 200, 200))
        xm = (xb + fore) / 2                                           # manifold across the beam
        for k in range(4):
            xx = xm - 3 + 2 * k
            self.raise_(_rect(xx - 0.35, xx + 0.35, -0.42 * B, 0.42 * B), 1.8, pipe)
        for side in (-1.0, 1.0):                                        # hose-handling cranes at the manifold
            self.raise_(_disc(xm + 6, side * 0.3 * B, 1.8), 12.0, (40, 160, 220))
            self.raise_(_rect(xm + 6, xm + 6 + 0.3 * B, side * 0.3 * B - 0.3, side * 0.3 * B + 0.3), 11.5,
                        (40, 160, 220))
        for xx in (xb + 3, fore - 4):                                   # mooring winches
            for side in (-1.0, 1.0):
                self.raise_(_rect(xx - 1.5, xx + 1.5, side * 0.35 * B - 1, side * 0.35 * B + 1), 1.5, (70, 70, 70))
        for xx in np.linspace(xb + 8, fore - 8, int(r.integers(5, 10))):   # tank hatches
            for yy in (-0.3 * B, 0.3 * B):
                self.raise_(_disc(xx, yy, 1.2), 1.0, (80, 80, 80))
        self.casters.append((self.outline, r.uniform(4, 9)))

    def _paint_bulk(self, L, B, hull, r) -> None:
        deck = np.array(r.choice([(50, 55, 120), (80, 85, 85), (60, 100, 60)]), np.float32)
        self._deck(max(0.35, 0.03 * B), deck)
        x0, x1 = self.x0, self.x1
        xa = x0 + 0.05 * L
        xb = xa + r.uniform(0.08, 0.1) * L
        self._superstructure(xa, xb, B * 0.8, 24.0, (232, 232, 230), r)
        fore = x1 - 0.1 * L
        self.raise_(_rect(fore, x1, -B / 2, B / 2), 3.0, deck * 1.1)
        n = int(r.integers(5, 10))
        cover = np.array(r.choice([(40, 40, 140), (70, 110, 60), (120, 80, 40), (90, 90, 90), (30, 110, 190)]),
                         np.float32)
        xs = np.linspace(xb + 4, fore - 3, n + 1)
        cranes = r.random() < 0.5
        for k in range(n):
            a, b = xs[k] + 2.0, xs[k + 1] - 2.0
            self.raise_(_rect(a, b, -0.32 * B, 0.32 * B), 2.5, cover)
            self.raise_(_rect((a + b) / 2 - 0.3, (a + b) / 2 + 0.3, -0.32 * B, 0.32 * B), 2.6, cover * 0.8)
            if cranes and k % 2 == 0 and k + 1 < n:
                self.raise_(_disc(xs[k + 1], 0.0, 3.0), 18.0, (40, 150, 210))
                self.raise_(_rect(xs[k + 1], xs[k + 1] + 0.25 * L / n * 2, -0.6, 0.6), 17.0, (40, 150, 210))
        self.casters.append((self.outline, r.uniform(4, 9)))

    def _paint_ferry(self, L, B, hull, r) -> None:
        self._deck(max(0.3, 0.04 * B), (200, 200, 198))
        x0, x1 = self.x0, self.x1
        xa, xb = x0 + r.uniform(0.08, 0.15) * L, x1 - r.uniform(0.12, 0.2) * L
        roof = np.array(r.choice([(235, 235, 235), (220, 222, 225), (200, 160, 110), (230, 230, 225)]), np.float32)
        self.raise_(_rect(xa, xb, -0.44 * B, 0.44 * B), 12.0, roof)
        self.raise_(_rect(xb - 0.12 * (xb - xa), xb, -0.45 * B, 0.45 * B), 14.0, (225, 225, 225))
        self.raise_(_rect(xb - 0.04 * (xb - xa), xb, -0.38 * B, 0.38 * B), 14.1, (60, 55, 50))
        for k in range(int(r.integers(2, 5))):                        # lifeboats along the sides
            xx = xa + (k + 1) * (xb - xa) / 6
            for side in (-1, 1):
                self.raise_(_rect(xx, xx + 0.08 * L, side * 0.42 * B - 0.7, side * 0.42 * B + 0.7), 12.5,
                            (30, 120, 230))
        ua, ub = xa + r.uniform(0.15, 0.3) * (xb - xa), xb - r.uniform(0.15, 0.25) * (xb - xa)
        self.raise_(_rect(ua, ub, -0.3 * B, 0.3 * B), 14.5, roof * r.uniform(0.85, 0.95))    # upper deck
        for xx in np.arange(ua + 2.0, ub - 2.0, 2.5):                                    # benches / vents
            if r.random() < 0.5:
                self.raise_(_rect(xx, xx + 0.8, -0.2 * B, 0.2 * B), 15.0, (120, 130, 140))
        fw = 0.15 * B
        self.raise_(_rect(xa + 0.2 * (xb - xa), xa + 0.2 * (xb - xa) + 2 * fw, -fw, fw), 18.0,
                    r.choice([(40, 40, 170), (150, 90, 30), (40, 40, 40)]))
        for k in range(int(r.integers(2, 6))):                         # vents and gear on the roof
            self.raise_(_rect(xa + r.uniform(0.3, 0.7) * (xb - xa), xa + r.uniform(0.3, 0.7) * (xb - xa) + 2,
                              r.uniform(-0.3, 0.3) * B - 1, r.uniform(-0.3, 0.3) * B + 1), 13.0, (150, 150, 150))
        self.casters.append((self.outline, 4.0))
        self.casters.append((_rect(xa, xb, -0.44 * B, 0.44 * B), 14.0))

    def _paint_patrol(self, L, B, hull, r) -> None:
        grey = np.array([r.uniform(120, 150)] * 3, np.float32) * np.array([1.02, 1.0, 0.97])
        self.base[:] = self.col(grey * 0.9)
        self._deck(max(0.2, 0.03 * B), grey)
        x0, x1 = self.x0, self.x1
        xa, xb = x0 + 0.35 * L, x0 + 0.62 * L
        self.raise_(_rect(xa, xb, -0.36 * B, 0.36 * B), 8.0, grey * 1.05)
        self.raise_(_rect(xb - 2, xb, -0.3 * B, 0.3 * B), 8.1, (60, 60, 60))
        self.raise_(_disc(xa + 0.5 * (xb - xa), 0.0, 0.18 * B), 16.0, grey * 0.8)   # mast
        g = x0 + 0.78 * L                                               # gun
        self.raise_(_disc(g, 0.0, 0.2 * B), 3.0, grey * 0.92)
        self.raise_(_rect(g, g + 0.1 * L, -0.2, 0.2), 3.2, grey * 0.7)
        self.draw(_rect(x0 + 0.04 * L, x0 + 0.3 * L, -0.4 * B, 0.4 * B), grey * 0.75)   # helideck
        hd = x0 + 0.17 * L
        cv2.circle(self.base, tuple(int(v * (1 << _SHIFT)) for v in self.px([hd, 0.0])),
                   int(0.25 * B / self.res * (1 << _SHIFT)), self.col((230, 230, 230)),
                   max(1, int(0.3 / self.res)), cv2.LINE_AA, _SHIFT)
        self.casters.append((self.outline, 3.5))
        self.casters.append((_rect(xa, xb, -0.36 * B, 0.36 * B), 10.0))

    def _paint_tug(self, L, B, hull, r) -> None:
        fender = _inset(self.outline, 0.0)
        self.draw(fender, (25, 25, 28))                                # thick rubber fender all round
        deck = np.array(r.choice([(60, 60, 62), (40, 40, 110), (90, 90, 90)]), np.float32)
        self._deck(max(0.6, 0.09 * B), np.asarray(self.spec.hull_color, np.float32) * 0.9)
        self.draw(_inset(self.outline, max(0.9, 0.13 * B)), deck)
        xw = self.x0 + r.uniform(0.45, 0.6) * L
        ww = B * 0.5
        self.raise_(_rect(xw - 0.15 * L, xw + 0.12 * L, -ww / 2, ww / 2), 4.0, np.asarray(self.spec.hull_color) * 1.1)
        self.raise_(_rect(xw - 0.05 * L, xw + 0.1 * L, -ww * 0.42, ww * 0.42), 7.0,
                    r.choice([(235, 235, 235), (40, 40, 160), (220, 220, 220)]))
        self.raise_(_rect(xw + 0.07 * L, xw + 0.1 * L, -ww * 0.38, ww * 0.38), 7.05, (60, 50, 45))
        self.raise_(_rect(xw - 0.16 * L, xw - 0.1 * L, -0.08 * B, 0.08 * B), 9.0, (30, 30, 30))  # stacks
        self.raise_(_disc(self.x0 + 0.2 * L, 0.0, 0.16 * B), 2.0, (50, 50, 50))                 # towing winch
        self.casters.append((self.outline, 2.5))
        self.casters.append((_rect(xw - 0.15 * L, xw + 0.12 * L, -ww / 2, ww / 2), 8.0))

    def _paint_yacht(self, L, B, hull, r) -> None:
        white = np.array([238, 238, 235], np.float32) * r.uniform(0.95, 1.02)
        self.base[:] = self.col(np.asarray(self.spec.hull_color, np.float32) * 0.6 + white * 0.4)
        teak = r.random() < 0.6
        deck = np.array([75, 120, 165], np.float32) if teak else white * 0.95
        self._deck(max(0.12, 0.05 * B), deck)
        x0, x1 = self.x0, self.x1
        sail = r.random() < 0.45
        self.raise_(_rect(x0 + 0.15 * L, x0 + 0.6 * L, -0.33 * B, 0.33 * B), 1.2, white)     # cabin top
        self.raise_(_rect(x0 + 0.55 * L, x0 + 0.6 * L, -0.3 * B, 0.3 * B), 1.25, (60, 55, 50))     # windscreen
        for side in (-1.0, 1.0):                                                              # side windows
            self.raise_(_rect(x0 + 0.25 * L, x0 + 0.52 * L, side * 0.3 * B - 0.04 * B, side * 0.3 * B + 0.04 * B),
                        1.22, (70, 62, 55))
        for k in range(int(r.integers(1, 3))):                                                # foredeck hatches
            xh = x0 + (0.66 + 0.1 * k) * L
            self.raise_(_rect(xh, xh + 0.05 * L, -0.07 * B, 0.07 * B), 0.1, (150, 150, 150))
        self.draw(_rect(x0 + 0.03 * L, x0 + 0.17 * L, -0.33 * B, 0.33 * B), (45, 40, 38))   # dark cockpit
        if sail:
            m = x0 + 0.55 * L
            self.raise_(_disc(m, 0.0, max(0.25, 0.03 * B)), 14.0, (200, 200, 200))
            self.raise_(_rect(x0 + 0.2 * L, m, -0.12, 0.12), 3.0, (180, 180, 180))            # boom
            self.casters.append((_disc(m, 0.0, 0.2, 8), 14.0))
        self.casters.append((self.outline, 1.2))
        self.casters.append((_rect(x0 + 0.15 * L, x0 + 0.6 * L, -0.33 * B, 0.33 * B), 2.5))

    def _paint_small(self, L, B, hull, r) -> None:
        inner = np.array(r.choice([(232, 232, 230), (205, 205, 205), (150, 160, 170), (120, 120, 118)]), np.float32)
        self._deck(max(0.1, 0.08 * B), inner)
        x0 = self.x0
        xc = x0 + r.uniform(0.42, 0.55) * L
        self.raise_(_rect(xc, xc + 0.13 * L, -0.22 * B, 0.22 * B), 1.0, (215, 215, 212))        # console
        self.raise_(_rect(xc + 0.1 * L, xc + 0.13 * L, -0.22 * B, 0.22 * B), 1.05, (55, 50, 45))  # windscreen
        self.raise_(_rect(x0 + 0.1 * L, x0 + 0.2 * L, -0.38 * B, 0.38 * B), 0.5, inner * 0.8)     # stern bench
        if r.random() < 0.5:                                                              # bow cushions
            self.raise_(_rect(x0 + 0.68 * L, x0 + 0.8 * L, -0.25 * B, 0.25 * B), 0.4, (70, 90, 120))
        self.raise_(_rect(x0 - 0.0, x0 + 0.06 * L, -0.12 * B, 0.12 * B), 0.8, (30, 30, 30))       # outboard
        self.casters.append((self.outline, 0.8))

    # -- lighting -----------------------------------------------------------------------------------
    def image(self, shadow_angle_body: float) -> np.ndarray:
        """(Ht, Wt, 3) uint8 texture with deck shadows falling along ``shadow_angle_body`` (rad, body frame),
        quantised to :data:`N_SUN_BINS` directions and cached."""
        b = int(np.round(shadow_angle_body / (2 * np.pi) * N_SUN_BINS)) % N_SUN_BINS
        img = self._cache.get(b)
        if img is None:
            img = self._light(b * 2 * np.pi / N_SUN_BINS)
            self._cache[b] = img
        return img

    def _light(self, ang: float) -> np.ndarray:
        from .land import darken_poly
        img = self.base.copy()
        d = np.array([np.cos(ang), np.sin(ang)])
        cot = 1.0 / max(np.tan(self.elev), 0.125)
        # the hull's flank on the side away from the sun is a dark band
        flank = np.zeros(self.shape, np.uint8)
        fill(flank, self.px(self.outline), 255)
        fill(flank, self.px(_inset(self.outline, max(0.1, 0.035 * self.B))), 0)
        h, w = self.shape
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        c = self.px([(self.x0 + self.x1) / 2, 0.0])
        side = ((xx - c[0]) * d[0] * 0.15 + (yy - c[1]) * d[1]) > 0
        a = (flank > 0) & side
        img[a] = (img[a].astype(np.float32) * 0.6).astype(np.uint8)
        for i, (poly, height, bgr) in enumerate(self.raised):
            # the shadow falls from the part's top onto what it stands on: a vent on a roof casts a short one
            rise = height - self._base[i]
            if rise > 0.05:
                off = d * rise * cot
                sh = cv2.convexHull(np.vstack([poly, poly + off]).astype(np.float32)).reshape(-1, 2)
                darken_poly(img, self.px(sh), 0.68, blur_px=0.0)
            fill(img, self.px(poly), self.col(bgr))
        return np.clip(img * self.grain, 0, 255).astype(np.uint8)

    def water_shadows(self) -> list[tuple[np.ndarray, float]]:
        """Body-frame polygons and their heights (m) that cast shadows on the water."""
        return self.casters
