"""Time to collision between vessels: one interface, several methods.

* :func:`ttc_matrix` -- (N, N) seconds to first contact of oriented boxes; ``method="exact"`` (separating
  axes, :mod:`.exact`) or ``"corner"`` (the paper's method, :mod:`.corner`);
* :func:`ttc_polygons` -- the exact method on convex hulls of any vertex count;
* :func:`cpa` / :func:`encounter_type` -- closest point of approach and COLREGs encounter class;
* :func:`ttc_interval` -- 5th-95th percentile TTC and probability of contact from the tracks' centre and
  velocity covariances (and, optionally, their boxes' size and angle std);
* :func:`ttc_turning` -- first contact under constant turn rates.

Matrix conventions (all methods): symmetric, ``inf`` where no contact, ``0`` where overlapping or touching
now, diagonal ``inf``; details as :class:`TTCResult` (see :mod:`.result`).
"""

from __future__ import annotations

import numpy as np

from .cpa import ENCOUNTERS, cpa_pairs, encounter_type, give_way, relative_bearing
from .cpa import cpa  # the function shadows the submodule's name on purpose (DESIGN.md: hw.ttc.cpa(...))
from .exact import TOUCH_TOL_PX, candidate_pairs, ttc_exact, ttc_pairs, ttc_polygons
from .result import TTCResult
from .turning import ttc_turning, turning_pose
from .uncertainty import ttc_interval

METHODS: tuple[str, ...] = ("exact", "corner")


def ttc_matrix(boxes, velocities, method: str = "exact", return_details: bool = False,
               horizon_s: float = np.inf):
    """TTC matrix (N, N) in seconds of N oriented boxes moving at constant velocity.

    ``boxes`` (N, 5) ``(cx, cy, length, beam, angle)`` px/rad; ``velocities`` (N, 2) px/s (or m/s with
    boxes in m: the units only have to agree).  ``method``: ``"exact"`` (separating axes, exact for
    translating boxes) or ``"corner"`` (the paper's corner/side tables, reconstructed; see
    :mod:`harborwatch.ttc.corner`).  ``horizon_s`` limits (and speeds up) ``exact``; ``corner`` ignores it
    (its later contacts are set to inf here so both agree on the convention).  With ``return_details`` a
    :class:`TTCResult` (contact point, corner and side) is returned instead of the matrix.

    >>> b = np.array([[0, 0, 10, 4, 0], [30, 0, 10, 4, 0]], float)
    >>> round(float(ttc_matrix(b, np.array([[5.0, 0], [-5.0, 0]]))[0, 1]), 6)
    2.0
    """
    if method == "exact":
        return ttc_exact(boxes, velocities, horizon_s=horizon_s, return_details=return_details)
    if method == "corner":
        from .corner import ttc_matrix_corner  # lazy: a separate module, written in parallel

        got = ttc_matrix_corner(boxes, velocities, return_details=return_details)
        if np.isfinite(horizon_s):
            mat = got.ttc if return_details else got
            with np.errstate(invalid="ignore"):
                late = mat > horizon_s
            mat[late] = np.inf
            if return_details:
                got.contact[late] = np.nan
                for name in ("corner_of", "corner", "side_of", "side"):
                    getattr(got, name)[late] = -1
        return got
    raise ValueError(f"unknown TTC method {method!r}; expected one of {', '.join(METHODS)}")


__all__ = ["METHODS", "TOUCH_TOL_PX", "TTCResult", "candidate_pairs", "ttc_exact", "ttc_matrix", "ttc_pairs",
           "ttc_polygons", "cpa", "cpa_pairs", "encounter_type", "give_way", "relative_bearing", "ENCOUNTERS",
           "ttc_interval", "ttc_turning", "turning_pose"]
