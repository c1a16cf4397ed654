"""CPA (TCPA, DCPA) and COLREGs encounter classification."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from harborwatch.ttc import cpa
from harborwatch.ttc.cpa import (CROSSING, HEAD_ON, NONE, OVERTAKING, cpa_pairs, encounter_type, give_way,
                                 relative_bearing)


def test_cpa_against_dense_sampling():
    rng = np.random.default_rng(0)
    n = 40
    p = rng.uniform(-500, 500, (n, 2)) + 1e5
    v = rng.normal(0, 10, (n, 2))
    tcpa, dcpa = cpa(p, v)
    np.testing.assert_array_equal(tcpa, tcpa.T)
    np.testing.assert_array_equal(dcpa, dcpa.T)
    i, j = np.triu_indices(n, 1)
    ts = np.linspace(-200, 200, 400001)
    inside = np.abs(tcpa[i, j]) < 190
    assert inside.sum() > 60
    for a, b in zip(i[inside][:60], j[inside][:60]):
        d = np.linalg.norm((p[b] - p[a])[None] + (v[b] - v[a])[None] * ts[:, None], axis=1)
        k = d.argmin()
        assert tcpa[a, b] == pytest.approx(ts[k], abs=2e-3)
        assert dcpa[a, b] == pytest.approx(d[k], abs=1e-3)


def test_cpa_conventions():
    p = np.array([[0.0, 0], [100, 0], [0, 50], [np.nan, 0]])
    v = np.array([[1.0, 0], [1.0, 0], [1.0, 2.0], [0, 0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tcpa, dcpa = cpa(p, v)
        assert cpa(np.zeros((0, 2)), np.zeros((0, 2)))[0].shape == (0, 0)
    assert np.isnan(tcpa[0, 1]) and dcpa[0, 1] == 100.0  # same velocity: undefined TCPA, constant distance
    assert tcpa[0, 2] < 0  # moving apart: CPA passed
    assert np.isnan(tcpa[3]).all() and np.isnan(dcpa[3]).all()
    assert np.isnan(np.diag(tcpa)).all() and (np.diag(dcpa)[:3] == 0).all()
    t, d = cpa_pairs([[0, 0]], [[100, 10]], [[0, 0]], [[-10, 0]])
    assert t[0] == pytest.approx(10.0) and d[0] == pytest.approx(10.0)
    with pytest.raises(ValueError):
        cpa(np.zeros((2, 2)), np.zeros((3, 2)))


def test_relative_bearing_is_clockwise_on_screen():
    p = np.array([[0.0, 0], [10, 0], [0, 10], [-10, 0], [0, -10]])
    beta = relative_bearing(p, np.zeros(5))[0]
    np.testing.assert_allclose(beta[1:], [0, 90, 180, 270], atol=1e-12)
    # Heading +y (down on screen): the vessel at +x is on its port side.
    assert relative_bearing(p, np.full(5, np.pi / 2))[0, 1] == pytest.approx(270.0)


def _rot(p, h, a):
    c, s = np.cos(a), np.sin(a)
    return p @ np.array([[c, -s], [s, c]]).T, h + a


@pytest.mark.parametrize("turn", [0.0, 0.9, -2.3])
def test_encounter_types(turn):
    # 0 heading +x; 1 ahead, reciprocal: head-on; 2 ahead at 40 deg starboard going up: crossing;
    # 3 astern of 0, same heading: overtaking; 4 astern of 0 heading away: stern to stern.
    p = np.array([[0.0, 0], [200, 2], [100, 84], [-80, 1], [-100, 0]])
    h = np.array([0.0, np.pi + 0.02, -np.pi / 2, 0.03, np.pi])
    p, h = _rot(p, h, turn)
    kind = encounter_type(p, h)
    np.testing.assert_array_equal(kind, kind.T)
    assert kind[0, 1] == HEAD_ON and kind[0, 2] == CROSSING and kind[0, 3] == OVERTAKING and kind[0, 4] == NONE
    assert kind[0, 0] == NONE
    gw = give_way(p, h)
    assert gw[0, 1] and gw[1, 0]  # head-on: both alter
    assert gw[0, 2] and not gw[2, 0]  # 2 is on 0's starboard bow
    assert gw[3, 0] and not gw[0, 3]  # 3 overtakes 0
    # Not quite reciprocal (10 deg): crossing, not head-on.
    h2 = h.copy()
    h2[1] += np.radians(10)
    assert encounter_type(p, h2)[0, 1] == CROSSING


def test_encounter_bad_input():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        kind = encounter_type(np.array([[0.0, 0], [np.nan, 1], [5, 5]]), np.array([0.0, 0.0, np.nan]))
    assert (kind == NONE).all()
    assert encounter_type(np.zeros((0, 2)), np.zeros(0)).shape == (0, 0)
