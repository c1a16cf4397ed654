"""TTC evaluation: predicted time to collision against simulator truth, per colliding pair of vessels.

Like the paper's Tables 2-3: for each truth pair that collides, over the frames before contact, how many
frames got an estimate, how many were missed, and the errors of the estimates; this is the ``"ttc"`` section
of ``report.json`` (DESIGN.md).

Inputs (DataFrames, or files through :func:`evaluate_ttc`):

* ``collisions`` — a run's ``collisions.csv``: ``frame, time, a, b, ttc, ...`` with ``a, b`` *track* ids;
* ``truth`` — ``truth/ttc.csv``: ``frame, time, a, b, ttc, ttc_box`` with ``a, b`` *truth* ids, every frame
  before contact of every pair that will touch (``inf`` where that outline never touches);
* ``mapping`` — which truth vessel each track is, frame by frame: a DataFrame ``frame, track_id, truth_id``
  (what :func:`harborwatch.eval.mot.mot_metrics` returns as ``MotResult.mapping``; extra columns are
  ignored), a dict ``{(frame, track_id): truth_id}``, or ``None`` for "track ids are truth ids".

Definitions (one truth pair A < B, truth column ``ttc`` by default, ``ttc_box`` on request):

* ``frames``: truth rows of the pair with a finite truth TTC >= 0 (frames before contact);
* an *estimate* for such a frame: a collisions row of the same frame whose two tracks map, in that frame, to
  A and B (either order) with a finite TTC >= 0; several rows for one truth pair in one frame (two tracks
  on one vessel) -> the smallest TTC, the warning the operator would see;
* ``estimated``: frames with an estimate; ``missed`` = ``frames - estimated``;
* errors e = estimate - truth (s) over the estimated frames: ``mean_abs_error`` mean |e|, ``mean_error``
  mean e (bias), ``std_error`` population standard deviation of e, ``mse`` mean e², ``max_abs_error``;
  ``None`` (JSON null) when the pair has no estimate;
* ``interval_frames``: the estimated frames whose estimate carries an interval (``ttc_low``/``ttc_high``
  columns, not NaN; either end may be inf); ``interval_coverage``: the fraction of them whose truth lies
  inside it (a 5-95 % interval should hold about 0.90); ``truth_before_interval``: the fraction whose truth
  comes before ``ttc_low`` (the contact earlier than the interval says: the dangerous side, an infinite
  ``ttc_low`` included); both ``None`` without interval columns or such frames;
* ``worst_mean_abs_error``: the largest ``mean_abs_error`` over the pairs (None when none has estimates);
  ``total_missed``, ``total_frames``, ``total_estimated``: sums over the pairs; ``interval_frames``,
  ``interval_coverage`` and ``truth_before_interval`` at the top level: the same over every pair's frames;
* ``false_alarms``: estimates (frame and pair, after merging duplicates) for pairs of truth vessels that
  never collide (by the chosen truth column), listed per pair in ``false_alarm_pairs`` ``[{"truth_a", "truth_b", "frames"}]``;
* ``unmapped_estimates``: estimate rows where a track maps to no truth vessel in that frame (or both tracks
  to the same one) — a track on nothing; ``extra_estimates``: estimates for a colliding pair in a frame
  without a finite truth TTC (for example after contact), also per frame and pair; ``invalid_estimates``:
  rows whose TTC is NaN, inf or negative (they are not estimates; inf means "no contact").

>>> import pandas as pd
>>> truth = pd.DataFrame({"frame": [0, 1, 2], "time": [0.0, 0.1, 0.2], "a": 1, "b": 2,
...                       "ttc": [0.3, 0.2, 0.1], "ttc_box": [0.3, 0.2, 0.1]})
>>> est = pd.DataFrame({"frame": [0, 1], "time": [0.0, 0.1], "a": 7, "b": 5, "ttc": [0.35, 0.2]})
>>> rep = ttc_errors(est, truth, {(0, 5): 1, (0, 7): 2, (1, 5): 1, (1, 7): 2})
>>> rep["pairs"][0]["missed"], round(rep["pairs"][0]["mean_abs_error"], 3)
(1, 0.025)
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Optional, Union

import numpy as np
import pandas as pd

from ..io.tables import read_csv_checked, require_columns

__all__ = ["TRUTH_COLUMNS", "COLLISION_COLUMNS", "mapping_frame", "match_estimates", "ttc_errors", "evaluate_ttc"]

#: Columns required of ``truth/ttc.csv`` and of a run's ``collisions.csv`` (DESIGN.md).
TRUTH_COLUMNS: tuple[str, ...] = ("frame", "time", "a", "b", "ttc", "ttc_box")
COLLISION_COLUMNS: tuple[str, ...] = ("frame", "time", "a", "b", "ttc", "ttc_low", "ttc_high", "tcpa", "dcpa",
                                      "method")
_NEEDED_COLLISION = ("frame", "a", "b", "ttc")  # what the evaluation reads

MappingLike = Union[pd.DataFrame, Mapping, None]


def _ints(series: pd.Series) -> np.ndarray:
    """Integer ids/frames; non-numeric or non-finite values become -1 (never a valid id)."""
    x = pd.to_numeric(series, errors="coerce").to_numpy(dtype=np.float64)
    ok = np.isfinite(x)
    return np.where(ok, x, -1).astype(np.int64)


def _floats(series: pd.Series) -> np.ndarray:
    return pd.to_numeric(series, errors="coerce").to_numpy(dtype=np.float64)


def mapping_frame(mapping: MappingLike) -> Optional[pd.DataFrame]:
    """The track -> truth mapping as a DataFrame ``frame, track_id, truth_id`` (int64), one row per
    (frame, track_id) (the first where duplicated), or None for the identity mapping."""
    if mapping is None:
        return None
    if isinstance(mapping, pd.DataFrame):
        require_columns(mapping, ("frame", "track_id", "truth_id"), "mapping")
        df = pd.DataFrame({k: _ints(mapping[k]) for k in ("frame", "track_id", "truth_id")})
    else:
        items = list(dict(mapping).items())
        if items and not all(isinstance(k, tuple) and len(k) == 2 for k, _ in items):
            raise ValueError("mapping dict keys must be (frame, track_id) tuples")
        df = pd.DataFrame({"frame": np.array([k[0] for k, _ in items], dtype=np.int64),
                           "track_id": np.array([k[1] for k, _ in items], dtype=np.int64),
                           "truth_id": np.array([v for _, v in items], dtype=np.int64)})
    df = df[(df["frame"] >= 0) & (df["track_id"] > 0) & (df["truth_id"] > 0)]
    return df.drop_duplicates(["frame", "track_id"], keep="first").reset_index(drop=True)


def _truth_pairs(truth: pd.DataFrame, column: str) -> pd.DataFrame:
    """Truth rows as ``frame, time, truth_a, truth_b, truth_ttc`` (a < b), finite TTC >= 0 only; also the set
    of pairs that collide."""
    require_columns(truth, ("frame", "time", "a", "b", column), "truth")
    a, b = _ints(truth["a"]), _ints(truth["b"])
    df = pd.DataFrame({"frame": _ints(truth["frame"]), "time": _floats(truth["time"]),
                       "truth_a": np.minimum(a, b), "truth_b": np.maximum(a, b),
                       "truth_ttc": _floats(truth[column])})
    with np.errstate(invalid="ignore"):
        keep = (np.isfinite(df["truth_ttc"].to_numpy()) & (df["truth_ttc"].to_numpy() >= 0)
                & (df["frame"].to_numpy() >= 0) & (df["truth_a"].to_numpy() > 0)
                & (df["truth_a"].to_numpy() != df["truth_b"].to_numpy()))
    df = df[keep].drop_duplicates(["frame", "truth_a", "truth_b"], keep="first")
    return df.sort_values(["truth_a", "truth_b", "frame"], kind="stable").reset_index(drop=True)


def _estimates(collisions: pd.DataFrame, mapping: Optional[pd.DataFrame]) -> tuple[pd.DataFrame, dict]:
    """Collision rows mapped to truth ids: ``frame, truth_a, truth_b, est_ttc, est_low, est_high`` (the row of
    the smallest TTC per key; the interval NaN without ``ttc_low``/``ttc_high`` columns), and the counts of
    unmapped and invalid rows."""
    require_columns(collisions, _NEEDED_COLLISION, "collisions")
    frame, ta, tb = _ints(collisions["frame"]), _ints(collisions["a"]), _ints(collisions["b"])
    ttc = _floats(collisions["ttc"])
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(ttc) & (ttc >= 0)
    counts = {"invalid_estimates": int((~valid).sum())}
    nan = np.full(len(ttc), np.nan)
    low = _floats(collisions["ttc_low"]) if "ttc_low" in collisions else nan
    high = _floats(collisions["ttc_high"]) if "ttc_high" in collisions else nan
    df = pd.DataFrame({"frame": frame, "a": ta, "b": tb, "est_ttc": ttc, "est_low": low, "est_high": high})[valid]
    if mapping is None:
        ga, gb = df["a"].to_numpy(), df["b"].to_numpy()
    else:
        key = mapping.set_index(["frame", "track_id"])["truth_id"]
        look = lambda col: key.reindex(pd.MultiIndex.from_arrays([df["frame"], df[col]])).to_numpy()  # noqa: E731
        ga, gb = look("a"), look("b")
        ga = np.where(np.isnan(ga.astype(np.float64)), -1, ga).astype(np.int64)
        gb = np.where(np.isnan(gb.astype(np.float64)), -1, gb).astype(np.int64)
    mapped = (ga > 0) & (gb > 0) & (ga != gb) & (df["frame"].to_numpy() >= 0)
    counts["unmapped_estimates"] = int((~mapped).sum())
    est = pd.DataFrame({"frame": df["frame"].to_numpy()[mapped], "truth_a": np.minimum(ga, gb)[mapped],
                        "truth_b": np.maximum(ga, gb)[mapped], "est_ttc": df["est_ttc"].to_numpy()[mapped],
                        "est_low": df["est_low"].to_numpy()[mapped], "est_high": df["est_high"].to_numpy()[mapped]})
    est = est.sort_values(["frame", "truth_a", "truth_b", "est_ttc"], kind="stable")
    est = est.drop_duplicates(["frame", "truth_a", "truth_b"], keep="first").reset_index(drop=True)
    return est, counts


def match_estimates(collisions: pd.DataFrame, truth: pd.DataFrame, mapping: MappingLike = None,
                    truth_column: str = "ttc") -> pd.DataFrame:
    """One row per truth frame before contact: ``frame, time, truth_a, truth_b, truth_ttc, est_ttc, est_low,
    est_high`` with the estimate NaN where missed (see the module docstring for the rules).  Sorted by pair, then frame; the
    table behind both :func:`ttc_errors` and :func:`harborwatch.viz.plots.plot_ttc_vs_truth`."""
    rows = _truth_pairs(truth, truth_column)
    est, _ = _estimates(collisions, mapping_frame(mapping))
    out = rows.merge(est, on=["frame", "truth_a", "truth_b"], how="left")
    return out.sort_values(["truth_a", "truth_b", "frame"], kind="stable").reset_index(drop=True)


def _none_if_nan(x: float) -> Optional[float]:
    return None if not np.isfinite(x) else float(x)


def _interval_counts(tru: np.ndarray, low: np.ndarray, high: np.ndarray) -> tuple[int, int, int]:
    """Frames with an interval (``low`` and ``high`` not NaN; ``low`` may be inf: fewer than 5 % of the samples
    touch), those holding the truth, those whose truth comes before ``low``."""
    with np.errstate(invalid="ignore"):
        ok = ~np.isnan(low) & ~np.isnan(high) & np.isfinite(tru)
        inside = ok & (tru >= low) & (tru <= high)
        before = ok & (tru < low)
    return int(ok.sum()), int(inside.sum()), int(before.sum())


def _ratio(k: int, n: int) -> Optional[float]:
    return float(k / n) if n else None


def _pair_stats(est: np.ndarray, tru: np.ndarray, low: np.ndarray, high: np.ndarray) -> dict:
    have = ~np.isnan(est)
    e = est[have] - tru[have]
    n = int(have.sum())
    m, inside, before = _interval_counts(tru[have], low[have], high[have])
    stats = {"frames": int(len(est)), "estimated": n, "missed": int(len(est) - n), "interval_frames": m,
             "interval_coverage": _ratio(inside, m), "truth_before_interval": _ratio(before, m)}
    if n:
        stats.update(mean_abs_error=float(np.mean(np.abs(e))), mean_error=float(np.mean(e)),
                     std_error=float(np.std(e)), mse=float(np.mean(e * e)), max_abs_error=float(np.max(np.abs(e))))
    else:
        stats.update(mean_abs_error=None, mean_error=None, std_error=None, mse=None, max_abs_error=None)
    return stats


def ttc_errors(collisions: pd.DataFrame, truth: pd.DataFrame, mapping: MappingLike = None,
               truth_column: str = "ttc") -> dict:
    """The ``"ttc"`` section of report.json from DataFrames (pure; JSON-able; definitions in the module
    docstring).  ``truth_column`` is ``"ttc"`` (true hulls) or ``"ttc_box"`` (true oriented boxes)."""
    if truth_column not in ("ttc", "ttc_box"):
        raise ValueError(f"truth_column must be 'ttc' or 'ttc_box', got {truth_column!r}")
    rows = _truth_pairs(truth, truth_column)
    est, counts = _estimates(collisions, mapping_frame(mapping))
    merged = rows.merge(est, on=["frame", "truth_a", "truth_b"], how="left")
    pairs = []
    for (a, b), g in merged.groupby(["truth_a", "truth_b"], sort=True):
        pairs.append({"truth_a": int(a), "truth_b": int(b),
                      **_pair_stats(*(g[c].to_numpy(np.float64) for c in ("est_ttc", "truth_ttc", "est_low",
                                                                            "est_high")))})
    have = ~np.isnan(merged["est_ttc"].to_numpy(np.float64))
    m, inside, before = _interval_counts(*(merged[c].to_numpy(np.float64)[have]
                                           for c in ("truth_ttc", "est_low", "est_high")))
    colliding = set(zip(rows["truth_a"].tolist(), rows["truth_b"].tolist()))
    keyed = est.merge(rows[["frame", "truth_a", "truth_b"]], on=["frame", "truth_a", "truth_b"], how="left",
                      indicator=True)
    unmatched = keyed[keyed["_merge"] == "left_only"]
    is_pair = np.array([(a, b) in colliding for a, b in zip(unmatched["truth_a"], unmatched["truth_b"])], bool)
    alarms = unmatched[~is_pair] if len(unmatched) else unmatched
    false_pairs = [{"truth_a": int(a), "truth_b": int(b), "frames": int(len(g))}
                   for (a, b), g in alarms.groupby(["truth_a", "truth_b"], sort=True)]
    maes = [p["mean_abs_error"] for p in pairs if p["mean_abs_error"] is not None]
    return {
        "pairs": pairs,
        "worst_mean_abs_error": max(maes) if maes else None,
        "total_missed": int(sum(p["missed"] for p in pairs)),
        "total_frames": int(sum(p["frames"] for p in pairs)),
        "total_estimated": int(sum(p["estimated"] for p in pairs)),
        "interval_frames": m,
        "interval_coverage": _ratio(inside, m),
        "truth_before_interval": _ratio(before, m),
        "false_alarms": int(len(alarms)),
        "false_alarm_pairs": false_pairs,
        "extra_estimates": int(is_pair.sum()),
        **counts,
        "truth_column": truth_column,
    }


def evaluate_ttc(collisions_csv: Union[str, Path], truth_csv: Union[str, Path], mapping: MappingLike = None,
                 truth_column: str = "ttc") -> dict:
    """:func:`ttc_errors` of a run's ``collisions.csv`` against ``truth/ttc.csv`` (paths).

    Missing files raise ``FileNotFoundError``, unreadable ones or missing columns a one-line ``ValueError``;
    an empty file (header only or nothing) is an empty table.
    """
    collisions = read_csv_checked(collisions_csv, _NEEDED_COLLISION, "collisions")
    truth = read_csv_checked(truth_csv, ("frame", "time", "a", "b", truth_column), "truth TTC")
    return ttc_errors(collisions, truth, mapping, truth_column)
