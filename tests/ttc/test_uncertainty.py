"""TTC interval and contact probability from velocity covariances."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from harborwatch.ttc import ttc_matrix, ttc_pairs
from harborwatch.ttc.uncertainty import sqrtm_psd, standard_samples, ttc_interval


def _scene():
    boxes = np.array([[0, 0, 40, 10, 0], [200, 5, 30, 8, np.pi], [100, -150, 50, 12, np.pi / 2],
                      [-300, 300, 20, 6, 0.3]], float)
    vel = np.array([[5.0, 0], [-15.0, 0], [0, 10.0], [0.5, 0.2]])
    return boxes, vel


def test_zero_covariance_gives_exact_ttc():
    boxes, vel = _scene()
    lo, hi, p = ttc_interval(boxes, vel, np.zeros((4, 2, 2)), horizon_s=60)
    t = ttc_matrix(boxes, vel, horizon_s=60)
    np.testing.assert_array_equal(lo, t)
    np.testing.assert_array_equal(hi, t)
    np.testing.assert_array_equal(p, np.where(np.isfinite(t), 1.0, 0.0) * (1 - np.eye(4)))
    for m in (lo, hi, p):
        np.testing.assert_array_equal(m, m.T)


def test_percentiles_match_independent_monte_carlo():
    boxes, vel = _scene()
    cov = np.array([np.diag([1.0, 0.5]), [[2.0, 0.7], [0.7, 1.0]], np.diag([0.3, 3.0]), np.eye(2)])
    pairs = np.array([[0, 1], [0, 2], [1, 2]])
    lo, hi, p = ttc_interval(boxes, vel, cov, pairs=pairs, horizon_s=60, n_samples=4000, seed=1)
    rng = np.random.default_rng(99)
    for k, (a, b) in enumerate(pairs):
        m = 40000
        va = vel[a] + rng.multivariate_normal(np.zeros(2), cov[a], m)
        vb = vel[b] + rng.multivariate_normal(np.zeros(2), cov[b], m)
        t = ttc_pairs(np.repeat(boxes[a:a + 1], m, 0), np.repeat(boxes[b:b + 1], m, 0), va, vb, 60.0)
        assert p[k] == pytest.approx(np.isfinite(t).mean(), abs=0.03)
        ts = np.sort(t)
        ref_lo, ref_hi = ts[int(0.05 * m)], ts[int(0.95 * m)]
        if np.isfinite(ref_lo):
            assert lo[k] == pytest.approx(ref_lo, rel=0.03)
        if np.isfinite(ref_hi):
            assert hi[k] == pytest.approx(ref_hi, rel=0.03)
        else:
            assert np.isinf(hi[k])
    assert 0 < p.min() and (lo[np.isfinite(lo)] < hi[np.isfinite(lo)]).all()


def test_interval_widens_with_covariance_and_brackets_nominal():
    boxes, vel = _scene()
    t = ttc_matrix(boxes, vel)[0, 1]
    widths = []
    for s2 in (0.0005, 0.005, 0.02):
        lo, hi, p = ttc_interval(boxes, vel, np.tile(s2 * np.eye(2), (4, 1, 1)), pairs=[[0, 1]])
        assert lo[0] <= t <= hi[0]
        widths.append(hi[0] - lo[0])
    assert widths[0] < widths[1] < widths[2]


def test_near_miss_has_intermediate_probability():
    boxes = np.array([[0, 0, 40, 10, 0], [0, 100, 40, 10, 0]], float)
    vel = np.array([[0.0, 0], [2.3, -5.0]])  # passes 1.4 px clear of the bow
    assert np.isinf(ttc_matrix(boxes, vel)[0, 1])
    lo, hi, p = ttc_interval(boxes, vel, np.tile(0.5 * np.eye(2), (2, 1, 1)), pairs=[[0, 1]])
    assert 0.05 < p[0] < 0.95 and np.isinf(hi[0])


def test_bad_input_and_shapes():
    boxes, vel = _scene()
    cov = np.tile(np.eye(2), (4, 1, 1))
    cov[3] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lo, hi, p = ttc_interval(boxes, vel, cov, pairs=[[0, 3], [0, 1]])
        assert np.isnan([lo[0], hi[0], p[0]]).all() and np.isfinite(lo[1])
        e = ttc_interval(boxes, vel, cov, pairs=np.zeros((0, 2), int))
        assert all(x.shape == (0,) for x in e)
        m = ttc_interval(np.zeros((0, 5)), np.zeros((0, 2)), np.zeros((0, 2, 2)))
        assert all(x.shape == (0, 0) for x in m)
        lo, hi, p = ttc_interval(boxes, vel, None)
        assert lo.shape == (4, 4)
    with pytest.raises(ValueError):
        ttc_interval(boxes, vel, np.zeros((3, 2, 2)))
    # A non-PSD covariance (numerical noise) is clipped, not an error.
    r = sqrtm_psd(np.array([[1.0, 0.0], [0.0, -1e-12]]))
    assert np.isfinite(r).all() and r[1, 1] == 0
    z = standard_samples(63, seed=3)
    assert len(z) == 64 and np.allclose(z[:32], -z[32:])


# ------------------------------------------------------------------ position uncertainty (state covariances)

def _state_cov(pos_var: float, vel_cov: np.ndarray, n: int) -> np.ndarray:
    s = np.zeros((n, 4, 4))
    s[:, 0, 0] = s[:, 1, 1] = pos_var
    s[:, 2:, 2:] = vel_cov
    return s


def test_position_uncertainty_alone_gives_gap_over_closing_speed():
    """Head-on, 100 px of gap closing at 20 px/s (TTC 5 s), exact velocities, each centre 1 px std along the
    line: the gap's std is sqrt(2) px, so the TTC's is sqrt(2) / 20 s and the 5-95 % interval 2 x 1.645 times
    that wide (up to the 256 samples' quantile error)."""
    boxes = np.array([[0, 0, 40, 10, 0], [140, 0, 40, 10, 0]], float)
    vel = np.array([[10.0, 0], [-10.0, 0]])
    s = _state_cov(1.0, np.zeros((2, 2)), 2)
    lo, hi, p = ttc_interval(boxes, vel, None, pairs=[[0, 1]], n_samples=256, state_covariances=s)
    assert lo[0] < 5.0 < hi[0] and p[0] == 1.0
    assert hi[0] - lo[0] == pytest.approx(2 * 1.645 * np.sqrt(2) / 20, rel=0.15)
    lo0, hi0, _ = ttc_interval(boxes, vel, np.zeros((2, 2, 2)), pairs=[[0, 1]])   # velocities alone: no width
    assert lo0[0] == hi0[0] == pytest.approx(5.0)


def test_state_interval_is_calibrated_against_draws_from_its_covariance():
    """Truth drawn from the covariance the interval is given (centres and velocities, correlated): about 90 %
    of the true TTCs fall inside the 5-95 % interval, and about 5 % below it."""
    boxes = np.array([[0, 0, 40, 10, 0], [160, 30, 30, 8, 2.0]], float)
    vel = np.array([[8.0, 0.0], [-10.0, -2.5]])
    a = np.array([[4.0, 0.5, 0.6, 0.0], [0.5, 3.0, 0.0, 0.4], [0.6, 0.0, 0.25, 0.02], [0.0, 0.4, 0.02, 0.2]])
    s = np.stack([a, 0.5 * a])
    lo, hi, _ = ttc_interval(boxes, vel, None, pairs=[[0, 1]], n_samples=4000, state_covariances=s)
    assert np.isfinite(lo[0]) and np.isfinite(hi[0])
    rng = np.random.default_rng(5)
    m = 20000
    xa, xb = rng.multivariate_normal(np.zeros(4), s[0], m), rng.multivariate_normal(np.zeros(4), s[1], m)
    ba, bb = np.repeat(boxes[:1], m, 0), np.repeat(boxes[1:], m, 0)
    ba[:, :2] += xa[:, :2]
    bb[:, :2] += xb[:, :2]
    t = ttc_pairs(ba, bb, vel[0] + xa[:, 2:], vel[1] + xb[:, 2:], 60.0)
    inside = np.mean((t >= lo[0]) & (t <= hi[0]))
    assert inside == pytest.approx(0.90, abs=0.03)
    assert np.mean(t < lo[0]) == pytest.approx(0.05, abs=0.02)


def test_state_covariances_shape_and_bad_rows():
    boxes, vel = _scene()
    s = _state_cov(1.0, np.eye(2), 4)
    with pytest.raises(ValueError, match="state_covariances"):
        ttc_interval(boxes, vel, None, state_covariances=s[:, :2, :2])
    s[3, 0, 0] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lo, hi, p = ttc_interval(boxes, vel, None, pairs=[[0, 3], [0, 1]], state_covariances=s)
    assert np.isnan([lo[0], hi[0], p[0]]).all() and np.isfinite(lo[1])
    # a zero position block with the same velocity block: the velocities-only interval, up to the samples
    v_only = ttc_interval(boxes, vel, np.tile(0.02 * np.eye(2), (4, 1, 1)), pairs=[[0, 1]], n_samples=2000)
    s0 = _state_cov(0.0, 0.02 * np.eye(2), 4)
    with_s = ttc_interval(boxes, vel, None, pairs=[[0, 1]], n_samples=2000, state_covariances=s0)
    np.testing.assert_allclose(np.concatenate(with_s), np.concatenate(v_only), rtol=0.02)


def _head_on_pair():
    """Two 40 x 10 px boxes 100 px apart (centres), closing at 10 px/s: contact at 6 s less the touch tolerance."""
    boxes = np.array([[0, 0, 40, 10, 0], [100, 0, 40, 10, np.pi]], float)
    vel = np.array([[5.0, 0], [-5.0, 0]])
    return boxes, vel, ttc_matrix(boxes, vel)[0, 1]


def test_zero_shape_stds_change_nothing():
    """Shape samples have their own draws: with zero stds the interval is the exact-shape one (also with
    centre and velocity uncertainty, whose samples must not move)."""
    boxes, vel = _scene()
    s = np.tile(np.diag([0.5, 0.5, 0.2, 0.2]), (4, 1, 1))
    a = ttc_interval(boxes, vel, None, horizon_s=60, state_covariances=s)
    b = ttc_interval(boxes, vel, None, horizon_s=60, state_covariances=s, shape_stds=np.zeros((4, 3)))
    for x, y in zip(a, b):
        np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12)


def test_size_uncertainty_widens_a_head_on_interval_by_gap_std_over_closing_speed():
    """Lengths with std 2 px each move the contact gap by (dL_i + dL_j) / 2, std sqrt(2) px: the 5-95 %
    interval is +-1.645 x sqrt(2) / 10 s about the exact TTC.  The beam does not limit a head-on contact."""
    boxes, vel, t = _head_on_pair()
    zero = np.zeros((2, 2, 2))
    lo0, hi0, _ = ttc_interval(boxes, vel, zero, pairs=[[0, 1]], n_samples=4000)
    assert lo0[0] == pytest.approx(t) and hi0[0] == pytest.approx(t)
    lo, hi, p = ttc_interval(boxes, vel, zero, pairs=[[0, 1]], n_samples=4000,
                             shape_stds=np.array([[2.0, 0.0, 0.0], [2.0, 0.0, 0.0]]))
    half = 1.645 * np.sqrt(2) / 10
    assert t - lo[0] == pytest.approx(half, rel=0.05) and hi[0] - t == pytest.approx(half, rel=0.05)
    assert p[0] == 1.0
    lo_b, hi_b, _ = ttc_interval(boxes, vel, zero, pairs=[[0, 1]], n_samples=4000,
                                 shape_stds=np.array([[2.0, 1.5, 0.0], [2.0, 1.5, 0.0]]))
    np.testing.assert_allclose([lo_b[0], hi_b[0]], [lo[0], hi[0]], rtol=1e-9)


def test_angle_uncertainty_turns_boxes_that_then_reach_further():
    """A turned box reaches further along the approach (L/2 cos d + B/2 |sin d| > L/2 for small d), so angle
    uncertainty alone moves the interval's low end earlier and never its high end later."""
    boxes, vel, t = _head_on_pair()
    lo, hi, _ = ttc_interval(boxes, vel, np.zeros((2, 2, 2)), pairs=[[0, 1]], n_samples=1000,
                             shape_stds=np.array([[0.0, 0.0, 0.05], [0.0, 0.0, 0.05]]))
    assert lo[0] < t - 0.01 and hi[0] <= t + 1e-9


def test_shape_stds_shape_and_bad_values():
    boxes, vel = _scene()
    with pytest.raises(ValueError, match="shape_stds"):
        ttc_interval(boxes, vel, None, shape_stds=np.zeros((4, 2)))
    bad = np.full((4, 3), np.nan)      # unknown stds count as exact shapes, never an error
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        a = ttc_interval(boxes, vel, np.tile(np.eye(2), (4, 1, 1)), pairs=[[0, 1]], shape_stds=bad)
    b = ttc_interval(boxes, vel, np.tile(np.eye(2), (4, 1, 1)), pairs=[[0, 1]])
    np.testing.assert_allclose(np.array(a), np.array(b), rtol=1e-12)
