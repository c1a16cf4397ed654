"""Constant-velocity Kalman filter for oriented boxes, vectorised over tracks.

State (10,): ``[cx, cy, length, beam, angle, vcx, vcy, vlength, vbeam, vangle]`` in px, rad and px/s, rad/s.
Measurement (5,): an oriented box ``(cx, cy, length, beam, angle)``.  Every function takes and returns arrays
for N tracks at once: means ``(N, 10)``, covariances ``(N, 10, 10)``; the filter keeps no per-track state.

Time is seconds: :func:`predict` takes the elapsed time ``dt`` (s) from the frame timestamps, never a frame
count.

Noise model (:class:`KalmanParams`), tied to the box size like Deep SORT's, but per second:

* process noise is continuous white-noise acceleration: over ``dt`` a component with acceleration spectral
  density ``q`` gets ``q * [[dt^3/3, dt^2/2], [dt^2/2, dt]]`` on its (value, rate) pair.  For the centre
  ``sqrt(q) = accel_rel * length + accel_px`` px/s^2 (per sqrt(s)).  Ships seen from above accelerate
  little: a 25 m tug at 5 m/s turning 10 deg/s peaks near 0.035 length/s^2, a ferry near 0.01, a 200 m ship
  below 0.001.  The default is low, 0.0005 length/s^2 plus a 0.05 px/s^2 floor: the filter then averages the
  detector's jitter and the camera-motion compensation's frame-to-frame error over a few seconds, and the
  per-track adaptive scale (:func:`adapt_noise_scale`, up to 100x) opens it up when a vessel manoeuvres.
  History, on the simulator's Table 1 scenes (seed 0; ``python -m harborwatch.eval.table1``, constant-velocity
  vessels, tracks >= 1 s old), median speed / heading error on static-1, each with the code of its day:
  2.14 % / 1.36 deg with 0.005 length/s^2 + 1 px/s^2, 0.68 % / 0.54 deg with 0.001 + 0.1 (0.002 + 0.2 in
  between: 0.81 % / 0.70 deg); with the camera-motion compensation of 2026-12-21, 0.69 % / 0.32 deg with
  0.001 + 0.1 and 0.50 % / 0.22 deg with the default.
  The halving to 0.0005 + 0.05 was chosen on held-out scenes (the four presets at seeds 1 and 2, truth-noise
  detections; mean over the 8 scenes): constant-velocity medians 2.49 % / 0.90 deg -> 2.31 % / 0.64 deg,
  all moving vessels 2.52 % / 1.01 deg -> 2.35 % / 0.86 deg, their 90th-percentile heading error 2.81 ->
  2.84 deg, MOTA unchanged.  Halving once more (0.00025 + 0.025) gave 2.18 % / 0.46 deg but a 90th
  percentile of 3.29 deg: a manoeuvring vessel's velocity lags more.  Box sizes change only with altitude:
  ``size_accel_rel * size``; the angle: ``angle_accel`` rad/s^2.
* measurement noise: centre ``pos_rel * length + pos_px`` px, sizes ``size_rel * size + pos_px`` px, angle
  ``angle_std`` rad, inflated for nearly square boxes (whose axis is ill defined) by ``aspect / (aspect - 1)``.

The box angle is π-periodic: innovations are wrapped into ``[-π/2, π/2)``.  A measurement whose long side
flipped against the track (``length`` and ``beam`` swapped with the angle off by π/2, as happens on nearly
square boxes) is aligned to the track before use, and a state whose ``length`` drops below its ``beam`` is
swapped back (``angle ± π/2``), so the state's long side stays ``length``.

Example::

    >>> import numpy as np
    >>> p = KalmanParams()
    >>> m, P = initiate(np.array([[100.0, 50.0, 80.0, 20.0, 0.1]]), p)
    >>> m, P = predict(m, P, 1 / 30, p)
    >>> m, P = update(m, P, np.array([[101.0, 50.0, 80.0, 20.0, 0.1]]), p)
    >>> m.shape, P.shape
    ((1, 10), (1, 10, 10))
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

NDIM = 5
#: Squared-Mahalanobis gate: the chi-square 95 % bound for 5 degrees of freedom (about 11.07).
CHI2_95_5 = float(chi2.ppf(0.95, NDIM))
#: The same bound for 2 degrees of freedom (centre only, about 5.99).
CHI2_95_2 = float(chi2.ppf(0.95, 2))

_HALF_PI = np.pi / 2
#: State indices of the box centre and its velocity, ``cx, cy, vcx, vcy`` (the TTC interval's 4 x 4 block).
CENTRE_VELOCITY = np.array([0, 1, 5, 6])
#: State indices of the box's length, beam and angle.
BOX_SHAPE = np.array([2, 3, 4])
#: A ``std_scale`` for a measured component that carries no information (its std becomes ~1000x the model's).
UNMEASURED = 1e3


@dataclass(frozen=True)
class KalmanParams:
    """Noise of the filter; see the module docstring for the model.  Units: px, s, rad."""

    accel_rel: float = 0.0005    # centre acceleration std per px of length, 1/s^2 (per sqrt(s))
    accel_px: float = 0.05       # centre acceleration floor, px/s^2
    size_accel_rel: float = 0.02  # length/beam acceleration per px of size, 1/s^2
    angle_accel: float = 0.05    # angular acceleration std, rad/s^2
    pos_rel: float = 0.01        # measured centre std per px of length
    pos_px: float = 0.5          # measured centre / size std floor, px
    size_rel: float = 0.015      # measured length / beam std per px of size
    angle_std: float = 0.012     # measured angle std, rad (0.7 deg)
    init_vel_rel: float = 0.5    # initial centre-velocity std per px of length, 1/s
    init_vel_px: float = 30.0    # initial centre-velocity std floor, px/s
    init_size_vel_rel: float = 0.05  # initial size-rate std per px of size, 1/s
    init_angle_vel: float = 0.1  # initial angular-rate std, rad/s
    min_size: float = 2.0        # sizes used in noise terms are clipped below to this, px


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wrap π-periodic angles (any shape) into ``[-π/2, π/2)``."""
    return (np.asarray(a, dtype=np.float64) + _HALF_PI) % np.pi - _HALF_PI


def box_stds(cov: np.ndarray) -> np.ndarray:
    """The std ``(N, 3)`` of length, beam (px) and angle (rad) from covariances ``(N, 10, 10)``."""
    return np.sqrt(np.clip(cov[:, BOX_SHAPE, BOX_SHAPE], 0.0, None))


def with_velocity_variance(cov: np.ndarray, variance) -> np.ndarray:
    """Covariances ``(N, 10, 10)`` with ``variance`` (px^2/s^2; one for all, or ``(N,)``) added to each centre
    velocity's two diagonal terms (an independent, isotropic error of the velocity, such as the camera-motion
    compensation's drift); a copy, or ``cov`` itself when every variance is 0.

    >>> c = with_velocity_variance(np.zeros((2, 10, 10)), np.array([0.25, 1.0]))
    >>> float(c[0, 5, 5]), float(c[0, 6, 6]), float(c[1, 6, 6]), float(c.sum())
    (0.25, 0.25, 1.0, 2.5)
    """
    v = np.asarray(variance, dtype=np.float64)
    if not (np.all(np.isfinite(v)) and np.all(v >= 0)):
        raise ValueError(f"velocity variance must be finite and >= 0, got {variance!r}")
    if not np.any(v):
        return cov
    out = np.array(cov, dtype=np.float64, copy=True)
    for i in CENTRE_VELOCITY[2:]:                       # vx, vy
        out[:, i, i] += v
    return out


def _sizes(mean_or_box: np.ndarray, p: KalmanParams) -> tuple[np.ndarray, np.ndarray]:
    length = np.maximum(np.abs(mean_or_box[..., 2]), p.min_size)
    beam = np.maximum(np.abs(mean_or_box[..., 3]), p.min_size)
    return length, beam


def measurement_std(boxes: np.ndarray, p: KalmanParams) -> np.ndarray:
    """Measurement std ``(N, 5)`` (px, px, px, px, rad) for boxes or state means ``(N, >=5)``."""
    length, beam = _sizes(boxes, p)
    aspect = length / np.maximum(beam, 1e-9)
    pos = p.pos_rel * length + p.pos_px
    ang = p.angle_std * np.minimum(aspect / np.maximum(aspect - 1.0, 1e-3), 20.0)
    out = np.empty(length.shape + (NDIM,))
    out[..., 0] = pos
    out[..., 1] = pos
    out[..., 2] = p.size_rel * length + p.pos_px
    out[..., 3] = p.size_rel * beam + p.pos_px
    out[..., 4] = np.minimum(ang, np.pi / 4)
    return out


def initiate(boxes: np.ndarray, p: KalmanParams = KalmanParams()) -> tuple[np.ndarray, np.ndarray]:
    """New track states from boxes ``(N, 5)``: means ``(N, 10)`` (zero velocity), covariances ``(N, 10, 10)``."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, NDIM)
    n = len(boxes)
    mean = np.zeros((n, 2 * NDIM))
    mean[:, :NDIM] = boxes
    mean[:, 4] = wrap_angle(boxes[:, 4])
    length, beam = _sizes(boxes, p)
    std_vel = p.init_vel_rel * length + p.init_vel_px
    std = np.concatenate([2.0 * measurement_std(boxes, p),
                          np.stack([std_vel, std_vel, p.init_size_vel_rel * length + 1.0,
                                    p.init_size_vel_rel * beam + 1.0,
                                    np.full(n, p.init_angle_vel)], axis=-1)], axis=1)
    cov = np.zeros((n, 2 * NDIM, 2 * NDIM))
    idx = np.arange(2 * NDIM)
    cov[:, idx, idx] = std ** 2
    return mean, cov


def process_noise(mean: np.ndarray, dt: np.ndarray, p: KalmanParams, q_scale=None) -> np.ndarray:
    """Process-noise covariance ``(N, 10, 10)`` over ``dt`` seconds (scalar or ``(N,)``) for means ``(N, 10)``.

    ``q_scale`` (scalar or ``(N,)``, default 1) multiplies the centre's spectral density (see
    :func:`adapt_noise_scale`).
    """
    n = len(mean)
    dt = np.broadcast_to(np.asarray(dt, dtype=np.float64), (n,))
    length, beam = _sizes(mean, p)
    acc_pos = p.accel_rel * length + p.accel_px
    q = np.empty((n, NDIM))                                   # (N, 5) spectral densities
    q[:, 0] = q[:, 1] = acc_pos ** 2
    q[:, 2] = (p.size_accel_rel * length) ** 2
    q[:, 3] = (p.size_accel_rel * beam) ** 2
    q[:, 4] = p.angle_accel ** 2
    if q_scale is not None:
        q[:, :2] *= np.broadcast_to(np.asarray(q_scale, dtype=np.float64), (n,))[:, None]
    Q = np.zeros((n, 2 * NDIM, 2 * NDIM))
    i = np.arange(NDIM)
    Q[:, i, i] = q * (dt ** 3 / 3.0)[:, None]
    Q[:, i, i + NDIM] = q * (dt ** 2 / 2.0)[:, None]
    Q[:, i + NDIM, i] = Q[:, i, i + NDIM]
    Q[:, i + NDIM, i + NDIM] = q * dt[:, None]
    return Q


def transition(dt: np.ndarray, n: int) -> np.ndarray:
    """Constant-velocity transition matrices ``(n, 10, 10)`` for ``dt`` seconds (scalar or ``(n,)``)."""
    dt = np.broadcast_to(np.asarray(dt, dtype=np.float64), (n,))
    F = np.broadcast_to(np.eye(2 * NDIM), (n, 2 * NDIM, 2 * NDIM)).copy()
    i = np.arange(NDIM)
    F[:, i, i + NDIM] = dt[:, None]
    return F


def predict(mean: np.ndarray, cov: np.ndarray, dt, p: KalmanParams = KalmanParams(), q_scale=None
            ) -> tuple[np.ndarray, np.ndarray]:
    """Propagate states ``(N, 10)``, ``(N, 10, 10)`` by ``dt`` seconds (scalar or ``(N,)``, ``dt >= 0``).

    ``dt <= 0`` rows are returned unchanged (a repeated timestamp is no motion).  ``q_scale`` see
    :func:`process_noise`.
    """
    n = len(mean)
    if n == 0:
        return mean.copy(), cov.copy()
    dt = np.maximum(np.broadcast_to(np.asarray(dt, dtype=np.float64), (n,)), 0.0)
    new_mean = mean.copy()
    new_mean[:, :NDIM] += dt[:, None] * mean[:, NDIM:]
    new_mean[:, 4] = wrap_angle(new_mean[:, 4])
    # F P F^T for F = [[I, dt I], [0, I]] (see transition), as two block updates: rows, then columns
    fp = cov.copy()
    fp[:, :NDIM, :] += dt[:, None, None] * cov[:, NDIM:, :]
    new_cov = fp.copy()
    new_cov[:, :, :NDIM] += dt[:, None, None] * fp[:, :, NDIM:]
    new_cov += process_noise(mean, dt, p, q_scale)
    return _fix_long_side(new_mean, 0.5 * (new_cov + new_cov.transpose(0, 2, 1)))


def project(mean: np.ndarray, cov: np.ndarray, p: KalmanParams = KalmanParams(), std_scale: np.ndarray | None = None
            ) -> tuple[np.ndarray, np.ndarray]:
    """Predicted measurement ``(N, 5)`` and innovation covariance ``(N, 5, 5)`` (state + measurement noise).
    ``std_scale`` ``(N, 5)`` multiplies the measurement std per component (None: 1)."""
    std = measurement_std(mean, p)
    r = (std if std_scale is None else std * np.asarray(std_scale, np.float64).reshape(std.shape)) ** 2
    S = cov[:, :NDIM, :NDIM].copy()
    i = np.arange(NDIM)
    S[:, i, i] += r
    return mean[:, :NDIM].copy(), S


def align(predicted: np.ndarray, boxes: np.ndarray, std: np.ndarray) -> np.ndarray:
    """Measurements re-expressed to match each prediction's long side.

    ``predicted`` ``(..., 5)`` and ``boxes`` ``(..., 5)`` broadcast together; ``std`` ``(..., 5)`` scales the
    comparison.  Where the box read with ``length``/``beam`` swapped and its angle turned by π/2 lies closer to
    the prediction (in size and angle, normalised by ``std``), that reading is returned; angles are returned
    unwrapped relative to the prediction (the angle innovation is already in ``[-π/2, π/2)``).
    """
    pred, z = np.broadcast_arrays(np.asarray(predicted, np.float64), np.asarray(boxes, np.float64))
    std = np.broadcast_to(std, pred.shape)
    d_ang = wrap_angle(z[..., 4] - pred[..., 4])
    d_ang_f = wrap_angle(z[..., 4] + _HALF_PI - pred[..., 4])
    cost = ((z[..., 2] - pred[..., 2]) / std[..., 2]) ** 2 + ((z[..., 3] - pred[..., 3]) / std[..., 3]) ** 2 \
        + (d_ang / std[..., 4]) ** 2
    cost_f = ((z[..., 3] - pred[..., 2]) / std[..., 2]) ** 2 + ((z[..., 2] - pred[..., 3]) / std[..., 3]) ** 2 \
        + (d_ang_f / std[..., 4]) ** 2
    flip = cost_f < cost
    out = z.copy()
    out[..., 2] = np.where(flip, z[..., 3], z[..., 2])
    out[..., 3] = np.where(flip, z[..., 2], z[..., 3])
    out[..., 4] = pred[..., 4] + np.where(flip, d_ang_f, d_ang)
    return out


def gating_distance(mean: np.ndarray, cov: np.ndarray, boxes: np.ndarray, p: KalmanParams = KalmanParams(),
                    only_position: bool = False, threshold: float | None = None) -> np.ndarray:
    """Squared Mahalanobis distances ``(N, M)`` between N track states and M boxes ``(M, 5)``.

    Compare with :data:`CHI2_95_5` (or :data:`CHI2_95_2` when ``only_position``, which returns the centre's
    distances for all pairs and ignores ``threshold``).  With ``threshold`` (a gate),
    only pairs that can pass it are computed exactly and the others are ``+inf``: a pair is skipped when its
    centre alone is farther than ``threshold`` (the squared distance of the centre's marginal never exceeds
    the full one), so ``d2 <= threshold`` is unchanged and tracks far from every box cost almost nothing.
    """
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, NDIM)
    n, m = len(mean), len(boxes)
    if n == 0 or m == 0:
        return np.zeros((n, m))
    z_pred, S = project(mean, cov, p)
    d2_pos = _centre_distance(z_pred, S, boxes)
    if only_position:
        return d2_pos
    if threshold is None:
        ti, bi = np.divmod(np.arange(n * m), m)                 # every pair
        out = np.empty((n, m))
    else:
        ti, bi = np.nonzero(d2_pos <= threshold)
        out = np.full((n, m), np.inf)
    if len(ti):
        std = np.sqrt(np.diagonal(S, axis1=1, axis2=2))      # (N, 5)
        y = align(z_pred[ti], boxes[bi], std[ti]) - z_pred[ti]
        out[ti, bi] = np.einsum("pi,pij,pj->p", y, np.linalg.inv(S)[ti], y)
    return out


def _centre_distance(z_pred: np.ndarray, S: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Squared Mahalanobis distance ``(N, M)`` of the box centres under each prediction's 2 x 2 centre block
    (closed-form inverse: a 2 x 2 covariance is positive definite here, its measurement noise is > 0)."""
    dx = boxes[None, :, 0] - z_pred[:, 0, None]
    dy = boxes[None, :, 1] - z_pred[:, 1, None]
    return quadratic_2x2(S[:, None], dx, dy)


def quadratic_2x2(S: np.ndarray, dx: np.ndarray, dy: np.ndarray) -> np.ndarray:
    """``(dx, dy) S^-1 (dx, dy)^T`` by the closed-form inverse of the leading 2 x 2 blocks ``S[..., :2, :2]``
    (broadcast against ``dx``, ``dy``); ``S`` positive definite."""
    a, b, c = S[..., 0, 0], S[..., 0, 1], S[..., 1, 1]
    return (c * dx * dx - 2.0 * b * dx * dy + a * dy * dy) / (a * c - b * b)


def update(mean: np.ndarray, cov: np.ndarray, boxes: np.ndarray, p: KalmanParams = KalmanParams(),
           std_scale: np.ndarray | None = None, hold_sizes: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Correct N states with their N matched boxes ``(N, 5)`` (row i with row i); returns new means, covs.

    ``std_scale`` ``(N, 5)``: factors on each box's measurement std, in the state's reading (component 2 the
    track's length, 3 its beam, whichever side the box calls long); a large factor (:data:`UNMEASURED`) makes
    a component carry no information, as for the size of a box that the image border cut and the tracker
    completed from the track (:mod:`.border`).  None: 1.  ``hold_sizes`` ``(N, 2)`` bool: the rates of these
    sizes (length, beam, in the state's reading before the update) are set to 0, so that an unmeasured size is
    held rather than extrapolated."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, NDIM)
    if len(mean) == 0:
        return mean.copy(), cov.copy()
    z_pred, S = project(mean, cov, p, std_scale)
    std = np.sqrt(np.diagonal(S, axis1=1, axis2=2))
    z = align(z_pred, boxes, std)
    y = z - z_pred
    PHt = cov[:, :, :NDIM]                                   # (N, 10, 5)
    K = np.linalg.solve(S, PHt.transpose(0, 2, 1)).transpose(0, 2, 1)  # (N, 10, 5); S symmetric
    new_mean = mean + np.einsum("nij,nj->ni", K, y)
    new_cov = cov - K @ PHt.transpose(0, 2, 1)               # K S K^T = K PHt^T since K = PHt S^-1
    new_cov = 0.5 * (new_cov + new_cov.transpose(0, 2, 1))
    new_mean[:, 4] = wrap_angle(new_mean[:, 4])
    if hold_sizes is not None:
        new_mean[:, 7:9] = np.where(np.asarray(hold_sizes, bool).reshape(-1, 2), 0.0, new_mean[:, 7:9])
    return _fix_long_side(new_mean, new_cov)


def position_nis(mean: np.ndarray, cov: np.ndarray, boxes: np.ndarray, p: KalmanParams = KalmanParams()
                 ) -> np.ndarray:
    """Normalised innovation squared of the centre ``(N,)`` for N states and their N matched boxes (2 dof,
    mean 2 when the filter's noise model is right)."""
    z_pred, S = project(mean, cov, p)
    dx, dy = (np.asarray(boxes, np.float64).reshape(-1, NDIM)[:, :2] - z_pred[:, :2]).T
    return quadratic_2x2(S, dx, dy)


def adapt_noise_scale(scale: np.ndarray, nis: np.ndarray, rate: float = 0.1, max_scale: float = 100.0
                      ) -> np.ndarray:
    """Covariance matching: grow a track's process-noise scale while its centre innovations are larger than
    the filter expects (NIS above 2, e.g. a jittering drone seen through imperfect motion compensation) and
    shrink it back towards 1 when they are not.  ``scale`` ``(N,)`` >= 1, ``nis`` ``(N,)`` from
    :func:`position_nis`; multiplicative step ``(nis / 2) ** rate``, each step clipped to [0.5, 2].
    """
    step = np.clip(np.maximum(np.asarray(nis, np.float64), 1e-6) / 2.0, 0.5 ** (1 / rate), 2.0 ** (1 / rate))
    return np.clip(np.asarray(scale, np.float64) * step ** rate, 1.0, max_scale)


_SWAP = np.arange(2 * NDIM)
_SWAP[[2, 3, 7, 8]] = [3, 2, 8, 7]


def _fix_long_side(mean: np.ndarray, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Swap ``length``/``beam`` (and their rates, and the covariance rows) where ``length < beam``."""
    flip = mean[:, 2] < mean[:, 3]
    if not flip.any():
        return mean, cov
    mean, cov = mean.copy(), cov.copy()
    mean[flip] = mean[flip][:, _SWAP]
    mean[flip, 4] = wrap_angle(mean[flip, 4] + _HALF_PI)
    cov[flip] = cov[flip][:, _SWAP][:, :, _SWAP]
    return mean, cov


__all__ = ["KalmanParams", "CHI2_95_5", "CHI2_95_2", "UNMEASURED", "CENTRE_VELOCITY", "BOX_SHAPE", "box_stds", "wrap_angle",
           "measurement_std", "initiate", "process_noise", "transition", "predict", "project", "align", "gating_distance", "update",
           "position_nis", "adapt_noise_scale", "quadratic_2x2", "with_velocity_variance"]
