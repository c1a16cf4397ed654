"""The paper's ``corner`` time-to-collision method, vectorised over all pairs of vessels.

Tøttrup et al. (2022), section 3.3, use the method of Jiménez, Naranjo & García (2013), "An improved method
to calculate the time-to-collision of two vehicles".  That text is not available here; this module follows
the reconstruction in ``shared/reference/ttc-methods.md``.  **Reconstructed** (not in the paper): the
corner labels, the exact contents of the two tables of 10 feasible first contacts (the paper only says
there are 10, split at α = 90°), the face test for contacts that do not happen at a vertex, the mirror
normalisation and the way a stationary vessel and parallel headings are handled.  **From the paper**: 4
intersection points of the side lines, 16 signed times to intersection (its eqs. 3-4), collision angle
α = θ1 - θ2 and the split into α < 90° and α > 90°.

Model.  Each vessel is a rectangle ``length x beam`` whose long axis points along its direction
θ = atan2(vy, vx) (the method assumes the bow points where the vessel goes; the box angle is *not* used for
a moving vessel) and moves at its speed ``v = |velocity|``.  Corners A (front-left), B (front-right),
C (rear-right), D (rear-left); front side AB, right BC, rear CD, left DA; left is the +90° rotation of the
direction (in image coordinates, y down, that is the right-hand side on screen).  The left line runs through
A and D, the right line through B and C; P_XY is the intersection of line X of vessel 1 with line Y of
vessel 2.  The signed distance of corner K of vessel i to P along its motion is D = (P - K) · e_i, and its
time to intersection is T = D / v_i (eqs. 3-4: |P - K| / v times the sign of (P - K) · v, the same thing
because K reaches P along its own line).

Choices, documented:

* **Intersections** use the parametric form (distances s, t along the two lines, ``s = ((p2 - p1) x e2) /
  (e1 x e2)``) written out in the pair's own coordinates, not the paper's tan/cot eqs. 1-2, which divide by
  tan θ or cot θ and fail in floating point at 0° and 90° headings.
* **Mirror normalisation**: α is wrapped to (-180°, 180°]; a pair with α < 0 is mirrored (y -> -y), which
  turns α into -α and swaps A<->B, C<->D and left<->right.  It is done by flipping the sign of the cross
  products, not by copying coordinates; the reported corner and side names are mapped back.
* **Stationary vessel** (speed <= ``min_speed``, default 1e-6 px/s, is treated as speed 0 and its tiny
  motion ignored): its direction is its box angle (bow or stern does not matter when it does not move).
  Its times to intersection are ±inf, so every comparison of the tables is multiplied through by the
  (non-negative) speeds: at vertex P, ``v1 v2 (T_K^1(P) - T_J^2(P)) = X_P - v2 k1 + v1 k2`` with
  ``X_P = v2 s_P - v1 t_P`` (s, t the distances of P along the two lines, k = ±half length the corner's
  offset), and the face test's ``g = T_K - T_F`` becomes ``v1 v2 g``.  For two moving vessels this is the
  paper's test exactly; as a speed goes to 0 it is its limit, which is the right geometry for a vessel at
  rest (a side spans a point iff the point lies between its ends).  A side contact whose hitting corner is
  at rest needs the corner to lie exactly on the other's line and is not counted.  Both at rest: inf unless
  overlapping now.
* **Parallel / anti-parallel** headings (|sin α| <= ``parallel_tol``), where the side lines do not meet:
  a 1-D fallback along the common direction — the lateral offsets must overlap, then the longitudinal gap
  over the closing speed.  Exact for aligned boxes.
* **Table split**: Table I for α < 90°, Table II for α > 90°, both at |cos α| <= ``parallel_tol`` (at 90°
  a corner can meet a corner, the boundary case of both tables).
* **Overlapping now** (closed: touching counts) -> 0.  Candidates with a time < 0 are in the past and are
  dropped; none left -> inf.

Where the assumption fails — heading not along the velocity (drift, crabbing, a box angle from a noisy mask)
— the method's rectangles are the wrong ones and the answer differs from the exact TTC of the real boxes;
see ``harborwatch.ttc.angle_sweep``.

Example::

    >>> import numpy as np
    >>> boxes = np.array([[0.0, 0.0, 40.0, 10.0, 0.0], [100.0, -100.0, 20.0, 6.0, -np.pi / 2]])
    >>> vel = np.array([[5.0, 0.0], [0.0, 5.0]])
    >>> ttc = ttc_matrix_corner(boxes, vel)
    >>> round(float(ttc[0, 1]), 6)   # the tug's bow corner meets the big vessel's side at (97, -5)
    17.0
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from harborwatch.geometry.boxes import box_corners
from harborwatch.geometry.polygon import clip_convex, polygon_centroid
from harborwatch.ttc.exact import candidate_pairs, check_inputs
from harborwatch.ttc.result import TTCResult

__all__ = ["EVENTS", "ttc_matrix_corner", "ttc_pairs_corner"]

#: The 10 feasible first contacts (reconstructed tables) as (hitting vessel 1 or 2, its corner 0-3 = A-D,
#: the other's side 0-3 = front, right, rear, left, kind), in the normalised frame (α in (0°, 180°));
#: index 0 is unused so that the numbers match the tables.
EVENTS: tuple[tuple[int, int, int, str], ...] = (
    (0, -1, -1, ""),
    (1, 0, 1, "side"),  # 1  A1 hits right side of 2 at P_LR          (Table I)
    (2, 1, 3, "side"),  # 2  B2 hits left side of 1 at P_LR           (Table I)
    (2, 2, 0, "face"),  # 3  C2 hits front of 1                       (Table I)
    (1, 3, 0, "face"),  # 4  D1 hits front of 2                       (Table I)
    (2, 0, 2, "face"),  # 5  A2 hits rear of 1                        (Table I)
    (1, 1, 2, "face"),  # 6  B1 hits rear of 2                        (Table I)
    (1, 0, 0, "face"),  # 7  A1 hits front of 2                       (Table II)
    (2, 1, 0, "face"),  # 8  B2 hits front of 1                       (Table II)
    (2, 0, 3, "side"),  # 9  A2 hits left side of 1 at P_LL           (Table II)
    (1, 1, 1, "side"),  # 10 B1 hits right side of 2 at P_RR          (Table II)
)
#: event codes besides 1-10: the parallel-heading fallback, overlapping now, no contact / invalid input
EVENT_PARALLEL, EVENT_OVERLAP, EVENT_NONE = 11, 0, -1
_MIRROR_CORNER = np.array([1, 0, 3, 2])  # mirroring swaps A<->B, C<->D ...
_MIRROR_SIDE = np.array([0, 3, 2, 1])  # ... and right<->left (corner k = A, B, C, D; side k = front, right, rear, left)


def _prepare(boxes, velocities, min_speed: float):
    """Per-vessel model: centre (N, 2), direction θ (N,), speed (N,), half length/beam (N,), valid (N,)."""
    b, v = check_inputs(boxes, velocities)
    valid = np.isfinite(b).all(axis=1) & np.isfinite(v).all(axis=1)
    b = np.where(valid[:, None], b, 0.0)
    v = np.where(valid[:, None], v, 0.0)
    speed = np.hypot(v[:, 0], v[:, 1])
    moving = speed > min_speed
    theta = np.where(moving, np.arctan2(v[:, 1], v[:, 0]), b[:, 4])
    speed = np.where(moving, speed, 0.0)
    return b[:, :2], theta, speed, 0.5 * np.abs(b[:, 2]), 0.5 * np.abs(b[:, 3]), valid


_BIG = 1e300  # stands for "no contact" inside the kernel (inf would turn into NaN in the arithmetic masks)


def ttc_pairs_corner(c1, u1, speed1, hl1, hw1, c2, u2, speed2, hl2, hw2,
                     parallel_tol: float = 1e-7, details: bool = False):
    """Corner-method TTC of M pairs of velocity-aligned rectangles (the kernel; arrays of shape (M,) or (M, 2)).

    ``c`` centres (M, 2) px; ``u`` unit directions (M, 2) (of motion, or the box axis when at rest);
    ``speed`` (M,) px/s >= 0; ``hl``/``hw`` (M,) half length / half beam px.  Returns ``ttc`` (M,) seconds
    (0 overlapping now, inf none) and, with ``details``, ``(ttc, event (M,), point (M, 2), mirrored (M,))``.
    Expects finite input; call it under ``np.errstate(all="ignore")`` (masked-out lanes may divide by 0).

    >>> one = lambda *v: np.array([v], dtype=float)
    >>> with np.errstate(all="ignore"):
    ...     t = ttc_pairs_corner(one(0, 0), one(1, 0), one(5)[0], one(20)[0], one(5)[0],
    ...                          one(100, -100), one(0, 1), one(5)[0], one(10)[0], one(3)[0])
    >>> t.tolist()
    [17.0]
    """
    ex1, ey1, ex2, ey2 = u1[:, 0], u1[:, 1], u2[:, 0], u2[:, 1]
    dx, dy = c2[:, 0] - c1[:, 0], c2[:, 1] - c1[:, 1]
    sin_a = ex2 * ey1 - ey2 * ex1  # sin(θ1 - θ2) = e2 x e1
    C = ex1 * ex2 + ey1 * ey2  # cos α
    de1 = dx * ex1 + dy * ey1  # d · e1
    dn1 = dy * ex1 - dx * ey1  # d · n1 (n = e turned +90°) = e1 x d
    de2 = dx * ex2 + dy * ey2
    dn2 = dy * ex2 - dx * ey2
    S = np.abs(sin_a)  # |sin α| = sin α in the mirrored frame
    aC = np.abs(C)
    v1, v2 = speed1, speed2

    # ---- overlapping now (separating axes of the two rectangles; closed: touching counts) ----
    overlap = ((np.abs(de1) <= hl1 + hl2 * aC + hw2 * S) & (np.abs(dn1) <= hw1 + hl2 * S + hw2 * aC)
               & (np.abs(de2) <= hl2 + hl1 * aC + hw1 * S) & (np.abs(dn2) <= hw2 + hl1 * S + hw1 * aC))
    parallel = S <= parallel_tol
    general = ~parallel
    # ---- the 4 intersection points P_XY = line X of 1 with line Y of 2, as distances along the lines ----
    # line X of 1: c1 + o1 n1 + s e1, line Y of 2: c2 + o2 n2 + t e2, offsets o = +hw (left), -hw (right)
    # in the mirrored frame (every cross product times sigma = sign(sin α), so sin α -> |sin α|):
    #   s = (-(d x e2) + o2 - o1 cos α) / |sin α|,   t = (-(d x e1) + o2 cos α - o1) / |sin α|
    # sigma / |sin α| = 1 / sin α, so the d-terms need no sigma at all.
    inv = 1.0 / np.where(parallel, 1.0, sin_a)
    a = (dy * ex2 - dx * ey2) * inv  # -(d x e2) / sin α
    b = (dy * ex1 - dx * ey1) * inv  # -(d x e1) / sin α
    csc = np.abs(inv)
    cot = C * csc
    s_L, s_R = a - hw1 * cot, a + hw1 * cot  # s on the left / right line of 1, before the o2 term
    t_L, t_R = b + hw2 * cot, b - hw2 * cot  # t on the left / right line of 2, before the o1 term
    s_w2, t_w1 = hw2 * csc, hw1 * csc
    s_LL, s_LR, s_RL, s_RR = s_L + s_w2, s_L - s_w2, s_R + s_w2, s_R - s_w2
    t_LL, t_LR, t_RL, t_RR = t_L - t_w1, t_R - t_w1, t_L + t_w1, t_R + t_w1
    # ---- the 16 signed distances and times (eqs. 3-4) ----
    # At P_XY the corners of 1 on line X are at D = s_XY - k1 and those of 2 on line Y at D = t_XY - k2,
    # with k = +hl for the front corners (A, B) and -hl for the rear ones (C, D); T = D / v.  Every test of
    # the tables compares a time of 1 with a time of 2 at one vertex; multiplied by v1 v2 >= 0:
    #   v1 v2 (T_K^1(P) - T_J^2(P)) = v2 (s_P - k1) - v1 (t_P - k2) = X_P - v2 k1 + v1 k2,
    #   X_P = v2 s_P - v1 t_P,
    # so each table condition is X_P against a constant made of v2 hl1 and v1 hl2 (no division by a speed,
    # which is what lets one vessel be at rest).
    X_LL, X_LR, X_RL, X_RR = v2 * s_LL - v1 * t_LL, v2 * s_LR - v1 * t_LR, v2 * s_RL - v1 * t_RL, v2 * s_RR - v1 * t_RR
    a1, a2 = v2 * hl1, v1 * hl2  # v2 k1 and v1 k2 of a front corner
    Q, R = a1 + a2, a1 - a2

    tol = 1e-12 * (1.0 + hl1 + hl2 + np.abs(a) + np.abs(b)) * (v1 + v2)  # px * px/s, for exact ties
    use_i = general & (C >= -parallel_tol)  # Table I: α < 90° (both tables at α = 90°)
    use_ii = general & (C <= parallel_tol)  # Table II: α > 90°
    inv_v1, inv_v2, inv_v12 = 1.0 / v1, 1.0 / v2, 1.0 / (v1 + v2)  # inf where at rest: those lanes drop out

    def masked(t, ok):  # t where ok and t >= 0 (clamped at 0), else _BIG; NaN-free
        ok = ok & (t >= -1e-9)
        return np.fmax(t, (~ok) * _BIG)

    def side(X, centre, half, D, inv_vK, use):
        # corner K meets the other's side at the vertex P: T_front <= T_K <= T_rear, i.e. (times v1 v2)
        # |X_P - centre| <= half; TTC = T_K = D_K / v_K (inf / NaN when K is at rest: dropped)
        ok = use & (np.abs(X - centre) <= half + tol)
        return masked(D * inv_vK, ok), None

    def face(X0, X1, c, S0, S1, k, use):
        # corner K runs from P0 to P1 on its line, the face crosses that line at P0 (at T_F0) and P1 (T_F1):
        # g = T_K - T_F, and v1 v2 g = +-(X - c) at P0 and P1; contact iff g0 g1 <= 0 and g0 != g1, at
        # λ = g0 / (g0 - g1) in [0, 1]; there D_K = vK t and D_F = vF t, so t* = (D_K + D_F) / (v1 + v2)
        # with D_K + D_F = s + t - k1 - k2 = S - k (the paper's t* = T_K(P0) + λ (T_K(P1) - T_K(P0)))
        lam = (X0 - c) / (X0 - X1)
        ok = use & (lam >= 0.0) & (lam <= 1.0)
        return masked((S0 + lam * (S1 - S0) - k) * inv_v12, ok), lam

    S_LL, S_LR, S_RL, S_RR = s_LL + t_LL, s_LR + t_LR, s_RL + t_RL, s_RR + t_RR
    k_ff, k_fr = hl1 + hl2, hl1 - hl2  # k1 + k2: front with front, front of 1 with rear of 2
    cands = (
        side(X_LR, a1, a2, s_LR - hl1, inv_v1, use_i),              # 1  A1 -> right side of 2 at P_LR
        side(X_LR, -a2, a1, t_LR - hl2, inv_v2, use_i),             # 2  B2 -> left side of 1 at P_LR
        face(X_LR, X_RR, Q, S_LR, S_RR, k_fr, use_i),               # 3  C2 -> front of 1, P_LR..P_RR
        face(X_LL, X_LR, -Q, S_LL, S_LR, -k_fr, use_i),             # 4  D1 -> front of 2, P_LL..P_LR
        face(X_LL, X_RL, -Q, S_LL, S_RL, -k_fr, use_i),             # 5  A2 -> rear of 1,  P_LL..P_RL
        face(X_RL, X_RR, Q, S_RL, S_RR, k_fr, use_i),               # 6  B1 -> rear of 2,  P_RL..P_RR
        face(X_LL, X_LR, R, S_LL, S_LR, k_ff, use_ii),              # 7  A1 -> front of 2, P_LL..P_LR
        face(X_LR, X_RR, R, S_LR, S_RR, k_ff, use_ii),              # 8  B2 -> front of 1, P_LR..P_RR
        side(X_LL, -a2, a1, t_LL - hl2, inv_v2, use_ii),            # 9  A2 -> left side of 1 at P_LL
        side(X_RR, a1, a2, s_RR - hl1, inv_v1, use_ii),             # 10 B1 -> right side of 2 at P_RR
    )

    # ---- parallel / anti-parallel headings: 1-D along the common direction (e2 = sign(cos α) e1) ----
    closing_rate = v2 * np.where(C < 0.0, -1.0, 1.0) - v1  # d(d · e1)/dt
    reach = hl1 + hl2
    ahead, behind = de1 > reach, de1 < -reach
    gap = np.where(ahead, de1 - reach, -reach - de1)
    closing = np.where(ahead, -closing_rate, closing_rate)
    # a closing rate within rounding of zero (equal velocities: v2 - v1 of two equal speeds) is no closing
    ok_par = parallel & (np.abs(dn1) <= hw1 + hw2) & (ahead | behind) & (closing > 1e-12 * (v1 + v2))
    t_par = masked(gap / closing, ok_par)

    if details:
        times = np.stack([c[0] for c in cands] + [t_par], axis=1)  # (M, 11)
        k = np.argmin(times, axis=1)
        best = times[np.arange(len(k)), k]
    else:
        best = t_par
        for t, _ in cands:
            best = np.minimum(best, t)
    ttc = np.where(overlap, 0.0, np.where(best >= 0.5 * _BIG, np.inf, best))
    if not details:
        return ttc
    event = np.where(np.isfinite(ttc), k + 1, EVENT_NONE)
    event = np.where(overlap, EVENT_OVERLAP, event)
    sigma = np.where(sin_a < 0.0, -1.0, 1.0)
    point = _contact_points(event, [c[1] for c in cands], c1, c2, u1, u2, sigma, hl1, hw1, hl2, hw2, ttc,
                            v1, v2, s_LL, s_LR, s_RL, s_RR, de1)
    return ttc, event, point, sigma < 0


def _contact_points(event, lams, c1, c2, e1, e2, sigma, hl1, hw1, hl2, hw2, ttc, v1, v2,
                    s_LL, s_LR, s_RL, s_RR, de1) -> np.ndarray:
    """First contact point (M, 2) px of the event chosen for each pair (NaN where none).

    Side events touch at the vertex P_XY, face events at P0 + λ (P1 - P0), the parallel fallback midway
    across the shared stretch of the two touching ends, an overlap at the centroid of the overlap now.
    """
    n1 = np.stack([-e1[:, 1], e1[:, 0]], axis=-1) * sigma[:, None]  # left normal in the mirrored frame

    def P(o1, s):  # point on a line of vessel 1: offset o1 along n1, distance s along e1
        return c1 + o1[:, None] * n1 + s[:, None] * e1

    P_LL, P_LR, P_RL, P_RR = P(hw1, s_LL), P(hw1, s_LR), P(-hw1, s_RL), P(-hw1, s_RR)
    seg = {1: (P_LR, P_LR), 2: (P_LR, P_LR), 3: (P_LR, P_RR), 4: (P_LL, P_LR), 5: (P_LL, P_RL),
           6: (P_RL, P_RR), 7: (P_LL, P_LR), 8: (P_LR, P_RR), 9: (P_LL, P_LL), 10: (P_RR, P_RR)}
    out = np.full(c1.shape, np.nan)
    for ev, (p0, p1) in seg.items():
        m = event == ev
        if m.any():
            lam = np.zeros(int(m.sum())) if lams[ev - 1] is None else lams[ev - 1][m]
            out[m] = p0[m] + lam[:, None] * (p1[m] - p0[m])
    m = event == EVENT_PARALLEL
    if m.any():
        p1 = c1[m] + (v1[m] * ttc[m])[:, None] * e1[m]  # centres at the contact time
        p2 = c2[m] + (v2[m] * ttc[m])[:, None] * e2[m]
        n = np.stack([-e1[m, 1], e1[m, 0]], axis=-1)
        end = p1 + np.where(de1[m] > 0, hl1[m], -hl1[m])[:, None] * e1[m]
        off2 = np.sum((p2 - p1) * n, axis=1)
        lo, hi = np.maximum(-hw1[m], off2 - hw2[m]), np.minimum(hw1[m], off2 + hw2[m])
        out[m] = end + (0.5 * (lo + hi))[:, None] * n
    m = event == EVENT_OVERLAP
    if m.any():
        def rect(c, e, hl, hw):
            ang = np.arctan2(e[:, 1], e[:, 0])
            return box_corners(np.column_stack([c - c1[m], 2 * hl, 2 * hw, ang]))  # near the origin

        poly, cnt = clip_convex(rect(c1[m], e1[m], hl1[m], hw1[m]), rect(c2[m], e2[m], hl2[m], hw2[m]))
        cen = polygon_centroid(poly) + c1[m]
        out[m] = np.where((cnt > 0)[:, None], cen, 0.5 * (c1[m] + c2[m]))
    return out


@lru_cache(maxsize=16)
def _pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Upper-triangle index pairs (i < j) of an n x n matrix, cached (read-only)."""
    i, j = np.triu_indices(n, 1)
    i.setflags(write=False)
    j.setflags(write=False)
    return i, j


def ttc_matrix_corner(boxes, velocities, return_details: bool = False, *, min_speed: float = 1e-6,
                      parallel_tol: float = 1e-7, prune: bool = True):
    """Time to collision of every pair of vessels by the paper's corner method.

    ``boxes`` (N, 5) ``(cx, cy, length, beam, angle)`` px / rad; ``velocities`` (N, 2) px/s.  Each vessel is
    modelled as a ``|length| x |beam|`` rectangle whose length runs along its velocity (along its box angle
    when its speed is <= ``min_speed`` px/s, which counts as at rest).  Returns an (N, N) symmetric float64
    array of seconds: 0 where the two overlap or touch now, ``inf`` where they never meet, on the diagonal,
    and with any vessel whose box or velocity is not finite (the convention of
    :mod:`harborwatch.ttc.result`).  With ``return_details`` returns a
    :class:`~harborwatch.ttc.result.TTCResult` (``method="corner"``) whose ``ttc`` is that matrix, with the
    contact point and which corner (A-D = 0-3) of which vessel meets which side (front, right, rear, left
    = 0-3) of the other; end-to-end contacts of the parallel fallback have ``corner`` -1.
    Bad shapes raise ``ValueError``; N = 0 gives a (0, 0) array.  ``prune`` first drops the pairs whose
    bounding circles never touch (:func:`harborwatch.ttc.exact.candidate_pairs`; same answers, faster).

    >>> t = ttc_matrix_corner([[0, 0, 40, 10, 0], [100, -100, 20, 6, -np.pi / 2]], [[5, 0], [0, 5]])
    >>> float(t[0, 1])
    17.0
    """
    c, theta, speed, hl, hw, valid = _prepare(boxes, velocities, min_speed)
    n = len(c)
    ttc = np.full((n, n), np.inf)
    u = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    if prune:  # only pairs whose bounding circles can ever touch (exact pre-test, shared with ``exact``)
        i, j = candidate_pairs(np.where(valid[:, None], c, np.nan), np.hypot(hl, hw), speed[:, None] * u,
                               tol_px=1e-6)
    else:
        i, j = _pairs(n)
    feat = np.stack([c[:, 0], c[:, 1], u[:, 0], u[:, 1], speed, hl, hw])  # (7, N): one gather per side
    fi, fj = np.take(feat, i, axis=1), np.take(feat, j, axis=1)
    with np.errstate(all="ignore"):  # masked-out lanes divide by 0; huge finite inputs may overflow
        out = ttc_pairs_corner(fi[0:2].T, fi[2:4].T, fi[4], fi[5], fi[6], fj[0:2].T, fj[2:4].T, fj[4], fj[5], fj[6],
                               parallel_tol=parallel_tol, details=return_details)
    t = out[0] if return_details else out
    pair_ok = valid[i] & valid[j]
    t = np.where(pair_ok, t, np.inf)
    ttc[i, j] = t
    ttc[j, i] = t
    if not return_details:
        return ttc
    _, event, point, mirrored = out
    event = np.where(pair_ok, event, EVENT_NONE)
    res = TTCResult.empty(n, method="corner")
    res.ttc = ttc
    point = np.where((event != EVENT_NONE)[:, None], point, np.nan)
    res.contact[i, j] = point
    res.contact[j, i] = point
    hit = (event >= 1) & (event <= 10)
    ev = np.where(hit, event, 0)
    table = np.array(EVENTS[:11], dtype=object)
    who = table[ev, 0].astype(np.int64)
    k = table[ev, 1].astype(np.int64)
    sd = table[ev, 2].astype(np.int64)
    k = np.where(mirrored, _MIRROR_CORNER[k], k)
    sd = np.where(mirrored, _MIRROR_SIDE[sd], sd)
    corner_of = np.where(who == 1, i, j)
    side_of = np.where(who == 1, j, i)
    # parallel fallback: an end of the rear vessel meets an end of the one ahead; no single corner
    par = event == EVENT_PARALLEL
    ahead2 = np.sum((c[j] - c[i]) * u[i], axis=1) > 0  # vessel j ahead of i along i's direction
    toward = np.sum(u[i] * u[j], axis=1) < 0  # j's front faces i
    par_side_of = np.where(ahead2, j, i)
    par_corner_of = np.where(ahead2, i, j)
    par_side = np.where(toward, 0, 2)  # front when heading towards each other, else the leader's rear
    corner_of = np.where(par, par_corner_of, np.where(hit, corner_of, -1))
    side_of = np.where(par, par_side_of, np.where(hit, side_of, -1))
    k = np.where(hit, k, -1)
    sd = np.where(par, par_side, np.where(hit, sd, -1))
    for arr, val in ((res.corner_of, corner_of), (res.corner, k), (res.side_of, side_of), (res.side, sd)):
        arr[i, j] = val
        arr[j, i] = val
    return res
