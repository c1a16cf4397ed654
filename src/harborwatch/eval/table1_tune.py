"""Post-processing of the learned detector for Table 1, chosen on held-out scenes (never the Table 1 ones).

    python -m harborwatch.eval.table1_tune --out DIR [--seeds 1 2] [--frames 150] [--presets ...] [--jobs 2]
                                           [--configs JSON]

The Table 1 scenes are the four presets at seed 0 (:mod:`harborwatch.eval.table1`); this renders the same
presets at other seeds (default 1 and 2, ``--frames`` each), runs :class:`harborwatch.detect.Detector` once per
frame at a low score threshold (``CACHE_MIN_SCORE``) and caches every detection (raw boxes) with its mask area
(``DIR/<preset>-s<seed>/detections.csv``).  Greedy rotated NMS is consistent under a higher score threshold (a
box is only suppressed by higher-scoring ones), so the detections of any threshold >= the cache's are a
filter of the cache (the minimum area is applied after NMS here, before it in the detector: an
approximation).  The box calibration (``Detector(box_scale=..., box_margin=...)``) is fitted on these
pairs (:func:`fit_box_calibration`, ``DIR/box_scale_fit.json``), then a sweep (coordinate ascent over :data:`GRID`,
passes repeated until one changes nothing, at most :data:`MAX_PASSES`, so that the threshold is chosen again
once ``n_init`` and the second stage have moved: box calibration, score threshold, tracker ``n_init``, minimum mask area, the tracker's
second-stage ``low_score`` (ByteTrack's association of the detections under the threshold to confirmed
tracks; off or a floor below the threshold), the boxes' minimum aspect ``min_aspect`` (length / beam, boxes cut by
the image border exempt: :func:`harborwatch.detect.infer.vessel_shaped`), the hits ``low_n_init`` after which a
track started by the second stage's detections is confirmed (off: they start none), how long a tentative track
outlives a gap in its detections (``tentative_max_age_s``; 0: none), starting from :data:`START`, the
model card's 0.65 / 3 / 12 px with raw boxes, no second stage, no aspect filter and no gaps) replays them through the same tracker and
MOT scoring as Table 1 (:func:`harborwatch.eval.table1.track_scenario`, the frames of the video still feed
camera-motion compensation) without running the network again.
``--configs`` scores only the configurations it lists (e.g. a few operating points on longer held-out scenes,
``--frames 600``, where the full ascent would take hours); ``--jobs N`` scores each configuration's scenes in N
processes.  Writes ``DIR/sweep.csv`` (one row per configuration and scene; its ``box_scale`` column is the box calibration,
``0.9x0.775`` for factors, ``1x1-3x4.5px`` with margins) and prints the pooled MOTA per configuration.
``--calibrate`` writes the best configuration into the model file as its operating point
(:mod:`harborwatch.detect.calibration`: ``box_scale``, ``box_margin``, ``score_threshold``, ``n_init``,
``min_area``, ``low_score``, ``min_aspect``, ``low_n_init``, ``tentative_max_age_s``; with ``--detector-scale S`` the box calibration as ``box_scale_tiled`` and
``box_margin_tiled`` and ``scale`` S, so that the
detector runs tiled at S by default), which the detector, ``table1 --detector model`` and ``harborwatch run
--detector model`` then use.  To choose between input scales, sweep each into its own ``--out`` and calibrate
with the best.  ``--calibrate-box`` writes only the fitted box calibration, for the other input (e.g. the
letterboxed frame of a model whose operating point was chosen tiled), without a sweep.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shlex
import sys
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np
import pandas as pd

from harborwatch.eval.mot import mota
from harborwatch.eval.table1 import DETECTION_CSV_COLUMNS, PRESETS
from harborwatch.track.tracker import score_floor

CACHE_MIN_SCORE = 0.3
CACHE_COLUMNS = (*DETECTION_CSV_COLUMNS, "area")
#: Values tried per axis, in the order of the ascent: box calibration (length, beam factors, length, beam
#: margins px; "fit" = :func:`fit_box_calibration` on these scenes), score threshold, tracker n_init, minimum mask area px, the tracker's
#: second-stage floor (None: off; a floor not below the threshold means off, :func:`_valid`), the boxes' minimum
#: length / beam (1: off; the simulator's hulls are 2.6-7.8), the second stage's track births (None: off; else the
#: consecutive hits that confirm such a track, never below the n_init values above), and how long a tentative track
#: outlives a gap in its detections, s (0: it dies at its first miss; :class:`harborwatch.track.TrackerParams`).
GRID: dict[str, Sequence[Any]] = {"box_scale": ((1.0, 1.0, 0.0, 0.0), "fit"),
                                  "min_score": (0.5, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.875, 0.9, 0.925, 0.95),
                                  "n_init": (3, 4, 5, 6, 8), "min_area": (12, 40, 100),
                                  "low_score": (None, 0.5, 0.6, 0.7, 0.8),
                                  "min_aspect": (1.0, 1.5, 1.8, 2.0, 2.2, 2.4),
                                  "low_n_init": (None, 8, 10, 15, 20, 30),
                                  "tentative_max_age_s": (0.0, 0.1, 0.2, 0.3, 0.5)}
#: Coordinate-ascent passes at most (a pass that changes nothing ends the sweep).
MAX_PASSES = 3
#: Where the coordinate ascent starts: the model card's settings, raw boxes, no second stage, no aspect filter.
START = ((1.0, 1.0, 0.0, 0.0), 0.65, 3, 12, None, 1.0, None, 0.0)
BOX = ["cx", "cy", "length", "beam", "angle"]


def candidate_pairs(scenes: list[tuple[str, int, Path]], caches: dict, min_score: float = 0.65
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Every cached detection (score >= ``min_score``) with the truth box it overlaps most (rotated IoU >=
    0.1), as two (P, 5) arrays: detections, truths."""
    from harborwatch.eval.mot import TRUTH_COLUMNS
    from harborwatch.geometry import rotated_iou
    from harborwatch.io.tables import read_csv_checked

    D, T = [], []
    for preset, seed, sdir in scenes:
        truth = read_csv_checked(Path(sdir) / "truth" / "objects.csv", TRUTH_COLUMNS, "truth")
        tg = {int(f): g[BOX].to_numpy(float) for f, g in truth.groupby("frame")}
        det = caches[(preset, seed)]
        for k, d in det[det["score"] >= min_score].groupby("frame"):
            g = tg.get(int(k))
            if g is None:
                continue
            db = d[BOX].to_numpy(float)
            iou = rotated_iou(db, g)
            j = iou.argmax(axis=1)
            ok = iou.max(axis=1) >= 0.1
            D.append(db[ok]), T.append(g[j[ok]])
    return (np.concatenate(D), np.concatenate(T)) if D else (np.zeros((0, 5)), np.zeros((0, 5)))


def box_calibration(box: Sequence[float]) -> tuple[tuple[float, float], tuple[float, float]]:
    """``(factors, margins)`` of a box calibration given as ``(fl, fb)`` or ``(fl, fb, ml, mb)``.

    >>> box_calibration((0.9, 0.8)), box_calibration((1, 1, 3, 4.5))
    (((0.9, 0.8), (0.0, 0.0)), ((1.0, 1.0), (3.0, 4.5)))
    """
    from harborwatch.detect.calibration import box_factors, box_margins

    try:
        b = list(box)
    except TypeError:
        b = []
    if len(b) not in (2, 4):
        raise ValueError(f"a box calibration is (fl, fb) or (fl, fb, ml, mb); got {box!r}")
    return box_factors(b[:2], "box factors"), (box_margins(b[2:], "box margins") if len(b) == 4 else (0.0, 0.0))


def box_label(box: Sequence[float]) -> str:
    """The sweep table's ``box_scale`` column: ``0.9x0.775`` (factors), ``1x1-3x4.5px`` (with margins)."""
    (fl, fb), (ml, mb) = box_calibration(box)
    return f"{fl:g}x{fb:g}" + ("" if (ml, mb) == (0.0, 0.0) else f"-{ml:g}x{mb:g}px")


def fit_box_calibration(D: np.ndarray, T: np.ndarray, lengths=np.arange(0.9, 1.051, 0.025),
                        beams=np.arange(0.5, 1.001, 0.025), length_margins=np.arange(0.0, 12.01, 0.5),
                        beam_margins=np.arange(0.0, 12.01, 0.5)) -> tuple[tuple, dict]:
    """The box calibration ``(fl, fb, ml, mb)`` that maximises the summed rotated IoU of the detection / truth
    pairs at IoU >= 0.5, over two families: factors alone (``lengths`` x ``beams``) and margins alone
    (``length_margins`` x ``beam_margins`` px).  The sum counts both Table 1's matches (MOTA) and how well
    they fit (MOTP).  Returns it and ``{calibration: (pairs at IoU >= 0.5, their mean IoU)}``."""
    from harborwatch.detect.infer import scale_boxes
    from harborwatch.geometry.iou import rotated_iou_pairs

    grid = [(round(float(fl), 3), round(float(fb), 3), 0.0, 0.0) for fl in lengths for fb in beams]
    grid += [(1.0, 1.0, round(float(ml), 3), round(float(mb), 3)) for ml in length_margins for mb in beam_margins]
    table: dict[tuple, tuple[int, float]] = {}
    for cfg in dict.fromkeys(grid):
        iou = rotated_iou_pairs(scale_boxes(D, None, cfg[:2], cfg[2:])[0], T)
        hit = iou >= 0.5
        table[cfg] = (int(hit.sum()), float(iou[hit].mean()) if hit.any() else 0.0)
    best = max(table, key=lambda k: (table[k][0] * table[k][1], -abs(k[0] - 1) - abs(k[1] - 1) - k[2] - k[3]))
    return best, table


def cache_detections(scenario_dir: Path, detector, progress: bool = True) -> pd.DataFrame:
    """Every frame of ``scenario_dir/video.mp4`` through ``detector``: :data:`CACHE_COLUMNS`."""
    from tqdm import tqdm

    from harborwatch.eval.table1 import _detections_rows, _video_frames
    from harborwatch.io.sources import read_scenario_meta

    meta = read_scenario_meta(scenario_dir)
    fps, n = float(meta["fps"]), int(meta["frames"])
    rows = []
    for k, img in zip(tqdm(range(n), desc=f"detect {Path(scenario_dir).parent.name}", disable=not progress,
                           leave=False), _video_frames(Path(scenario_dir) / "video.mp4")):
        if img is None:
            raise ValueError(f"{scenario_dir}: video ends after {k} frames")
        d = detector(img)
        areas = [int(m.sum()) for m in d.masks] if d.masks is not None else [0] * len(d)
        rows.extend((*r, a) for r, a in zip(_detections_rows(k, k / fps, d), areas))
    return pd.DataFrame(rows, columns=list(CACHE_COLUMNS))


class Replay:
    """A detector that hands out cached detections frame by frame (the image is ignored)."""

    def __init__(self, dets: pd.DataFrame, n_frames: int, min_score: float = 0.0, min_area: int = 0,
                 box_scale: Sequence[float] = (1.0, 1.0), min_aspect: float = 1.0,
                 image_size: Optional[tuple[int, int]] = None) -> None:
        """``min_aspect`` > 1 (:func:`harborwatch.detect.infer.vessel_shaped` on the calibrated boxes, as the
        detector applies it) needs the frames' ``image_size`` (width, height)."""
        from harborwatch.detect.infer import check_min_aspect, scale_boxes, vessel_shaped
        from harborwatch.types import CLASSES, Detections

        min_aspect = check_min_aspect(min_aspect)
        if min_aspect > 1.0 and image_size is None:
            raise ValueError("Replay: min_aspect needs the frames' image_size")

        factors, margins = box_calibration(box_scale)
        keep = dets[(dets["score"] >= min_score) & (dets["area"] >= min_area)]
        # the box calibration and the aspect filter on every cached row at once, then split by frame
        boxes = scale_boxes(keep[BOX].to_numpy(float).reshape(-1, 5), None, factors, margins)[0]
        if min_aspect > 1.0 and len(keep):
            shaped = vessel_shaped(boxes, min_aspect, image_size)
            keep, boxes = keep[shaped], boxes[shaped]
        idx = {c: i for i, c in enumerate(CLASSES)}
        rows = {int(f): r for f, r in keep.groupby("frame").indices.items()}
        scores, classes = keep["score"].to_numpy(float), np.array([idx[c] for c in keep["class"]], np.int64)
        self.frames = []
        for k in range(n_frames):
            r = rows.get(k)
            self.frames.append(Detections.empty() if r is None else
                               Detections(boxes=boxes[r], scores=scores[r], classes=classes[r]))
        self._k = 0
        self.path = "replay"

    def __call__(self, image, frame=None):
        d = self.frames[self._k]
        self._k += 1
        return d


def score_config(scenes: list[tuple[str, int, Path]], caches: dict, box_scale: Sequence[float],
                 min_score: float, n_init: int, min_area: int, low_score: Optional[float] = None,
                 min_aspect: float = 1.0, low_n_init: Optional[int] = None, tentative_max_age_s: float = 0.0,
                 pool: Any = None, confirm_first_frame: bool = False) -> list[dict]:
    """One configuration on every held-out scene: MOT counts per scene.  ``low_score`` (below
    ``min_score``): the tracker's second stage takes the detections down to it; ``min_aspect`` > 1: boxes
    less elongated are dropped unless the image border cut them; ``low_n_init`` (with ``low_score``): the
    second stage's detections start tracks too, confirmed after that many hits; ``tentative_max_age_s``: a
    tentative track outlives gaps up to that long (s; 0: it dies at its first miss); ``confirm_first_frame``:
    the tracker's rule of that name (the same for every configuration of a sweep).  ``pool``: an executor
    (``concurrent.futures``) to score the scenes in parallel; the rows come back in the order of ``scenes``
    either way."""
    cfg = (tuple(box_scale), min_score, n_init, min_area, low_score, min_aspect, low_n_init,
           float(tentative_max_age_s))
    jobs = [(scene, caches[scene[:2]], cfg, bool(confirm_first_frame)) for scene in scenes]
    return list(pool.map(_score_scene, jobs) if pool is not None else map(_score_scene, jobs))


def _score_scene(job: tuple) -> dict:
    """One scene of :func:`score_config`: ``((preset, seed, scenario_dir), cached detections, configuration,
    confirm_first_frame)``."""
    from harborwatch.eval.mot import mot_metrics, public_summary
    from harborwatch.eval.table1 import track_scenario
    from harborwatch.io.sources import read_scenario_meta

    (preset, seed, sdir), cache, cfg, first = job
    box_scale, min_score, n_init, min_area, low_score, min_aspect, low_n_init, tentative_age = cfg
    meta = read_scenario_meta(sdir)
    n = int(meta["frames"])
    rep = Replay(cache, n, score_floor(min_score, low_score), min_area, box_scale,
                 min_aspect, (int(meta["width"]), int(meta["height"])))
    tracks, truth, info = track_scenario(sdir, preset, seed, min_score=min_score, detector="model", model=rep,
                                         tracker_params={"n_init": n_init, "low_score": low_score,
                                                         "low_n_init": low_n_init,
                                                         "tentative_max_age_s": tentative_age,
                                                         "confirm_first_frame": first})
    s = public_summary(mot_metrics(tracks, truth, name=preset, frames=range(n)).summary)
    return {"preset": preset, "seed": seed, "box_scale": box_label(box_scale), "min_score": min_score,
            "n_init": n_init, "min_area": min_area, "low_score": _low_label(low_score),
            "min_aspect": float(min_aspect), "low_n_init": _off_label(low_n_init),
            "tentative_max_age_s": float(tentative_age), "confirm_first_frame": bool(first),
            **{k: s[k] for k in ("mota", "motp", "idf1", "tp", "fn", "fp", "idsw", "gt")}}


KEYS = ["box_scale", "min_score", "n_init", "min_area", "low_score", "min_aspect", "low_n_init", "tentative_max_age_s"]


def _valid(cfg: tuple) -> tuple:
    """A sweep configuration whose second-stage floor is not below its threshold has no second stage, and then
    no track births by it (``low_n_init``).

    >>> _valid(((1.0, 1.0, 0.0, 0.0), 0.8, 3, 12, 0.8, 1.0, 10))
    ((1.0, 1.0, 0.0, 0.0), 0.8, 3, 12, None, 1.0, None)
    >>> _valid(((1.0, 1.0, 0.0, 0.0), 0.85, 3, 12, 0.8, 1.0, 10))[4:]
    (0.8, 1.0, 10)
    >>> _valid(((1.0, 1.0, 0.0, 0.0), 0.8, 3, 12, 0.8, 1.0, 10, 0.2))[4:]
    (None, 1.0, None, 0.2)
    """
    if cfg[4] is not None and cfg[4] < cfg[1]:
        return cfg
    return (*cfg[:4], None, *cfg[5:6], *((None,) if len(cfg) > 6 else ()), *cfg[7:])


def _low_label(low_score: Optional[float]) -> str:
    """The sweep table's ``low_score`` column: ``off`` or the floor."""
    return "off" if low_score is None else f"{float(low_score):g}"


def _off_label(n: Optional[int]) -> str:
    """The sweep table's ``low_n_init`` column: ``off`` or the hits."""
    return "off" if n is None else str(int(n))


def model_fingerprint(det) -> str:
    """What the detector's network computes, independent of the file's metadata (a calibration written into
    it does not change it): a hash of its probabilities, rounded to 1e-3, on a fixed synthetic frame, plus the
    inference settings that change the cached detections."""
    rng = np.random.default_rng(20261217)
    img = np.clip(rng.normal(110, 40, (360, 640, 3)), 0, 255).astype(np.uint8)
    img[100:130, 200:320] = 230                              # something vessel-like
    probs, _ = det.probabilities(img)
    h = hashlib.sha256(np.round(probs.astype(np.float64), 3).tobytes())
    settings = [det.scale, det.tiles, det.fuse, det.score_threshold, det.min_area]
    if getattr(det, "merge_px", 0):
        settings.append(det.merge_px)        # (absent when off: caches made before the setting stay valid)
    if getattr(det, "flip", False):
        settings.append("flip" if det.flip is True else f"flip={det.flip}")     # (the same)
    if getattr(det, "refiner", None) is not None:
        # the refined boxes of the file's box calibration and aspect filter (the same)
        settings.append(f"refine={det.refiner.fingerprint},{det.box_scale},{det.box_margin},{det.min_aspect}")
    h.update(json.dumps(settings).encode())
    return h.hexdigest()[:16]


def check_cache_model(out: Path, det) -> None:
    """``out/cache_model.json`` records which network filled the caches under ``out``; a folder cached by
    another one (or by this one with other inference settings) is refused (``ValueError``), so that its
    detections can neither be scored nor calibrated into the wrong model."""
    path = Path(out) / "cache_model.json"
    mine = {"fingerprint": model_fingerprint(det), "model": str(det.path)}
    if path.is_file():
        theirs = json.loads(path.read_text())
        if theirs.get("fingerprint") != mine["fingerprint"]:
            raise ValueError(f"{out} holds detections of another model or setting ({theirs.get('model')}); "
                             "use a new --out")
    elif any(Path(out).glob("*/detections.csv")):
        raise ValueError(f"{out} holds detections of an unrecorded model; use a new --out")
    else:
        path.write_text(json.dumps(mine, indent=1) + "\n")


def parse_configs(text: str) -> list[tuple]:
    """``--configs``: a JSON list of sweep configurations ``[box, min_score, n_init, min_area, low_score,
    min_aspect, low_n_init[, tentative_max_age_s]]`` (the last 0 s when left out) as tuples;
    ``argparse.ArgumentTypeError`` naming what is wrong.

    >>> parse_configs('[[[1, 1, 2.5, 4], 0.85, 3, 100, 0.7, 2.4, 10], ["fit", 0.8, 3, 100, null, 1, null, 0.2]]')
    [((1.0, 1.0, 2.5, 4.0), 0.85, 3, 100, 0.7, 2.4, 10, 0.0), ('fit', 0.8, 3, 100, None, 1.0, None, 0.2)]
    """
    from harborwatch.detect.infer import check_min_aspect
    from harborwatch.track.tracker import check_tentative_max_age

    try:
        raw = json.loads(text)
        if not isinstance(raw, list) or not raw:
            raise ValueError("not a non-empty list")
        out = []
        for c in raw:
            if not isinstance(c, list) or len(c) not in (7, 8):
                raise ValueError(f"{c!r} is not a list of 7 or 8")
            box, thr, n_init, area, low, aspect, lni, tage = (*c, 0.0) if len(c) == 7 else c
            tage = check_tentative_max_age(tage, name=f"{c!r}: tentative_max_age_s")
            if box != "fit":
                box = tuple(float(v) for v in box)
                box_calibration(box)
            ints = [v for v in (n_init, area, lni) if v is not None]
            if any(isinstance(v, bool) or not isinstance(v, int) for v in ints) or n_init < 1 or area < 0:
                raise ValueError(f"{c!r}: n_init, min_area and low_n_init are integers (n_init >= 1, min_area >= 0)")
            if not 0.0 <= float(thr) <= 1.0 or (low is not None and not 0.0 <= float(low) <= 1.0):
                raise ValueError(f"{c!r}: scores are in [0, 1]")
            if lni is not None and (low is None or lni < n_init):
                raise ValueError(f"{c!r}: low_n_init needs a low_score and is not below n_init")
            out.append((box, float(thr), n_init, area, None if low is None else float(low),
                        check_min_aspect(aspect, "min_aspect"), lni, tage))
        return out
    except (ValueError, TypeError) as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def pooled(df: pd.DataFrame) -> pd.DataFrame:
    """Counts added over scenes per configuration, MOTA from the pooled counts."""
    g = df.groupby(KEYS)[["tp", "fn", "fp", "idsw", "gt"]].sum().reset_index()
    g["mota"] = mota(g["gt"], g["fn"], g["fp"], g["idsw"])
    return g.sort_values("mota", ascending=False)


def replay_table1(run_dir: Path, scenarios: Path, out: Path, seed: int = 0,
                  box_scale: Optional[Sequence[float]] = None, min_score: Optional[float] = None,
                  n_init: Optional[int] = None, presets: Sequence[str] = PRESETS,
                  recorded_box_scale: Optional[Sequence[float]] = None,
                  tracker_params: Optional[dict] = None, min_aspect: Optional[float] = None,
                  cmc_tilt: str = "estimate") -> dict:
    """Table 1 from the detections of an earlier ``table1 --detector model`` run (``run_dir/<preset>/
    detections.csv`` at its score threshold) with other post-processing (``box_scale``, a higher
    ``min_score``, ``n_init``), the scenarios from ``scenarios/<preset>/scenario``, the frames still feeding
    camera-motion compensation.  The box calibration acts after NMS and the tracker reads boxes, scores and
    classes only, so this equals running the detector with that post-processing.  Each of ``box_scale``,
    ``min_score`` and ``n_init`` left None is the run's own (its settings; ``n_init`` else the tracker's 3).
    ``tracker_params`` override the tracker's settings further (e.g. ``{"border_px": None}``: the tracker without
    the completion of boxes cut by the image border); they are recorded in the settings.  ``min_aspect``: drop
    the recorded boxes less elongated than it that the border did not cut (as ``Detector(min_aspect=...)``,
    after the box calibration; None: the run's own, which its boxes already passed). A run so filtered is
    replayed neither with a lower
    ``min_aspect`` nor with another box calibration, which would bring back boxes it dropped (``ValueError``).

    ``box_scale`` is the calibration the replayed boxes end with, ``(fl, fb)`` or ``(fl, fb, ml, mb)`` with
    margins (:func:`box_calibration`): the recorded boxes already carry the run's own (``settings.box_scale``
    and ``settings.box_margin``, or ``recorded_box_scale`` for runs that did not record it; ``ValueError`` when
    neither says), so they are scaled by the ratio of the factors (exact while the beam factor does not exceed
    the length factor, so that no box turns its long side), then shortened by the margins.  A margin cannot
    be undone: a run whose boxes carry one replays only with its own box calibration (``ValueError`` else).  Writes ``out/table1.json`` and ``table1.md`` like
    :func:`harborwatch.eval.table1.run_table1`.  ``cmc_tilt``: the camera-motion compensation's tilt, estimated
    or the scenario's telemetry (:func:`harborwatch.eval.table1.cmc_settings`), recorded in the settings."""
    from harborwatch.eval.table1 import check_cmc_tilt, score_presets, track_scenario, tracker_label, with_n_init
    from harborwatch.io.sources import read_scenario_meta

    check_cmc_tilt(cmc_tilt)
    prior = json.loads((Path(run_dir) / "table1.json").read_text())["settings"]
    min_score = float(prior["min_score"]) if min_score is None else float(min_score)
    n_init = int(prior.get("tracker_params", {}).get("n_init", 3)) if n_init is None else int(n_init)
    # the run recorded its detections down to its threshold, or to its second stage's floor
    low = prior.get("tracker_params", {}).get("low_score")
    if prior.get("detector") != "model" or score_floor(prior["min_score"], low) > min_score or prior.get("seed") != seed:
        raise ValueError(f"{run_dir}: not a model run at seed {seed} with detections down to {min_score}")
    recorded = prior.get("box_scale") if recorded_box_scale is None else recorded_box_scale
    if recorded is None:
        raise ValueError(f"{run_dir}: its settings do not record the box calibration of its detections; "
                         "pass recorded_box_scale (1, 1 for raw boxes)")
    rec_factors = box_calibration(recorded)[0]
    rec_margins = box_calibration((1.0, 1.0, *(prior.get("box_margin") or (0.0, 0.0))))[1]
    factors, margins = (rec_factors, rec_margins) if box_scale is None else box_calibration(box_scale)
    if rec_margins != (0.0, 0.0):
        if (factors, margins) != (rec_factors, rec_margins):
            raise ValueError(f"{run_dir}: its boxes carry a box margin {list(rec_margins)}, which a replay cannot "
                             "undo; run table1 again with the other box calibration")
        relative, add = (1.0, 1.0), (0.0, 0.0)
    else:
        relative, add = (factors[0] / rec_factors[0], factors[1] / rec_factors[1]), margins
    from harborwatch.detect.infer import check_min_aspect

    rec_aspect = float(prior.get("min_aspect", 1.0))      # runs before the filter: none
    min_aspect = rec_aspect if min_aspect is None else check_min_aspect(min_aspect)
    if min_aspect < rec_aspect:
        raise ValueError(f"{run_dir}: its detections passed min_aspect {rec_aspect}; a replay cannot bring back "
                         "the boxes it dropped")
    if rec_aspect > 1.0 and (factors, margins) != (rec_factors, rec_margins):
        raise ValueError(f"{run_dir}: its detections passed min_aspect {rec_aspect} with their own box "
                         "calibration; another one would bring back boxes it dropped")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tparams = {**with_n_init(prior.get("tracker_params", {}), n_init), **(tracker_params or {})}
    prior = {k: v for k, v in prior.items() if k != "detector_ms_median"}     # a replay times no detector
    settings = {**prior, "min_score": min_score, "box_scale": list(factors), "box_margin": list(margins),
                "n_init": n_init, "tracker_params": tparams, "tracker": tracker_label(tparams),
                "min_aspect": min_aspect, "replayed_from": str(run_dir), "cmc_tilt": cmc_tilt,
                "detections": prior["detections"] + f", replayed with box_scale {factors}, box_margin {margins}, "
                                                    f"n_init {n_init}, min_aspect {min_aspect:g}"}

    def track(preset: str) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
        sdir = Path(scenarios) / preset / "scenario"
        meta = read_scenario_meta(sdir)
        n = int(meta["frames"])
        dets = pd.read_csv(Path(run_dir) / preset / "detections.csv").assign(area=np.inf)
        rep = Replay(dets, n, score_floor(min_score, tparams.get("low_score")), 0, (*relative, *add), min_aspect,
                     (int(meta["width"]), int(meta["height"])))
        tracks, truth, info = track_scenario(sdir, preset, seed, min_score=min_score, detector="model", model=rep,
                                             tracker_params=tparams, cmc_tilt=cmc_tilt)
        info.pop("detector_ms_median", None), info.pop("detector_ms_p90", None)    # a replay times nothing
        return tracks, truth, info

    return score_presets(out, presets, seed, settings, track)


def main(argv: Sequence[str] | None = None) -> int:
    import harborwatch as hw
    from harborwatch.detect import Detector, ModelError
    from harborwatch.detect.infer import flip_option

    ap = argparse.ArgumentParser(prog="python -m harborwatch.eval.table1_tune", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--presets", nargs="+", default=list(PRESETS), choices=list(PRESETS))
    ap.add_argument("--model", type=Path, default=None)
    ap.add_argument("--cache-only", action="store_true", help="render and cache the detections, no sweep")
    ap.add_argument("--detector-scale", type=float, default=None,
                    help="Detector(scale=...): run the network on overlapping tiles of the frame resized by this "
                         "factor (1 = full resolution; default: the whole frame letterboxed, i.e. halved)")
    ap.add_argument("--detector-tiles", type=int, nargs=2, default=None, metavar=("COLS", "ROWS"),
                    help="Detector(tiles=...): tile grid for --detector-scale (default: fewest with >= 32 px overlap)")
    ap.add_argument("--detector-fuse", action="store_true", help="Detector(fuse=True): also the halved map, max-fused")
    ap.add_argument("--detector-flip", nargs="?", const="on", default=None, choices=("on", "boxes"),
                    help="Detector(flip=True), or 'boxes': flip='boxes': the test-time flip (the mirrored frame's map "
                         "averaged in; 'boxes': for the masks only); --calibrate stores it")
    ap.add_argument("--threads", type=int, default=2, help="ONNX Runtime threads (default 2)")
    ap.add_argument("--merge-px", type=int, default=None, metavar="PX",
                    help="Detector(merge_px=...): instances under PX frame px that touch another one under PX join "
                         "it (0: off; default: the model file's); --calibrate stores it")
    ap.add_argument("--confirm-first-frame", action="store_true",
                    help="score every configuration with the tracker's confirm_first_frame (ByteTrack's rule: the "
                         "first frame's detections at the threshold start confirmed tracks); --calibrate stores it")
    ap.add_argument("--refine", action="store_true",
                    help="cache the detector's final boxes: the model file's box calibration and aspect filter, then "
                         "the box refiner (models/box_refiner.onnx); needs --configs, each with box [1, 1] and "
                         "min_aspect 1 (the cache holds both already); --calibrate then keeps the file's box "
                         "calibration and aspect limit and stores refine")
    ap.add_argument("--jobs", type=int, default=1,
                    help="processes scoring the scenes of each configuration in parallel (default 1)")
    ap.add_argument("--calibrate", action="store_true",
                    help="write the best configuration into the model file as its operating point (needs onnx)")
    ap.add_argument("--configs", type=parse_configs, default=None, metavar="JSON",
                    help="score these configurations instead of the coordinate ascent: a JSON list of "
                         "[box, min_score, n_init, min_area, low_score, min_aspect, low_n_init] (and optionally "
                         "tentative_max_age_s, s; else 0), box [fl, fb], "
                         "[fl, fb, ml, mb] or \"fit\", low_score and low_n_init null for off (with --calibrate: "
                         "the best of them is written)")
    ap.add_argument("--calibrate-box", action="store_true",
                    help="write only the fitted box calibration for this input (the other one than the file's "
                         "operating point was chosen at, e.g. the letterboxed frame of a model calibrated tiled) "
                         "into the model file; no sweep (needs onnx)")
    args = ap.parse_args(argv)
    if args.calibrate and args.cache_only:
        print("table1_tune: --calibrate needs the sweep (not --cache-only)", file=sys.stderr)
        return 2
    if args.calibrate_box and (args.calibrate or args.cache_only):
        print("table1_tune: --calibrate-box is a calibration of its own (not with --calibrate or --cache-only)",
              file=sys.stderr)
        return 2
    if (args.calibrate or args.calibrate_box) and (args.detector_tiles is not None or args.detector_fuse):
        print("table1_tune: a calibration stores an input scale (--detector-scale), not a tile grid or fusion",
              file=sys.stderr)
        return 2
    if args.jobs < 1:
        print("table1_tune: --jobs must be >= 1", file=sys.stderr)
        return 2
    if args.refine:
        bad = [c for c in (args.configs or []) if c[0] == "fit" or box_calibration(c[0]) != ((1.0, 1.0), (0.0, 0.0))
               or (len(c) > 5 and c[5] is not None and float(c[5]) != 1.0)]
        if args.configs is None or bad or args.calibrate_box:
            print("table1_tune: --refine caches the calibrated, filtered and refined boxes: it needs --configs whose "
                  "box is [1, 1] and min_aspect 1 (and no --calibrate-box)", file=sys.stderr)
            return 2
    if 0 in args.seeds:
        print("table1_tune: seed 0 is the Table 1 evaluation seed; tune on other seeds", file=sys.stderr)
        return 2
    try:
        # raw boxes, the smallest area of the grid, no aspect filter: the cache must not carry an earlier
        # calibration's filters
        # (with --refine: the file's box calibration and aspect filter, then the refiner)
        det = Detector(args.model, threads=args.threads, score_threshold=CACHE_MIN_SCORE,
                       box_scale=None if args.refine else (1.0, 1.0),
                       min_area=min(GRID["min_area"]), scale=args.detector_scale, tiles=args.detector_tiles,
                       fuse=args.detector_fuse, min_aspect=None if args.refine else 1.0, merge_px=args.merge_px,
                       flip=flip_option(args.detector_flip or "off"), refine=args.refine)
    except (ModelError, ValueError) as exc:
        print(f"table1_tune: {exc}", file=sys.stderr)
        return 1
    if args.calibrate_box and "score_threshold" in det.calibration and det.scale == det.calibration.get("scale"):
        print(f"table1_tune: the operating point of {det.path} was chosen at this input; its box calibration "
              "comes with it (--calibrate)", file=sys.stderr)
        return 2
    chosen_flip = det.calibration.get("flip", False)
    if args.calibrate_box and det.flip != chosen_flip:
        how = {False: "without --detector-flip", True: "with --detector-flip on"}.get(chosen_flip,
                                                                                      f"with --detector-flip {chosen_flip}")
        print(f"table1_tune: the operating point of {det.path} was chosen {how}; its other input's box "
              "calibration must be fitted the same way", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    try:
        check_cache_model(args.out, det)
    except ValueError as exc:
        print(f"table1_tune: {exc}", file=sys.stderr)
        return 1
    scenes, caches = [], {}
    for seed in args.seeds:
        for preset in args.presets:
            d = args.out / f"{preset}-s{seed}"
            sdir = d / "scenario"
            if not (sdir / "video.mp4").is_file():
                hw.simulate(preset, sdir, seed=seed, frames=args.frames, progress=True)
            csv = d / "detections.csv"
            if csv.is_file():
                caches[(preset, seed)] = pd.read_csv(csv)
            else:
                caches[(preset, seed)] = cache_detections(sdir, det)
                caches[(preset, seed)].to_csv(csv, index=False, float_format="%.6f")
            scenes.append((preset, seed, sdir))
    if args.cache_only:
        return 0
    D, T = candidate_pairs(scenes, caches)
    fitted, table = fit_box_calibration(D, T)
    by_count = max((k for k in table if k[2:] == (0.0, 0.0)),
                   key=lambda k: (table[k][0], -abs(k[0] - 1) - abs(k[1] - 1)))     # (ties: the least shrink)
    fit_info = {"pairs": int(len(D)), "raw_iou50": table[(1.0, 1.0, 0.0, 0.0)][0],
                "raw_mean_iou": round(table[(1.0, 1.0, 0.0, 0.0)][1], 4), "fitted": list(fitted),
                "fitted_iou50": table[fitted][0], "fitted_mean_iou": round(table[fitted][1], 4),
                "most_matches_by_factors": list(by_count), "its_iou50": table[by_count][0],
                "its_mean_iou": round(table[by_count][1], 4)}
    (args.out / "box_scale_fit.json").write_text(json.dumps(fit_info, indent=1) + "\n")
    print("box scale fit:", json.dumps(fit_info), file=sys.stderr)
    if args.calibrate_box:
        stored = calibrate_box(det.path, fitted, det.scale)
        print(f"box calibration written into {det.path}: {json.dumps(stored)}", file=sys.stderr)
        return 0
    rows: list[dict] = []
    scores: dict[tuple, float] = {}           # pooled MOTA per configuration, each scored once
    from concurrent.futures import ProcessPoolExecutor

    pool = ProcessPoolExecutor(args.jobs) if args.jobs > 1 else None

    def run(cfg: tuple) -> float:
        if cfg not in scores:
            new = score_config(scenes, caches, *cfg, pool=pool, confirm_first_frame=args.confirm_first_frame)
            rows.extend(new)
            pd.DataFrame(rows).to_csv(args.out / "sweep.csv", index=False)
            best_row = pooled(pd.DataFrame(new)).iloc[0]
            print(json.dumps(best_row.to_dict()), file=sys.stderr)
            scores[cfg] = float(best_row["mota"])
        return scores[cfg]

    # coordinate ascent over GRID from START (the model card's settings, raw boxes), one axis at a time, until a
    # pass changes nothing (axes interact: a sharper model's best threshold depends on n_init and the second stage)
    best = _valid(START)
    if args.configs is not None:        # or only the configurations asked for
        cfgs = [_valid((fitted if c[0] == "fit" else c[0], *c[1:])) for c in args.configs]
        best = max(cfgs, key=run)       # (ties: the first listed)
    for _ in range(MAX_PASSES if args.configs is None else 0):
        start = best
        for axis, values in enumerate(GRID.values()):
            for v in values:
                v = fitted if v == "fit" else v
                cfg = _valid(tuple(v if i == axis else best[i] for i in range(len(best))))
                if run(cfg) > run(best):
                    best = cfg
        if best == start:
            break
    if pool is not None:
        pool.shutdown()
    print("best:", best, file=sys.stderr)
    df = pd.DataFrame(rows)
    df.to_csv(args.out / "sweep.csv", index=False)
    print(pooled(df).to_string(index=False))
    if args.calibrate:
        stored = calibrate(det.path, best, scale=det.scale, merge_px=det.merge_px, flip=det.flip,
                           confirm_first_frame=args.confirm_first_frame, refine=args.refine,
                           chosen_on=f"{', '.join(args.presets)} at seeds {', '.join(map(str, args.seeds))} "
                                     f"({args.frames} frames each), best pooled MOTA {run(best):.2f}: "
                                     "python -m harborwatch.eval.table1_tune "
                                     f"{shlex.join(list(sys.argv[1:] if argv is None else argv))}")
        print(f"calibration written into {det.path}: {json.dumps(stored)}", file=sys.stderr)
    return 0


def calibrate_box(model_path: Path, box: Sequence[float], scale: Optional[float]) -> dict:
    """Write only a box calibration ``box`` (:func:`box_calibration`) into the model file, for the letterboxed
    input (``scale`` None: ``box_scale`` / ``box_margin``) or the tiled one (``box_scale_tiled`` /
    ``box_margin_tiled``), keeping every other key.  Returns the stored calibration."""
    from harborwatch.detect.calibration import read_calibration, write_calibration

    return write_calibration(model_path, _with_box(read_calibration(model_path), box, scale))


def _with_box(cal: dict, box: Sequence[float], scale: Optional[float]) -> dict:
    """``cal`` with the box calibration ``box`` for the letterboxed (``scale`` None) or the tiled input; a box
    without margins removes that input's stored margins."""
    factors, margins = box_calibration(box)
    tiled = "" if scale is None else "_tiled"
    cal = {k: v for k, v in cal.items() if k != "box_margin" + tiled}
    cal["box_scale" + tiled] = [float(v) for v in factors]
    if margins != (0.0, 0.0):
        cal["box_margin" + tiled] = [float(v) for v in margins]
    return cal


def calibrate(model_path: Path, best: tuple, scale: Optional[float] = None, chosen_on: str = "",
              merge_px: int = 0, flip: bool | str = False, confirm_first_frame: bool = False,
              refine: bool = False) -> dict:
    """Write a sweep's ``best`` configuration ``(box, min_score, n_init, min_area, low_score[, min_aspect[,
    low_n_init[, tentative_max_age_s]]])`` into the model file as its operating point (keeping its other keys;
    ``low_score`` None, ``min_aspect`` 1, ``low_n_init`` None and ``tentative_max_age_s`` 0, or any of them
    absent, remove their keys); ``box`` is
    ``(fl, fb)`` or ``(fl, fb, ml, mb)`` (:func:`box_calibration`).  ``scale``: the input scale of tiled
    inference the sweep's detections were made at: stored as the calibration's ``scale`` (a ``Detector`` then
    runs tiled at it by default) with the box calibration as ``box_scale_tiled`` / ``box_margin_tiled``; None
    (letterboxed detections): it goes to ``box_scale`` / ``box_margin`` and any stored ``scale`` is removed.
    A box calibration without margins removes the stored margin of that input.  ``merge_px``: the
    detector setting the sweep's detections were cached with (0 removes the key); ``flip`` likewise (the
    test-time flip, True or ``"boxes"``; False removes the key); ``confirm_first_frame`` likewise (the tracker
    setting the sweep scored with).  ``refine``: the sweep's detections were the file's calibrated boxes, its
    aspect filter and the box refiner (``--refine``): the file's box calibration and ``min_aspect`` are kept
    (``best``'s are ``(1, 1)`` and 1 then) and ``refine`` is stored; False removes the key.  Returns the stored
    calibration."""
    from harborwatch.detect.calibration import read_calibration, write_calibration

    box, min_score, n_init, min_area, low_score = best[:5]
    min_aspect = float(best[5]) if len(best) > 5 and best[5] is not None else 1.0
    cal = read_calibration(model_path)
    if refine:
        min_aspect = float(cal.get("min_aspect", 1.0))
    else:
        cal = _with_box(cal, box, scale)
    cal.update(score_threshold=float(min_score), n_init=int(n_init), min_area=int(min_area), chosen_on=chosen_on)
    cal.pop("scale", None)
    if scale is not None:
        cal["scale"] = float(scale)
    cal.pop("low_score", None)
    if low_score is not None:
        cal["low_score"] = float(low_score)
    cal.pop("min_aspect", None)
    if min_aspect > 1.0:
        cal["min_aspect"] = min_aspect
    cal.pop("merge_px", None)
    if merge_px:
        cal["merge_px"] = int(merge_px)
    cal.pop("flip", None)
    if flip:
        cal["flip"] = flip
    cal.pop("low_n_init", None)
    low_n_init = best[6] if len(best) > 6 else None
    if low_n_init is not None and low_score is not None:
        cal["low_n_init"] = int(low_n_init)
    cal.pop("tentative_max_age_s", None)
    if len(best) > 7 and best[7]:
        cal["tentative_max_age_s"] = float(best[7])
    cal.pop("confirm_first_frame", None)
    if confirm_first_frame:
        cal["confirm_first_frame"] = True
    cal.pop("refine", None)
    if refine:
        cal["refine"] = True
    return write_calibration(model_path, cal)


if __name__ == "__main__":
    raise SystemExit(main())
