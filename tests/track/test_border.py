"""Vessels cut by the image border: cut ends, visible parts, completion, and the tracker keeping whole hulls."""

import cv2
import numpy as np
import pytest

import harborwatch as hw
from harborwatch.geometry import box_corners, box_from_mask, rotated_iou
from harborwatch.track import Tracker
from harborwatch.track import kalman as kf
from harborwatch.track.border import complete_cut, cut_ends, out_of_view, outside_distance, visible_part

W, H = 640, 480


def seen_box(box, size=(W, H)):
    """What a segmenting detector reports for a true box: the rotating-calipers box of its mask inside the
    image (None when fewer than 20 px are in view)."""
    mask = np.zeros((size[1], size[0]), np.uint8)
    pts = np.round(box_corners(np.asarray(box, float)) * 8).astype(np.int32)
    cv2.fillPoly(mask, [pts], 1, shift=3)
    if mask.sum() < 20:
        return None
    return box_from_mask(mask.astype(bool))[0]


def test_outside_distance_uses_pixel_edges():
    d = outside_distance(np.array([[-0.5, 10.0], [W - 0.5, 10.0], [-3.5, 10.0], [100.0, 100.0]]), (W, H))
    assert d.tolist() == [0.0, 0.0, 3.0, -100.5]


def test_cut_end_of_a_box_seen_at_the_left_edge():
    box = seen_box([10.0, 200.0, 80.0, 20.0, 0.0])        # 30 px of 80 beyond the edge
    cut = cut_ends(box[None], (W, H))[0]
    assert cut.tolist() == [[False, True], [False, False]]   # the -length end only (box angle 0: -x)


def test_rotated_vessel_leaving_through_the_top():
    truth = np.array([300.0, 10.0, 120.0, 30.0, np.deg2rad(60)])
    box = seen_box(truth)
    cut = cut_ends(box[None], (W, H))[0]
    # one end of the length axis is cut (which one depends on the box's angle reading), the sides are not
    assert cut[0].sum() == 1 and not cut[1].any()
    end = 1.0 if cut[0, 0] else -1.0
    e = np.array([np.cos(box[4]), np.sin(box[4])])
    assert (box[:2] + end * box[2] / 2 * e)[1] < box[1]    # the cut end is the one towards the top edge


def test_beam_side_on_the_edge_is_cut():
    box = seen_box([320.0, 470.0, 100.0, 40.0, 0.0])       # half its beam below the bottom edge
    cut = cut_ends(box[None], (W, H))[0]
    assert not cut[0].any() and cut[1].sum() == 1
    side = 1.0 if cut[1, 0] else -1.0                        # the cut side's normal points down (image y)
    n = np.array([-np.sin(box[4]), np.cos(box[4])])
    assert side * n[1] > 0.9


def test_boxes_inside_or_reaching_past_the_border_are_not_cut():
    boxes = np.array([[320.0, 240.0, 100.0, 20.0, 0.3],     # inside
                      [-30.0, 240.0, 100.0, 20.0, 0.0],     # the whole hull, reaching 80 px past the edge
                      [-200.0, 240.0, 100.0, 20.0, 0.0],    # wholly outside
                      [np.nan, 240.0, 100.0, 20.0, 0.0]])
    cut = cut_ends(boxes, (W, H))
    assert not cut[[0, 2, 3]].any()
    assert not cut[1].any()                                  # its ends lie outside and inside, not on the edge
    # a box touching the edge with one corner only is not cut either
    corner = np.array([[40.0, 200.0, 60.0, 20.0, np.deg2rad(30)]])
    corner[0, 0] -= box_corners(corner[0])[:, 0].min() + 0.5
    assert outside_distance(box_corners(corner[0]), (W, H)).max() == pytest.approx(0.0, abs=1e-9)
    assert not cut_ends(corner, (W, H)).any()


def test_bad_arguments():
    with pytest.raises(ValueError, match="image_size"):
        cut_ends(np.zeros((1, 5)), (0, 10))
    with pytest.raises(ValueError, match="margin"):
        cut_ends(np.zeros((1, 5)), (10, 10), margin=-1)
    with pytest.raises(ValueError, match="complete_cut"):
        complete_cut(np.zeros((2, 5)), np.zeros((1, 2)), np.zeros((2, 2, 2), bool))
    assert cut_ends(np.zeros((0, 5)), (W, H)).shape == (0, 2, 2)
    assert visible_part(np.zeros((0, 5)), (W, H))[0].shape == (0, 5)


def test_visible_part_matches_the_seen_box():
    for truth in ([10.0, 200.0, 80.0, 20.0, 0.0], [300.0, 10.0, 120.0, 30.0, np.deg2rad(60)],
                  [630.0, 470.0, 90.0, 24.0, np.deg2rad(-30)]):
        truth = np.array(truth)
        part, clipped = visible_part(truth[None], (W, H))
        assert clipped.tolist() == [True]
        seen = seen_box(truth)
        assert rotated_iou(part, seen[None])[0, 0] > 0.9
    inside = np.array([[320.0, 240.0, 100.0, 20.0, 0.3], [-300.0, 240.0, 100.0, 20.0, 0.0],
                       [np.nan, 0.0, 1.0, 1.0, 0.0]])
    part, clipped = visible_part(inside, (W, H))
    assert not clipped.any()
    np.testing.assert_array_equal(part, inside)


def test_completion_recovers_the_hull():
    for truth in ([10.0, 200.0, 80.0, 20.0, 0.0], [300.0, 10.0, 120.0, 30.0, np.deg2rad(60)],
                  [320.0, 470.0, 100.0, 40.0, 0.0]):
        truth = np.array(truth)
        seen = seen_box(truth)
        z = kf.align(truth[None], seen[None], kf.measurement_std(truth[None], kf.KalmanParams()))
        done, filled = complete_cut(z, truth[None, 2:4], cut_ends(z, (W, H)))
        assert filled.sum() == 1
        # (the mask adds 1-2 px to the beam, so the IoU stays under 1) against 0.61-0.72 for the cut boxes
        assert rotated_iou(done, truth[None])[0, 0] > 0.9 > 0.75 > rotated_iou(seen[None], truth[None])[0, 0]


def test_completion_never_shrinks_and_leaves_uncut_axes():
    box = np.array([[14.5, 40.0, 30.0, 10.0, 0.0]])
    cut = cut_ends(box, (100, 80))
    done, filled = complete_cut(box, np.array([[20.0, 30.0]]), cut)   # track shorter than the box
    np.testing.assert_array_equal(done, box)
    assert not filled.any()
    both = np.zeros((1, 2, 2), bool)
    both[0, 0] = True                                        # cut at both ends: nothing known to keep
    assert not complete_cut(box, np.array([[60.0, 10.0]]), both)[1].any()


def test_unmeasured_length_is_not_pulled_by_the_cut_box():
    p = kf.KalmanParams()
    m, P = kf.initiate(np.array([[100.0, 50.0, 80.0, 20.0, 0.0]]), p)
    z = np.array([[100.0, 50.0, 40.0, 20.0, 0.0]])            # a wrong (cut) length
    scale = np.ones((1, 5))
    scale[0, 2] = kf.UNMEASURED
    m1, P1 = kf.update(m, P, z, p, scale)
    m2, _ = kf.update(m, P, z, p)
    assert abs(m1[0, 2] - 80.0) < 0.01 < abs(m2[0, 2] - 80.0)
    assert P1[0, 2, 2] > 0.99 * P[0, 2, 2]                    # no information about the length


def _leave(border_px, speed=40.0, fps=10.0, steps=60, heading_deg=0.0):
    """A 120 x 30 px vessel crossing the right edge at ``speed`` px/s along ``heading_deg``, detected as its
    visible part."""
    trk = Tracker(n_init=2, border_px=border_px)
    out = []
    a = np.deg2rad(heading_deg)
    for k in range(steps):
        t = k / fps
        truth = np.array([480.0 + speed * t * np.cos(a), 240.0 + speed * t * np.sin(a), 120.0, 30.0, a])
        seen = seen_box(truth)
        d = hw.Detections(boxes=seen[None] if seen is not None else np.zeros((0, 5)),
                          scores=np.full(0 if seen is None else 1, 0.9), classes=np.zeros(0 if seen is None else 1, int))
        out.append((truth, trk.update(d, t, image_size=(W, H))))
    return out


def test_tracker_keeps_the_whole_hull_of_a_vessel_leaving_the_frame():
    ious, ids = [], set()
    for truth, tracks in _leave(3.0):
        vis = visible_part(truth[None], (W, H))[0][0, 2] / truth[2]
        ids.update(tracks.ids.tolist())
        if 0.2 <= vis < 0.95 and len(tracks):
            ious.append(rotated_iou(tracks.boxes[:1], truth[None])[0, 0])
    assert ids == {1}                                        # one track, no new one from the cut boxes
    assert len(ious) > 20 and min(ious) > 0.85
    # without the border handling the track shrinks with what is in view
    off = [rotated_iou(tr.boxes[:1], truth[None])[0, 0] for truth, tr in _leave(None)
           if len(tr) and 0.2 <= visible_part(truth[None], (W, H))[0][0, 2] / truth[2] < 0.5]
    assert off and max(off) < 0.6


@pytest.mark.parametrize("heading_deg", [-45.0, -30.0, -20.0, 30.0])
def test_a_vessel_leaving_at_an_angle_keeps_one_track(heading_deg):
    """The last triangle of a hull crossing the border at an angle gives a box lying along the border: it
    must move the track, not turn or shrink it (nor start a second one)."""
    ids, ious = set(), []
    for truth, tracks in _leave(6.0, heading_deg=heading_deg, steps=70):
        ids.update(tracks.ids.tolist())
        vis = visible_part(truth[None], (W, H))[0][0, 2] / truth[2]
        if 0.15 <= vis < 0.95 and len(tracks):
            ious.append(rotated_iou(tracks.boxes[:1], truth[None])[0, 0])
    assert ids == {1}
    assert len(ious) > 15 and min(ious) > 0.6 and np.median(ious) > 0.85


@pytest.mark.parametrize("heading_deg", [-20.0, -30.0, -45.0, -60.0])
def test_a_vessel_leaving_through_the_top_keeps_one_track(heading_deg):
    """Its last corner in view overlaps the prediction's visible part too little for the IoU stage; it lies
    inside the predicted whole hull, and joins that track rather than starting a new one."""
    a = np.deg2rad(heading_deg)
    trk = Tracker(n_init=2)
    ids, last = set(), None
    for k in range(150):
        t = k / 10
        truth = np.array([200.0 + 60 * t * np.cos(a), 100.0 + 60 * t * np.sin(a), 120.0, 30.0, a])
        seen = seen_box(truth)
        d = hw.Detections(boxes=np.zeros((0, 5)) if seen is None else seen[None],
                          scores=np.full(0 if seen is None else 1, 0.9), classes=np.zeros(0 if seen is None else 1, int))
        tracks = trk.update(d, t, image_size=(W, H))
        ids.update(tracks.ids.tolist())
        if seen is not None and len(tracks):
            last = rotated_iou(tracks.boxes[:1], truth[None])[0, 0]
    assert ids == {1}
    assert last > 0.85                         # still on the whole hull when its last corner is seen


def test_a_vessel_entering_grows_with_what_is_seen():
    trk = Tracker(n_init=2)
    for k in range(50):
        t = k / 10
        truth = np.array([-60.0 + 40.0 * t, 240.0, 120.0, 30.0, 0.0])
        seen = seen_box(truth)
        d = hw.Detections(boxes=np.zeros((0, 5)) if seen is None else seen[None],
                          scores=np.full(0 if seen is None else 1, 0.9), classes=np.zeros(0 if seen is None else 1, int))
        tracks = trk.update(d, t, image_size=(W, H))
    assert truth[0] - truth[2] / 2 > 0 and len(tracks) == 1  # now wholly in view
    assert tracks.boxes[0, 2] == pytest.approx(120.0, abs=4.0)
    assert rotated_iou(tracks.boxes[:1], truth[None])[0, 0] > 0.85


def _whole_hulls(border_px, truth_fn, steps=40):
    trk = Tracker(n_init=2) if border_px == "default" else Tracker(n_init=2, border_px=border_px)
    rng = np.random.default_rng(0)
    out = []
    for k in range(steps):
        truth = truth_fn(k)
        d = hw.Detections(boxes=truth + rng.normal(0, 0.5, truth.shape) * [1, 1, 1, 1, 0.01],
                          scores=np.full(len(truth), 0.9), classes=np.zeros(len(truth), int))
        out.append(trk.update(d, k / 10, image_size=(W, H)).boxes)
    return out


def test_whole_boxes_past_the_border_are_tracked_as_without_it():
    """Detections of the whole hull (as the simulated detector gives) whose end lies beyond the edge by more
    than ``border_px`` are not cut: the tracks are the same with the border handling (default) on and off."""
    def truth(k):     # ends 20 px or more past the right and the bottom edge, the other ends well inside
        return np.array([[600.0 + 8.0 * k, 240.0, 120.0, 30.0, 0.0], [300.0 + 2.0 * k, 500.0, 80.0, 20.0, 1.5708]])

    for a, b in zip(_whole_hulls("default", truth, steps=11), _whole_hulls(None, truth, steps=11)):
        np.testing.assert_array_equal(a, b)


def test_whole_box_across_the_border_changes_within_the_noise():
    """A whole-hull box whose edge runs across the border cannot be told from a cut one; it is completed only
    where it is shorter than its track, which moves it by a fraction of a px."""
    def truth(k):
        return np.array([[300.0, 5.0 - 0.5 * k, 80.0, 20.0, 0.4]])

    on, off = _whole_hulls(3.0, truth), _whole_hulls(None, truth)
    assert any(not np.array_equal(a, b) for a, b in zip(on, off))        # it is treated as cut at times
    for a, b in zip(on, off):
        assert a.shape == b.shape and (len(a) == 0 or np.abs(a - b)[:, :4].max() < 1.0)


def test_border_px_is_checked():
    with pytest.raises(ValueError, match="border_px"):
        Tracker(border_px=-1.0)
    with pytest.raises(ValueError, match="border_px"):
        Tracker(border_px=float("nan"))


def test_held_size_rate_follows_a_long_side_swap():
    """A held (unmeasured) size keeps a zero rate even when the update swaps length and beam."""
    p = kf.KalmanParams()
    m, P = kf.initiate(np.array([[100.0, 50.0, 44.0, 41.0, 0.0]]), p)
    m[0, 7], m[0, 8] = -3.0, 1.4                             # the length shrinking, the beam growing
    z = np.array([[100.0, 50.0, 44.0, 47.0, 0.0]])            # the beam measured wider than the length
    scale = np.ones((1, 5))
    scale[0, 2] = kf.UNMEASURED
    m1, _ = kf.update(m, P, z, p, scale, hold_sizes=np.array([[True, False]]))
    assert m1[0, 2] > m1[0, 3]                                # swapped back to length >= beam ...
    assert abs(m1[0, 4]) == pytest.approx(np.pi / 2, abs=1e-6)
    assert m1[0, 8] == 0.0 and m1[0, 7] != 0.0                # ... and the held size (now the beam) has rate 0


def test_image_boxes_keep_the_state_reading_under_a_stretch():
    """Under a camera transform that makes a near-square track's length the shorter side in the image, the
    completion still works on the state's length (transform_boxes alone would swap the sides)."""
    trk = Tracker()
    means = np.zeros((1, 10))
    means[0, :5] = [100.0, 100.0, 40.0, 34.0, 0.0]
    stretch = np.diag([1.0, 1.3, 1.0])                        # reference -> image: y stretched
    trk.means, trk.shapes = means, [None]
    box = trk._image_boxes(np.arange(1), stretch)[0]
    assert box[2] == pytest.approx(40.0) and box[3] == pytest.approx(34.0 * 1.3)
    assert abs(kf.wrap_angle(np.array([box[4]]))[0]) < 1e-9
    plain = hw.track.transform_boxes(means[:, :5], stretch)[0]
    assert plain[2] == pytest.approx(34.0 * 1.3)              # the plain transform reads the other side as long


def test_low_score_cut_detections_complete_the_track():
    """The second stage's detections (scores in [low_score, min_score)) are compared and completed like the
    others: a vessel whose score dips while it leaves keeps its whole hull."""
    trk = Tracker(n_init=2, min_score=0.85, low_score=0.7)
    ious = []
    for k in range(60):
        t = k / 10
        truth = np.array([480.0 + 40.0 * t, 240.0, 120.0, 30.0, 0.0])
        seen = seen_box(truth)
        if seen is None:
            continue
        cut = bool(cut_ends(seen[None], (W, H)).any())
        d = hw.Detections(boxes=seen[None], scores=np.array([0.75 if cut else 0.9]), classes=np.zeros(1, int))
        tracks = trk.update(d, t, image_size=(W, H))
        vis = visible_part(truth[None], (W, H))[0][0, 2] / truth[2]
        if cut and 0.2 <= vis < 0.95:
            assert tracks.ids.tolist() == [1]
            ious.append(rotated_iou(tracks.boxes[:1], truth[None])[0, 0])
    assert len(ious) > 20 and min(ious) > 0.85


def test_cut_ends_prefilter_changes_nothing():
    """Only boxes whose circumcircle reaches within ``margin`` of the border are examined; the result equals
    the edge rule applied to every box."""
    rng = np.random.default_rng(7)
    n = 400
    boxes = np.column_stack([rng.uniform(-40, W + 40, n), rng.uniform(-40, H + 40, n), rng.uniform(5, 150, n),
                             rng.uniform(3, 40, n), rng.uniform(-np.pi / 2, np.pi / 2, n)])
    boxes[:5, 0] = -0.5 + boxes[:5, 2] / 2                    # some ends exactly on the left edge
    boxes[:5, 4] = 0.0
    for margin in (0.0, 3.0, 6.0):
        o = outside_distance(box_corners(boxes), (W, H))[:, [[[0, 1], [2, 3]], [[0, 3], [1, 2]]]]
        on = np.abs(o) <= margin
        brute = (on[..., 0] & (o[..., 1] >= -margin)) | (on[..., 1] & (o[..., 0] >= -margin))
        got = cut_ends(boxes, (W, H), margin)
        np.testing.assert_array_equal(got, brute)
        assert got.any(axis=(1, 2)).sum() >= 5


def test_out_of_view_agrees_with_clipping():
    """Wholly outside the image, decided by separating axes, is what clipping each box by the image says
    (no area in common; touching is outside), for boxes of every angle around all four edges and corners."""
    from harborwatch.geometry import convex_intersection_area

    rng = np.random.default_rng(5)
    n, w, h = 20000, 100, 80
    b = np.column_stack([rng.uniform(-60, w + 60, n), rng.uniform(-60, h + 60, n), rng.uniform(1, 80, n),
                         rng.uniform(0.5, 30, n), rng.uniform(-2, 2, n)])
    b[:50, 4] = 0.0
    b[:50, 0] = -b[:50, 2] / 2 - 0.5 + rng.choice([0.0, 1e-3, -1e-3], 50)      # just touching, in, out
    frame = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]])
    clipped = convex_intersection_area(box_corners(b), np.broadcast_to(frame, (n, 4, 2))) <= 1e-9
    got = out_of_view(b, (w, h))
    assert 0.2 * n < clipped.sum() < 0.8 * n
    np.testing.assert_array_equal(got, clipped)
    assert not out_of_view(np.array([[np.nan, 10.0, 5.0, 2.0, 0.0]]), (w, h)).any()
