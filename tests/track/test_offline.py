"""Offline RTS smoothing: lower velocity error than the online filter, against truth."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

import harborwatch as hw
from harborwatch.track import Tracker
from harborwatch.track import kalman as kf
from harborwatch.track.noise import NoiseModel, detections_from_truth
from harborwatch.track.offline import rts_smooth, smooth, smoothed_tracks

_spec = importlib.util.spec_from_file_location("track_helpers", Path(__file__).with_name("helpers.py"))
helpers = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(helpers)


# The smoother's gain depends on how much the online filter already averages: with a filter that follows
# manoeuvres (high process noise, the pre-2026-12-17 default) it removes about half the velocity error; with
# the default low process noise (no image here, so the uncompensated 1 px/s^2 floor applies) about a third.
@pytest.mark.parametrize("kalman, ratio", [(kf.KalmanParams(accel_rel=0.005, accel_px=1.0), 0.6),
                                           (kf.KalmanParams(), 0.75)])
def test_rts_reduces_velocity_error_vs_truth(kalman, ratio):
    truth = helpers.cv_truth(n=8, seconds=3.0, fps=30.0, seed=21)
    trk = Tracker(offline=True, kalman=kalman)
    online: dict[int, list] = {}
    frames = detections_from_truth(truth, seed=2, model=NoiseModel(clutter_rate=0.0))
    for f, t, d in frames:
        o = trk.update(d, t)
        for i in range(len(o)):
            online.setdefault(int(o.ids[i]), []).append((t, o.boxes[i], o.velocities[i]))
    smoothed = smoothed_tracks(trk)
    assert set(online) <= set(smoothed)
    err_on, err_off = [], []
    for tid, rows in online.items():
        s = smoothed[tid]
        for t, box, v in rows:
            g = truth[np.isclose(truth.time, t)]
            j = np.argmin(np.hypot(g.cx - box[0], g.cy - box[1]))
            gv = g[["vx", "vy"]].to_numpy(float)[j]
            k = int(np.argmin(np.abs(s["time"] - t)))
            err_on.append(np.hypot(*(v - gv)))
            err_off.append(np.hypot(*(s["velocities"][k] - gv)))
    err_on, err_off = np.array(err_on), np.array(err_off)
    print(f"median velocity error online {np.median(err_on):.3f} px/s, smoothed {np.median(err_off):.3f} px/s")
    assert np.median(err_off) < ratio * np.median(err_on), (np.median(err_off), np.median(err_on))
    assert np.mean(err_off) < np.mean(err_on)
    # the smoothed joint covariance (no camera motion here: the smoothed state's own blocks): symmetric,
    # positive definite, and
    # smoothing is no less certain than filtering (the last state, which both share, excepted)
    s = smoothed[next(iter(online))]
    sc = s["state_covariances"]
    assert sc.shape == (len(s["time"]), 4, 4) and np.allclose(sc, sc.transpose(0, 2, 1))
    assert np.all(np.linalg.eigvalsh(sc) > 0)
    np.testing.assert_allclose(sc, s["covs"][:, [0, 1, 5, 6]][:, :, [0, 1, 5, 6]])
    filt = np.asarray(trk.history[next(iter(online))]["cov"])[:, [0, 1, 5, 6]][:, :, [0, 1, 5, 6]]
    assert np.all(np.trace(sc[:-1], axis1=1, axis2=2) <= np.trace(filt[:-1], axis1=1, axis2=2) + 1e-9)
    # the boxes' length, beam and angle std: the smoothed state's own, no larger than the filter's
    filt_shape = np.sqrt(np.asarray(trk.history[next(iter(online))]["cov"])[:, [2, 3, 4], [2, 3, 4]])
    np.testing.assert_allclose(s["box_stds"], np.sqrt(s["covs"][:, [2, 3, 4], [2, 3, 4]]))
    assert np.all(s["box_stds"] <= filt_shape + 1e-9)


def test_rts_on_a_single_state_and_shapes():
    m, c = kf.initiate(np.array([[0.0, 0, 50, 10, 0]]))
    sm, sc = rts_smooth(np.array([0.0]), m, c)
    np.testing.assert_allclose(sm, m)
    trk = Tracker(n_init=1)
    with pytest.raises(ValueError, match="offline"):
        smoothed_tracks(trk)


def test_rts_handles_angle_wrap():
    # a vessel whose axis sits at +-90 degrees: the smoothed angle must not average +89 and -89 to 0
    trk = Tracker(offline=True, n_init=1)
    rng = np.random.default_rng(0)
    for k in range(30):
        a = np.pi / 2 - 0.002 + rng.normal(0, 0.01)
        box = [100.0, 100.0 + 2 * k, 80.0, 20.0, float(kf.wrap_angle(a))]
        trk.update(hw.Detections(boxes=[box], scores=[0.9], classes=[0]), k / 10)
    s = smoothed_tracks(trk)[1]
    assert np.all(np.abs(np.abs(s["boxes"][:, 4]) - np.pi / 2) < 0.05)
    assert s["velocities"][5:, 1] == pytest.approx(20.0, abs=1.0)


def _turning_track(speed: float, turn_deg: float, turn_s: float, seconds: float = 16.0, fps: float = 30.0,
                   seed: int = 3):
    """A 120 x 25 px vessel on a straight leg for 4 s, then turning ``turn_deg`` at a constant rate over
    ``turn_s`` s, then straight again, detected every frame with 1 px of centre noise: the tracker's history
    and the true velocities."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * fps)) / fps
    head = np.radians(turn_deg) * np.clip((t - 4.0) / turn_s, 0.0, 1.0)
    v = speed * np.stack([np.cos(head), np.sin(head)], axis=1)
    pos = np.cumsum(v / fps, axis=0) + [100.0, 100.0]
    trk = Tracker(offline=True, n_init=1)
    for k in range(len(t)):
        box = [pos[k, 0] + rng.normal(0, 1.0), pos[k, 1] + rng.normal(0, 1.0), 120.0 + rng.normal(0, 1.0),
               25.0 + rng.normal(0, 0.5), float(kf.wrap_angle(head[k] + rng.normal(0, 0.01)))]
        trk.update(hw.Detections(boxes=[box], scores=[0.9], classes=[0]), float(t[k]))
    return trk, t, v


@pytest.mark.parametrize("speed, turn_deg, turn_s", [(30.0, 45.0, 9.0), (60.0, 90.0, 3.0)])
def test_the_smoother_follows_a_turn_the_filter_s_process_noise_would_straighten(speed, turn_deg, turn_s):
    """The online filter's low process noise, kept as it is, makes the smoother draw a turning vessel's
    velocity from its whole track; with the noise estimated from the track (process_noise_scales) it follows
    the turn.  Measured, median / 90th percentile velocity error after the first second, px/s: a gentle turn
    (45 deg in 9 s at 30 px/s, 2.6 px/s^2) online 1.56 / 2.32, smoothed 0.22 / 0.38, smoothed with the
    filter's own noise (its adaptive scale, recorded) 6.89 / 11.67; a sharp one (90 deg in 3 s at 60 px/s,
    31 px/s^2) 0.51 / 11.81, 0.42 / 5.58 and 0.30 / 58.09."""
    trk, t, v = _turning_track(speed, turn_deg, turn_s)
    h = trk.history[1]
    late = t > 1.0
    err = {}
    for name, vel in (("online", np.asarray(h["mean"])[:, 5:7]), ("smoothed", smooth(h)["velocities"]),
                      ("as filtered", smooth(h, adapt=False)["velocities"])):
        e = np.hypot(*(vel - v).T)[late]
        err[name] = (np.median(e), np.percentile(e, 90))
    print({k: tuple(round(float(x), 2) for x in e) for k, e in err.items()})
    assert err["smoothed"][0] < err["online"][0] and err["smoothed"][1] < 0.6 * err["online"][1]
    assert err["as filtered"][1] > 4.0 * err["smoothed"][1]          # what the estimated noise is for
    assert np.max(smooth(h)["q_scale"]) > 10.0                         # the turn got the noise it needed


def test_the_history_keeps_the_filter_s_adaptive_noise_scale():
    trk, _, _ = _turning_track(60.0, 90.0, 3.0)
    h = trk.history[1]
    q = np.asarray(h["q_scale"])
    assert len(q) == len(h["time"]) and q.min() >= 1.0 and q.max() > 10.0     # the filter opened up in the turn
    np.testing.assert_allclose(smooth(h, adapt=False)["q_scale"], q)          # and the smoother can keep it
    # without the adaptive scale the history records ones
    plain = Tracker(offline=True, n_init=1, adaptive_noise=False)
    for k in range(5):
        plain.update(hw.Detections(boxes=[[10.0 + k, 5.0, 40.0, 10.0, 0.0]], scores=[1.0], classes=[0]), k / 10)
    assert plain.history[1]["q_scale"] == [1.0] * 5


def _state(times, boxes, velocities):
    n = len(times)
    return {"time": np.asarray(times, float), "boxes": np.asarray(boxes, float),
            "velocities": np.asarray(velocities, float), "covariances": np.tile(np.eye(2), (n, 1, 1)),
            "state_covariances": np.tile(np.eye(4), (n, 1, 1)), "box_stds": np.ones((n, 3))}


def _frame(ids, boxes, headings=None):
    n = len(ids)
    return hw.Tracks(ids=np.asarray(ids), boxes=np.asarray(boxes, float), velocities=np.zeros((n, 2)),
                     scores=np.full(n, 0.9), headings=headings)


def test_smoothed_frame_replaces_the_states_and_refuses_what_it_lacks():
    from harborwatch.track.offline import smoothed_frame

    s = _state([0.0, 0.1], [[1.5, 0.1, 31.0, 8.5, 0.01], [2.5, 0.2, 31.0, 8.5, 0.02]], [[10.0, 1.0], [10.0, 1.0]])
    online = _frame([7], [[2.0, 0.0, 30.0, 8.0, 0.0]], headings=np.array([0.0]))
    out = smoothed_frame(online, 0.1, {7: s})
    np.testing.assert_allclose(out.boxes, s["boxes"][1:])
    np.testing.assert_allclose(out.velocities, s["velocities"][1:])
    assert out.headings[0] == pytest.approx(np.arctan2(1.0, 10.0))      # re-read from the smoothed velocity
    assert out.scores.tolist() == [0.9] and online.boxes[0, 0] == 2.0     # a copy
    with pytest.raises(KeyError, match="track 7"):
        smoothed_frame(online, 0.1, {})
    with pytest.raises(KeyError, match="no smoothed state"):
        smoothed_frame(online, 0.3, {7: s})


def test_smoothed_frame_finds_times_read_back_rounded():
    from harborwatch.track.offline import smoothed_frame

    times = np.arange(5) / 15.0
    s = _state(times, np.column_stack([np.arange(5.0), np.full(5, 0.0), np.full(5, 30.0), np.full(5, 8.0),
                                        np.zeros(5)]), np.zeros((5, 2)))
    online = _frame([1], [[0.0, 0.0, 30.0, 8.0, 0.0]])
    assert [smoothed_frame(online, round(t, 9), {1: s}).boxes[0, 0] for t in times] == [0.0, 1.0, 2.0, 3.0, 4.0]
    one = {k: v[:1] for k, v in s.items()}
    assert smoothed_frame(online, 0.0, {1: one}).boxes[0, 0] == 0.0


def test_smoothed_frame_survives_time_going_back_and_repeating():
    # a dropped-and-replayed stretch: the caller's time goes back 0.3 s, then one frame repeats; the filter's
    # clock never goes back, the output carries the caller's time, and every frame gets a smoothed state
    from harborwatch.track.offline import smoothed_frame

    trk = Tracker(offline=True, n_init=1)
    times = [0.0, 0.1, 0.2, 0.3, 0.4, 0.1, 0.2, 0.2, 0.3, 0.4, 0.5]
    frames = []
    for k, t in enumerate(times):
        frames.append((t, trk.update(hw.Detections(boxes=[[10.0 + k, 5.0, 40.0, 10.0, 0.0]], scores=[1.0],
                                                   classes=[0]), t)))
    assert trk.warnings["time_backwards"] == 1 and trk.warnings["repeated_time"] == 1
    smoothed = smoothed_tracks(trk)
    out = [smoothed_frame(o, t, smoothed) for t, o in frames]
    assert sum(len(o) for o in out) == sum(len(o) for _, o in frames)
    assert all(np.isfinite(o.boxes).all() and np.isfinite(o.velocities).all() for o in out)
    np.testing.assert_allclose(smoothed[1]["source_time"], times)


def test_a_track_handed_to_another_object_is_smoothed_in_two_stretches():
    # two vessels' histories joined into one at t = 3 s, as when a track is taken over at contact: the join is
    # found, and the first vessel's states are smoothed as if its history ended there
    from harborwatch.track.offline import discontinuities

    def history(box0, vel, t0, n=90):
        trk = Tracker(offline=True, n_init=1)
        rng = np.random.default_rng(int(t0))
        for k in range(n):
            t = t0 + k / 30
            box = [box0[0] + vel[0] * (t - t0) + rng.normal(0, 1.0), box0[1] + vel[1] * (t - t0) + rng.normal(0, 1.0),
                   *box0[2:]]
            trk.update(hw.Detections(boxes=[box], scores=[0.9], classes=[0]), t)
        return trk.history[1]

    a = history([100.0, 100.0, 120.0, 25.0, 0.0], (20.0, 0.0), 0.0)
    b = history([200.0, 140.0, 220.0, 40.0, 1.2], (0.0, 0.0), 3.0)
    joined = {k: list(a[k]) + list(b[k]) for k in a}
    t, m, c = (np.asarray(joined[k], dtype=np.float64) for k in ("time", "mean", "cov"))
    cuts = discontinuities(t, m, c, q_scales=np.asarray(joined["q_scale"]))
    assert np.flatnonzero(cuts).tolist() == [89]
    alone = smooth(a)["means"]
    both = smooth(joined)["means"][:90]
    np.testing.assert_allclose(both, alone, atol=1e-3)        # (the noise estimate windows over the join)
    dragged = rts_smooth(t, m, c, q_scales=np.asarray(joined["q_scale"]))[0][:90]
    assert np.abs(dragged[60:, 2] - 120.0).max() > 5.0           # carried across, the length leaks backwards
    assert np.abs(both[:, 5] - 20.0)[30:].max() < 1.0


def test_smoothed_covariances_carry_the_recorded_drift_term():
    # the tracker records the compensation's drift variance with each step; the smoother adds it to the
    # reported velocity covariances as the online output does, and leaves its own states alone
    trk = Tracker(offline=True, n_init=1)
    for k in range(20):
        trk.update(hw.Detections(boxes=[[10.0 + 2 * k, 5.0, 40.0, 10.0, 0.0]], scores=[1.0], classes=[0]), k / 10)
    h = trk.history[1]
    assert h["drift_var"] == [0.0] * 20                 # no image: nothing compensated, nothing added
    drifting = {**h, "drift_var": list(np.linspace(0.1, 0.5, 20))}
    a, b = smooth(h), smooth(drifting)
    np.testing.assert_allclose(b["velocities"], a["velocities"])
    np.testing.assert_allclose(b["covs"], a["covs"])
    added = b["covariances"] - a["covariances"]
    np.testing.assert_allclose(added[:, 0, 0], drifting["drift_var"], rtol=1e-9)
    np.testing.assert_allclose(added[:, 1, 1], drifting["drift_var"], rtol=1e-9)
    np.testing.assert_allclose(added[:, 0, 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(b["state_covariances"][:, 2:, 2:] - a["state_covariances"][:, 2:, 2:], added)
