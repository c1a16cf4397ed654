"""TTC interval and probability of contact from the tracker's covariances.

The exact TTC of two translating boxes depends on their relative position ``r = c_j - c_i`` and relative
velocity ``w = v_j - v_i``; with independent track errors the covariance of ``(r, w)`` is ``S_i + S_j``,
the sum of the tracks' centre-and-velocity covariances (``state_covariances``, 4 x 4), or of their velocity
covariances alone (``velocity_covariances``, 2 x 2: the positions are then taken as exact).  Each pair is
evaluated at the same fixed set of ``n_samples`` standard-normal points (antithetic: z and -z, drawn once
from ``seed``), mapped through the symmetric square root of the pair's covariance: ``(r_s, w_s) = (r, w) +
sqrt(S) z_s``.  The exact TTC of every sample of every pair is one vectorised separating-axis call
(``n_pairs x n_samples`` rows).  From the samples:

* ``low``/``high``: the 5th and 95th percentiles at the samples' plotting positions (:func:`sample_quantile`:
  the order statistic ``q (S + 1)``, interpolated; ``high = inf`` when about 5 % or more of the samples never
  touch within the horizon);
* ``probability``: the fraction of samples with contact within ``horizon_s``.

So a warning can say "9.4 s (8.8-10.1), p = 0.97".  Deterministic for a given seed.

Why the positions count: near contact the TTC is the gap over the closing speed, so a centre error of
sigma px is an error of sigma / closing speed seconds whatever the velocity's accuracy; with velocity
uncertainty alone the interval narrows to nothing as the contact nears.  On all-vs-all seeds 0-4 (exact method on
truth-noise hulls, tracks >= 0.5 s old; ``python benchmarks/bench_pipeline.py --ttc-table``) the 5-95 %
interval held the true contact in 54 % of the estimates from the velocities alone, and in 84 % with the
centres' uncertainty too.  Then (``harborwatch run`` + ``harborwatch eval`` on the same scenes, 83.7 % before):
the ends at the plotting positions instead of the nearest rank, 84.8 %; the boxes' length, beam and angle
sampled too (``shape_stds``), 85.7 %; the fixed samples whitened (:func:`standard_samples`), 85.9 %.
"""

from __future__ import annotations

import numpy as np

from .exact import TOUCH_TOL_PX, _first_contact, _intervals, box_pair_axes

__all__ = ["ttc_interval", "sqrtm_psd", "standard_samples", "sample_quantile"]

_SAMPLE_CACHE: dict[tuple[int, int, int], np.ndarray] = {}


def standard_samples(n_samples: int, seed: int = 0, dim: int = 2) -> np.ndarray:
    """Fixed antithetic standard-normal points (n_samples, dim) (n_samples rounded up to even), whitened:
    their mean is exactly 0 and their second moment exactly the identity (when there are more points than
    dimensions).

    A few dozen raw draws are not: 64 points in 4 dimensions drawn at seed 0 have second-moment eigenvalues
    0.48-1.39, an interval 0.69-1.18 times as wide as it should be depending on the direction, the same for
    every pair and frame.  Whitening maps them by the inverse square root of their second moment (a linear
    map: still antithetic).

    >>> z = standard_samples(64, dim=4); z.shape, bool(np.allclose(z.mean(axis=0), 0))
    ((64, 4), True)
    >>> bool(np.allclose(z.T @ z / len(z), np.eye(4)))
    True
    """
    key = (int(n_samples), int(seed), int(dim))
    z = _SAMPLE_CACHE.get(key)
    if z is None:
        half = max(1, (int(n_samples) + 1) // 2)
        g = np.random.default_rng(seed).standard_normal((half, int(dim)))
        z = np.concatenate([g, -g], axis=0)
        if len(z) > int(dim):
            w, v = np.linalg.eigh(z.T @ z / len(z))
            z = z @ (v / np.sqrt(w)) @ v.T
        _SAMPLE_CACHE[key] = z
    return z


def sqrtm_psd(cov: np.ndarray) -> np.ndarray:
    """Symmetric square root of covariances (..., k, k); negative eigenvalues clipped to 0, non-finite -> NaN.

    >>> sqrtm_psd(np.diag([4.0, 9.0])).tolist()
    [[2.0, 0.0], [0.0, 3.0]]
    """
    c = np.asarray(cov, dtype=np.float64)
    ok = np.isfinite(c).all(axis=(-2, -1))
    c = np.where(ok[..., None, None], c, 0.0)
    c = 0.5 * (c + np.swapaxes(c, -1, -2))
    w, v = np.linalg.eigh(c)
    s = np.sqrt(np.clip(w, 0.0, None))
    out = np.einsum("...ik,...k,...jk->...ij", v, s, v)
    return np.where(ok[..., None, None], out, np.nan)


def sample_quantile(sorted_t: np.ndarray, q: float) -> np.ndarray:
    """The ``q`` quantile of each row of ascending samples ``sorted_t`` (M, S), at the plotting position
    ``q (S + 1)`` (1-based; Weibull's), linear between the two order statistics there, clamped to the first
    and last; an ``inf`` neighbour gives ``inf``.

    The probability below the ``k``-th of S samples is ``k / (S + 1)`` on average for any continuous
    distribution, so this estimate has ``q`` below it on average.  The nearest rank (``ceil(q S)``) does
    not: a 5-95 % interval of 64 samples by nearest rank holds (61 - 4) / 65 = 87.7 % on average, not 90 %.

    >>> x = np.arange(1.0, 20.0)[None]                 # 19 samples: positions 1 and 19 are the 5th and 95th
    >>> sample_quantile(x, 0.05).tolist(), sample_quantile(x, 0.95).tolist(), sample_quantile(x, 0.5).tolist()
    ([1.0], [19.0], [10.0])
    >>> sample_quantile(np.array([[1.0, 2.0, np.inf, np.inf]]), 0.5).tolist()   # position 2.5: next is inf
    [inf]
    """
    t = np.asarray(sorted_t, dtype=np.float64)
    s = t.shape[1]
    pos = float(np.clip(q * (s + 1), 1.0, float(s))) - 1.0     # 0-based
    k = int(np.floor(pos))
    frac = pos - k
    below = t[:, k]
    if frac == 0.0 or k + 1 >= s:
        return below.copy()
    above = t[:, k + 1]
    with np.errstate(invalid="ignore"):
        return np.where(np.isinf(below), below, below + frac * (above - below))


def ttc_interval(boxes, velocities, velocity_covariances, pairs=None, horizon_s: float = 60.0,
                 n_samples: int = 64, seed: int = 0, quantiles: tuple[float, float] = (0.05, 0.95),
                 touch_tol_px: float = TOUCH_TOL_PX, state_covariances=None, shape_stds=None):
    """TTC percentiles and probability of contact within the horizon under position and velocity uncertainty.

    ``boxes`` (N, 5) px/rad, ``velocities`` (N, 2) px/s, ``velocity_covariances`` (N, 2, 2) px²/s² (None:
    all zero); ``state_covariances`` (N, 4, 4) the covariance of ``(cx, cy, vx, vy)`` (px², px²/s, px²/s²),
    used instead of ``velocity_covariances`` when given, so that the centres are uncertain too (the tracker's
    ``Tracks.state_covariances``); ``shape_stds`` (N, 3) the std of each box's length, beam (px) and angle
    (rad) (the tracker's ``Tracks.box_stds``; None: exact shapes), sampled independently of the centre and
    velocity and of the other box, so that each sample's boxes are resized and turned and the pair's
    separating axes follow them (a non-finite std counts as 0); ``pairs`` (M, 2) vessel indices, or None for
    all pairs; ``horizon_s`` s (> 0;
    contacts later count as no contact); ``n_samples`` per pair (antithetic, fixed).  Returns ``(low, high, probability)``:
    (M,) arrays for given pairs, (N, N) symmetric matrices otherwise (diagonal inf, inf, 0).  Pairs with a
    non-finite box, velocity or covariance give ``(NaN, NaN, NaN)``.  A zero covariance gives the exact TTC
    as both ends and probability 0 or 1.

    >>> b = np.array([[0, 0, 10, 4, 0], [40, 0, 10, 4, 0]], float); v = np.array([[5.0, 0], [-5.0, 0]])
    >>> lo, hi, p = ttc_interval(b, v, np.tile(0.25 * np.eye(2), (2, 1, 1)), pairs=[[0, 1]])
    >>> bool(lo[0] < 3.0 < hi[0]), round(float(p[0]), 2)  # 6 % pass > 4 px abeam (0.939 by 2e5 draws)
    (True, 0.94)
    """
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
    v = np.asarray(velocities, dtype=np.float64).reshape(-1, 2)
    n = len(b)
    if len(v) != n:
        raise ValueError(f"ttc_interval: {n} boxes but {len(v)} velocities")
    if state_covariances is not None:
        cov = np.asarray(state_covariances, np.float64)
        if cov.shape != (n, 4, 4):
            raise ValueError(f"state_covariances must have shape ({n}, 4, 4), got {cov.shape}")
    else:
        cov = np.zeros((n, 2, 2)) if velocity_covariances is None else np.asarray(velocity_covariances, np.float64)
        if cov.shape != (n, 2, 2):
            raise ValueError(f"velocity_covariances must have shape ({n}, 2, 2), got {cov.shape}")
    dim = cov.shape[1]
    shape = None
    if shape_stds is not None:
        shape = np.asarray(shape_stds, np.float64)
        if shape.shape != (n, 3):
            raise ValueError(f"shape_stds must have shape ({n}, 3), got {shape.shape}")
        with np.errstate(invalid="ignore"):
            shape = np.where(np.isfinite(shape), np.abs(shape), 0.0)
    as_matrix = pairs is None
    if as_matrix:
        i, j = np.triu_indices(n, 1)
    else:
        pr = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
        i, j = pr[:, 0], pr[:, 1]
    m = len(i)
    z = standard_samples(n_samples, seed, dim)
    zs = None if shape is None else standard_samples(n_samples, seed + 1, 6)  # own draws: z stays the same
    if m:
        with np.errstate(invalid="ignore", over="ignore"):
            root = sqrtm_psd(cov[i] + cov[j])  # (M, dim, dim)
            w = v[j] - v[i]
            x = z[None] @ np.swapaxes(root, 1, 2)  # (M, S, dim): (r, w) offsets, or w offsets alone
            ws = w[:, None, :] + x[..., -2:]  # (M, S, 2)
            if shape is None:
                # The pair's axes and box sizes are shared by its samples; the axis speeds differ, and with
                # position uncertainty the centre offsets on the axes too.
                axes, delta, radius = box_pair_axes(b[i], b[j], touch_tol_px)
                axes_t = np.swapaxes(axes, 1, 2)  # (M, 2, 4)
                speed = ws @ axes_t  # (M, S, 4)
                delta_s = delta[:, None, :] + (x[..., :2] @ axes_t if dim == 4 else 0.0)
                radius_s = radius[:, None, :]
            else:
                # Each sample resizes and turns both boxes: its own axes and radii.
                s = len(z)
                bi = np.repeat(b[i][:, None, :], s, axis=1)  # (M, S, 5)
                bj = np.repeat(b[j][:, None, :], s, axis=1)
                bi[..., 2:] += shape[i][:, None, :] * zs[None, :, :3]
                bj[..., 2:] += shape[j][:, None, :] * zs[None, :, 3:]
                axes, delta, radius_s = (a.reshape((m, s) + a.shape[1:]) for a in
                                         box_pair_axes(bi.reshape(-1, 5), bj.reshape(-1, 5), touch_tol_px))
                speed = np.einsum("msk,msak->msa", ws, axes)  # (M, S, 4)
                delta_s = delta + (np.einsum("msk,msak->msa", x[..., :2], axes) if dim == 4 else 0.0)
            t_enter, t_leave, _ = _intervals(delta_s, speed, radius_s, np.hypot(ws[..., 0], ws[..., 1]))
            t = _first_contact(t_enter, t_leave, horizon_s)
            t.sort(axis=1)
            low = sample_quantile(t, quantiles[0])
            high = sample_quantile(t, quantiles[1])
            prob = np.mean(np.isfinite(t), axis=1)
            bad = ~(np.isfinite(b[i]).all(axis=1) & np.isfinite(b[j]).all(axis=1) & np.isfinite(w).all(axis=1)
                    & np.isfinite(root).all(axis=(1, 2)))
        low[bad] = high[bad] = prob[bad] = np.nan
    else:
        low = high = prob = np.zeros(0)
    if not as_matrix:
        return low, high, prob
    lo_m = np.full((n, n), np.inf)
    hi_m = np.full((n, n), np.inf)
    p_m = np.zeros((n, n))
    for mat, val in ((lo_m, low), (hi_m, high), (p_m, prob)):
        mat[i, j] = val
        mat[j, i] = val
    return lo_m, hi_m, p_m
