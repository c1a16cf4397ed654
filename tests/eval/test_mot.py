"""MOT metrics: against motmetrics' own MOTChallenge samples, the visibility rule, HOTA on hand cases."""

from __future__ import annotations

import os

import numpy as np
import pandas as pd
import pytest

mm = pytest.importorskip("motmetrics")
pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning:motmetrics", "ignore::FutureWarning:motmetrics")

from harborwatch.eval.mot import (  # noqa: E402
    HOTA_ALPHAS,
    FrameMatch,
    filter_low_visibility,
    hota_counts,
    iou_matrix,
    mot_metrics,
    mot_metrics_dirs,
    pool,
)

DATA = os.path.join(os.path.dirname(mm.__file__), "data")
SEQS = ["TUD-Campus", "TUD-Stadtmitte"]

# motmetrics' published results on its MOTChallenge samples (motmetrics/tests/test_metrics.py, IoU >= 0.5):
# idf1, idp, idr, recall, precision, FP, FN, IDSW, mota, motp (distance) for Campus, Stadtmitte, overall.
EXPECTED = {
    "TUD-Campus": (0.557659, 0.729730, 0.451253, 0.582173, 0.941441, 13, 150, 7, 0.526462, 0.277201),
    "TUD-Stadtmitte": (0.644619, 0.819760, 0.531142, 0.608997, 0.939920, 45, 452, 7, 0.564014, 0.345904),
    "OVERALL": (0.624296, 0.799176, 0.512211, 0.602640, 0.940268, 58, 602, 14, 0.555116, 0.330177),
}


def _as_rotated(df: pd.DataFrame, visibility: float | None = None) -> pd.DataFrame:
    """MOTChallenge rows (X, Y, Width, Height) as degenerate rotated boxes (angle 0 or -pi/2)."""
    x, y, w, h = (df[c].to_numpy(float) for c in ("X", "Y", "Width", "Height"))
    wide = w >= h
    out = pd.DataFrame({
        "frame": df.index.get_level_values("FrameId").to_numpy() - 1,
        "id": df.index.get_level_values("Id").to_numpy(),
        "cx": x + w / 2, "cy": y + h / 2,
        "length": np.where(wide, w, h), "beam": np.where(wide, h, w),
        "angle": np.where(wide, 0.0, -np.pi / 2),
    })
    if visibility is not None:
        out["visibility"] = visibility
    return out


def _reference_acc(gt: pd.DataFrame, dt: pd.DataFrame):
    """motmetrics' own IoU pipeline (compare_to_groundtruth), its numpy-2 helper bypassed with boxiou."""
    acc = mm.MOTAccumulator()
    gtf = dict(iter(gt[["X", "Y", "Width", "Height"]].groupby("FrameId")))
    dtf = dict(iter(dt[["X", "Y", "Width", "Height"]].groupby("FrameId")))
    for fid in gt.index.union(dt.index).levels[0]:
        o = gtf.get(fid)
        h = dtf.get(fid)
        oids = [] if o is None else o.index.get_level_values("Id")
        hids = [] if h is None else h.index.get_level_values("Id")
        d = np.empty((len(oids), len(hids)))
        if len(oids) and len(hids):
            d = 1 - mm.distances.boxiou(o.to_numpy(float)[:, None], h.to_numpy(float)[None, :])
            d = np.where(d > 0.5, np.nan, d)
        acc.update(oids, hids, d, frameid=fid)
    return acc


@pytest.fixture(scope="module")
def tud():
    out = {}
    for s in SEQS:
        gt = mm.io.loadtxt(os.path.join(DATA, s, "gt.txt"))
        dt = mm.io.loadtxt(os.path.join(DATA, s, "test.txt"))
        out[s] = (gt, dt, mot_metrics(_as_rotated(dt), _as_rotated(gt, 1.0), name=s))
    return out


@pytest.mark.parametrize("seq", SEQS)
def test_tud_matches_motmetrics_published(tud, seq):
    idf1, idp, idr, rec, prec, fp, fn, idsw, mota, motp_d = EXPECTED[seq]
    s = tud[seq][2].summary
    assert (s["fp"], s["fn"], s["idsw"]) == (fp, fn, idsw)
    np.testing.assert_allclose([s["mota"], s["idf1"], s["idp"], s["idr"], s["recall"], s["precision"]],
                               100 * np.array([mota, idf1, idp, idr, rec, prec]), atol=1e-3)
    # the paper's MOTP is mean IoU x 100, motmetrics' is the mean distance 1 - IoU
    assert s["motp"] == pytest.approx(100 * (1 - motp_d), abs=1e-3)


@pytest.mark.parametrize("seq", SEQS)
def test_tud_matches_motmetrics_computed(tud, seq):
    gt, dt, res = tud[seq]
    ref = mm.metrics.create().compute(_reference_acc(gt, dt), metrics=["mota", "idf1", "motp", "num_detections",
                                                                       "num_objects"], return_dataframe=False)
    s = res.summary
    assert s["mota"] == pytest.approx(100 * ref["mota"], abs=1e-9)
    assert s["idf1"] == pytest.approx(100 * ref["idf1"], abs=1e-9)
    assert s["motp"] == pytest.approx(100 * (1 - ref["motp"]), abs=1e-6)
    assert (s["tp"], s["gt"]) == (ref["num_detections"], ref["num_objects"])


def test_pool_adds_counts_like_motmetrics_overall(tud):
    p = pool([tud[s][2] for s in SEQS])
    idf1, idp, idr, rec, prec, fp, fn, idsw, mota, motp_d = EXPECTED["OVERALL"]
    assert (p["fp"], p["fn"], p["idsw"]) == (fp, fn, idsw)
    assert p["tp"] == sum(tud[s][2].summary["tp"] for s in SEQS)
    np.testing.assert_allclose([p["mota"], p["idf1"], p["motp"]], [100 * mota, 100 * idf1, 100 * (1 - motp_d)],
                               atol=1e-3)


def test_rotated_boxes_are_matched_by_rotated_iou():
    # a long thin vessel at 45 degrees; the track is the same box rotated by 90 degrees (IoU ~ 0.1, no match)
    # in frame 1, and exactly on it in frame 0.
    gt = pd.DataFrame({"frame": [0, 1], "id": [1, 1], "cx": [50.0, 50.0], "cy": [50.0, 50.0], "length": [80.0, 80.0],
                       "beam": [10.0, 10.0], "angle": [np.pi / 4] * 2, "visibility": [1.0, 1.0]})
    tr = gt.drop(columns="visibility").copy()
    tr.loc[1, "angle"] = -np.pi / 4
    s = mot_metrics(tr, gt).summary
    assert (s["tp"], s["fp"], s["fn"], s["idsw"]) == (1, 1, 1, 0)
    assert s["motp"] == pytest.approx(100.0)
    assert s["mota"] == pytest.approx(0.0)


def _truth(rows):
    return pd.DataFrame(rows, columns=["frame", "id", "cx", "cy", "length", "beam", "angle", "visibility"])


def _tracks(rows):
    return pd.DataFrame(rows, columns=["frame", "id", "cx", "cy", "length", "beam", "angle"])


def test_low_visibility_truth_neither_required_nor_penalised():
    # truth 1 fully visible, truth 2 only 30 % visible in frame 1.  Track 10 follows 1, track 20 sits on 2,
    # track 30 is on nothing (a real false positive).
    gt = _truth([(0, 1, 10, 10, 8, 4, 0, 1.0), (0, 2, 50, 50, 8, 4, 0, 0.9),
                 (1, 1, 11, 10, 8, 4, 0, 1.0), (1, 2, 51, 50, 8, 4, 0, 0.3)])
    tr = _tracks([(0, 10, 10, 10, 8, 4, 0), (0, 20, 50, 50, 8, 4, 0),
                  (1, 10, 11, 10, 8, 4, 0), (1, 20, 51, 50, 8, 4, 0), (1, 30, 90, 90, 8, 4, 0)])
    res = mot_metrics(tr, gt)
    s = res.summary
    assert s["gt"] == 3          # truth 2 in frame 1 is not required
    assert s["tp"] == 3 and s["fn"] == 0
    assert s["fp"] == 1          # only track 30; track 20 on the hidden vessel is not a false positive
    # a missed low-visibility vessel is not a false negative either
    s2 = mot_metrics(tr[tr["id"] != 20], gt).summary
    assert (s2["gt"], s2["fn"], s2["fp"]) == (3, 1, 1)   # the miss is frame 0's visible truth 2
    # the mapping keeps the hidden vessel's pairing for TTC evaluation, flagged not required
    m = res.mapping
    hidden = m[(m["frame"] == 1) & (m["track_id"] == 20)]
    assert hidden["truth_id"].tolist() == [2] and hidden["required"].tolist() == [False]
    assert set(m[m["frame"] == 0]["track_id"]) == {10, 20}


def test_filter_matches_all_truth_before_dropping():
    # hypothesis 0 overlaps the visible truth 0 a little (0.55) and the hidden truth 1 strongly (0.9);
    # hypothesis 1 overlaps truth 0 well.  The joint assignment pairs h0-t1, h1-t0, so h0 is dropped.
    iou = np.array([[0.55, 0.8], [0.9, 0.0]])
    keep, rows, cols = filter_low_visibility(iou, np.array([True, False]))
    assert keep.tolist() == [False, True] and rows.tolist() == [1] and cols.tolist() == [0]
    # a hypothesis overlapping a hidden vessel below the threshold is kept (and counts as a false positive)
    keep, _, _ = filter_low_visibility(np.array([[0.4]]), np.array([False]))
    assert keep.tolist() == [True]


def test_identity_switch_and_mapping():
    gt = _truth([(f, 1, 10 + f, 10, 8, 4, 0, 1.0) for f in range(4)])
    tr = _tracks([(f, 7 if f < 2 else 8, 10 + f, 10, 8, 4, 0) for f in range(4)])
    res = mot_metrics(tr, gt)
    s = res.summary
    assert (s["tp"], s["fp"], s["fn"], s["idsw"]) == (4, 0, 0, 1)
    assert s["mota"] == pytest.approx(75.0)
    assert s["idf1"] == pytest.approx(50.0)
    assert res.mapping[["frame", "track_id", "truth_id"]].values.tolist() == [[0, 7, 1], [1, 7, 1], [2, 8, 1],
                                                                              [3, 8, 1]]


def test_hota_hand_cases():
    gt = _truth([(f, 1, 10, 10, 20, 10, 0, 1.0) for f in range(4)])
    # perfect boxes, one id: HOTA = DetA = AssA = 100
    s = mot_metrics(_tracks([(f, 5, 10, 10, 20, 10, 0) for f in range(4)]), gt).summary
    assert s["hota"] == pytest.approx(100.0) and s["loca"] == pytest.approx(100.0)
    # perfect boxes, id changes half way: DetA 1, A(c) = 2 / (2 + 2 + 0) = 0.5 for every TP, HOTA = sqrt(0.5)
    s = mot_metrics(_tracks([(f, 5 if f < 2 else 6, 10, 10, 20, 10, 0) for f in range(4)]), gt).summary
    assert s["deta"] == pytest.approx(100.0)
    assert s["assa"] == pytest.approx(50.0)
    assert s["hota"] == pytest.approx(100 * np.sqrt(0.5))
    # shifted box with IoU 0.62 (a 20 x 10 box moved by dx: IoU = (20-dx)/(20+dx)): TPs for alpha <= 0.60 only
    dx = 20 * (1 - 0.62) / 1.62
    s = mot_metrics(_tracks([(f, 5, 10 + dx, 10, 20, 10, 0) for f in range(4)]), gt).summary
    n_ok = int(np.sum(HOTA_ALPHAS <= 0.62))
    assert n_ok == 12
    assert s["hota"] == pytest.approx(100 * n_ok / len(HOTA_ALPHAS))
    assert s["loca"] == pytest.approx(100 * (0.62 * n_ok + 1.0 * (19 - n_ok)) / 19)
    # an extra false track in every frame: DetA = 4 / (4 + 4) at every alpha, AssA 1
    tr = _tracks([(f, 5, 10, 10, 20, 10, 0) for f in range(4)] + [(f, 9, 90, 90, 20, 10, 0) for f in range(4)])
    s = mot_metrics(tr, gt).summary
    assert s["hota"] == pytest.approx(100 * np.sqrt(0.5))


def test_hota_pools_by_tp_weight():
    gt = _truth([(f, 1, 10, 10, 20, 10, 0, 1.0) for f in range(4)])
    a = mot_metrics(_tracks([(f, 5, 10, 10, 20, 10, 0) for f in range(4)]), gt)
    b = mot_metrics(_tracks([(f, 5 if f < 2 else 6, 10, 10, 20, 10, 0) for f in range(4)]), gt)
    p = pool([a, b])
    assert p["assa"] == pytest.approx(75.0)
    assert p["hota"] == pytest.approx(100 * np.sqrt(0.75))


def test_empty_and_bad_inputs():
    gt = _truth([(0, 1, 10, 10, 8, 4, 0, 1.0), (1, 1, np.nan, 10, 8, 4, 0, 1.0)])
    s = mot_metrics(_tracks([]), gt).summary
    assert (s["gt"], s["fn"], s["tp"], s["fp"]) == (1, 1, 0, 0)   # the NaN truth box is not required
    s = mot_metrics(_tracks([(0, 3, 10, 10, 0, 0, 0)]), _truth([])).summary  # zero-size track, no truth
    assert (s["gt"], s["fp"]) == (0, 1) and np.isnan(s["mota"])
    s = mot_metrics(_tracks([]), _truth([])).summary
    assert s["gt"] == 0 and s["frames"] == 0 and np.isnan(s["hota"])
    with pytest.raises(ValueError, match="lacks column"):
        mot_metrics(_tracks([]).drop(columns="angle"), gt)
    with pytest.raises(ValueError, match="more than once"):
        mot_metrics(_tracks([(0, 3, 1, 1, 2, 1, 0), (0, 3, 1, 1, 2, 1, 0)]), gt)


def test_file_wrapper(tmp_path):
    run, scen = tmp_path / "run", tmp_path / "scen"
    (scen / "truth").mkdir(parents=True)
    run.mkdir()
    _truth([(0, 1, 10, 10, 8, 4, 0, 1.0)]).to_csv(scen / "truth" / "objects.csv", index=False)
    (scen / "scenario.json").write_text('{"frames": 3}')
    tr = _tracks([(0, 4, 10, 10, 8, 4, 0)])
    tr.insert(1, "time", 0.0)
    tr.to_csv(run / "tracks.csv", index=False)
    s = mot_metrics_dirs(run, scen).summary
    assert (s["tp"], s["frames"]) == (1, 3)
    assert mot_metrics_dirs(run, scen / "truth").summary["tp"] == 1
    (run / "tracks.csv").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ValueError):
        mot_metrics_dirs(run, scen)
    with pytest.raises(FileNotFoundError, match="tracks file not found"):
        mot_metrics_dirs(tmp_path / "nope", scen)


# TrackEval 1.3.0 (trackeval.metrics.HOTA().eval_sequence, means over alpha) on the random sequences of
# _random_sequence(seed): HOTA, DetA, AssA, LocA.  Computed once outside this project's environment.
TRACKEVAL_HOTA = {
    0: (0.125689937138, 0.174823249142, 0.092772867185, 0.803358857683),
    1: (0.160364780899, 0.199721321065, 0.131465591135, 0.808857334005),
    2: (0.083978944830, 0.085685045337, 0.085594380222, 0.751440633363),
    3: (0.091040882419, 0.097481326224, 0.085569665791, 0.725099642859),
    4: (0.164498512730, 0.255804105762, 0.107407001155, 0.816650902571),
    5: (0.085360125916, 0.068610488454, 0.106946933898, 0.789171108541),
}


def _random_sequence(seed: int):
    rng = np.random.default_rng(seed)
    n_frames, n_gt, n_hyp = rng.integers(5, 30), rng.integers(1, 6), rng.integers(1, 8)
    out = []
    for t in range(n_frames):
        g = np.sort(rng.choice(n_gt, rng.integers(0, n_gt + 1), replace=False))
        h = np.sort(rng.choice(n_hyp, rng.integers(0, n_hyp + 1), replace=False))
        s = rng.uniform(0, 1, (len(g), len(h))) * (rng.uniform(size=(len(g), len(h))) < 0.5)
        out.append(FrameMatch(t, g + 1, h + 1, s))
    return out


@pytest.mark.parametrize("seed", sorted(TRACKEVAL_HOTA))
def test_hota_matches_trackeval_on_random_sequences(seed):
    got = hota_counts(_random_sequence(seed)).scores()
    np.testing.assert_allclose([got["hota"], got["deta"], got["assa"], got["loca"]], TRACKEVAL_HOTA[seed], atol=1e-9)


def test_iou_matrix_invalid_boxes_never_match():
    a = np.array([[0, 0, 4, 2, 0.0], [np.nan, 0, 4, 2, 0], [0, 0, 0, 0, 0]])
    b = np.array([[0, 0, 4, 2, np.pi / 2 - 1e-12], [0, 0, 4, 2, 0], [1e6, 0, 4, 2, 0]])
    m = iou_matrix(a, b)
    assert m.shape == (3, 3)
    np.testing.assert_allclose(m[0], [2 * 2 / (8 + 8 - 4), 1.0, 0.0], atol=1e-9)
    assert not m[1:].any()
    assert iou_matrix(np.zeros((0, 5)), b).shape == (0, 3)
