"""Kalman filter on oriented boxes: prediction, update, wrapping, long-side swap, gating, vectorisation."""

import numpy as np
import pytest
from scipy.stats import chi2

from harborwatch.track import kalman as kf

P = kf.KalmanParams()


def test_gate_is_chi2_95_for_five_dims():
    assert kf.CHI2_95_5 == pytest.approx(chi2.ppf(0.95, 5))
    assert kf.CHI2_95_5 == pytest.approx(11.0705, abs=1e-3)


def test_predict_moves_by_velocity_times_seconds():
    m, c = kf.initiate(np.array([[100.0, 50.0, 80.0, 20.0, 0.0]]), P)
    m[0, 5:7] = [10.0, -4.0]
    m2, c2 = kf.predict(m, c, 0.5, P)
    assert m2[0, :2] == pytest.approx([105.0, 48.0])
    assert np.all(np.linalg.eigvalsh(c2[0]) > 0)
    assert np.trace(c2[0]) > np.trace(c[0])  # uncertainty grows


def test_predict_zero_or_negative_dt_changes_nothing():
    m, c = kf.initiate(np.array([[100.0, 50.0, 80.0, 20.0, 0.0]]), P)
    m[0, 5] = 10.0
    for dt in (0.0, -1.0):
        m2, c2 = kf.predict(m, c, dt, P)
        np.testing.assert_allclose(m2, m)
        np.testing.assert_allclose(c2, c)


def test_process_noise_scales_with_dt_and_box_size():
    m, _ = kf.initiate(np.array([[0, 0, 50.0, 10.0, 0.0], [0, 0, 500.0, 100.0, 0.0]]), P)
    q1 = kf.process_noise(m, 0.1, P)
    q2 = kf.process_noise(m, 0.2, P)
    assert q2[0, 5, 5] == pytest.approx(2 * q1[0, 5, 5])        # velocity variance ~ dt
    assert q2[0, 0, 0] == pytest.approx(8 * q1[0, 0, 0])        # position variance ~ dt^3
    assert q1[1, 5, 5] > q1[0, 5, 5]                             # bigger box, bigger noise (px)


def test_filter_converges_to_true_velocity_from_timestamps():
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.02, 0.05, 150))  # irregular frame times
    v = np.array([12.0, -7.0])
    m, c = kf.initiate(np.array([[0.0, 0.0, 100.0, 25.0, -0.53]]), P)
    for k in range(1, len(t)):
        m, c = kf.predict(m, c, t[k] - t[k - 1], P)
        z = np.array([[v[0] * (t[k] - t[0]), v[1] * (t[k] - t[0]), 100.0, 25.0, -0.53]])
        z[:, :2] += rng.normal(0, 0.5, 2)
        m, c = kf.update(m, c, z, P)
    sigma = np.sqrt(np.diag(c[0])[5:7])
    assert np.all(np.abs(m[0, 5:7] - v) < 3 * sigma)   # the error is within the filter's own uncertainty
    assert np.all(sigma < 0.1 * np.hypot(*v))


def test_angle_innovation_wraps_pi_periodically():
    # state at +89 deg, measurement at -89 deg: the same axis 2 deg away, not 178 deg
    a = np.radians(89.0)
    m, c = kf.initiate(np.array([[0, 0, 100.0, 20.0, a]]), P)
    m2, _ = kf.update(m, c, np.array([[0, 0, 100.0, 20.0, -a]]), P)
    d = kf.wrap_angle(m2[0, 4] - np.pi / 2)
    assert abs(d) < np.radians(1.01)
    d2 = kf.gating_distance(m, c, np.array([[0, 0, 100.0, 20.0, -a]]), P)
    assert d2[0, 0] < kf.CHI2_95_5


def test_flipped_length_beam_measurement_is_aligned():
    # a nearly square box read with its sides swapped and angle turned by pi/2 is the same box
    m, c = kf.initiate(np.array([[0, 0, 40.0, 36.0, 0.2]]), P)
    # true sides 37 along the axis at 0.2 rad and 39 across it: normalised, that reads (39, 37, 0.2 + pi/2)
    z = np.array([[0, 0, 39.0, 37.0, kf.wrap_angle(0.2 + np.pi / 2)]])
    z_alt = np.array([[0, 0, 37.0, 39.0, 0.2]])
    d_flip = kf.gating_distance(m, c, z, P)[0, 0]
    d_same = kf.gating_distance(m, c, z_alt, P)[0, 0]
    assert d_flip == pytest.approx(d_same, rel=1e-6)
    m2, c2 = kf.update(m, c, z, P)
    m3, c3 = kf.update(m, c, z_alt, P)   # the same box read without the flip
    np.testing.assert_allclose(m2, m3, atol=1e-9)
    np.testing.assert_allclose(c2, c3, atol=1e-9)
    assert m2[0, 2] >= m2[0, 3]


def test_state_keeps_long_side_as_length():
    m, c = kf.initiate(np.array([[0, 0, 30.0, 29.0, 0.1]]), P)
    m[0, 7] = -5.0   # length shrinking, beam fixed: after 1 s length < beam
    m2, c2 = kf.predict(m, c, 1.0, P)
    assert m2[0, 2] >= m2[0, 3]
    assert m2[0, 2] == pytest.approx(29.0)
    assert m2[0, 3] == pytest.approx(25.0)
    assert kf.wrap_angle(m2[0, 4] - (0.1 + np.pi / 2)) == pytest.approx(0.0, abs=1e-9)
    assert np.allclose(c2, c2.transpose(0, 2, 1))


def test_vectorised_matches_one_by_one():
    rng = np.random.default_rng(3)
    boxes = np.column_stack([rng.uniform(0, 500, 6), rng.uniform(0, 500, 6), rng.uniform(40, 200, 6),
                             rng.uniform(8, 30, 6), rng.uniform(-1.5, 1.5, 6)])
    m, c = kf.initiate(boxes, P)
    m[:, 5:7] = rng.normal(0, 10, (6, 2))
    dts = rng.uniform(0.01, 0.2, 6)
    mp, cp = kf.predict(m, c, dts, P)
    z = boxes + rng.normal(0, 1, boxes.shape) * [1, 1, 1, 1, 0.01]
    mu, cu = kf.update(mp, cp, z, P)
    d2 = kf.gating_distance(mp, cp, z, P)
    for i in range(6):
        mi, ci = kf.predict(m[i:i + 1], c[i:i + 1], dts[i], P)
        np.testing.assert_allclose(mi, mp[i:i + 1])
        mui, cui = kf.update(mi, ci, z[i:i + 1], P)
        np.testing.assert_allclose(mui, mu[i:i + 1], atol=1e-9)
        np.testing.assert_allclose(cui, cu[i:i + 1], atol=1e-9)
        assert kf.gating_distance(mi, ci, z, P)[0] == pytest.approx(d2[i])
    assert d2.shape == (6, 6)
    assert np.all(np.diag(d2) < np.delete(d2, np.arange(0, 36, 7)).reshape(6, 5).min(axis=1))


def test_gating_distance_is_chi2_distributed():
    # innovations drawn from the innovation covariance fall inside the 95 % gate about 95 % of the time
    rng = np.random.default_rng(7)
    m, c = kf.initiate(np.array([[100.0, 100.0, 120.0, 30.0, 0.4]]), P)
    zp, S = kf.project(m, c, P)
    z = zp + rng.multivariate_normal(np.zeros(5), S[0], 4000)
    d2 = kf.gating_distance(m, c, z, P)[0]
    assert np.mean(d2 <= kf.CHI2_95_5) == pytest.approx(0.95, abs=0.015)


def test_empty_inputs():
    m, c = kf.initiate(np.zeros((0, 5)), P)
    assert m.shape == (0, 10) and c.shape == (0, 10, 10)
    assert kf.predict(m, c, 0.1, P)[0].shape == (0, 10)
    assert kf.gating_distance(m, c, np.zeros((3, 5)), P).shape == (0, 3)


def test_process_noise_scale_multiplies_centre_only():
    m, _ = kf.initiate(np.array([[0, 0, 50.0, 10.0, 0.0]]), P)
    q1 = kf.process_noise(m, 0.1, P)
    q4 = kf.process_noise(m, 0.1, P, q_scale=np.array([4.0]))
    assert q4[0, 0, 0] == pytest.approx(4 * q1[0, 0, 0]) and q4[0, 5, 5] == pytest.approx(4 * q1[0, 5, 5])
    assert q4[0, 2, 2] == pytest.approx(q1[0, 2, 2]) and q4[0, 4, 4] == pytest.approx(q1[0, 4, 4])


def test_adaptive_scale_grows_on_large_innovations_and_relaxes():
    s = np.ones(2)
    for _ in range(30):
        s = kf.adapt_noise_scale(s, np.array([20.0, 1.0]))
    assert s[0] > 5.0 and s[1] == 1.0
    for _ in range(200):
        s = kf.adapt_noise_scale(s, np.array([1.0, 1.0]))
    assert s[0] < 1.5
    assert np.all(kf.adapt_noise_scale(np.ones(1), np.array([1e9]), max_scale=3.0) <= 3.0)


def test_position_nis_mean_is_two_when_model_is_right():
    rng = np.random.default_rng(1)
    m, c = kf.initiate(np.tile([[100.0, 100.0, 120.0, 30.0, 0.4]], (3000, 1)), P)
    zp, S = kf.project(m, c, P)
    z = zp + np.stack([rng.multivariate_normal(np.zeros(5), S[0]) for _ in range(3000)])
    assert np.mean(kf.position_nis(m, c, z, P)) == pytest.approx(2.0, rel=0.1)


def _random_states(n, seed):
    rng = np.random.default_rng(seed)
    boxes = np.column_stack([rng.uniform(0, 800, n), rng.uniform(0, 800, n), rng.uniform(20, 300, n),
                             rng.uniform(5, 40, n), rng.uniform(-1.5, 1.5, n)])
    m, c = kf.initiate(boxes, P)
    m[:, 5:7] = rng.normal(0, 20, (n, 2))
    m, c = kf.predict(m, c, rng.uniform(0.03, 2.0, n), P)     # correlated position / velocity blocks
    return rng, boxes, m, c


def test_predict_covariance_is_f_p_ft_plus_q():
    # predict applies F P F^T by blocks; it must equal the textbook product with the transition matrices
    rng, _, m, c = _random_states(12, 11)
    dts = rng.uniform(0.0, 1.5, 12)
    q_scale = rng.uniform(1, 5, 12)
    _, cp = kf.predict(m, c, dts, P, q_scale)
    F = kf.transition(dts, 12)
    expect = F @ c @ F.transpose(0, 2, 1) + kf.process_noise(m, dts, P, q_scale)
    np.testing.assert_allclose(cp, expect, rtol=1e-12, atol=1e-9)


def test_update_covariance_is_the_textbook_form():
    rng, boxes, m, c = _random_states(12, 12)
    z = boxes + rng.normal(0, 2, boxes.shape) * [1, 1, 1, 1, 0.01]
    _, cu = kf.update(m, c, z, P)
    _, S = kf.project(m, c, P)
    PHt = c[:, :, :5]
    K = PHt @ np.linalg.inv(S)
    np.testing.assert_allclose(cu, c - K @ S @ K.transpose(0, 2, 1), rtol=1e-9, atol=1e-9)


def test_position_nis_is_the_centre_mahalanobis_distance():
    rng, boxes, m, c = _random_states(12, 13)
    z = boxes + rng.normal(0, 5, boxes.shape)
    zp, S = kf.project(m, c, P)
    y = z[:, :2] - zp[:, :2]
    expect = np.einsum("ni,nij,nj->n", y, np.linalg.inv(S[:, :2, :2]), y)
    np.testing.assert_allclose(kf.position_nis(m, c, z, P), expect, rtol=1e-10)
    np.testing.assert_allclose(np.diag(kf.gating_distance(m, c, z, P, only_position=True)), expect, rtol=1e-10)


def test_gated_distance_is_exact_inside_the_gate_and_inf_outside():
    # tracks spread over the frame and boxes near some of them: the gated call computes only the pairs whose
    # centre alone passes, yet every pair within the gate has the full distance and none is lost
    rng, boxes, m, c = _random_states(40, 14)
    z = np.concatenate([boxes[:25] + rng.normal(0, 3, (25, 5)) * [1, 1, 1, 1, 0.02],
                        rng.uniform(0, 800, (15, 5)) * [1, 1, 0.3, 0.05, 0.002]])
    full = kf.gating_distance(m, c, z, P)
    gated = kf.gating_distance(m, c, z, P, threshold=kf.CHI2_95_5)
    inside = full <= kf.CHI2_95_5
    assert 20 <= inside.sum() < inside.size / 4          # the case exercises both sides
    np.testing.assert_array_equal(gated <= kf.CHI2_95_5, inside)
    np.testing.assert_allclose(gated[inside], full[inside], rtol=1e-12)
    assert np.all(np.isinf(gated[~inside]) | (gated[~inside] == full[~inside]))
