"""Top-view hull outlines of the vessel kinds, in the body frame, metres.

Body frame (sim contract): +x towards the bow, +y to starboard (on screen, y down).  An outline is a convex
polygon (K, 2) float64, counter-clockwise in (x, y) numbers (positive shoelace area), symmetric about the
x axis, spanning exactly ``x in [-length/2, length/2]`` and ``y in [-beam/2, beam/2]`` so that its
minimum-area box is ``length x beam`` centred on the origin (the hull has a long parallel midbody, whose
straight sides are the minimum-area rectangle's long sides).

Shapes, from nadir photos (``/work/shared/reference/real-look.md``): long parallel sides; merchant ships a
pointed, slightly rounded bow and a square transom with rounded corners (length/beam 6-8); ferries rounded at
both ends; patrol boats a sharp bow and square stern; tugs a full rounded bow and rounded stern (3-4);
yachts a pointed bow and a narrow transom (3-4); small craft a pointed bow and square stern (2.5-4).

>>> import numpy as np
>>> p = hull_outline("tug", 28.0, 9.0)
>>> float(p[:, 0].max() - p[:, 0].min()), float(p[:, 1].max() - p[:, 1].min())
(28.0, 9.0)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["KINDS", "KIND_CLASS", "HullShape", "SHAPES", "hull_outline", "random_dimensions"]


@dataclass(frozen=True)
class HullShape:
    """Half-breadth profile of one kind and its real dimensions.

    ``bow`` and ``stern`` are the fractions of the length taken by the bow and stern sections (the rest is
    the parallel midbody).  Bow half-breadth ``y = (beam/2) * (1 - u**bow_a) ** (1/bow_b)`` for ``u`` in
    [0, 1] from the start of the bow section to the tip (``bow_b = 1``: pointed, ``2``: rounded); the stern
    is a superellipse of exponent ``stern_k`` (2: rounded, >= 6: square transom with rounded corners)
    ending in a transom of half-width ``transom * beam/2``.
    """

    cls: str
    length: tuple[float, float]   # m, min and max
    ratio: tuple[float, float]    # length / beam, min and max
    bow: float
    bow_a: float
    bow_b: float
    stern: float
    stern_k: float
    transom: float


SHAPES: dict[str, HullShape] = {
    "container": HullShape("large", (150.0, 300.0), (6.5, 8.0), 0.16, 2.0, 1.3, 0.05, 8.0, 0.85),
    "tanker": HullShape("large", (120.0, 280.0), (6.0, 7.0), 0.12, 2.0, 1.6, 0.04, 8.0, 0.85),
    "bulk": HullShape("large", (120.0, 260.0), (6.0, 7.0), 0.12, 2.0, 1.7, 0.04, 8.0, 0.9),
    "ferry": HullShape("ferry", (40.0, 80.0), (4.5, 6.0), 0.16, 2.0, 1.8, 0.12, 2.5, 0.0),
    "patrol": HullShape("ferry", (40.0, 80.0), (6.0, 7.5), 0.25, 2.0, 1.0, 0.04, 8.0, 0.8),
    "tug": HullShape("tug", (20.0, 35.0), (3.0, 3.6), 0.28, 2.0, 2.0, 0.2, 2.5, 0.0),
    "yacht": HullShape("small", (8.0, 15.0), (3.0, 4.0), 0.35, 2.0, 1.1, 0.06, 6.0, 0.6),
    "small": HullShape("small", (6.0, 12.0), (2.6, 3.5), 0.3, 2.0, 1.0, 0.04, 10.0, 0.85),
}

#: Vessel kinds, and the class (:data:`harborwatch.CLASSES`) of each.
KINDS: tuple[str, ...] = tuple(SHAPES)
KIND_CLASS: dict[str, str] = {k: s.cls for k, s in SHAPES.items()}


def _shape(kind: str) -> HullShape:
    try:
        return SHAPES[kind]
    except KeyError:
        raise ValueError(f"unknown vessel kind {kind!r}; expected one of {', '.join(KINDS)}") from None


def random_dimensions(kind: str, rng: np.random.Generator) -> tuple[float, float]:
    """A realistic ``(length, beam)`` in metres for ``kind``, drawn uniformly within its ranges."""
    s = _shape(kind)
    length = float(rng.uniform(*s.length))
    return length, length / float(rng.uniform(*s.ratio))


def hull_outline(kind: str, length: float, beam: float, n: int = 14) -> np.ndarray:
    """Convex top-view outline (K, 2) of a ``kind`` hull, body frame, metres, CCW in (x, y) numbers.

    ``n`` segments per bow and per stern quarter, so ``K <= 4 n + 4`` vertices.  Raises ``ValueError`` for an unknown
    kind or non-positive / non-finite dimensions or ``beam > length``.
    """
    s = _shape(kind)
    length, beam = float(length), float(beam)
    if not (np.isfinite(length) and np.isfinite(beam) and length > 0 and beam > 0):
        raise ValueError(f"hull dimensions must be positive and finite, got {length} x {beam} m")
    if beam > length:
        raise ValueError(f"hull beam {beam} m exceeds its length {length} m")
    half_l, half_b = length / 2, beam / 2
    x_bow = half_l - s.bow * length          # start of the bow section
    x_stern = -half_l + s.stern * length     # end of the stern section
    # Bow: from the midbody (u=0) to the tip (u=1, y=0).
    u = np.linspace(0.0, 1.0, n + 1)
    yb = half_b * np.clip(1.0 - u ** s.bow_a, 0.0, None) ** (1.0 / s.bow_b)
    xb = x_bow + u * (half_l - x_bow)
    # Stern: a superellipse quadrant, scaled to end in a transom of half-width transom * half_b.
    phi = np.linspace(np.pi / 2, 0.0, n + 1)            # from the transom to the midbody
    xs = x_stern - (x_stern + half_l) * np.sin(phi) ** (2.0 / s.stern_k)
    ys = half_b * (s.transom + (1.0 - s.transom) * np.cos(phi) ** (2.0 / s.stern_k))
    # Starboard curve (y >= 0) from the transom to the bow tip, x increasing (the midbody is the straight
    # segment between the stern's last and the bow's first point).
    starboard = np.vstack([np.column_stack([xs, ys]), np.column_stack([xb, yb])])
    # CCW in (x, y) numbers: the y <= 0 side with x increasing, then the y >= 0 side with x decreasing.
    pts = np.vstack([starboard * np.array([1.0, -1.0]), starboard[::-1]])
    return _dedupe(pts)


def _dedupe(pts: np.ndarray) -> np.ndarray:
    """Drop consecutive (cyclic) duplicate vertices and collinear midbody runs."""
    d = np.roll(pts, -1, axis=0) - pts
    keep = np.hypot(d[:, 0], d[:, 1]) > 1e-9
    return np.ascontiguousarray(pts[keep])
