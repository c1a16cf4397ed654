"""Instance extraction on hand-made probability maps (no model needed)."""

import numpy as np
import pytest

from harborwatch.detect import extract_instances
from harborwatch.detect.data import targets_from_labels


def _probs(sem: np.ndarray, p: float = 0.9) -> np.ndarray:
    """(3, h, w) probabilities with ``p`` on the channel given by ``sem`` (0 bg, 1 interior, 2 boundary)."""
    out = np.full((3,) + sem.shape, (1 - p) / 2, np.float32)
    for k in range(3):
        out[k][sem == k] = p
    return out


def test_touching_rectangles_split_by_the_boundary_band():
    lab = np.zeros((40, 60), np.uint16)
    lab[10:30, 5:30] = 1        # moored side by side: the two hulls touch along x = 30
    lab[10:30, 30:55] = 2
    sem, _ = targets_from_labels(lab, {1: 0, 2: 3})
    labels, nearest = extract_instances(_probs(sem))
    assert labels.max() == 2
    # every truth pixel gets the instance of its own vessel, and the two are different
    a, b = np.unique(labels[lab == 1]), np.unique(labels[lab == 2])
    assert len(a) == 1 and len(b) == 1 and a[0] != b[0] and 0 not in (a[0], b[0])
    assert (labels[lab == 0] == 0).all()
    assert (nearest > 0).all()          # every pixel knows its nearest instance


def test_diagonal_touch_and_three_in_a_row():
    lab = np.zeros((50, 90), np.uint16)
    lab[5:15, 5:40] = 1
    lab[15:25, 40:75] = 2       # touches vessel 1 only at a corner
    lab[30:45, 5:30] = 3
    lab[30:45, 30:55] = 4
    lab[30:45, 55:80] = 5
    sem, _ = targets_from_labels(lab, {i: 0 for i in range(1, 6)})
    labels, _ = extract_instances(_probs(sem))
    assert labels.max() == 5
    for i in range(1, 6):
        assert len(np.unique(labels[lab == i])) == 1


def test_foreground_without_interior_is_one_instance_and_noise_seeds_are_dropped():
    sem = np.zeros((20, 20), np.uint8)
    sem[3:6, 3:9] = 2           # a small boat predicted all boundary
    sem[12, 12] = 1             # a lone 1-px interior speck inside a boundary blob
    sem[11:14, 11:14][sem[11:14, 11:14] == 0] = 2
    labels, _ = extract_instances(_probs(sem))
    assert labels.max() == 2
    assert len(np.unique(labels[3:6, 3:9])) == 1 and labels[4, 4] > 0


def test_nothing_nan_and_bad_shapes():
    labels, nearest = extract_instances(_probs(np.zeros((8, 8), np.uint8)))
    assert labels.max() == 0 and nearest.max() == 0 and labels.shape == (8, 8)
    p = np.full((3, 8, 8), np.nan, np.float32)
    assert extract_instances(p)[0].max() == 0
    with pytest.raises(ValueError, match="shape"):
        extract_instances(np.zeros((2, 8, 8)))


def test_targets_boundary_between_touching_vessels_and_classes():
    lab = np.zeros((6, 10), np.uint16)
    lab[1:5, 1:5] = 3
    lab[1:5, 5:9] = 7
    sem, cls = targets_from_labels(lab, {3: 1, 7: 2})
    assert (sem[:, 4:6][lab[:, 4:6] > 0] == 2).all()      # the seam is boundary on both sides
    assert sem[2, 2] == 1 and sem[2, 7] == 1 and sem[0, 0] == 0
    assert cls[2, 2] == 1 and cls[2, 7] == 2 and cls[0, 0] == 255


def test_small_parts_of_one_foreground_join_their_neighbour():
    # a small craft the network paints mostly as boundary, with two specks of interior: two seeds
    sem = np.zeros((20, 40), np.uint8)
    sem[5:12, 5:30] = 2
    sem[7:10, 8:11] = 1
    sem[7:10, 24:27] = 1
    labels, _ = extract_instances(_probs(sem))
    assert labels.max() == 2                              # cut in two, each under 100 px
    parts = np.bincount(labels.ravel())[1:]
    assert parts.max() < 100
    labels, nearest = extract_instances(_probs(sem), min_part_px=100)
    assert labels.max() == 1 and (labels[5:12, 5:30] == 1).all() and (labels[sem == 0] == 0).all()
    assert (nearest == 1).all()
    # a part as large as min_part_px is kept apart (so are the other instances' numbers)
    labels, _ = extract_instances(_probs(sem), min_part_px=int(parts.min()))
    assert labels.max() == 2


def test_merging_never_changes_an_instance_of_min_part_px_and_picks_the_longest_contact():
    lab = np.zeros((40, 70), np.uint16)
    lab[10:30, 5:30] = 1        # two moored hulls side by side, 500 px each
    lab[10:30, 30:55] = 2
    sem, _ = targets_from_labels(lab, {1: 0, 2: 3})
    # a small fragment with its own interior seed against vessel 2's side: it is not merged into the hull
    sem[6:10, 33:38] = 2
    sem[7, 35:37] = 1
    before, _ = extract_instances(_probs(sem))
    after, _ = extract_instances(_probs(sem), min_part_px=100)
    assert before.max() == 3 and (after == before).all()
    # three parts in a row, 18, 14 and 40 px: the middle one, the smallest, touches the left along 3 px and
    # the right along 5 -> joins the right, which reaches 54 px; under 50 px the left one can join nothing
    # now and stays an instance; a lone speck in a foreground component of its own stays one too
    sem = np.zeros((20, 40), np.uint8)
    sem[5:8, 2:9] = 2
    sem[6, 4:7] = 1                    # left part
    sem[5:8, 9:11] = 2
    sem[6, 9:11] = 1                   # middle part
    sem[4:9, 11:20] = 2
    sem[5:8, 13:18] = 1                # right part, the tallest
    sem[15:17, 30:32] = 2
    labels, _ = extract_instances(_probs(sem))
    assert labels.max() == 4
    assert np.bincount(labels.ravel())[[labels[6, 4], labels[6, 9], labels[6, 15]]].tolist() == [18, 14, 40]
    labels, _ = extract_instances(_probs(sem), min_part_px=50)
    assert labels.max() == 3
    assert labels[6, 9] == labels[6, 15] != labels[6, 4] and labels[15, 30] not in (labels[6, 15], labels[6, 4])
    assert extract_instances(_probs(sem), min_part_px=100)[0].max() == 2    # 54 + 18 px: all three are one
