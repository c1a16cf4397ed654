"""Offline mode: a Rauch-Tung-Striebel smoother over each track's filtered history.

The online filter estimates each state from the past only; once a video is over, every state can also use
the future.  :func:`rts_smooth` runs the RTS backward pass over one track's filtered means and covariances
(the forward predictions are recomputed with the same model, :func:`harborwatch.track.kalman.predict`, so a
history needs only times, means and covariances).  :func:`smoothed_tracks` applies it to every track a
``Tracker(offline=True)`` recorded, and :func:`smooth` is the same from a history dict.

Smoothed velocities are markedly more accurate than online ones early in a track's life and around
manoeuvres (tests/track/test_offline.py measures it against truth).

Example::

    >>> import numpy as np, harborwatch as hw
    >>> from harborwatch.track import Tracker
    >>> trk = Tracker(offline=True, n_init=1)
    >>> for k in range(20):
    ...     _ = trk.update(hw.Detections(boxes=[[10.0 + k, 5.0, 40.0, 10.0, 0.0]], scores=[1.0], classes=[0]),
    ...                    k / 10)
    >>> out = smoothed_tracks(trk)
    >>> out[1]["velocities"].shape
    (20, 2)
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import kalman as kf
from .motion import states_in_image

_SWAP = np.arange(10)
_SWAP[[2, 3, 7, 8]] = [3, 2, 8, 7]


def rts_smooth(times: np.ndarray, means: np.ndarray, covs: np.ndarray,
               params: kf.KalmanParams = kf.KalmanParams()) -> tuple[np.ndarray, np.ndarray]:
    """RTS-smoothed states of one track.

    ``times`` ``(K,)`` s (non-decreasing), ``means`` ``(K, 10)`` and ``covs`` ``(K, 10, 10)`` the filtered
    states at those times (after each update, or the prediction where the track coasted).  Returns smoothed
    ``(K, 10)``, ``(K, 10, 10)``.  Angles are combined π-periodically; where the long side of the state
    flipped between two steps the later state is re-read in the earlier one's convention.
    """
    times = np.asarray(times, dtype=np.float64)
    means = np.asarray(means, dtype=np.float64)
    covs = np.asarray(covs, dtype=np.float64)
    k = len(times)
    if k <= 1:
        return means.copy(), covs.copy()
    dts = np.maximum(np.diff(times), 0.0)
    pred_m, pred_c = kf.predict(means[:-1], covs[:-1], dts, params)   # x_{k+1|k}, P_{k+1|k}
    F = kf.transition(dts, k - 1)
    sm, sc = means.copy(), covs.copy()
    for i in range(k - 2, -1, -1):
        nxt_m, nxt_c = sm[i + 1], sc[i + 1]
        if abs(kf.wrap_angle(nxt_m[4] - pred_m[i, 4])) > np.pi / 4:      # long side flipped in between
            nxt_m = nxt_m[_SWAP]
            nxt_m[4] = nxt_m[4] + np.pi / 2
            nxt_c = nxt_c[_SWAP][:, _SWAP]
        C = np.linalg.solve(pred_c[i], F[i] @ covs[i]).T          # P_k F^T P_{k+1|k}^-1 (symmetric P)
        diff = nxt_m - pred_m[i]
        diff[4] = kf.wrap_angle(diff[4])
        sm[i] = means[i] + C @ diff
        sm[i, 4] = kf.wrap_angle(sm[i, 4])
        c = covs[i] + C @ (nxt_c - pred_c[i]) @ C.T
        sc[i] = 0.5 * (c + c.T)
    return sm, sc


def smooth(history: dict[str, list], params: kf.KalmanParams = kf.KalmanParams()) -> dict[str, np.ndarray]:
    """Smooth one recorded track history (a value of ``Tracker.history``).

    Returns ``time`` ``(K,)`` s, ``boxes`` ``(K, 5)`` px in each frame's image, ``velocities`` ``(K, 2)`` px/s
    (relative to the stabilised scene, in each frame's image axes), ``covariances`` ``(K, 2, 2)`` px^2/s^2,
    ``state_covariances`` ``(K, 4, 4)`` of ``(cx, cy, vx, vy)`` (as ``Tracks.state_covariances``), ``box_stds``
    ``(K, 3)`` the std of length, beam (px) and angle (rad) (as ``Tracks.box_stds``), ``matched``
    ``(K,)`` bool (frames where a detection was assigned), and ``means``/``covs`` in the
    stabilised reference frame.
    """
    t = np.asarray(history["time"], dtype=np.float64)
    m, c = rts_smooth(t, np.asarray(history["mean"]), np.asarray(history["cov"]), params)
    cur_from_ref = history.get("cur_from_ref")
    if cur_from_ref is None:
        boxes, vel, vcov, scov, shape = states_in_image(m, c, np.eye(3))
    else:   # each frame through its own camera transform
        boxes, vel, vcov, scov, shape = (np.concatenate(a) for a in zip(*(
            states_in_image(m[i:i + 1], c[i:i + 1], np.asarray(cur_from_ref[i])) for i in range(len(t)))))
    return {"time": t, "boxes": boxes, "velocities": vel, "covariances": vcov, "state_covariances": scov,
            "box_stds": shape,
            "matched": np.asarray(history.get("matched", np.ones(len(t), bool)), dtype=bool),
            "means": m, "covs": c}


def smoothed_tracks(tracker: Any) -> dict[int, dict[str, np.ndarray]]:
    """Smoothed history of every track a ``Tracker(offline=True)`` recorded: track id -> :func:`smooth` dict.

    Tracks never confirmed are left out.  Raises ``ValueError`` if the tracker did not record histories.
    """
    if not tracker.params.offline:
        raise ValueError("smoothed_tracks needs a Tracker(offline=True): this one kept no history")
    out = {}
    for tid, h in tracker.history.items():
        if not any(h.get("confirmed", [True])):
            continue
        out[int(tid)] = smooth(h, tracker.params.kalman)
    return out


__all__ = ["rts_smooth", "smooth", "smoothed_tracks"]
