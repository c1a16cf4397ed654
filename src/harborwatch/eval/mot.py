"""Multiple-object-tracking metrics on oriented vessel boxes: MOTA, MOTP, IDF1, HOTA.

A track box and a truth box match when their rotated-box IoU is at least 0.5 (:func:`harborwatch.geometry.
rotated_iou`).  Truth vessels less than half visible (``visibility < 0.5``) are neither required nor
penalised, as in the MOTChallenge preprocessing: in each frame every hypothesis is first matched (Hungarian,
maximum IoU, IoU >= threshold) against *all* truth; hypotheses matched to a low-visibility vessel are removed
together with those vessels, and only then are the CLEAR-MOT, identity and HOTA counts taken.

The CLEAR-MOT and identity arithmetic is motmetrics' (we hand it a ``1 - IoU`` distance matrix, NaN where
IoU < threshold, so none of its numpy-2-broken box helpers is used); HOTA is computed here from
Luiten et al. 2021, "HOTA: A Higher Order Metric for Evaluating Multi-Object Tracking", IJCV.

Conventions of the returned numbers (the paper's Table 1): ``mota``, ``motp``, ``idf1``, ``hota``, ``deta``,
``assa``, ``loca`` are percentages (x 100); ``motp`` is the mean IoU of matched pairs x 100, higher is better
(motmetrics' own MOTP is a distance, 1 - IoU); ``tp`` counts every matched truth box (switches included), ``gt``
the required truth boxes, ``fp``, ``fn``, ``idsw`` as usual.  A metric whose denominator is zero is NaN.

Usage (``tracks_df`` and ``truth_df`` as read from a run folder's ``tracks.csv`` and a scenario's
``truth/objects.csv``)::

    res = mot_metrics(tracks_df, truth_df, name="static-1")
    res.table_row()["mota"], res.table_row()["idsw"]
    public_summary(pool([res_a, res_b]))["mota"]   # counts added, like the paper's "Combined"
    res.mapping.head(1)          # frame, track_id, truth_id, iou, required  (for the TTC evaluation)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Optional, Sequence, Union

import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment

from ..geometry import rotated_iou
from ..io.tables import read_csv_checked, require_columns

BOX_COLUMNS: tuple[str, ...] = ("cx", "cy", "length", "beam", "angle")
TRACK_COLUMNS: tuple[str, ...] = ("frame", "id", *BOX_COLUMNS)
TRUTH_COLUMNS: tuple[str, ...] = ("frame", "id", *BOX_COLUMNS, "visibility")
#: HOTA's localisation thresholds alpha = 0.05, 0.10, ..., 0.95.
HOTA_ALPHAS: np.ndarray = np.arange(1, 20) * 0.05
_EPS = np.finfo(float).eps

IouFn = Callable[[np.ndarray, np.ndarray], np.ndarray]


# ----------------------------------------------------------------------------------------------- inputs
def _clean(df: pd.DataFrame, columns: Sequence[str], what: str) -> pd.DataFrame:
    """Copy of ``df`` with integer ``frame``/``id`` and float box columns; rows without frame/id dropped."""
    require_columns(df, columns, what)
    out = df.loc[:, list(columns)].copy()
    for c in columns:
        out[c] = pd.to_numeric(out[c], errors="coerce")
    out = out[np.isfinite(out["frame"].to_numpy(float)) & np.isfinite(out["id"].to_numpy(float))]
    out["frame"] = out["frame"].astype(np.int64)
    out["id"] = out["id"].astype(np.int64)
    dup = out.duplicated(["frame", "id"])
    if dup.any():
        f, i = out.loc[dup, ["frame", "id"]].iloc[0]
        raise ValueError(f"{what}: id {i} appears more than once in frame {f}")
    return out


def valid_boxes(boxes: np.ndarray) -> np.ndarray:
    """(N,) bool: rows of an (N, 5) box array that are finite with positive length and beam."""
    boxes = np.asarray(boxes, dtype=float).reshape(-1, 5)
    return np.isfinite(boxes).all(axis=1) & (boxes[:, 2] > 0) & (boxes[:, 3] > 0)


def iou_matrix(truth_boxes: np.ndarray, hyp_boxes: np.ndarray, iou_fn: Optional[IouFn] = None) -> np.ndarray:
    """(N, M) rotated IoU between N truth and M hypothesis boxes (N, 5), (M, 5); 0 for invalid boxes.

    Invalid boxes (non-finite, zero or negative size) never match anything.
    """
    a = np.asarray(truth_boxes, dtype=float).reshape(-1, 5)
    b = np.asarray(hyp_boxes, dtype=float).reshape(-1, 5)
    out = np.zeros((len(a), len(b)))
    va, vb = valid_boxes(a), valid_boxes(b)
    if va.any() and vb.any():
        fn = iou_fn or rotated_iou
        sub = np.asarray(fn(a[va], b[vb]), dtype=float)
        out[np.ix_(va, vb)] = np.clip(np.nan_to_num(sub, nan=0.0), 0.0, 1.0)
    return out


# ----------------------------------------------------------------------------------------------- frames
@dataclass
class FrameMatch:
    """One frame after the low-visibility filter.

    ``truth_ids`` (N,) required truth vessels, ``hyp_ids`` (M,) counted hypotheses, ``iou`` (N, M) between
    them; ``ignored`` (K, 3) rows ``(track_id, truth_id, iou)`` of hypotheses matched to low-visibility truth.
    """

    frame: int
    truth_ids: np.ndarray
    hyp_ids: np.ndarray
    iou: np.ndarray
    ignored: list = field(default_factory=list)


def filter_low_visibility(iou: np.ndarray, required: np.ndarray, threshold: float = 0.5
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Which hypotheses survive the removal of truth that is not required.

    ``iou`` (N, M) against *all* truth, ``required`` (N,) bool.  Matches all truth to all hypotheses
    (Hungarian, maximum IoU, only pairs with IoU >= ``threshold``); a hypothesis matched to a non-required
    truth is dropped.  Returns ``keep_hyp`` (M,) bool and the dropped pairs as index arrays ``(rows, cols)``.

    >>> filter_low_visibility(np.array([[0.9, 0.0], [0.0, 0.8]]), np.array([True, False]))[0]
    array([ True, False])
    """
    n, m = iou.shape
    keep = np.ones(m, dtype=bool)
    if n == 0 or m == 0 or required.all():
        return keep, np.zeros(0, np.int64), np.zeros(0, np.int64)
    gain = np.where(iou >= threshold, iou, 0.0)
    rows, cols = linear_sum_assignment(-gain)
    hit = gain[rows, cols] > 0
    rows, cols = rows[hit], cols[hit]
    drop = ~required[rows]
    keep[cols[drop]] = False
    return keep, rows[drop], cols[drop]


def _pair_ious(a: np.ndarray, b: np.ndarray, iou_fn: Optional[IouFn]) -> np.ndarray:
    """IoU of row-aligned box pairs a (P, 5), b (P, 5); 0 for invalid boxes and far-apart pairs."""
    out = np.zeros(len(a))
    ok = valid_boxes(a) & valid_boxes(b)
    reach = 0.5 * (np.hypot(a[:, 2], a[:, 3]) + np.hypot(b[:, 2], b[:, 3]))
    with np.errstate(invalid="ignore"):
        ok &= np.hypot(a[:, 0] - b[:, 0], a[:, 1] - b[:, 1]) <= reach * (1 + 1e-9)
    idx = np.flatnonzero(ok)
    if len(idx):
        if iou_fn is None:
            from harborwatch.geometry import rotated_iou_pairs

            vals = rotated_iou_pairs(a[idx], b[idx])
        else:
            vals = np.array([iou_fn(a[i:i + 1], b[i:i + 1])[0, 0] for i in idx], dtype=float)
        out[idx] = np.clip(np.nan_to_num(np.asarray(vals, dtype=float), nan=0.0), 0.0, 1.0)
    return out


def frame_matches(tracks: pd.DataFrame, truth: pd.DataFrame, *, threshold: float = 0.5,
                  min_visibility: float = 0.5, frames: Optional[Iterable[int]] = None,
                  iou_fn: Optional[IouFn] = None) -> list[FrameMatch]:
    """Per-frame IoU matrices of one sequence after the low-visibility filter (inputs as in :func:`mot_metrics`).

    The IoU of every same-frame (truth, track) pair of the whole sequence is computed in one vectorised call.
    """
    tr = _clean(tracks, TRACK_COLUMNS, "tracks").sort_values("frame", kind="stable")
    gt = _clean(truth, TRUTH_COLUMNS, "truth").sort_values("frame", kind="stable")
    tf, tid, tbox = tr["frame"].to_numpy(np.int64), tr["id"].to_numpy(np.int64), tr[list(BOX_COLUMNS)].to_numpy(float)
    gf, gid, gbox = gt["frame"].to_numpy(np.int64), gt["id"].to_numpy(np.int64), gt[list(BOX_COLUMNS)].to_numpy(float)
    vis = gt["visibility"].to_numpy(float)
    with np.errstate(invalid="ignore"):
        required_all = np.isfinite(vis) & (vis >= min_visibility) & valid_boxes(gbox)
    all_frames = np.union1d(tf, gf)
    if frames is not None:
        all_frames = np.union1d(all_frames, np.fromiter((int(f) for f in frames), np.int64))
    g0, g1 = np.searchsorted(gf, all_frames, "left"), np.searchsorted(gf, all_frames, "right")
    t0, t1 = np.searchsorted(tf, all_frames, "left"), np.searchsorted(tf, all_frames, "right")
    pi, pj = [], []
    for a0, a1, b0, b1 in zip(g0, g1, t0, t1):
        if a1 > a0 and b1 > b0:
            pi.append(np.repeat(np.arange(a0, a1), b1 - b0))
            pj.append(np.tile(np.arange(b0, b1), a1 - a0))
    pi_all = np.concatenate(pi) if pi else np.zeros(0, np.int64)
    pj_all = np.concatenate(pj) if pj else np.zeros(0, np.int64)
    vals = _pair_ious(gbox[pi_all], tbox[pj_all], iou_fn)
    out, offset = [], 0
    for f, a0, a1, b0, b1 in zip(all_frames, g0, g1, t0, t1):
        n, m = a1 - a0, b1 - b0
        iou = np.zeros((n, m))
        if n and m:
            iou = vals[offset:offset + n * m].reshape(n, m)
            offset += n * m
        required = required_all[a0:a1]
        keep, rows, cols = filter_low_visibility(iou, required, threshold)
        g_ids, t_ids = gid[a0:a1], tid[b0:b1]
        ignored = [(int(t_ids[c]), int(g_ids[r]), float(iou[r, c])) for r, c in zip(rows, cols)]
        out.append(FrameMatch(int(f), g_ids[required], t_ids[keep], iou[np.ix_(required, keep)], ignored))
    return out


# ----------------------------------------------------------------------------------------------- HOTA
@dataclass
class HotaCounts:
    """Per-alpha sums from which HOTA is computed and by which sequences are pooled.

    Each field is (19,) over :data:`HOTA_ALPHAS`: ``tp``, ``fn``, ``fp`` detection counts, ``loc`` the summed
    IoU of the TP matches, ``ass`` the summed association IoU A(c) over TP matches, ``ass_re`` / ``ass_pr`` the
    summed association recall / precision over TP matches.
    """

    tp: np.ndarray
    fn: np.ndarray
    fp: np.ndarray
    loc: np.ndarray
    ass: np.ndarray
    ass_re: np.ndarray
    ass_pr: np.ndarray

    @classmethod
    def zeros(cls) -> "HotaCounts":
        return cls(*(np.zeros(len(HOTA_ALPHAS)) for _ in range(7)))

    def __add__(self, other: "HotaCounts") -> "HotaCounts":
        return HotaCounts(*(getattr(self, k) + getattr(other, k) for k in self.__dataclass_fields__))

    def scores(self) -> dict:
        """HOTA, DetA, AssA, LocA, DetRe, DetPr, AssRe, AssPr as fractions (means over alpha)."""
        tp = self.tp
        with np.errstate(divide="ignore", invalid="ignore"):
            det_a = tp / np.maximum(1.0, tp + self.fn + self.fp)
            ass_a = np.where(tp > 0, self.ass / np.maximum(1.0, tp), 0.0)
            hota = np.sqrt(det_a * ass_a)
            loc_a = np.where(tp > 0, self.loc / np.maximum(1.0, tp), 1.0)
            res = {
                "hota": hota, "deta": det_a, "assa": ass_a, "loca": loc_a,
                "detre": tp / np.maximum(1.0, tp + self.fn), "detpr": tp / np.maximum(1.0, tp + self.fp),
                "assre": np.where(tp > 0, self.ass_re / np.maximum(1.0, tp), 0.0),
                "asspr": np.where(tp > 0, self.ass_pr / np.maximum(1.0, tp), 0.0),
            }
        if (self.tp + self.fn + self.fp).sum() == 0:
            return {k: float("nan") for k in res}
        return {k: float(np.mean(v)) for k, v in res.items()}


def hota_counts(matches: Sequence[FrameMatch]) -> HotaCounts:
    """HOTA sums of one sequence (Luiten et al. 2021, Sec. 5).

    Per frame, truth and hypotheses are matched once (Hungarian) maximising IoU weighted by the global
    alignment of the two ids (their soft Jaccard overlap over the whole sequence), which prefers pairings that
    are consistent over time; for each alpha, the matched pairs with IoU >= alpha are the TPs.  The association
    score of a TP pair c = (g, h) is A(c) = TPA / (TPA + FNA + FPA) with TPA the frames g and h are matched at
    that alpha, FNA the other frames of g, FPA the other frames of h.
    """
    gids = np.unique(np.concatenate([m.truth_ids for m in matches] + [np.zeros(0, np.int64)]))
    hids = np.unique(np.concatenate([m.hyp_ids for m in matches] + [np.zeros(0, np.int64)]))
    gpos = {g: i for i, g in enumerate(gids)}
    hpos = {h: i for i, h in enumerate(hids)}
    G, H, A = len(gids), len(hids), len(HOTA_ALPHAS)
    counts = HotaCounts.zeros()
    if G == 0 or H == 0:
        counts.fn += sum(len(m.truth_ids) for m in matches)
        counts.fp += sum(len(m.hyp_ids) for m in matches)
        return counts
    idx = [(np.array([gpos[g] for g in m.truth_ids], np.int64), np.array([hpos[h] for h in m.hyp_ids], np.int64))
           for m in matches]
    potential = np.zeros((G, H))
    g_count, h_count = np.zeros(G), np.zeros(H)
    for m, (gi, hi) in zip(matches, idx):
        s = m.iou
        denom = s.sum(axis=0, keepdims=True) + s.sum(axis=1, keepdims=True) - s
        soft = np.divide(s, denom, out=np.zeros_like(s), where=denom > _EPS)
        potential[np.ix_(gi, hi)] += soft
        g_count[gi] += 1
        h_count[hi] += 1
    alignment = potential / (g_count[:, None] + h_count[None, :] - potential)
    trip_a, trip_g, trip_h = [], [], []     # (alpha, truth, hypothesis) of every TP, kept sparse
    for m, (gi, hi) in zip(matches, idx):
        if len(gi) == 0 or len(hi) == 0:
            counts.fn += len(gi)
            counts.fp += len(hi)
            continue
        s = m.iou
        rows, cols = linear_sum_assignment(-(alignment[np.ix_(gi, hi)] * s))
        sim = s[rows, cols]
        ok = sim[None, :] >= HOTA_ALPHAS[:, None] - _EPS  # (A, K)
        n_ok = ok.sum(axis=1)
        counts.tp += n_ok
        counts.fn += len(gi) - n_ok
        counts.fp += len(hi) - n_ok
        counts.loc += (ok * sim[None, :]).sum(axis=1)
        a_idx, k_idx = np.nonzero(ok)
        trip_a.append(a_idx)
        trip_g.append(gi[rows[k_idx]])
        trip_h.append(hi[cols[k_idx]])
    if trip_a:
        key = (np.concatenate(trip_a) * G + np.concatenate(trip_g)) * H + np.concatenate(trip_h)
        uniq, tpa = np.unique(key, return_counts=True)       # TPA of each (alpha, g, h) that ever matched
        a_u, rest = np.divmod(uniq, G * H)
        g_u, h_u = np.divmod(rest, H)
        tpa = tpa.astype(float)
        counts.ass = np.bincount(a_u, tpa * tpa / (g_count[g_u] + h_count[h_u] - tpa), minlength=A)
        counts.ass_re = np.bincount(a_u, tpa * tpa / g_count[g_u], minlength=A)
        counts.ass_pr = np.bincount(a_u, tpa * tpa / h_count[h_u], minlength=A)
    return counts


# ----------------------------------------------------------------------------------------------- CLEAR / ID
def _accumulate(matches: Sequence[FrameMatch], threshold: float):
    import motmetrics as mm

    acc = mm.MOTAccumulator(auto_id=False)
    for m in matches:
        dist = 1.0 - m.iou
        dist = np.where(m.iou >= threshold, dist, np.nan) if m.iou.size else np.empty(m.iou.shape)
        acc.update(m.truth_ids.tolist(), m.hyp_ids.tolist(), dist, frameid=m.frame)
    return acc


_MM_METRICS = ["num_frames", "num_objects", "num_predictions", "num_detections", "num_switches",
               "num_false_positives", "num_misses", "idtp", "idfp", "idfn", "motp", "mostly_tracked",
               "partially_tracked", "mostly_lost", "num_fragmentations", "num_unique_objects"]


def _pct(num: float, den: float) -> float:
    return float(100.0 * num / den) if den > 0 else float("nan")


def mota(gt, fn, fp, idsw):
    """MOTA in percent, ``100 (1 - (FN + FP + IDSW) / GT)``, NaN where ``gt`` is 0; scalars or arrays
    (e.g. pandas columns of counts pooled per configuration).

    >>> mota(200, 10, 5, 1), mota(0, 0, 0, 0)
    (92.0, nan)
    >>> mota(np.array([100, 50]), np.array([0, 5]), np.array([0, 0]), np.array([0, 0])).tolist()
    [100.0, 90.0]
    """
    gt = np.asarray(gt, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(gt > 0, 100.0 * (1.0 - (np.asarray(fn) + np.asarray(fp) + np.asarray(idsw)) / gt), np.nan)
    return float(out) if out.ndim == 0 else out


def summarize(counts: dict) -> dict:
    """Metrics from raw counts (the keys :func:`mot_metrics` puts in ``summary``, summed for pooling).

    Needs ``gt, tp, fp, fn, idsw, iou_sum, idtp, idfp, idfn, hota_counts``; returns them plus ``mota``,
    ``motp``, ``idf1``, ``idp``, ``idr``, ``recall``, ``precision`` (percent) and the HOTA family (percent).
    """
    out = dict(counts)
    gt, tp, fp = counts["gt"], counts["tp"], counts["fp"]
    out["mota"] = mota(gt, counts["fn"], fp, counts["idsw"])
    out["motp"] = _pct(counts["iou_sum"], tp)
    out["idf1"] = _pct(2 * counts["idtp"], 2 * counts["idtp"] + counts["idfp"] + counts["idfn"])
    out["idp"] = _pct(counts["idtp"], counts["idtp"] + counts["idfp"])
    out["idr"] = _pct(counts["idtp"], counts["idtp"] + counts["idfn"])
    out["recall"] = _pct(tp, gt)
    out["precision"] = _pct(tp, tp + fp)
    for k, v in counts["hota_counts"].scores().items():
        out[k] = 100.0 * v
    return out


@dataclass
class MotResult:
    """Evaluation of one sequence.

    ``summary`` dict (see :func:`summarize`; JSON-able except ``hota_counts``), ``accumulator`` the motmetrics
    accumulator (its ``mot_events`` list every match, miss, false positive and switch), ``mapping`` a
    DataFrame ``frame, track_id, truth_id, iou, required`` pairing each matched track with its truth vessel
    per frame (``required`` False for vessels less than half visible, matched per frame by maximum IoU).
    """

    name: str
    summary: dict
    accumulator: object
    mapping: pd.DataFrame

    def table_row(self) -> dict:
        """The JSON-able metrics (what report.json's "mot" holds)."""
        return public_summary(self.summary)


_PUBLIC = ("mota", "motp", "idf1", "hota", "deta", "assa", "loca", "tp", "fp", "fn", "idsw", "gt",
           "idp", "idr", "recall", "precision", "frames", "mostly_tracked", "partially_tracked",
           "mostly_lost", "fragmentations")


def public_summary(summary: dict) -> dict:
    """The JSON-able part of a summary: metrics as float (percent), counts as int; NaN (no truth) as None."""
    out = {}
    for k in _PUBLIC:
        if k in summary:
            v = summary[k]
            if isinstance(v, (int, np.integer)):
                out[k] = int(v)
            else:
                out[k] = float(v) if np.isfinite(v) else None
    return out


def _empty_mapping() -> pd.DataFrame:
    return pd.DataFrame({"frame": np.zeros(0, np.int64), "track_id": np.zeros(0, np.int64),
                         "truth_id": np.zeros(0, np.int64), "iou": np.zeros(0), "required": np.zeros(0, bool)})


def _mapping(acc, matches: Sequence[FrameMatch]) -> pd.DataFrame:
    ev = acc.mot_events
    hit = ev[ev["Type"].isin(["MATCH", "SWITCH"])]
    rows = pd.DataFrame({
        "frame": hit.index.get_level_values("FrameId").astype(np.int64),
        "track_id": hit["HId"].astype(np.int64).to_numpy(),
        "truth_id": hit["OId"].astype(np.int64).to_numpy(),
        "iou": 1.0 - hit["D"].astype(float).to_numpy(),
        "required": True,
    })
    extra = [(m.frame, t, g, i, False) for m in matches for (t, g, i) in m.ignored]
    if extra:
        rows = pd.concat([rows, pd.DataFrame(extra, columns=rows.columns)], ignore_index=True)
    return rows.sort_values(["frame", "track_id"], kind="stable").reset_index(drop=True)


def mot_metrics(tracks: pd.DataFrame, truth: pd.DataFrame, *, name: str = "sequence",
                iou_threshold: float = 0.5, min_visibility: float = 0.5, frames: Optional[Iterable[int]] = None,
                iou_fn: Optional[IouFn] = None) -> MotResult:
    """MOTA, MOTP, IDF1, HOTA and counts of one sequence.

    ``tracks``: DataFrame with at least ``frame, id, cx, cy, length, beam, angle`` (tracks.csv); ``truth``: the
    same plus ``visibility`` in [0, 1] (truth/objects.csv).  Boxes in px; ``frame`` 0-based.  Frames present in
    either (or listed in ``frames``) are evaluated; a track in a frame without truth is a false positive.
    Truth with ``visibility < min_visibility`` (or NaN, or an invalid box) is not required; tracks matched to
    it are not counted.  ``iou_fn(a (N,5), b (M,5)) -> (N,M)`` defaults to ``harborwatch.geometry.rotated_iou``.
    """
    if not 0.0 < iou_threshold <= 1.0:
        raise ValueError(f"iou_threshold must be in (0, 1], got {iou_threshold}")
    matches = frame_matches(tracks, truth, threshold=iou_threshold, min_visibility=min_visibility,
                            frames=frames, iou_fn=iou_fn)
    acc = _accumulate(matches, iou_threshold)
    import motmetrics as mm

    mh = mm.metrics.create()
    if len(matches):
        raw = mh.compute(acc, metrics=_MM_METRICS, return_dataframe=False)
    else:
        raw = {k: 0 for k in _MM_METRICS}
    tp = int(raw["num_detections"])
    mapping = _mapping(acc, matches) if len(matches) else _empty_mapping()
    req = mapping.loc[mapping["required"].to_numpy(bool)]
    counts = {
        "frames": len(matches), "gt": int(raw["num_objects"]), "tp": tp, "fp": int(raw["num_false_positives"]),
        "fn": int(raw["num_misses"]), "idsw": int(raw["num_switches"]),
        "iou_sum": float(req["iou"].sum()), "predictions": int(raw["num_predictions"]),
        "idtp": int(raw["idtp"]), "idfp": int(raw["idfp"]), "idfn": int(raw["idfn"]),
        "mostly_tracked": int(raw["mostly_tracked"]), "partially_tracked": int(raw["partially_tracked"]),
        "mostly_lost": int(raw["mostly_lost"]), "fragmentations": int(raw["num_fragmentations"]),
        "hota_counts": hota_counts(matches),
    }
    return MotResult(name, summarize(counts), acc, mapping)


_SUMMED = ("frames", "gt", "tp", "fp", "fn", "idsw", "iou_sum", "predictions", "idtp", "idfp", "idfn",
           "mostly_tracked", "partially_tracked", "mostly_lost", "fragmentations", "hota_counts")


def pool(results: Sequence[Union[MotResult, dict]]) -> dict:
    """Metrics over several sequences with their counts added (the paper's "Combined" row).

    Accepts :class:`MotResult` objects or their ``summary`` dicts.  HOTA pools its per-alpha TP/FN/FP and
    association sums, i.e. AssA and LocA are TP-weighted means over the sequences.
    """
    summaries = [r.summary if isinstance(r, MotResult) else r for r in results]
    if not summaries:
        raise ValueError("pool() needs at least one sequence")
    total = {k: sum((s[k] for s in summaries[1:]), summaries[0][k]) for k in _SUMMED}
    return summarize(total)


# ----------------------------------------------------------------------------------------------- files
def mot_metrics_dirs(run_dir: Union[str, Path], truth_dir: Union[str, Path], **kwargs) -> MotResult:
    """:func:`mot_metrics` of ``run_dir/tracks.csv`` against ``truth_dir/[truth/]objects.csv``.

    ``truth_dir`` may be a scenario directory (with ``truth/``) or its ``truth/`` folder; when a
    ``scenario.json`` gives ``frames``, every frame is evaluated.
    """
    run_dir, truth_dir = Path(run_dir), Path(truth_dir)
    tdir = truth_dir / "truth" if (truth_dir / "truth" / "objects.csv").is_file() else truth_dir
    tracks = read_csv_checked(run_dir / "tracks.csv", TRACK_COLUMNS, "tracks")
    truth = read_csv_checked(tdir / "objects.csv", TRUTH_COLUMNS, "truth")
    frames = None
    scen = tdir.parent / "scenario.json" if tdir.name == "truth" else tdir / "scenario.json"
    if scen.is_file() and "frames" not in kwargs:
        import json

        try:
            n = json.loads(scen.read_text()).get("frames")
            if isinstance(n, int) and n > 0:
                frames = range(n)
        except (ValueError, OSError):
            frames = None
    kwargs.setdefault("name", run_dir.name)
    return mot_metrics(tracks, truth, frames=frames, **kwargs)


__all__ = ["BOX_COLUMNS", "HOTA_ALPHAS", "FrameMatch", "HotaCounts", "MotResult", "filter_low_visibility",
           "frame_matches", "hota_counts", "iou_matrix", "mot_metrics", "mot_metrics_dirs", "mota", "pool",
           "public_summary", "read_csv_checked", "summarize", "valid_boxes"]
