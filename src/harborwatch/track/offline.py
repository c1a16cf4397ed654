"""Offline mode: a Rauch-Tung-Striebel smoother over each track's filtered history.

The online filter estimates each state from the past only; once a video is over, every state can also use
the future.  :func:`rts_smooth` runs the RTS backward pass over one track's filtered means and covariances
(the forward predictions are recomputed with the same model, :func:`harborwatch.track.kalman.predict`, so a
history needs only times, means and covariances).  :func:`smoothed_tracks` applies it to every track a
``Tracker(offline=True)`` recorded, and :func:`smooth` is the same from a history dict.

The smoother does not keep the online filter's process noise as it is: that noise is low (ships barely
accelerate), and a smoother that keeps it draws a turning vessel's velocity from its whole track.  The
centre's process noise is estimated from each track instead (:func:`process_noise_scales`,
expectation-maximisation over the smoother), so that a turn gets the noise it needs and a straight leg keeps
the filter's; and where a track was handed to another object (a jump far beyond the filter's prediction,
:func:`discontinuities`) each side is smoothed on its own.  Smoothed velocities are then markedly more
accurate than online ones, on straight legs, early in a track's life and through manoeuvres
(tests/track/test_offline.py measures it against truth; Table 1's figures with ``--offline`` are in the
README).  :func:`smoothed_frame` puts the smoothed states into a frame's online output.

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

from dataclasses import replace
from typing import Any

import numpy as np

from harborwatch.types import Tracks

from . import kalman as kf
from .motion import states_in_image

#: :func:`discontinuities`' bound on the squared Mahalanobis distance of a filtered state from the filter's
#: prediction (ten components; the chi-square's 1 - 1e-9 quantile is about 58)
JUMP_D2 = 60.0

_SWAP = np.arange(10)
_SWAP[[2, 3, 7, 8]] = [3, 2, 8, 7]


def rts_smooth(times: np.ndarray, means: np.ndarray, covs: np.ndarray,
               params: kf.KalmanParams = kf.KalmanParams(), q_scales: np.ndarray | None = None,
               cuts: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """RTS-smoothed states of one track.

    ``times`` ``(K,)`` s (non-decreasing), ``means`` ``(K, 10)`` and ``covs`` ``(K, 10, 10)`` the filtered
    states at those times (after each update, or the prediction where the track coasted).  ``q_scales``
    ``(K,)``: the centre's process-noise scale from each state to the next (:func:`process_noise_scales`, or
    the tracker's own adaptive scale; None: 1).  ``cuts`` ``(K - 1,)`` bool: no smoothing across the step
    from state ``k`` to ``k + 1`` where true (:func:`discontinuities`: the track jumped to another object);
    each side is smoothed on its own.  Returns smoothed ``(K, 10)``, ``(K, 10, 10)``.  Angles are
    combined π-periodically; where the long side of the state flipped between two steps the later state is
    re-read in the earlier one's convention.
    """
    sm, sc, _ = _rts(times, means, covs, params, q_scales, cuts)
    return sm, sc


def _predictions(times: np.ndarray, means: np.ndarray, covs: np.ndarray, params: kf.KalmanParams,
                 q_scales: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The filter's predictions from each state to the next, ``x_{k+1|k}``, ``P_{k+1|k}``, and the steps' dt."""
    k = len(times)
    dts = np.maximum(np.diff(times), 0.0)
    q = None if q_scales is None else np.asarray(q_scales, dtype=np.float64).reshape(k)[:-1]
    pred_m, pred_c = kf.predict(means[:-1], covs[:-1], dts, params, q)
    return pred_m, pred_c, dts


def _aligned(means: np.ndarray, pred_angles: np.ndarray, covs: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray | None]:
    """States ``(..., 10)`` (and covariances ``(..., 10, 10)``) read in the convention of predictions whose angles
    are ``pred_angles`` ``(...)``: where the long side flipped in between (angles more than 45 deg apart),
    length and beam and their rates swapped and the angle turned by 90 deg.  Copies."""
    means = np.array(means, dtype=np.float64, copy=True)
    flip = np.abs(kf.wrap_angle(means[..., 4] - pred_angles)) > np.pi / 4
    means[flip] = means[flip][..., _SWAP]
    means[flip, 4] += np.pi / 2
    if covs is not None:
        covs = np.array(covs, dtype=np.float64, copy=True)
        covs[flip] = covs[flip][..., _SWAP, :][..., _SWAP]
    return means, covs


def discontinuities(times: np.ndarray, means: np.ndarray, covs: np.ndarray,
                    params: kf.KalmanParams = kf.KalmanParams(), q_scales: np.ndarray | None = None,
                    threshold: float = JUMP_D2) -> np.ndarray:
    """``(K - 1,)`` bool: the steps where a track's filtered state moved from the filter's own prediction by a
    squared Mahalanobis distance (in the prediction's covariance, all ten components) above ``threshold``: the
    track was handed to another object (vessels merging at contact, an identity switch).  A smoother
    carried across such a step draws the two objects' states into one another for seconds either side (on
    all-vs-all at seed 0 a track taken over by a stopped ship at contact had its box grown by 50 % and its
    heading turned 4 s before the switch)."""
    times = np.asarray(times, dtype=np.float64)
    means = np.asarray(means, dtype=np.float64)
    covs = np.asarray(covs, dtype=np.float64)
    if len(times) < 2:
        return np.zeros(0, bool)
    pred_m, pred_c, _ = _predictions(times, means, covs, params, q_scales)
    nxt, _ = _aligned(means[1:], pred_m[:, 4])
    diff = nxt - pred_m
    diff[:, 4] = kf.wrap_angle(diff[:, 4])
    try:
        d2 = np.einsum("ni,ni->n", diff, np.linalg.solve(pred_c, diff[..., None])[..., 0])
    except np.linalg.LinAlgError:                   # a singular prediction (process noise makes none): step by step
        d2 = np.array([float(d @ np.linalg.lstsq(c, d, rcond=None)[0]) for d, c in zip(diff, pred_c)])
    return ~(d2 <= threshold)                      # NaN counts as a jump


def _rts(times: np.ndarray, means: np.ndarray, covs: np.ndarray, params: kf.KalmanParams,
         q_scales: np.ndarray | None, cuts: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`rts_smooth` and its gains ``C`` ``(K - 1, 10, 10)`` (``Cov(x_{k+1}, x_k | all) = P_{k+1} C_k^T``)."""
    times = np.asarray(times, dtype=np.float64)
    means = np.asarray(means, dtype=np.float64)
    covs = np.asarray(covs, dtype=np.float64)
    k = len(times)
    if k <= 1:
        return means.copy(), covs.copy(), np.zeros((0, 2 * kf.NDIM, 2 * kf.NDIM))
    pred_m, pred_c, dts = _predictions(times, means, covs, params, q_scales)   # x_{k+1|k}, P_{k+1|k}
    F = kf.transition(dts, k - 1)
    sm, sc = means.copy(), covs.copy()
    gains = np.zeros((k - 1, 2 * kf.NDIM, 2 * kf.NDIM))
    cut = np.zeros(k - 1, bool) if cuts is None else np.asarray(cuts, bool).reshape(k - 1)
    for i in range(k - 2, -1, -1):
        if cut[i]:
            continue                                   # the filtered state stands: a new stretch ends here
        nxt_m, nxt_c = _aligned(sm[i + 1], pred_m[i, 4], sc[i + 1])
        C = np.linalg.solve(pred_c[i], F[i] @ covs[i]).T          # P_k F^T P_{k+1|k}^-1 (symmetric P)
        gains[i] = C
        diff = nxt_m - pred_m[i]
        diff[4] = kf.wrap_angle(diff[4])
        sm[i] = means[i] + C @ diff
        sm[i, 4] = kf.wrap_angle(sm[i, 4])
        c = covs[i] + C @ (nxt_c - pred_c[i]) @ C.T
        sc[i] = 0.5 * (c + c.T)
    return sm, sc, gains


def process_noise_scales(times: np.ndarray, means: np.ndarray, covs: np.ndarray,
                         params: kf.KalmanParams = kf.KalmanParams(), q_scales: np.ndarray | None = None,
                         iterations: int = 8, window_s: float = 1.0, max_scale: float = 1e5,
                         cuts: np.ndarray | None = None) -> np.ndarray:
    """The centre's process-noise scale ``(K,)`` from each state to the next, estimated from the whole track:
    expectation-maximisation over the RTS smoother.  Each round smooths with the current scales, takes the
    expected squared change of the centre velocity from one state to the next (its smoothed means,
    covariances and lag-one covariances) against what the model's process noise allows, averages that ratio
    over ``window_s`` seconds either side, and keeps it between 1 and ``max_scale``; ``q_scales`` (the
    tracker's own adaptive scale) is the start; ``cuts`` (:func:`discontinuities`) as in :func:`rts_smooth`,
    the steps across them left out of the ratio.

    The online filter's low process noise (ships barely accelerate) makes a smoother that keeps it draw a
    turning vessel's velocity from the whole track: a vessel turning 45° in 9 s at 30 px/s (0.25 of its
    length per s), whose online velocity error is 1.6 px/s (median), came out at 6.9 px/s.  With the scales
    estimated here the turn gets the noise it needs and the straight legs keep theirs: 0.22 px/s
    (``tests/track/test_offline.py``; a straight track's 0.36 px/s online, 0.21 smoothed).  Eight rounds, each
    one RTS pass.
    """
    times = np.asarray(times, dtype=np.float64)
    means = np.asarray(means, dtype=np.float64)
    covs = np.asarray(covs, dtype=np.float64)
    k = len(times)
    q = np.ones(k) if q_scales is None else np.clip(np.asarray(q_scales, dtype=np.float64).reshape(k), 1.0, max_scale)
    if k < 3:
        return q
    from scipy.ndimage import uniform_filter1d

    dts = np.maximum(np.diff(times), 0.0)
    moving = dts > 0
    if cuts is not None:
        moving = moving & ~np.asarray(cuts, bool).reshape(k - 1)
    unit = kf.process_noise(means[:-1], dts, params)[:, kf.NDIM, kf.NDIM]     # q dt of one velocity axis at scale 1
    allowed = 2.0 * unit                                                     # of both axes
    step = float(np.median(dts[moving])) if moving.any() else 1.0
    half = max(int(round(window_s / step)), 0) if step > 0 else 0
    v = slice(kf.NDIM, kf.NDIM + 2)
    for _ in range(int(iterations)):
        sm, sc, C = _rts(times, means, covs, params, q, cuts)
        dv = sm[1:, v] - sm[:-1, v]
        lag = np.einsum("nij,nkj->nik", sc[1:], C)[:, v, v]                   # Cov(v_{k+1}, v_k | all)
        change = ((dv * dv).sum(axis=1) + np.trace(sc[1:, v, v], axis1=1, axis2=2)
                  + np.trace(sc[:-1, v, v], axis1=1, axis2=2) - 2.0 * np.trace(lag, axis1=1, axis2=2))
        ratio = np.where(moving & (allowed > 0), change / np.where(allowed > 0, allowed, 1.0), 1.0)
        if half > 0:
            ratio = uniform_filter1d(ratio, size=2 * half + 1, mode="nearest")
        q = np.clip(np.append(ratio, ratio[-1]), 1.0, max_scale)
    return q


def smooth(history: dict[str, list], params: kf.KalmanParams = kf.KalmanParams(), adapt: bool = True
           ) -> dict[str, np.ndarray]:
    """Smooth one recorded track history (a value of ``Tracker.history``): with ``adapt``, the RTS smoother
    over the process-noise scales estimated from the track (:func:`process_noise_scales`, started from the
    tracker's own adaptive scale ``q_scale`` when the history has it); else over the recorded scale as it is.
    Either way not across the steps where the track jumped to another object (:func:`discontinuities`).

    Returns ``time`` ``(K,)`` s, ``boxes`` ``(K, 5)`` px in each frame's image, ``velocities`` ``(K, 2)`` px/s
    (relative to the stabilised scene, in each frame's image axes), ``covariances`` ``(K, 2, 2)`` px^2/s^2,
    ``state_covariances`` ``(K, 4, 4)`` of ``(cx, cy, vx, vy)`` (as ``Tracks.state_covariances``), ``box_stds``
    ``(K, 3)`` the std of length, beam (px) and angle (rad) (as ``Tracks.box_stds``; the velocity's
    covariances with the compensation's drift term the tracker recorded, ``drift_var``, added as online),
    ``matched``
    ``(K,)`` bool (frames where a detection was assigned), ``means``/``covs`` in the stabilised reference
    frame, ``q_scale`` ``(K,)`` the process-noise scales smoothed with, ``cuts`` ``(K - 1,)`` the steps not
    smoothed across, and ``source_time`` ``(K,)`` s the
    caller's time of each state (as the tracker's output carries it; ``time`` is the filter's own clock, which
    does not go back when the caller's time does).
    """
    t = np.asarray(history["time"], dtype=np.float64)
    means, covs = np.asarray(history["mean"]), np.asarray(history["cov"])
    q = history.get("q_scale")
    q = None if q is None else np.asarray(q, dtype=np.float64)
    cuts = discontinuities(t, means, covs, params, q)
    if adapt:
        q = process_noise_scales(t, means, covs, params, q, cuts=cuts)
    m, c = rts_smooth(t, means, covs, params, q, cuts)
    drift = history.get("drift_var")         # the compensation's drift, in the reported covariances only
    cr = c if drift is None else kf.with_velocity_variance(c, np.asarray(drift, dtype=np.float64))
    cur_from_ref = history.get("cur_from_ref")
    if cur_from_ref is None:
        boxes, vel, vcov, scov, shape = states_in_image(m, cr, np.eye(3))
    else:   # each frame through its own camera transform
        boxes, vel, vcov, scov, shape = (np.concatenate(a) for a in zip(*(
            states_in_image(m[i:i + 1], cr[i:i + 1], np.asarray(cur_from_ref[i])) for i in range(len(t)))))
    return {"time": t, "boxes": boxes, "velocities": vel, "covariances": vcov, "state_covariances": scov,
            "box_stds": shape,
            "matched": np.asarray(history.get("matched", np.ones(len(t), bool)), dtype=bool),
            "means": m, "covs": c, "q_scale": np.ones(len(t)) if q is None else q,
            "source_time": np.asarray(history.get("time_in", t), dtype=np.float64), "cuts": cuts}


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


def _nearest_states(source_time: np.ndarray, t: np.ndarray) -> np.ndarray | None:
    """Indices into a track's smoothed states (``source_time`` ``(K,)``, the caller's times, in any order) of the
    state nearest each time ``t`` ``(N,)`` (the first of equal times), or None when one lies more than 1e-6 s
    from every state (times read back from a file are rounded)."""
    st = np.asarray(source_time, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    if len(st) == 0:
        return None if len(t) else np.zeros(0, np.int64)
    order = np.argsort(st, kind="stable")
    srt = st[order]
    if len(srt) > 1:                                   # the nearer of the two sorted neighbours
        j = np.clip(np.searchsorted(srt, t), 1, len(srt) - 1)
        j = np.where(np.abs(srt[j - 1] - t) <= np.abs(srt[j] - t), j - 1, j)
    else:
        j = np.zeros(len(t), np.int64)
    if not np.allclose(srt[j], t, rtol=0.0, atol=1e-6):
        return None
    return order[j]


def smoothed_frame(tracks: Tracks, time_s: float, smoothed: dict[int, dict[str, np.ndarray]]) -> Tracks:
    """One frame's online ``tracks`` (the tracker's output at ``time_s``, the caller's time) with each track's
    box, velocity, velocity and state covariances and box stds its smoothed state at that time (``smoothed``:
    :func:`smoothed_tracks`), the heading re-read from the smoothed velocity where the online one was known;
    ids, classes, status, scores and hulls stay.  ``KeyError`` for a track or time the smoother lacks."""
    n = len(tracks)
    if n == 0:
        return tracks
    out = {"boxes": np.array(tracks.boxes, dtype=np.float64, copy=True),
           "velocities": np.array(tracks.velocities, dtype=np.float64, copy=True),
           "covariances": np.zeros((n, 2, 2)), "state_covariances": np.zeros((n, 4, 4)), "box_stds": np.zeros((n, 3))}
    for i, tid in enumerate(np.asarray(tracks.ids).tolist()):
        s = smoothed.get(int(tid))
        j = None if s is None else _nearest_states(s.get("source_time", s["time"]), np.array([time_s]))
        if j is None:
            raise KeyError(f"track {tid}: no smoothed state at {time_s} s")
        for key in out:
            out[key][i] = s[key][j[0]]
    headings = tracks.headings
    if headings is not None:
        known = np.isfinite(np.asarray(headings, dtype=np.float64))
        headings = np.where(known, np.arctan2(out["velocities"][:, 1], out["velocities"][:, 0]), np.nan)
    return replace(tracks, headings=headings, **out)


__all__ = ["JUMP_D2", "discontinuities", "process_noise_scales", "rts_smooth", "smooth", "smoothed_frame",
           "smoothed_tracks"]
