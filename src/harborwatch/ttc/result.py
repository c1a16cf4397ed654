"""The per-pair record every TTC method returns when asked for details.

Return convention shared by all methods (``exact``, ``corner``, polygons, turning):

* ``ttc_matrix(boxes, velocities, return_details=False)`` -> ``(N, N)`` float64 seconds;
* ``ttc_matrix(..., return_details=True)`` -> a :class:`TTCResult` whose ``ttc`` is that same matrix.

Matrix conventions: symmetric; ``inf`` where the pair never touches (or beyond the horizon); ``0`` where
the pair overlaps or touches now; the diagonal is ``inf`` (a vessel does not collide with itself); a
vessel with a non-finite box or velocity gives ``inf`` with every other vessel.  Entry ``[i, j]`` of every
detail array equals entry ``[j, i]``: the arrays name vessels by index, not by row/column role.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harborwatch.geometry.boxes import CORNER_NAMES, SIDE_NAMES

__all__ = ["TTCResult"]


@dataclass
class TTCResult:
    """Per-pair first-contact details, all (N, N) (``contact`` (N, N, 2)), symmetric in i and j.

    ``ttc`` seconds (see module docstring); ``contact`` px, the predicted first contact point in image
    coordinates at the moment of contact (NaN where ``ttc`` is inf; the centroid of the overlap where it is
    0; the midpoint of the shared segment when two parallel sides meet); ``corner_of`` the index of the
    vessel whose corner (vertex) meets the other's side, ``corner`` that corner (0..3 = A, B, C, D for boxes,
    a vertex index for hulls); ``side_of`` the vessel whose side is hit and ``side`` that side (box side k
    runs from corner k to k+1: 0 front, 1 right, 2 rear, 3 left; hull edge k from vertex k to k+1).  Index
    fields are -1 where not applicable: no contact, overlapping now, or (``corner`` only) side-to-side
    contact.  ``method`` names the method that filled it.

    >>> r = TTCResult.empty(2, "exact"); r.ttc.shape, r.contact.shape, int(r.corner[0, 1])
    ((2, 2), (2, 2, 2), -1)
    """

    ttc: np.ndarray
    contact: np.ndarray
    corner_of: np.ndarray
    corner: np.ndarray
    side_of: np.ndarray
    side: np.ndarray
    method: str = "exact"

    @classmethod
    def empty(cls, n: int, method: str = "exact") -> "TTCResult":
        """A record for ``n`` vessels with no contact anywhere (inf, NaN, -1)."""
        minus = lambda: np.full((n, n), -1, dtype=np.int64)  # noqa: E731
        return cls(ttc=np.full((n, n), np.inf), contact=np.full((n, n, 2), np.nan), corner_of=minus(),
                   corner=minus(), side_of=minus(), side=minus(), method=method)

    def describe(self, i: int, j: int, boxes: bool = True) -> str:
        """One line for pair (i, j), e.g. ``"9.40 s: corner A of 3 meets the left side of 7 at (12.0, 4.5)"``."""
        t = float(self.ttc[i, j])
        if not np.isfinite(t):
            return f"{i}-{j}: no contact"
        x, y = self.contact[i, j]
        if t == 0:
            return f"{i}-{j}: overlapping now around ({x:.1f}, {y:.1f})"
        so, s, co, c = (int(v[i, j]) for v in (self.side_of, self.side, self.corner_of, self.corner))
        side = SIDE_NAMES[s] if boxes and 0 <= s < 4 else f"edge {s}"
        if c < 0:
            who = f"a side of {co if co >= 0 else (j if so == i else i)}"
        else:
            who = f"corner {CORNER_NAMES[c] if boxes and c < 4 else c} of {co}"
        return f"{t:.2f} s: {who} meets the {side} side of {so} at ({x:.1f}, {y:.1f})"
