"""Tests of the frame overlays (harborwatch.viz.draw): colours, masks, arrows, labels, robustness, and a
simulator frame written to /tmp/harborwatch_draw_all_vs_all.png for looking at."""

from __future__ import annotations

import warnings

import cv2
import numpy as np
import pytest

import harborwatch as hw
from harborwatch.viz.draw import (
    PALETTE,
    DrawStyle,
    draw_frame,
    format_distance,
    format_speed,
    format_ttc_label,
    track_colour,
    ttc_colour,
)

W, H = 320, 240


def _blank(value: int = 40) -> np.ndarray:
    return np.full((H, W, 3), value, np.uint8)


def _two_tracks(**kw) -> hw.Tracks:
    return hw.Tracks(ids=[3, 8], boxes=[[60, 120, 50, 14, 0.0], [260, 120, 50, 14, 0.0]],
                     velocities=[[10, 0], [-10, 0]], classes=[2, 1], **kw)


# ------------------------------------------------------------------------------------------ colours

def test_colour_end_points_and_monotone():
    st = DrawStyle()
    assert ttc_colour(np.array([st.red_at_s, 0.0, -3.0, 1.0]), st).tolist() == [[0, 0, 255]] * 4
    assert ttc_colour(np.array([st.green_at_s, 100.0, np.inf]), st).tolist() == [[0, 255, 0]] * 3
    t = np.linspace(st.red_at_s, st.green_at_s, 200)
    c = ttc_colour(t, st).astype(int)
    assert (c[:, 0] == 0).all()
    assert (np.diff(c[:, 2]) <= 0).all() and (np.diff(c[:, 1]) >= 0).all()   # red falls, green rises with TTC
    assert c[100, 1] > 200 and c[100, 2] > 200                                # yellow half way
    assert ttc_colour(np.array([np.nan])).tolist() == [[128, 128, 128]]
    assert ttc_colour(np.zeros(0)).shape == (0, 3)


def test_colour_follows_style():
    st = DrawStyle(red_at_s=1.0, green_at_s=2.0)
    assert ttc_colour(np.array([1.0, 2.0]), st).tolist() == [[0, 0, 255], [0, 255, 0]]


def test_track_colours_stable_per_id():
    assert (track_colour([5, 5 + len(PALETTE)]) == PALETTE[5]).all()
    assert len({tuple(c) for c in track_colour(range(len(PALETTE)))}) == len(PALETTE)


# ------------------------------------------------------------------------------------------ labels

def test_ttc_label_formatting():
    assert format_ttc_label(9.42, 8.81, 10.06) == "9.4 s (8.8–10.1)"
    assert format_ttc_label(9.42, np.nan, 10.0) == "9.4 s"
    assert format_ttc_label(9.42, None, None) == "9.4 s"
    assert format_ttc_label(0.0) == "CONTACT"
    assert format_ttc_label(np.nan) == ""
    assert format_ttc_label(123.4) == "123 s"


def test_speed_and_distance_with_and_without_gsd():
    assert format_speed([30.0, 40.0]) == "50 px/s"
    # 50 px/s * 0.1 m/px = 5 m/s = 9.72 kn
    assert format_speed([30.0, 40.0], gsd=0.1) == "9.7 kn"
    assert format_speed([np.nan, 1.0], gsd=0.1) == ""
    assert format_distance(40.0) == "40 px"
    assert format_distance(40.0, gsd=0.1) == "4.0 m"
    assert format_distance(12.0, gsd=0.1, already_metres=True) == "12 m"
    assert format_distance(np.inf, gsd=0.1) == ""


# ------------------------------------------------------------------------------------------ drawing

def test_input_untouched_and_new_array():
    img = _blank()
    before = img.copy()
    col = hw.Collisions(pairs=[[3, 8]], ttc=[4.0], contact=[[160, 120]])
    out = draw_frame(img, tracks=_two_tracks(), collisions=col, time_s=1.0, info={"fps": 30.0})
    assert np.array_equal(img, before)
    assert out is not img and not np.shares_memory(out, img)
    assert out.shape == img.shape and out.dtype == np.uint8
    assert not np.array_equal(out, img)


def test_empty_everything_is_plain_copy():
    img = _blank()
    for kw in ({}, {"detections": hw.Detections.empty(), "tracks": hw.Tracks.empty(),
                    "collisions": hw.Collisions.empty()}):
        out = draw_frame(img, **kw)
        assert np.array_equal(out, img) and out is not img


def test_bad_image_one_line_error():
    with pytest.raises(ValueError, match="uint8"):
        draw_frame(np.zeros((10, 10, 3), np.float32))
    assert draw_frame(np.zeros((10, 12), np.uint8)).shape == (10, 12, 3)


def test_mask_fill_inside_not_far_outside():
    img = _blank()
    mask = np.zeros((30, 60), bool)
    mask[5:25, 10:50] = True
    det = hw.Detections(boxes=[[130, 115, 40, 20, 0.0]], scores=[0.9], classes=[3], masks=[mask],
                        mask_origins=[[100, 100]])
    st = DrawStyle(show_hud=False, show_labels=False, show_velocity=False, box_thickness=1)
    out = draw_frame(img, detections=det, style=st).astype(int)
    inside = out[108:122, 113:147]                  # well inside the mask, away from the box outline
    assert (np.abs(inside - 40).sum(axis=2) > 20).all()
    far = np.ones((H, W), bool)
    far[90:140, 95:165] = False
    assert (out[far] == 40).all()


def test_mask_colour_follows_matched_track():
    img = _blank(0)
    mask = np.ones((20, 40), bool)
    det = hw.Detections(boxes=[[60, 120, 40, 20, 0.0]], scores=[0.9], classes=[3], masks=[mask],
                        mask_origins=[[40, 110]])
    tr = hw.Tracks(ids=[7], boxes=[[61, 121, 40, 20, 0.0]], velocities=[[0, 0]])
    st = DrawStyle(show_hud=False, show_labels=False, mask_alpha=1.0)
    out = draw_frame(img, detections=det, tracks=tr, style=st)
    assert out[115, 50].tolist() == PALETTE[7].tolist()


def test_masks_partly_and_wholly_off_frame():
    mask = np.ones((50, 50), bool)
    det = hw.Detections(boxes=[[0, 0, 50, 50, 0], [2000, 2000, 50, 50, 0]], scores=[1, 1], classes=[0, 0],
                        masks=[mask, mask], mask_origins=[[-25, -25], [1975, 1975]])
    out = draw_frame(_blank(), detections=det, style=DrawStyle(show_labels=False))
    assert (out[5, 5] != 40).any() and (out[100:, 100:] == 40).all()


def test_hull_fill_without_masks():
    hull = np.array([[100, 100], [160, 100], [160, 130], [100, 130]], float)
    det = hw.Detections(boxes=[[130, 115, 60, 30, 0]], scores=[1], classes=[0], hulls=[hull])
    out = draw_frame(_blank(), detections=det, style=DrawStyle(show_labels=False, box_thickness=1))
    assert (out[115, 130] != 40).any() and (out[200, 300] == 40).all()


def _on_segment_pixels(out, p, q, colour, tol=40):
    """Fraction of sample points along p->q (away from both ends) where a pixel within 1 px has ``colour``."""
    hits = 0
    ts = np.linspace(0.25, 0.75, 21)
    for t in ts:
        x, y = np.rint(np.asarray(p) + t * (np.asarray(q) - p)).astype(int)
        patch = out[y - 1:y + 2, x - 1:x + 2].astype(int)
        hits += bool((np.abs(patch - np.array(colour)).sum(axis=2) <= tol).any())
    return hits / len(ts)


def test_collision_arrows_along_segments_in_pair_colour():
    tr = hw.Tracks(ids=[3, 8], boxes=[[60, 60, 30, 10, 0.0], [260, 200, 30, 10, 0.0]],
                   velocities=[[np.nan, 0], [np.nan, 0]])
    contact = np.array([200.0, 90.0])
    st = DrawStyle(show_hud=False, show_labels=False)
    for ttc in (2.0, 17.5, 40.0):
        col = hw.Collisions(pairs=[[3, 8]], ttc=[ttc], contact=[contact])
        out = draw_frame(_blank(), tracks=tr, collisions=col, style=st)
        colour = ttc_colour(np.array([ttc]), st)[0].tolist()
        assert _on_segment_pixels(out, (60, 60), contact, colour) > 0.9
        assert _on_segment_pixels(out, (260, 200), contact, colour) > 0.9
        # the arrows go via the contact point, not along the straight line between the two centres
        assert _on_segment_pixels(out, (60, 60), (260, 200), colour) == 0


def test_arrow_thicker_when_urgent_and_midpoint_without_contact():
    tr = hw.Tracks(ids=[1, 2], boxes=[[40, 120, 20, 8, 0.0], [280, 120, 20, 8, 0.0]], velocities=[[0, 0], [0, 0]])
    st = DrawStyle(show_hud=False, show_labels=False, show_velocity=False)

    def coloured_rows(ttc):
        col = hw.Collisions(pairs=[[1, 2]], ttc=[ttc], contact=[[np.nan, np.nan]])
        out = draw_frame(_blank(), tracks=tr, collisions=col, style=st).astype(int)
        c = ttc_colour(np.array([ttc]), st)[0]
        col_x = out[:, 100]                       # a column crossing the arrow from vessel 1 to the midpoint
        return int((np.abs(col_x - c).sum(axis=1) <= 30).sum())

    assert coloured_rows(1.0) > coloured_rows(29.0) >= 1


def test_pairs_beyond_horizon_nan_or_unknown_ids_not_drawn():
    tr = _two_tracks()
    st = DrawStyle(show_hud=False, show_labels=False, show_velocity=False)
    base = draw_frame(_blank(), tracks=tr, style=st)
    for pairs, ttc in (([[3, 8]], [61.0]), ([[3, 8]], [np.nan]), ([[3, 99]], [2.0]), ([[3, 8]], [np.inf])):
        col = hw.Collisions(pairs=pairs, ttc=ttc, contact=[[160, 120]])
        assert np.array_equal(draw_frame(_blank(), tracks=tr, collisions=col, style=st), base), (pairs, ttc)


def test_nan_and_offframe_inputs_no_warnings():
    tr = hw.Tracks(ids=[1, 2, 3, 4, 5, 6],
                   boxes=[[np.nan, 10, 20, 5, 0], [50, 50, np.inf, 5, 0], [-500, -500, 40, 10, 0.3],
                          [310, 230, 400, 30, 0.5], [1e12, -1e12, 30, 10, 0], [100, 100, 0, 0, 0]],
                   velocities=[[1, 1], [np.nan, 0], [np.inf, -np.inf], [5, 5], [1e300, 1e300], [0, 0]],
                   headings=[np.nan, 0.0, np.inf, 1.0, np.nan, 0.0], status=["confirmed"] * 5 + ["lost"])
    col = hw.Collisions(pairs=[[1, 2], [3, 4], [4, 5], [4, 6]], ttc=[1.0, np.nan, 3.0, 0.0],
                        ttc_low=[np.nan, np.inf, 2.0, 0.0], ttc_high=[np.nan, np.nan, np.inf, 0.0],
                        contact=[[np.nan, 1], [np.inf, 0], [1e15, 1e15], [100, 100]])
    det = hw.Detections(boxes=[[np.nan] * 5, [300, 230, 100, 50, 0.2]], scores=[np.nan, 0.5], classes=[0, 9])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = draw_frame(_blank(), detections=det, tracks=tr, collisions=col, time_s=np.nan, gsd=np.nan,
                         info={"x": np.nan})
    assert out.shape == (H, W, 3)


def test_contact_label_drawn():
    tr = _two_tracks()
    st = DrawStyle(show_hud=False, show_labels=False, show_velocity=False)
    far = hw.Collisions(pairs=[[3, 8]], ttc=[0.0], contact=[[160, 60]])
    out = draw_frame(_blank(), tracks=tr, collisions=far, style=st)
    red = (out[30:60, 100:220] == (0, 0, 255)).all(axis=2).sum()
    assert red > 100                                   # the solid red "CONTACT" label box above the point


def test_hud_lists_pairs_and_gsd_changes_labels():
    tr = _two_tracks()
    col = hw.Collisions(pairs=[[3, 8]], ttc=[9.4], ttc_low=[8.8], ttc_high=[10.1], dcpa=[0.5], contact=[[160, 120]])
    a = draw_frame(_blank(), tracks=tr, collisions=col, time_s=2.0)
    b = draw_frame(_blank(), tracks=tr, collisions=col, time_s=2.0, gsd=0.2)
    assert not np.array_equal(a, b)                    # px/s vs kn, px vs m
    assert (a[:40, :150] != 40).any()                  # the HUD panel at the top left
    no_hud = draw_frame(_blank(), tracks=tr, collisions=col, time_s=2.0, style=DrawStyle(show_hud=False))
    assert (no_hud[:15, :15] == 40).all()


# ------------------------------------------------------------------------------------------ simulator frame

def _bench_draw():
    """benchmarks/bench_draw.py (its ``sim_scene`` builds the simulator frame with truth-based tracks)."""
    import importlib.util
    import sys
    from pathlib import Path

    here = Path(__file__).resolve().parents[2] / "benchmarks"
    sys.path.insert(0, str(here))
    spec = importlib.util.spec_from_file_location("bench_draw", here / "bench_draw.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_simulator_frame_png():
    image, tracks, coll, gsd = _bench_draw().sim_scene(2.0)
    assert len(coll) >= 3
    out = draw_frame(image, tracks=tracks, collisions=coll, time_s=2.0, gsd=gsd,
                     info={"method": coll.method, "fps": 30.0})
    assert cv2.imwrite("/tmp/harborwatch_draw_all_vs_all.png", out)
    # every drawn pair has its colour at its contact point region and the vessels are tinted
    for (a, b), ttc, c in zip(coll.pairs, coll.ttc, coll.contact):
        colour = ttc_colour(np.array([ttc]))[0].astype(int)
        x, y = np.rint(c).astype(int)
        patch = out[max(y - 3, 0):y + 4, max(x - 3, 0):x + 4].astype(int)
        assert (np.abs(patch - colour).sum(axis=2) <= 40).any(), (a, b)
    changed = np.abs(out.astype(int) - image).sum(axis=2) > 0
    assert changed.mean() < 0.5                        # overlays, not a repaint


# ------------------------------------------------------------------------------------------ more behaviour

def test_bow_marked_at_the_heading_end():
    st = DrawStyle(show_hud=False, show_labels=False, show_velocity=False, mask_alpha=0.0)
    box = [[160, 120, 120, 30, 0.0]]

    def ink(heading):
        tr = hw.Tracks(ids=[1], boxes=box, velocities=[[0, 0]], headings=[heading])
        out = draw_frame(_blank(0), tracks=tr, style=st)
        drawn = out.any(axis=2)
        return drawn[:, 100:160].sum(), drawn[:, 160:221].sum()      # rear/left half, front/right half

    left_e, right_e = ink(0.0)          # bow towards +x (right)
    left_w, right_w = ink(np.pi)        # bow towards -x (left)
    assert right_e > left_e * 1.2 and left_w > right_w * 1.2
    left_n, right_n = ink(np.nan)       # unknown heading: a plain symmetric box
    assert abs(left_n - right_n) <= 0.05 * left_n


def test_hud_moves_off_vessels_in_its_corner():
    tr = hw.Tracks(ids=[1, 2], boxes=[[60, 40, 80, 20, 0.0], [120, 60, 60, 20, 0.3]], velocities=[[1, 0], [0, 1]])
    out = draw_frame(_blank(), tracks=tr, time_s=1.0, style=DrawStyle(show_labels=False, mask_alpha=0.0))
    dark = (out.astype(int).sum(axis=2) < 60)          # the panel darkens the 40-grey background
    assert dark[:, W // 2:].sum() > dark[:, :W // 2].sum() or dark[H // 2:].sum() > dark[:H // 2].sum()
    free = hw.Tracks(ids=[1], boxes=[[260, 200, 40, 10, 0.0]], velocities=[[1, 0]])
    out = draw_frame(_blank(), tracks=free, time_s=1.0, style=DrawStyle(show_labels=False))
    assert (out[5, 5].astype(int) < 40).all()           # free top-left corner: the HUD stays there


def test_detections_alone_boxes_and_labels():
    det = hw.Detections(boxes=[[100, 100, 60, 20, 0.2], [220, 160, 40, 12, -0.4]], scores=[0.91, 0.55],
                        classes=[0, 3])
    out = draw_frame(_blank(0), detections=det, style=DrawStyle(mask_alpha=0.0))
    for k, (x, y) in enumerate([(100, 100), (220, 160)]):
        near = out[y - 40:y + 20, x - 40:x + 40].reshape(-1, 3)
        assert (near == PALETTE[k]).all(axis=1).any()


def test_lost_and_tentative_tracks_drawn_thinner():
    box = [[160, 120, 120, 30, 0.4]]
    st = DrawStyle(show_hud=False, show_labels=False, show_velocity=False, mask_alpha=0.0)
    ink = {}
    for status in ("confirmed", "lost", "tentative"):
        tr = hw.Tracks(ids=[1], boxes=box, velocities=[[0, 0]], status=[status])
        ink[status] = int(draw_frame(_blank(0), tracks=tr, style=st).any(axis=2).sum())
    assert ink["lost"] < 0.8 * ink["confirmed"] and ink["tentative"] < 0.8 * ink["confirmed"]


def test_velocity_arrow_reaches_position_in_lookahead():
    tr = hw.Tracks(ids=[1], boxes=[[60, 120, 20, 8, 0.0]], velocities=[[30.0, 0.0]])   # 150 px in 5 s
    st = DrawStyle(show_hud=False, show_labels=False, mask_alpha=0.0)
    out = draw_frame(_blank(0), tracks=tr, style=st)
    white = (out.astype(int).min(axis=2) > 200)
    cols = np.flatnonzero(white.any(axis=0))
    assert 205 <= cols.max() <= 212 and white[:, 150].any()
    off = draw_frame(_blank(0), tracks=tr, style=DrawStyle(show_hud=False, show_labels=False, mask_alpha=0.0,
                                                              show_velocity=False))
    assert not (off.astype(int).min(axis=2) > 200).any()


def test_stale_hull_of_coasting_track_not_filled():
    st = DrawStyle(show_hud=False, show_labels=False, show_velocity=False, mask_alpha=1.0, box_thickness=1)
    stale = np.array([[20, 20], [60, 20], [60, 40], [20, 40]], float)        # far from the predicted box
    here = np.array([[140, 110], [180, 110], [180, 130], [140, 130]], float)
    for hull, filled_at, empty_at in ((stale, (160, 120), (40, 30)), (here, (160, 120), (40, 30))):
        tr = hw.Tracks(ids=[4], boxes=[[160, 120, 40, 20, 0.0]], velocities=[[0, 0]], hulls=[hull])
        out = draw_frame(_blank(0), tracks=tr, style=st)
        assert out[filled_at[1], filled_at[0]].tolist() == PALETTE[4].tolist()
        assert not out[empty_at[1], empty_at[0]].any()


def test_matched_detection_without_mask_uses_track_hull():
    st = DrawStyle(show_hud=False, show_labels=False, show_velocity=False, mask_alpha=1.0, box_thickness=1)
    hull = np.array([[130, 120], [160, 105], [190, 120], [160, 135]], float)   # a diamond inside the box
    det = hw.Detections(boxes=[[160, 120, 60, 30, 0.0]], scores=[0.9], classes=[1])
    tr = hw.Tracks(ids=[6], boxes=[[160, 120, 60, 30, 0.0]], velocities=[[0, 0]], hulls=[hull])
    out = draw_frame(_blank(0), detections=det, tracks=tr, style=st)
    assert out[120, 160].tolist() == PALETTE[6].tolist()
    assert not out[108, 135].any()                      # a box corner region outside the diamond stays dark


def test_labels_of_neighbours_do_not_overlap():
    from harborwatch.viz.draw import _label

    img = _blank(0)
    placed: list = []
    for _ in range(3):                                  # three labels asked for the same spot
        _label(img, "#12 ferry 9.9 kn", (100, 100), 0.5, (0, 0, 0), (255, 255, 255), placed)
    assert len(placed) == 3
    for k in range(3):
        for m in range(k + 1, 3):
            a, b = placed[k], placed[m]
            assert not (a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3])
    x0, y0, x1, y1 = placed[0]
    assert (img[y0:y1, x0:x1] == 255).any() and (img[y0:y1, x0:x1] == 0).any()   # box and text
