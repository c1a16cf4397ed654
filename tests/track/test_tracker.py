"""Tracker: life cycle (confirm, coast, delete in seconds), id stability, appearance, output fields."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

import harborwatch as hw
from harborwatch.track import Tracker, TrackerParams

_spec = importlib.util.spec_from_file_location("track_helpers", Path(__file__).with_name("helpers.py"))
helpers = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(helpers)


def det(boxes, emb=None, scores=None, classes=None):
    boxes = np.asarray(boxes, float).reshape(-1, 5)
    n = len(boxes)
    return hw.Detections(boxes=boxes, scores=np.full(n, 0.9) if scores is None else scores,
                         classes=np.zeros(n, int) if classes is None else classes, embeddings=emb)


def test_hw_tracker_is_ours():
    assert hw.Tracker is Tracker


def test_confirmation_after_n_init_hits():
    trk = Tracker(n_init=3)
    out = [trk.update(det([[100 + k, 50, 80, 20, 0]]), k * 0.1) for k in range(4)]
    assert [len(o) for o in out] == [0, 0, 1, 1]
    assert out[2].status.tolist() == ["confirmed"] and out[2].ids.tolist() == [1]
    tentative = Tracker(n_init=3, report_tentative=True).update(det([[0, 0, 10, 3, 0]]), 0.0)
    assert tentative.status.tolist() == ["tentative"]


def test_tentative_track_deleted_on_first_miss():
    trk = Tracker(n_init=3)
    trk.update(det([[100, 50, 80, 20, 0]]), 0.0)
    trk.update(det([[101, 50, 80, 20, 0]]), 0.1)
    trk.update(hw.Detections.empty(), 0.2)
    assert len(trk) == 0
    trk.update(det([[103, 50, 80, 20, 0]]), 0.3)
    assert trk.ids.tolist() == [2]


def test_tentative_max_age_lets_a_tentative_track_outlive_short_gaps():
    """With ``tentative_max_age_s`` a tentative track survives gaps up to that long (in seconds, not frames),
    is confirmed after ``n_init`` hits with gaps between them, and dies once unseen longer; at 0 (the default)
    it dies at its first miss, as before."""
    def run(times, seen, **kw):
        trk = Tracker(n_init=3, report_tentative=True, **kw)
        outs = [trk.update(det([[100 + 10 * t, 50, 80, 20, 0]]) if s else hw.Detections.empty(), t)
                for t, s in zip(times, seen)]
        return trk, outs

    times = [k / 30 for k in range(8)]
    seen = [1, 0, 0, 1, 0, 1, 1, 1]                       # hits at frames 0, 3, 5: gaps of 2 and 1 frames
    trk, outs = run(times, seen, tentative_max_age_s=0.1)
    assert [o.status.tolist() for o in outs[:5]] == [["tentative"]] * 5
    assert outs[5].status.tolist() == ["confirmed"] and outs[5].ids.tolist() == [1]
    assert outs[5].boxes[0, 0] == pytest.approx(100 + 10 * times[5], abs=0.5)
    _, outs = run(times, seen)                            # default: a new tentative track at every gap
    assert [o.ids.tolist() for o in outs] == [[1], [], [], [2], [], [3], [3], [3]]
    assert outs[7].status.tolist() == ["confirmed"]
    # the same frames at 10 fps: the 2-frame gap is 0.3 s, longer than 0.1 s, so the first track dies
    trk, outs = run([k / 10 for k in range(8)], seen, tentative_max_age_s=0.1)
    assert outs[1].ids.tolist() == [1] and outs[2].ids.tolist() == [] and len(outs[3]) == 1
    assert outs[3].ids.tolist() == [2] and outs[7].status.tolist() == ["confirmed"]
    # repeated timestamps (a duplicated frame) do not age it
    trk, outs = run([0.0, 0.0, 0.0, 0.2, 0.2], [1, 0, 0, 0, 0], tentative_max_age_s=0.1)
    assert [o.ids.tolist() for o in outs] == [[1], [1], [1], [], []]


@pytest.mark.parametrize("value", [-0.1, float("nan"), float("inf"), 5.0, True, "0.2"])
def test_bad_tentative_max_age_is_a_value_error(value):
    with pytest.raises(ValueError, match="tentative_max_age_s"):
        Tracker(tentative_max_age_s=value, max_age_s=3.0)


def test_confirm_first_frame_confirms_only_the_first_frames_detections_at_min_score():
    """``confirm_first_frame``: the detections of the first update at ``min_score`` or above start confirmed
    tracks (ByteTrack's rule); those under it, and every later birth, still need ``n_init`` hits; off (the
    default), the first frame's tracks are tentative like any other."""
    first = det([[100, 50, 80, 20, 0], [300, 50, 80, 20, 0], [500, 50, 80, 20, 0]],
                scores=np.array([0.9, 0.75, 0.9]))
    later = det([[101, 50, 80, 20, 0], [301, 50, 80, 20, 0], [501, 50, 80, 20, 0], [700, 300, 60, 15, 1.0]],
                scores=np.array([0.9, 0.9, 0.9, 0.9]))
    trk = Tracker(n_init=3, min_score=0.8, low_score=0.7, low_n_init=5, confirm_first_frame=True,
                  report_tentative=True)
    o0, o1 = trk.update(first, 0.0), trk.update(later, 1 / 30)
    by_x = lambda o: {int(round(x / 100)): st for x, st in zip(o.boxes[:, 0], o.status.tolist())}
    assert by_x(o0) == {1: "confirmed", 3: "tentative", 5: "confirmed"}
    assert by_x(o1) == {1: "confirmed", 3: "tentative", 5: "confirmed", 7: "tentative"}
    assert sorted(o1.ids.tolist()) == [1, 2, 3, 4]
    off = Tracker(n_init=3, min_score=0.8).update(first, 0.0)
    assert len(off) == 0
    empty_first = Tracker(n_init=3, confirm_first_frame=True)
    empty_first.update(hw.Detections.empty(), 0.0)
    assert len(empty_first.update(first, 1 / 30)) == 0        # the first frame had nothing: no exemption later


def test_coasting_and_deletion_after_max_age_seconds():
    trk = Tracker(n_init=1, max_age_s=1.0, report_lost_s=0.5)
    for k in range(10):
        trk.update(det([[100 + 3 * k, 50, 80, 20, 0]]), k / 10)
    # no detections for a while: reported as lost for 0.5 s, kept until 1.0 s, then deleted
    o = trk.update(hw.Detections.empty(), 1.2)
    assert o.status.tolist() == ["lost"] and o.scores[0] != o.scores[0]   # NaN score while coasting
    assert o.boxes[0, 0] == pytest.approx(100 + 3 * 9 + 30 * 0.3, abs=1.0)  # predicted on at 30 px/s
    assert len(trk.update(hw.Detections.empty(), 1.5)) == 0 and len(trk) == 1
    trk.update(hw.Detections.empty(), 1.91)
    assert len(trk) == 0


def test_max_age_is_seconds_not_frames():
    # at 100 fps, 50 missed frames are 0.5 s: under max_age_s = 1 the track must survive and come back
    trk = Tracker(n_init=1, max_age_s=1.0)
    t = 0.0
    for k in range(20):
        trk.update(det([[100 + 0.2 * k, 50, 80, 20, 0]]), t)
        t += 0.01
    for _ in range(50):
        trk.update(hw.Detections.empty(), t)
        t += 0.01
    o = trk.update(det([[100 + 0.2 * 70, 50, 80, 20, 0]]), t)
    assert o.ids.tolist() == [1] and o.status.tolist() == ["confirmed"]


def test_ids_stable_on_noisy_cv_vessels():
    truth = helpers.cv_truth(n=8, seconds=4.0, seed=2)
    from harborwatch.track.noise import detections_from_truth

    trk = Tracker()
    per_truth: dict[int, set] = {}
    for f, t, d in detections_from_truth(truth, seed=3):
        o = trk.update(d, t)
        g = truth[truth.frame == f]
        for i, j in helpers.match_to_truth(o, g):
            per_truth.setdefault(int(g["id"].iloc[j]), set()).add(int(o.ids[i]))
    assert len(per_truth) == 8
    assert all(len(v) == 1 for v in per_truth.values())       # no id switches
    assert len(set().union(*per_truth.values())) == 8        # one id per vessel


def test_crossing_vessels_keep_ids_through_a_gap():
    # two vessels cross; both missing for 0.5 s around the crossing; motion alone keeps their ids
    trk = Tracker(n_init=2, max_age_s=2.0)
    ids_a, ids_b = set(), set()
    for k in range(60):
        t = k / 20
        a = [200 + 40 * t, 300, 100, 25, 0.0]
        b = [320, 180 + 40 * t, 100, 25, -np.pi / 2]
        boxes = [] if 1.25 <= t <= 1.75 else [a, b]
        o = trk.update(det(boxes), t)
        if boxes and len(o) == 2:
            for i in range(2):
                (ids_a if abs(o.boxes[i, 4]) < 0.5 else ids_b).add(int(o.ids[i]))
    assert len(ids_a) == 1 and len(ids_b) == 1 and ids_a != ids_b


def test_appearance_decides_between_equal_motion_candidates():
    # two new tracks (velocity still unknown, so both detections lie inside both gates after 0.5 s)
    # come back with their places swapped: the embeddings bring each id back to its vessel, while
    # motion alone keeps ids by position
    rng = np.random.default_rng(0)
    e = rng.normal(size=(2, 128)).astype(np.float32)
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    swapped = det([[140, 100, 60, 20, 0], [100, 100, 60, 20, 0]], emb=e[[0, 1]])
    for emb, expect_swap in ((e, True), (None, False)):
        trk = Tracker(n_init=1, max_age_s=5.0, lambda_motion=0.0)
        o = trk.update(det([[100, 100, 60, 20, 0], [140, 100, 60, 20, 0]], emb=emb), 0.0)
        first = dict(zip(o.boxes[:, 0].round().tolist(), o.ids.tolist()))
        trk.update(hw.Detections.empty(), 0.25)
        o = trk.update(swapped if emb is not None else det(swapped.boxes), 0.5)
        now = dict(zip(np.round(swapped.boxes[:, 0]).tolist(), [None, None]))
        for i in range(len(o)):
            now[float(np.round(o.boxes[i, 0]))] = int(o.ids[i])
        if expect_swap:
            assert now[140.0] == first[100.0] and now[100.0] == first[140.0]
        else:
            assert now[140.0] == first[140.0] and now[100.0] == first[100.0]


def test_works_without_embeddings_and_with_them():
    rng = np.random.default_rng(1)
    e = rng.normal(size=(1, 128)).astype(np.float32)
    e /= np.linalg.norm(e)
    for emb in (None, e):
        trk = Tracker(n_init=2)
        for k in range(5):
            o = trk.update(det([[100 + k, 50, 80, 20, 0]], emb=emb), k * 0.1)
        assert o.ids.tolist() == [1]


def test_output_fields_shapes_units():
    trk = Tracker(n_init=1)
    for k in range(40):
        o = trk.update(det([[100 + 1.5 * k, 50 - 0.5 * k, 80, 20, -0.3], [400, 400, 50, 10, 0.2]],
                           classes=np.array([2, 3])), k / 15)
    assert o.boxes.shape == (2, 5) and o.velocities.shape == (2, 2) and o.covariances.shape == (2, 2, 2)
    moving = int(np.argmin(o.boxes[:, 0]))
    assert o.velocities[moving] == pytest.approx([22.5, -7.5], abs=0.5)      # px/s from timestamps
    assert o.headings[moving] == pytest.approx(np.arctan2(-7.5, 22.5), abs=0.02)
    assert np.isnan(o.headings[1 - moving])                                 # stationary: unknown heading
    assert o.classes.tolist() == [2, 3] or o.classes[moving] == 2
    assert np.all(np.linalg.eigvalsh(o.covariances) > 0)
    assert set(o.status) == {"confirmed"}
    # centre and velocity together: symmetric, positive definite, the velocity block is ``covariances``
    sc = o.state_covariances
    assert sc.shape == (2, 4, 4) and np.allclose(sc, sc.transpose(0, 2, 1))
    assert np.all(np.linalg.eigvalsh(sc) > 0)
    rows = trk.covs[:, [0, 1, 5, 6]][:, :, [0, 1, 5, 6]]            # no camera motion: the filter's own blocks
    order = [int(np.flatnonzero(trk.ids == i)[0]) for i in o.ids]
    np.testing.assert_array_equal(sc, rows[order])
    assert np.all(sc[:, 0, 0] > 0) and np.all(sc[:, 0, 2] > 0)     # a centre error comes with a velocity error
    # the boxes' length, beam and angle std: the filter's own, px, px, rad
    std = np.sqrt(trk.covs[:, [2, 3, 4], [2, 3, 4]])[order]
    assert o.box_stds.shape == (2, 3) and np.all(o.box_stds > 0)
    np.testing.assert_array_equal(o.box_stds, std)


def test_state_covariances_follow_the_camera_transform():
    """With the image an anisotropic, rotated, sheared copy of the reference frame (an affine map A: image <-
    reference), centres, velocities and their joint covariance map by A's linear part L: v -> L v,
    S -> blockdiag(L, L) S blockdiag(L, L)^T (not L^T, not one block only)."""
    trk = Tracker(n_init=1)
    for k in range(20):
        o = trk.update(det([[100 + 2.0 * k, 50 + 0.5 * k, 80, 20, 0.1]]), k / 10)
    c, s = np.cos(0.4), np.sin(0.4)
    L = np.array([[c, -s], [s, c]]) @ np.array([[1.3, 0.2], [0.0, 0.7]])
    A = np.eye(3)
    A[:2, :2], A[:2, 2] = L, [15.0, -4.0]
    trk._ref_from_cur = np.linalg.inv(A)
    o2 = trk._output()
    T = np.zeros((4, 4))
    T[:2, :2] = T[2:, 2:] = L
    np.testing.assert_allclose(o2.state_covariances[0], T @ o.state_covariances[0] @ T.T, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(o2.velocities[0], L @ o.velocities[0], rtol=1e-9)
    np.testing.assert_allclose(o2.covariances[0], L @ o.covariances[0] @ L.T, rtol=1e-9, atol=1e-12)
    # sizes' std scale with the map's area scale, the angle's does not
    k = np.sqrt(abs(np.linalg.det(L)))
    np.testing.assert_allclose(o2.box_stds[0], o.box_stds[0] * np.array([k, k, 1.0]), rtol=1e-9)
    assert trk.update(None, 2.0).state_covariances.shape[1:] == (4, 4)


def test_params_object_and_overrides():
    trk = Tracker(TrackerParams(n_init=5), max_age_s=7.0)
    assert trk.params.n_init == 5 and trk.params.max_age_s == 7.0
    with pytest.raises(TypeError):
        Tracker(no_such_param=1)


def test_adaptive_noise_follows_a_jittering_view_and_stays_low_on_a_steady_one():
    rng = np.random.default_rng(4)
    scales = {}
    for jitter in (0.0, 1.5):
        trk = Tracker(n_init=1)
        offset = np.zeros(2)
        for k in range(90):
            offset += rng.normal(0, jitter, 2) if jitter else 0.0     # random-walk camera shake, px
            box = [200 + 1.0 * k + offset[0], 100 + offset[1], 80, 20, 0.0]
            o = trk.update(det([box]), k / 30)
        assert o.ids.tolist() == [1]                                   # followed throughout
        scales[jitter] = float(trk.q_scale[0])
    assert scales[0.0] < 1.5 and scales[1.5] > 5.0


def test_duplicate_track_is_merged_into_the_older_identity():
    # a vessel's track drifts off while a fresh track takes its detections: the original id survives
    trk = Tracker(n_init=2, max_age_s=5.0)
    for k in range(10):
        trk.update(det([[100 + 2 * k, 50, 80, 20, 0.0]]), k / 10)
    trk.means[0, 1] += 12.0          # the state drifts across the beam: IoU with the detections falls
    trk.means[0, 6] = 0.0
    for k in range(10, 16):
        o = trk.update(det([[100 + 2 * k, 50, 80, 20, 0.0]]), k / 10)
    assert o.ids.tolist() == [1] and len(trk) == 1
    assert o.boxes[0, 1] == pytest.approx(50.0, abs=1.0)


def test_long_coasting_track_that_reaches_a_moored_vessel_gives_it_no_velocity():
    """A moored boat (track 1) and clutter on a pier (track 2, confirmed, then gone and coasting with a wide
    gate).  One frame the boat's box turns a little too far for its own tight gate but not for the clutter's:
    the clutter's track takes the detection and track 1 coasts on top of it.  The merge keeps id 1 and its
    velocity (about 0); taking the clutter track's state would give the moored boat its jump across as a
    velocity (a false course)."""
    trk = Tracker(n_init=3, max_age_s=5.0, adaptive_noise=False)
    boat = [300.0, 300.0, 34.0, 10.0, 1.2]
    for k in range(60):
        boxes = [boat] + ([[420.0, 230.0, 34.0, 10.0, 1.25]] if 10 <= k < 20 else [])
        trk.update(det(boxes), k / 30)
    assert sorted(trk.ids.tolist()) == [1, 2]
    two = int(np.flatnonzero(trk.ids == 2)[0])
    for i, v in ((0, 5), (1, 6)):                  # as after 1.5 s of coasting at a 30 px/s velocity std
        trk.covs[two, [i, i, v, v], [i, v, i, v]] = [45.0 ** 2, 30.0 * 45.0, 30.0 * 45.0, 30.0 ** 2]
    turned = [300.3, 300.4, 34.0, 10.0, 1.2 + 0.12]                # outside track 1's gate, inside track 2's
    o = trk.update(det([turned]), 60 / 30)
    assert trk.warnings["merged"] == 1
    for k in range(61, 75):
        o = trk.update(det([boat]), k / 30)
    assert o.ids.tolist() == [1]
    assert np.hypot(*o.velocities[0]) < 3.0                          # px/s: still moored
    assert o.boxes[0, :2] == pytest.approx(boat[:2], abs=0.5)


def test_track_that_left_the_view_is_not_reported_as_lost():
    """A vessel sails out at the right edge (image 200 x 100 px): while its coasting box still overlaps the
    image it is reported as lost; once the box lies wholly beyond the edge it is not (the vessel left the
    view), but the track lives on for ``max_age_s``.  ``report_out_of_view=True`` reports it all the
    ``report_lost_s``."""
    def run(**kw):
        trk = Tracker(n_init=2, max_age_s=5.0, report_lost_s=2.0, border_px=None, **kw)
        seen = []
        for k in range(40):
            cx = 120 + 4.0 * k                   # 120 px/s at 30 fps: seen up to frame 19, wholly out from 25
            boxes = [[cx, 50, 40, 10, 0.0]] if cx < 200 else []
            o = trk.update(det(boxes), k / 30, image_size=(200, 100))
            seen.append((cx, o.status.tolist()))
        return trk, seen

    trk, seen = run()
    lost = [cx for cx, st in seen if st == ["lost"]]
    assert lost and min(lost) >= 200 and max(lost) < 220 + 1e-9      # reported while part of it is in view
    assert all(st == [] for cx, st in seen if cx > 224)              # not once wholly beyond (cx - 20 > 199.5)
    assert trk.ids.tolist() == [1]                                   # still kept
    _, seen = run(report_out_of_view=True)
    assert [st for cx, st in seen if cx > 224] and all(st == ["lost"] for cx, st in seen if cx > 224)


def test_implausibly_fast_object_is_never_confirmed():
    # a bird crossing close to the lens: 90 px long, 900 px/s = 10 lengths/s; a vessel beside it is fine
    trk = Tracker(n_init=3)
    seen = set()
    for k in range(12):
        t = k / 30
        o = trk.update(det([[100 + 900 * t, 300, 90, 45, 0.0], [500, 100 + 30 * t, 90, 20, 1.5]]), t)
        seen |= set(o.ids.tolist())
    assert seen == {2}
    assert trk.warnings["implausible_speed"] >= 1


def test_import_track_does_not_load_onnxruntime():
    import subprocess
    import sys

    code = ("import sys, harborwatch.track as t; t.Tracker(); "
            "assert 'onnxruntime' not in sys.modules, 'loaded'; "
            "assert callable(t.smooth) and callable(t.noisy_detections)")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_low_score_stage_keeps_a_confirmed_track_but_starts_none():
    """ByteTrack's second stage (``low_score``): a confirmed vessel whose score dips under ``min_score``
    stays matched (status confirmed, updated, same id); a low-score detection elsewhere starts no track, a
    high-score one does; off (the default), the dip is a miss.  The clutter comes first in every frame and a
    new vessel appears mid-way, so the rows of the two stages are mixed."""
    def run(**kw):
        trk = Tracker(n_init=2, min_score=0.8, report_tentative=True, **kw)
        outs = []
        for k in range(12):
            s = 0.9 if k < 4 or k >= 10 else 0.6          # frames 4-9: the vessel scores under the threshold
            boxes = [[400, 300, 40, 12, 0.5], [100 + 5 * k, 50, 80, 20, 0]]   # first: clutter at 0.6
            scores = [0.6, s]
            if k >= 6:                                     # a second vessel, well scored, from frame 6
                boxes.append([700, 500 - 4 * k, 60, 15, 1.2])
                scores.append(0.95)
            outs.append(trk.update(det(boxes, scores=np.array(scores)), k / 10))
        return trk, outs

    trk, outs = run(low_score=0.5)
    assert all(o.ids.tolist()[:1] == [1] and o.status.tolist()[0] == "confirmed" for o in outs[2:])
    o = outs[9]
    assert o.ids.tolist() == [1, 2] and o.status.tolist() == ["confirmed", "confirmed"]
    assert o.scores[0] == pytest.approx(0.6) and o.scores[1] == pytest.approx(0.95)
    assert o.boxes[0, 0] == pytest.approx(145, abs=1.0)          # the dipping vessel follows its detection
    assert o.boxes[1, 1] == pytest.approx(500 - 36, abs=1.0)
    assert len(trk) == 2                                         # the clutter never became a track
    trk_off, outs_off = run()
    assert outs_off[5].status.tolist() == ["lost"]                # without the stage: coasting
    # a low-score detection far from the track is not taken by the second stage
    trk = Tracker(n_init=1, min_score=0.8, low_score=0.5)
    trk.update(det([[100, 50, 80, 20, 0]]), 0.0)
    o = trk.update(det([[300, 50, 80, 20, 0]], scores=np.array([0.6])), 0.1)
    assert o.status.tolist() == ["lost"] and len(trk) == 1


def test_low_n_init_lets_a_persistent_low_score_vessel_start_a_track():
    """With ``low_n_init``, a vessel that scores under ``min_score`` in every frame (but above ``low_score``) is
    tracked once it has been seen in ``low_n_init`` consecutive frames; a low-score detection that flickers
    (every other frame) never is; a well-scored vessel is still confirmed after ``n_init`` hits; without
    ``low_n_init`` the low-score vessel is never tracked."""
    def run(**kw):
        trk = Tracker(n_init=3, min_score=0.85, low_score=0.7, report_tentative=True, **kw)
        outs = []
        for k in range(16):
            boxes = [[100 + 3 * k, 50, 80, 20, 0]]       # the low-score vessel, 0.78 in every frame
            scores = [0.78]
            if k % 2 == 0:                                # a flickering low-score false positive
                boxes.append([600, 400, 30, 10, 1.0])
                scores.append(0.8)
            if k >= 4:                                    # a well-scored vessel from frame 4
                boxes.append([400, 300 + 2 * k, 60, 15, 1.2])
                scores.append(0.95)
            outs.append(trk.update(det(boxes, scores=np.array(scores)), k / 30))
        return trk, outs

    trk, outs = run(low_n_init=8)
    status = lambda o, i: dict(zip(o.ids.tolist(), o.status.tolist())).get(i)
    assert [status(o, 1) for o in outs[:8]] == ["tentative"] * 7 + ["confirmed"]    # the 8th hit confirms
    assert all(status(o, 1) == "confirmed" for o in outs[8:])
    assert outs[-1].boxes[0, 0] == pytest.approx(100 + 3 * 15, abs=1.0)
    well = [i for i in outs[-1].ids.tolist() if outs[-1].boxes[outs[-1].ids.tolist().index(i), 0] == pytest.approx(400, abs=2)]
    assert len(well) == 1 and status(outs[6], well[0]) == "confirmed"          # 3 high hits: frames 4, 5, 6
    assert status(outs[5], well[0]) == "tentative"
    confirmed = {i for o in outs for i, s in zip(o.ids.tolist(), o.status.tolist()) if s == "confirmed"}
    assert confirmed == {1, well[0]}                                            # the flicker never
    _, off = run()
    assert all(np.allclose(o.boxes[:, 0], 400, atol=2) for o in off)           # only the well-scored one
    assert len(off[-1]) == 1
    # a track mixing both: two high hits, then low ones, is confirmed at low_n_init hits in all
    trk = Tracker(n_init=3, min_score=0.85, low_score=0.7, low_n_init=5, report_tentative=True)
    sts = [trk.update(det([[100 + 3 * k, 50, 80, 20, 0]], scores=np.array([0.9 if k < 2 else 0.75])),
                      k / 30).status.tolist() for k in range(6)]
    assert sts == [["tentative"]] * 4 + [["confirmed"]] * 2


@pytest.mark.parametrize("kw", [{"low_n_init": 5}, {"low_score": 0.5, "low_n_init": 2},
                                {"low_score": 0.5, "low_n_init": True}, {"low_score": 0.5, "low_n_init": 6.5}])
def test_bad_low_n_init_settings_are_value_errors(kw):
    with pytest.raises(ValueError, match="low_n_init"):
        Tracker(n_init=3, min_score=0.8, **kw)


@pytest.mark.parametrize("kw", [{"low_score": 0.9, "min_score": 0.8}, {"low_score": float("nan")},
                                {"low_score": 0.1, "min_score": 0.5, "low_iou_distance": 0.0}])
def test_bad_low_score_settings_are_value_errors(kw):
    with pytest.raises(ValueError, match="low_score"):
        Tracker(**kw)
