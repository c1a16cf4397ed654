"""TTC evaluation (harborwatch.eval.ttc) on small hand-made tables whose answers are worked out by hand."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from harborwatch.eval.ttc import evaluate_ttc, mapping_frame, match_estimates, ttc_errors

INF, NAN = float("inf"), float("nan")


def truth_table() -> pd.DataFrame:
    rows = []
    for f, t in enumerate([0.4, 0.3, 0.2, 0.1]):  # pair 1-2 collides after frame 3
        rows.append((f, f * 0.1, 1, 2, t, t))
    for f, t in enumerate([5.0, 4.0, 3.0]):  # pair 4-3 (written b < a) collides, never estimated
        rows.append((f, f * 0.1, 4, 3, t, t))
    rows += [(0, 0.0, 1, 3, INF, 2.0), (1, 0.1, 1, 3, INF, 1.9)]  # only the boxes of 1 and 3 touch
    rows.append((0, 0.0, 2, 4, NAN, NAN))  # corrupt row: ignored
    return pd.DataFrame(rows, columns=["frame", "time", "a", "b", "ttc", "ttc_box"])


def mapping_dict() -> dict:
    m = {}
    for f in range(6):
        for track, truth in ((10, 1), (20, 2), (30, 3), (40, 4)):
            if (f, track) != (2, 10):  # track 10 is not matched to anything in frame 2
                m[(f, track)] = truth
    return m  # track 50 is never matched (a false track)


def collisions_table() -> pd.DataFrame:
    rows = [
        (0, 10, 20, 0.50),  # pair 1-2, frame 0 ...
        (0, 20, 10, 0.45),  # ... twice (reversed): the smaller, 0.45, counts -> error +0.05
        (1, 10, 20, 0.20),  # error -0.10
        (2, 10, 20, 0.20),  # track 10 unmapped in frame 2: unmapped, and frame 2 is missed
        (3, 10, 20, NAN),   # invalid: frame 3 missed
        (0, 10, 40, 7.0),   # pair 1-4 never collides: false alarm
        (1, 40, 10, 6.0),   # false alarm
        (5, 10, 20, 0.0),   # pair 1-2 after contact (no truth row): extra estimate
        (1, 50, 30, 1.0),   # false track: unmapped
        (0, 10, 30, 2.1),   # pair 1-3: false alarm by hulls, error +0.1 by boxes
        (0, 30, 40, INF),   # "no contact": invalid, not an estimate
    ]
    df = pd.DataFrame(rows, columns=["frame", "a", "b", "ttc"])
    df["time"] = df["frame"] * 0.1
    for c in ("ttc_low", "ttc_high", "tcpa", "dcpa"):
        df[c] = NAN
    df["method"] = "exact"
    return df


def pair(rep, a, b):
    (p,) = [p for p in rep["pairs"] if (p["truth_a"], p["truth_b"]) == (a, b)]
    return p


def test_hand_computed_report_hull_truth():
    rep = ttc_errors(collisions_table(), truth_table(), mapping_dict())
    assert [(p["truth_a"], p["truth_b"]) for p in rep["pairs"]] == [(1, 2), (3, 4)]
    p12 = pair(rep, 1, 2)
    assert (p12["frames"], p12["estimated"], p12["missed"]) == (4, 2, 2)
    e = np.array([0.05, -0.10])
    assert p12["mean_abs_error"] == pytest.approx(0.075)
    assert p12["mean_error"] == pytest.approx(-0.025)
    assert p12["std_error"] == pytest.approx(0.075)  # population std of the signed errors
    assert p12["mse"] == pytest.approx(np.mean(e ** 2)) and p12["mse"] == pytest.approx(0.00625)
    assert p12["max_abs_error"] == pytest.approx(0.10)
    p34 = pair(rep, 3, 4)  # never estimated
    assert (p34["frames"], p34["estimated"], p34["missed"]) == (3, 0, 3)
    assert p34["mean_abs_error"] is None and p34["mse"] is None and p34["std_error"] is None
    assert rep["worst_mean_abs_error"] == pytest.approx(0.075)
    assert (rep["total_missed"], rep["total_frames"], rep["total_estimated"]) == (5, 7, 2)
    assert rep["false_alarms"] == 3
    assert rep["false_alarm_pairs"] == [{"truth_a": 1, "truth_b": 3, "frames": 1},
                                        {"truth_a": 1, "truth_b": 4, "frames": 2}]
    assert rep["extra_estimates"] == 1 and rep["unmapped_estimates"] == 2 and rep["invalid_estimates"] == 2
    json.dumps(rep, allow_nan=False)  # strict JSON: no NaN anywhere


def test_hand_computed_report_box_truth():
    rep = ttc_errors(collisions_table(), truth_table(), mapping_dict(), truth_column="ttc_box")
    assert [(p["truth_a"], p["truth_b"]) for p in rep["pairs"]] == [(1, 2), (1, 3), (3, 4)]
    p13 = pair(rep, 1, 3)
    assert (p13["frames"], p13["estimated"], p13["missed"]) == (2, 1, 1)
    assert p13["mean_abs_error"] == pytest.approx(0.1) and p13["std_error"] == pytest.approx(0.0)
    assert rep["worst_mean_abs_error"] == pytest.approx(0.1)
    assert rep["total_missed"] == 6 and rep["false_alarms"] == 2
    assert rep["false_alarm_pairs"] == [{"truth_a": 1, "truth_b": 4, "frames": 2}]


def test_mapping_forms_agree_and_identity():
    m = mapping_dict()
    df = pd.DataFrame([(f, t, g, 0.9, True) for (f, t), g in m.items()],
                      columns=["frame", "track_id", "truth_id", "iou", "required"])  # MotResult.mapping
    a = ttc_errors(collisions_table(), truth_table(), m)
    b = ttc_errors(collisions_table(), truth_table(), df)
    assert a == b
    assert len(mapping_frame(df)) == len(m)
    # identity: track ids are truth ids
    est = pd.DataFrame({"frame": [0, 1, 2], "a": [2, 1, 1], "b": [1, 2, 2], "ttc": [0.4, 0.35, 0.1]})
    rep = ttc_errors(est, truth_table())
    p12 = pair(rep, 1, 2)
    assert (p12["estimated"], p12["missed"]) == (3, 1)
    assert p12["mean_abs_error"] == pytest.approx((0.0 + 0.05 + 0.1) / 3)
    with pytest.raises(ValueError, match="mapping"):
        ttc_errors(est, truth_table(), {1: 2})


def test_nothing_estimated_and_empty_inputs():
    empty = pd.DataFrame(columns=["frame", "a", "b", "ttc"])
    rep = ttc_errors(empty, truth_table(), mapping_dict())
    assert rep["total_missed"] == 7 and rep["total_estimated"] == 0 and rep["worst_mean_abs_error"] is None
    assert rep["false_alarms"] == 0 and rep["false_alarm_pairs"] == []
    rep = ttc_errors(collisions_table(), truth_table().iloc[:0], mapping_dict())
    assert rep["pairs"] == [] and rep["total_missed"] == 0
    assert rep["false_alarms"] == 6  # every valid mapped estimate is for a pair that never collides
    rep = ttc_errors(collisions_table(), truth_table(), pd.DataFrame(columns=["frame", "track_id", "truth_id"]))
    assert rep["unmapped_estimates"] == 9 and rep["total_estimated"] == 0


def test_match_estimates_table():
    tab = match_estimates(collisions_table(), truth_table(), mapping_dict())
    assert list(tab.columns) == ["frame", "time", "truth_a", "truth_b", "truth_ttc", "est_ttc", "est_low", "est_high"]
    t12 = tab[(tab.truth_a == 1) & (tab.truth_b == 2)]
    assert t12["frame"].tolist() == [0, 1, 2, 3]
    assert t12["est_ttc"].tolist()[:2] == [0.45, 0.20] and np.isnan(t12["est_ttc"].to_numpy()[2:]).all()
    assert len(tab) == 7


def test_files(tmp_path):
    collisions_table().to_csv(tmp_path / "collisions.csv", index=False)
    truth_table().to_csv(tmp_path / "ttc.csv", index=False)
    rep = evaluate_ttc(tmp_path / "collisions.csv", tmp_path / "ttc.csv", mapping=mapping_dict())
    assert rep == ttc_errors(collisions_table(), truth_table(), mapping_dict())
    (tmp_path / "empty.csv").write_text("")
    assert evaluate_ttc(tmp_path / "empty.csv", tmp_path / "ttc.csv")["total_missed"] == 7
    (tmp_path / "bad.csv").write_text("frame,x\n1,2\n")
    with pytest.raises(ValueError, match="lacks column"):
        evaluate_ttc(tmp_path / "bad.csv", tmp_path / "ttc.csv")
    with pytest.raises(FileNotFoundError):
        evaluate_ttc(tmp_path / "nope.csv", tmp_path / "ttc.csv")
    with pytest.raises(ValueError, match="truth_column"):
        ttc_errors(collisions_table(), truth_table(), truth_column="ttc_hull")


def test_garbage_values_do_not_crash():
    est = pd.DataFrame({"frame": ["0", "x", 1], "a": [1, 2, None], "b": [2, 1, 2], "ttc": ["0.5", 0.3, 0.1]})
    rep = ttc_errors(est, truth_table())
    assert pair(rep, 1, 2)["estimated"] == 1 and math.isclose(pair(rep, 1, 2)["mean_abs_error"], 0.1)
    assert rep["unmapped_estimates"] == 2


def test_interval_coverage():
    """Truth 1-2 is 0.4 / 0.3 / 0.2 / 0.1 s in frames 0-3; worked by hand: frame 0 holds it (the smaller TTC's
    row counts, whose interval is [0.35, 0.5]), frame 1's truth 0.3 comes before [0.32, 0.4], frame 2's 0.2
    lies in [0.1, inf), frame 3 has a TTC but no interval (NaN low: not counted)."""
    df = pd.DataFrame({"frame": [0, 0, 1, 2, 3], "a": [10, 20, 10, 10, 10], "b": [20, 10, 20, 20, 20],
                       "ttc": [0.45, 0.6, 0.35, 0.2, 0.1], "ttc_low": [0.35, 0.0, 0.32, 0.1, NAN],
                       "ttc_high": [0.5, 0.1, 0.4, INF, NAN]})
    m = {(f, t): g for f in range(4) for t, g in ((10, 1), (20, 2))}
    rep = ttc_errors(df, truth_table(), m)
    p = pair(rep, 1, 2)
    assert p["estimated"] == 4 and p["interval_frames"] == 3
    assert p["interval_coverage"] == pytest.approx(2 / 3) and p["truth_before_interval"] == pytest.approx(1 / 3)
    assert pair(rep, 3, 4)["interval_coverage"] is None          # never estimated
    assert rep["interval_coverage"] == pytest.approx(2 / 3) and rep["truth_before_interval"] == pytest.approx(1 / 3)
    # without interval columns there is nothing to cover
    rep2 = ttc_errors(df[["frame", "a", "b", "ttc"]], truth_table(), m)
    assert rep2["interval_coverage"] is None and pair(rep2, 1, 2)["interval_coverage"] is None
    assert pair(rep2, 1, 2)["mean_abs_error"] == pytest.approx(p["mean_abs_error"])
    # an infinite low end (under 5 % of the samples touch) is an interval whose truth comes before it
    df.loc[4, ["ttc_low", "ttc_high"]] = [INF, INF]
    p3 = pair(ttc_errors(df, truth_table(), m), 1, 2)
    assert p3["interval_frames"] == 4 and p3["truth_before_interval"] == pytest.approx(2 / 4)
