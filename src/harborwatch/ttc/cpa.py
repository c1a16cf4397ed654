"""Closest point of approach (TCPA, DCPA) between centres, and the COLREGs encounter type of each pair.

Maritime conventions (``reference/ttc-methods.md``): relative position ``r = p_j - p_i``, relative velocity
``w = v_j - v_i``; ``TCPA = -(r . w) / |w|^2`` and ``DCPA = |r + TCPA w|``.  When ``|w|`` is ~0 the CPA is
undefined: TCPA is NaN and DCPA is ``|r|`` (the distance never changes).  TCPA < 0 means the CPA has passed.

Bearings: in image coordinates (y down) an angle measured from +x towards +y turns clockwise on screen, so
the relative bearing ``beta_ij = bearing(p_j - p_i) - heading_i`` in [0, 360) degrees is clockwise from i's
bow, as on a chart: 0 dead ahead, 90 starboard beam, 180 astern, 270 port beam.  Classify by heading (the
bow direction), not course over ground.
"""

from __future__ import annotations

import numpy as np

__all__ = ["cpa", "cpa_pairs", "relative_bearing", "encounter_type", "give_way", "ENCOUNTERS",
           "NONE", "HEAD_ON", "CROSSING", "OVERTAKING"]

#: Encounter codes of :func:`encounter_type`, indexable by code.
ENCOUNTERS: tuple[str, ...] = ("none", "head_on", "crossing", "overtaking")
NONE, HEAD_ON, CROSSING, OVERTAKING = 0, 1, 2, 3

#: Relative bearings (deg) strictly inside (ABAFT_LO, ABAFT_HI) are more than 22.5 deg abaft the beam.
ABAFT_LO, ABAFT_HI = 112.5, 247.5
#: Relative speeds (px/s) at or below this make the CPA undefined.
MIN_REL_SPEED = 1e-9


def cpa_pairs(pa, pb, va, vb) -> tuple[np.ndarray, np.ndarray]:
    """TCPA (s) and DCPA (px) of pairs row by row: positions (P, 2) px, velocities (P, 2) px/s -> (P,), (P,).

    >>> t, d = cpa_pairs([[0, 0]], [[100, 10]], [[0, 0]], [[-10, 0]]); t.tolist(), d.tolist()
    ([10.0], [10.0])
    """
    pa, pb = np.asarray(pa, np.float64).reshape(-1, 2), np.asarray(pb, np.float64).reshape(-1, 2)
    va, vb = np.asarray(va, np.float64).reshape(-1, 2), np.asarray(vb, np.float64).reshape(-1, 2)
    with np.errstate(invalid="ignore", over="ignore"):
        r = pb - pa
        w = vb - va
        ww = np.einsum("pk,pk->p", w, w)
        rw = np.einsum("pk,pk->p", r, w)
        moving = ww > MIN_REL_SPEED ** 2
        tcpa = np.where(moving, -rw / np.where(moving, ww, 1.0), np.nan)
        closest = r + np.where(moving, tcpa, 0.0)[:, None] * w
        dcpa = np.hypot(closest[:, 0], closest[:, 1])
        bad = ~(np.isfinite(r).all(axis=1) & np.isfinite(w).all(axis=1))
    tcpa[bad] = np.nan
    dcpa[bad] = np.nan
    return tcpa, dcpa


def cpa(positions, velocities) -> tuple[np.ndarray, np.ndarray]:
    """TCPA (N, N) seconds and DCPA (N, N) px of every pair of centres.

    ``positions`` (N, 2) px, ``velocities`` (N, 2) px/s (m and m/s work the same).  Both matrices are
    symmetric; where the relative speed is ~0 TCPA is NaN and DCPA the current distance; non-finite rows give
    NaN; the diagonal is TCPA NaN, DCPA 0.

    >>> t, d = cpa(np.array([[0.0, 0], [100, 10]]), np.array([[0.0, 0], [-10, 0]])); float(t[0, 1]), float(d[1, 0])
    (10.0, 10.0)
    """
    p = np.asarray(positions, np.float64).reshape(-1, 2)
    v = np.asarray(velocities, np.float64).reshape(-1, 2)
    if len(p) != len(v):
        raise ValueError(f"cpa: {len(p)} positions but {len(v)} velocities")
    n = len(p)
    i, j = np.triu_indices(n, 1)
    t, d = cpa_pairs(p[i], p[j], v[i], v[j])
    tcpa = np.full((n, n), np.nan)
    dcpa = np.zeros((n, n))
    tcpa[i, j] = tcpa[j, i] = t
    dcpa[i, j] = dcpa[j, i] = d
    finite = np.isfinite(p).all(axis=1) & np.isfinite(v).all(axis=1)
    dcpa[np.diag_indices(n)] = np.where(finite, 0.0, np.nan)
    return tcpa, dcpa


def relative_bearing(positions, headings) -> np.ndarray:
    """Relative bearing (N, N) degrees in [0, 360) of vessel j seen from vessel i, clockwise from i's bow.

    ``positions`` (N, 2) px (image coordinates), ``headings`` (N,) rad (image convention, from +x towards +y).
    Diagonal and non-finite rows/columns are NaN.

    >>> relative_bearing(np.array([[0.0, 0], [0, 10]]), np.array([0.0, 0.0]))[0, 1]  # +y is starboard
    np.float64(90.0)
    """
    p = np.asarray(positions, np.float64).reshape(-1, 2)
    h = np.asarray(headings, np.float64).reshape(-1)
    with np.errstate(invalid="ignore"):
        dx = p[None, :, 0] - p[:, None, 0]
        dy = p[None, :, 1] - p[:, None, 1]
        beta = np.degrees(np.arctan2(dy, dx) - h[:, None]) % 360.0
        beta = np.where(beta >= 360.0, beta - 360.0, beta)
    ok = np.isfinite(beta)
    beta = np.where(ok, beta, np.nan)
    beta[np.diag_indices(len(p))] = np.nan
    return beta


def _wrap_deg(a: np.ndarray) -> np.ndarray:
    return (a + 180.0) % 360.0 - 180.0


def encounter_type(positions, headings, head_on_deg: float = 6.0) -> np.ndarray:
    """COLREGs encounter type (N, N) int codes (see :data:`ENCOUNTERS`), symmetric.

    ``positions`` (N, 2) px, ``headings`` (N,) rad (the bow direction, image convention).  Per pair:

    * ``HEAD_ON`` (1): reciprocal headings within ``head_on_deg`` (default 6 deg; the rules give no number)
      and each vessel within ``head_on_deg`` of dead ahead of the other (Rule 14);
    * ``OVERTAKING`` (3): exactly one vessel sees the other more than 22.5 deg abaft its beam (relative
      bearing in (112.5, 247.5) deg; Rule 13);
    * ``CROSSING`` (2): any other pair with at least one vessel forward of the other's quarter (Rule 15);
    * ``NONE`` (0): both abaft each other (stern to stern), the diagonal, or a non-finite input.

    Whether the pair actually closes is a question for :func:`cpa` / the TTC, not for this classification.

    >>> p = np.array([[0.0, 0], [100, 0], [50, 60]]); h = np.array([0.0, np.pi, -np.pi / 2])
    >>> [ENCOUNTERS[c] for c in encounter_type(p, h)[0]]
    ['none', 'head_on', 'crossing']
    """
    beta = relative_bearing(positions, headings)
    h = np.degrees(np.asarray(headings, np.float64).reshape(-1))
    with np.errstate(invalid="ignore"):
        reciprocal = np.abs(_wrap_deg(h[:, None] - h[None, :] - 180.0)) <= head_on_deg
        ahead = np.abs(_wrap_deg(beta)) <= head_on_deg
        abaft = (beta > ABAFT_LO) & (beta < ABAFT_HI)
    head_on = reciprocal & ahead & ahead.T
    overtaking = abaft ^ abaft.T
    both_abaft = abaft & abaft.T
    out = np.full(beta.shape, CROSSING, dtype=np.int64)
    out[overtaking] = OVERTAKING
    out[head_on] = HEAD_ON
    out[both_abaft] = NONE
    out[~np.isfinite(beta) | ~np.isfinite(beta.T)] = NONE
    return out


def give_way(positions, headings, head_on_deg: float = 6.0) -> np.ndarray:
    """(N, N) bool: True where vessel i must keep out of the way of vessel j under Rules 13-15.

    Head-on: both (each alters to starboard).  Crossing: i gives way when j is on i's starboard side
    (relative bearing in (0, 112.5] deg).  Overtaking: the overtaking vessel (the one abaft of the other's
    beam) gives way.  Symmetric only for head-on pairs.

    >>> p = np.array([[0.0, 0], [50, 50]]); h = np.array([0.0, -np.pi / 2])  # 1 is on 0's starboard bow
    >>> give_way(p, h).tolist()
    [[False, True], [False, False]]
    """
    kind = encounter_type(positions, headings, head_on_deg)
    beta = relative_bearing(positions, headings)
    with np.errstate(invalid="ignore"):
        starboard = (beta > 0) & (beta <= ABAFT_LO)
        abaft_of_other = (beta.T > ABAFT_LO) & (beta.T < ABAFT_HI)  # i is abaft j's beam (seen from j)
    out = np.zeros(kind.shape, dtype=bool)
    out |= kind == HEAD_ON
    out |= (kind == CROSSING) & starboard
    out |= (kind == OVERTAKING) & abaft_of_other
    return out
