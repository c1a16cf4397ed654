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


# ---------------------------------------------------------------- masks on the border; pointed hulls leaving
def pointed_hull(box, taper=0.3):
    """The outline (5, 2) px of a hull in ``box`` whose +length end tapers to a point over ``taper`` of its
    length (a bow), its other end square."""
    cx, cy, length, beam, a = box
    u = np.array([[0.5, 0.0], [0.5 - taper, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.5 - taper, -0.5]])
    u = u * [length, beam]
    c, s = np.cos(a), np.sin(a)
    return np.column_stack([cx + u[:, 0] * c - u[:, 1] * s, cy + u[:, 0] * s + u[:, 1] * c])


def segmented(outline, size=(W, H), with_masks=True):
    """A segmenter's detection of a hull ``outline``: its mask inside the image (cropped, with origin), box
    and hull by rotating calipers; an empty Detections when fewer than 20 px are in view."""
    full = np.zeros((size[1], size[0]), np.uint8)
    cv2.fillPoly(full, [np.round(outline * 8).astype(np.int32)], 1, shift=3)
    if full.sum() < 20:
        return hw.Detections.empty()
    ys, xs = np.nonzero(full)
    crop = full[ys.min():ys.max() + 1, xs.min():xs.max() + 1].astype(bool)
    box, hull = box_from_mask(crop, (int(xs.min()), int(ys.min())))
    return hw.Detections(boxes=box[None], scores=np.array([0.9]), classes=np.zeros(1, int),
                         masks=[crop] if with_masks else None,
                         mask_origins=np.array([[xs.min(), ys.min()]]) if with_masks else None, hulls=[hull])


def test_touches_border():
    from harborwatch.track.border import touches_border

    m = np.ones((4, 6), bool)
    ring = m.copy()
    ring[:, 0] = False                                     # its first column empty: at x0 = 0 it does not touch
    got = touches_border([m, m, m, ring, None, m, m], np.array([[0, 10], [20, 0], [W - 6, 30], [0, 30], [0, 0],
                                                                [10, 10], [-3, 10]]), (W, H))
    assert got.tolist() == [True, True, True, False, False, False, True]
    assert touches_border([], np.zeros((0, 2)), (W, H)).shape == (0,)
    with pytest.raises(ValueError, match="origins"):
        touches_border([m], np.zeros((2, 2)), (W, H))
    with pytest.raises(ValueError, match="2-D"):
        touches_border([np.ones(4, bool)], np.zeros((1, 2)), (W, H))


def test_hidden_ends_of_a_prediction_leaving_at_an_angle():
    from harborwatch.track.border import hidden_ends

    a = np.deg2rad(40.0)
    box = np.array([300.0, H - 40.0, 157.0, 31.0, a])        # its +length end reaches past the bottom edge
    got = hidden_ends(box[None], (W, H))[0]
    assert got.tolist() == [[True, False], [False, False]]   # the length's + end; the beam whole (both sides seen)
    side = np.array([[320.0, H - 5.0, 100.0, 30.0, 0.0]])    # half its beam below the bottom edge
    # the + side; the ends' outer corners lie beyond the border too: both ends read hidden, which completes
    # nothing along the length (complete_cut lengthens an axis cut at exactly one end)
    assert hidden_ends(side, (W, H))[0].tolist() == [[True, True], [True, False]]
    inside = np.array([[320.0, 240.0, 100.0, 30.0, 0.3], [np.nan, 0, 1, 1, 0], [-300.0, 240.0, 100.0, 30.0, 0.0]])
    assert not hidden_ends(inside, (W, H)).any()
    with pytest.raises(ValueError, match="margin"):
        hidden_ends(box[None], (W, H), margin=np.nan)


def _leave_pointed(with_masks, heading_deg=40.0, steps=80, speed=40.0, fps=10.0):
    """A 157 x 31 px pointed hull leaving bow first through the bottom edge at ``heading_deg`` to it."""
    a = np.deg2rad(heading_deg)
    trk = Tracker(n_init=2)
    out = []
    for k in range(steps):
        t = k / fps
        truth = np.array([300.0 + speed * t * np.cos(a), H - 120.0 + speed * t * np.sin(a), 157.0, 31.0, a])
        d = segmented(pointed_hull(truth), with_masks=with_masks)
        out.append((truth, d, trk.update(d, t, image_size=(W, H))))
    return out


def test_a_pointed_hull_leaving_at_an_angle_keeps_its_length():
    """Its cut end has no corner on the border (the visible part's farthest point lies on the border midway
    along the end): the box rule misses the cut while the mask touching the border sees it, and the track
    keeps the hull's length instead of shrinking with the visible part."""
    missed, lengths, ious, ids = 0, [], [], set()
    for truth, d, tracks in _leave_pointed(with_masks=True):
        ids.update(tracks.ids.tolist())
        if len(d) and not cut_ends(d.boxes, (W, H)).any() and d.boxes[0, 2] < truth[2] - 6:
            missed += 1                                      # the box rule alone sees no cut here
        vis = visible_part(truth[None], (W, H))[0][0, 2] / truth[2]
        if 0.3 <= vis < 0.97 and len(tracks):
            lengths.append(tracks.boxes[0, 2])
            ious.append(rotated_iou(tracks.boxes[:1], truth[None])[0, 0])
    assert missed >= 5                                       # the case this handles
    assert ids == {1}
    assert len(lengths) > 20 and np.min(lengths) > 0.97 * 157.0 and np.max(lengths) < 1.03 * 157.0
    assert np.median(ious) > 0.85
    # the same detections without their masks: the track's length follows the visible part down
    short = [tr.boxes[0, 2] for truth, d, tr in _leave_pointed(with_masks=False)
             if len(tr) and 0.3 <= visible_part(truth[None], (W, H))[0][0, 2] / truth[2] < 0.97]
    assert short and min(short) < 0.93 * 157.0


@pytest.mark.parametrize("gap_s, joins", [(0.3, True), (0.8, False)])
def test_a_hull_corner_unseen_for_a_moment_rejoins_its_track(gap_s, joins):
    """The last part of a hull leaving the frame, undetected for a moment (the learned detector missed a
    ferry's last corner for 0.1 s at static-1 seed 3) and then seen again where only the border stage can
    place it (inside the track's predicted hull; too small for the IoU and appearance-free gates), joins its
    track if that was seen within ``INSIDE_MAX_UNSEEN_S``: no new track is born on it, whose corner-sized
    state the old one would then take over."""
    from harborwatch.track.tracker import INSIDE_MAX_UNSEEN_S

    assert (gap_s < INSIDE_MAX_UNSEEN_S) is joins
    trk = Tracker(n_init=2)
    fps, speed = 10.0, 40.0
    t, k = 0.0, 0
    while True:                                             # a 200 x 30 px hull sails out through the right edge
        t = k / fps
        truth = np.array([500.0 + speed * t, 240.0, 200.0, 30.0, 0.0])
        if truth[0] - 100.0 > W - 80.0:                      # its last 80 px in view
            break
        trk.update(hw.Detections(boxes=seen_box(truth)[None], scores=np.array([0.9]), classes=np.zeros(1, int)),
                   t, image_size=(W, H))
        k += 1
    ids = set(trk.ids.tolist())
    assert ids == {1}
    for j in range(1, 5):                                   # unseen for gap_s, then a 16 px piece at the edge
        t2 = t + gap_s + (j - 1) / fps
        tail = 500.0 + speed * t2 - 100.0                   # the hull's stern, px
        piece = np.array([[W - 8.5, 240.0, 16.0, 16.0, 0.0]]) if tail < W - 16.0 else np.zeros((0, 5))
        assert len(piece) and cut_ends(piece, (W, H)).any()
        out = trk.update(hw.Detections(boxes=piece, scores=np.array([0.9]), classes=np.zeros(1, int)), t2,
                         image_size=(W, H))
        ids.update(out.ids.tolist())
    assert (ids == {1}) is joins


def _leave_turning(snap_boxes, omega):
    """A 300 x 50 px hull turning at ``omega`` rad/s as it leaves through the left edge; with ``snap_boxes``
    the squat cut boxes lie along the image axes (the learned detector's, its mask blurred at the cut).
    Returns the track's IoU with the whole hull while 8-40 % of it is in view."""
    from harborwatch.geometry import normalize_boxes

    trk = Tracker(n_init=2)
    th, x, y, fps, speed = np.pi + 0.3, 260.0, 330.0, 10.0, 30.0
    ious = []
    for k in range(300):
        truth = np.array([x, y, 300.0, 50.0, th])
        s = seen_box(truth)
        if s is not None and snap_boxes and s[2] < 2 * s[3] and cut_ends(s[None], (W, H)).any():
            c = box_corners(s[None])[0]
            lo, hi = np.maximum(c.min(axis=0), -0.5), c.max(axis=0)
            s = normalize_boxes(np.array([[(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, hi[0] - lo[0],
                                           hi[1] - lo[1], 0.0]]))[0]
        d = hw.Detections(boxes=np.zeros((0, 5)) if s is None else s[None],
                          scores=np.full(0 if s is None else 1, 0.9), classes=np.zeros(0 if s is None else 1, int))
        tracks = trk.update(d, k / fps, image_size=(W, H))
        if not out_of_view(truth[None], (W, H))[0] and len(tracks):
            vis = visible_part(truth[None], (W, H))[0][0, 2] / truth[2]
            if 0.08 <= vis < 0.4:
                ious.append(rotated_iou(tracks.boxes[:1], truth[None])[0, 0])
        x, y, th = x + speed / fps * np.cos(th), y + speed / fps * np.sin(th), th - omega / fps
    return np.array(ious)


@pytest.mark.parametrize("omega", [0.02, 0.04])
def test_a_turning_hull_leaving_is_not_turned_by_boxes_lying_along_the_border(omega, monkeypatch):
    """Squat cut boxes lying along the image axes give only their position: the track keeps turning with the
    hull (without the rule the border's angle turned the whole 300 px hull the track holds: IoU down to
    0.28-0.73), and clean boxes, which follow the hull's sides, are measured as before."""
    import harborwatch.track.tracker as tracker_module

    snapped = _leave_turning(True, omega)
    clean = _leave_turning(False, omega)
    monkeypatch.setattr(tracker_module, "SQUAT_CUT_ASPECT", 0.0)          # the rule off
    off = _leave_turning(True, omega)
    assert len(snapped) > 25 and len(clean) > 25
    assert snapped.min() > 0.9 and clean.min() > 0.85
    assert off.min() < 0.8
