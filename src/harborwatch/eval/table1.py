"""The paper's Table 1, reproduced: MOT accuracy of our tracker on the four tracking scenarios.

    python -m harborwatch.eval.table1 [--frames N] [--out DIR] [--seed S | --seeds 0-4 [--jobs 2]] [--no-cmc]
                                      [--cmc-tilt estimate|telemetry|sizes]
                                      [--min-score P]
                                      [--detector noise|model] [--model ONNX] [--n-init K] [--scenarios DIR]

For each preset (static-1, static-2, occlusion, moving-uav) the simulator renders the scene
(:func:`harborwatch.simulate`), the detector simulator (:mod:`harborwatch.track.noise`: per-class jitter,
5 % misses, clutter, and false positives on the birds/drones of the occlusion preset, like the paper's detector
that took the flying occluder for class 1) turns its truth into detections, the tracker
(:class:`harborwatch.track.Tracker`, no appearance descriptor, camera-motion compensation on the rendered
frames) follows them, and :func:`harborwatch.eval.mot.mot_metrics` scores the tracks against the truth
(rotated IoU >= 0.5; vessels less than half visible neither required nor penalised).  Detections under
``--min-score`` (0.5 by default) are dropped first, as the paper filters low-confidence detections.

Also: speed and heading errors of the tracks against the vessels' own water-relative velocities
(:func:`velocity_errors`, tracks at least 1 s old; also against the truth box centres' derivative, the former
reference), and the camera-motion compensation against the
scenario's exact water-plane homography (:func:`cmc_summary`: how far the tracker's stabilised frame moves
the water, px, and the fake water velocity that implies, px/s; ``run.cmc`` in the JSON).  Writes ``DIR/table1.json`` and ``DIR/table1.md`` and, per preset, ``DIR/<preset>/scenario/`` (the simulated
scenario), ``DIR/<preset>/tracks.csv`` and ``DIR/<preset>/detections.csv`` (what the tracker was fed);
prints the table beside the paper's numbers.  ``table1.json`` is rewritten after every preset
(``settings.complete`` false until the last), so a run that fails midway keeps the presets already scored.

Detectors (``--detector``):

* ``noise`` (default): the truth plus realistic noise as above, a tracker-only figure (the paper's includes
  its detector's errors).  ``--min-score`` (default 0.5) is the tracker's score threshold.
* ``model``: the project's learned detector (:class:`harborwatch.detect.Detector`, ``models/detector.onnx``
  or ``--model``, EXPERIMENTAL, see ``models/detector.md``) on every frame of the scenario's rendered
  ``video.mp4``; the video is read once and the same frames feed the tracker's camera-motion compensation.
  Scores are the detector's own (mean foreground probability of the instance); ``--min-score`` is the
  detector's ``score_threshold`` (applied before its rotated NMS) and the tracker's; when the model's
  calibration has a ``low_score`` below it, the detector also returns (and ``detections.csv`` records) the
  detections down to that floor, for the tracker's second stage (``TrackerParams.low_score``); by default the
  threshold, the floor and the tracker's ``n_init`` are the model file's own operating point (:mod:`harborwatch.detect.calibration`),
  chosen for the best MOTA on held-out scenes (:mod:`harborwatch.eval.table1_tune --calibrate`: the presets
  at seeds 1 and 2, never seed 0).
  ``settings.detector_ms_median`` (and per preset ``run.detector_ms_median``) is the detector's median wall
  time per frame.  A missing or damaged model file
  (:class:`harborwatch.detect.ModelError`) stops the run before anything is simulated, with a one-line
  message and exit code 1.

``--scenarios DIR`` takes ``DIR/<preset>/scenario`` (e.g. an earlier run's ``--out``) instead of rendering,
after checking that its preset, seed and frame count are the ones asked for.

``--seeds 0-4`` (or ``0,1,2`` or ``1 2``; ``--jobs N``: N seeds at once) runs the whole table once per
seed (``DIR/seed-S/``) and writes ``DIR/seeds.md`` / ``seeds.json``: each figure seed by seed, with its
median, mean and worst (:func:`run_seeds`, :mod:`harborwatch.eval.seed_spread`).  One seed is one draw of
the scene; on the flying drone the velocity figures move by several times their size between draws.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

import numpy as np
import pandas as pd

from harborwatch.detect.backends import BACKENDS
from harborwatch.detect.calibration import tracker_params as calibrated_tracker_params
from harborwatch.track.kalman import CHI2_95_2

PRESETS: tuple[str, ...] = ("static-1", "static-2", "occlusion", "moving-uav")

#: Tøttrup et al. 2022, Table 1 (MOTA, MOTP, TP, FN, FP, IDSW).
PAPER: dict[str, dict[str, float]] = {
    "static-1": {"mota": 98.55, "motp": 93.82, "tp": 5515, "fn": 55, "fp": 22, "idsw": 4},
    "static-2": {"mota": 97.52, "motp": 90.29, "tp": 6058, "fn": 69, "fp": 62, "idsw": 21},
    "occlusion": {"mota": 74.65, "motp": 88.22, "tp": 4388, "fn": 302, "fp": 536, "idsw": 351},
    "moving-uav": {"mota": 89.00, "motp": 86.59, "tp": 3141, "fn": 199, "fp": 111, "idsw": 65},
    "combined": {"mota": 90.89, "motp": 87.98, "tp": 19102, "fn": 625, "fp": 497, "idsw": 441},
}

DETECTORS: tuple[str, ...] = ("noise", "model")
#: ``--min-score`` when none is given, for the noisy truth (the tracker's threshold).  The learned model's comes
#: from its own file: the operating point chosen on held-out scenes (presets at seeds 1 and 2, never the Table 1
#: seed 0: ``python -m harborwatch.eval.table1_tune --calibrate``; :mod:`harborwatch.detect.calibration`).
DEFAULT_MIN_SCORE: dict[str, float] = {"noise": 0.5}
DETECTOR_LABELS: dict[str, str] = {
    "noise": "truth + harborwatch.track.noise.NoiseModel() (defaults)",
    "model": "harborwatch.detect.Detector (learned, EXPERIMENTAL; models/detector.md) on the rendered video.mp4",
}
DETECTION_CSV_COLUMNS = ("frame", "time", "class", "cx", "cy", "length", "beam", "angle", "score")

COLUMNS = ("mota", "motp", "idf1", "hota", "tp", "fn", "fp", "idsw")
#: The tracker's output per frame and track; ``var_vx, cov_vxvy, var_vy`` its velocity covariance (px^2/s^2), what
#: the velocity's consistency figure (:func:`velocity_errors`, ``velocity_nees``) is scored on.
VELOCITY_COV_COLUMNS = ("var_vx", "cov_vxvy", "var_vy")
TRACK_CSV_COLUMNS = ("frame", "time", "id", "class", "cx", "cy", "length", "beam", "angle", "vx", "vy", "score",
                     *VELOCITY_COV_COLUMNS)
#: The median of the chi-square distribution with 2 degrees of freedom (``2 ln 2``, 1.39): the middle of a 2-D
#: velocity error normalised by a consistent covariance (which stays under ``kalman.CHI2_95_2``, 5.99, 95 % of
#: the time).
CHI2_2_MEDIAN = 2.0 * float(np.log(2.0))


def _video_frames(path: Path) -> Iterator[np.ndarray | None]:
    """BGR frames of a video, then None forever (a short or unreadable video only disables compensation)."""
    import cv2

    cap = cv2.VideoCapture(str(path))
    try:
        while cap.isOpened():
            ok, img = cap.read()
            if not ok:
                break
            yield img
    finally:
        cap.release()
    while True:
        yield None


def resolve_min_score(detector: str, min_score: float | None) -> float | None:
    """``min_score``, or the detector's default when None: :data:`DEFAULT_MIN_SCORE` for the noisy truth,
    None for the learned model (its file's calibration decides, see :func:`load_detector`)."""
    if detector not in DETECTORS:
        raise ValueError(f"detector must be one of {', '.join(DETECTORS)}, got {detector!r}")
    return DEFAULT_MIN_SCORE.get(detector) if min_score is None else float(min_score)


def load_detector(model: Any = None, min_score: float | None = None, options: dict | None = None) -> Any:
    """The learned detector for ``--detector model``: ``model`` a ready detector (returned as is), or the path
    of an ONNX file (None: the shipped one), loaded with ``score_threshold = min_score`` (None: the model's
    calibrated threshold), returning too the detections for the tracker's second stage when its calibration
    has a ``low_score`` below that threshold (:func:`harborwatch.detect.calibration.use_second_stage`), and
    ``options`` (more :class:`harborwatch.detect.Detector` keywords, e.g.
    ``{"scale": 1.0}`` for tiled full-resolution inference).  Raises
    :class:`harborwatch.detect.ModelError` for a missing or damaged file, ``ValueError`` for bad options."""
    if model is not None and callable(model) and not isinstance(model, (str, Path)):
        return model
    from harborwatch.detect import Detector
    from harborwatch.detect.calibration import use_second_stage

    return use_second_stage(Detector(model, score_threshold=resolve_min_score("model", min_score), **(options or {})))


def tracker_label(params: dict) -> str:
    """The report's one-line description of the tracker run with ``params`` on top of its defaults."""
    return "harborwatch.track.Tracker defaults, no appearance descriptor" + "".join(
        f", {k}={v}" for k, v in params.items())


def _own_threshold(det: Any) -> float:
    """A ready detector's own score threshold; ``ValueError`` for one that has none (pass ``min_score``)."""
    s = getattr(det, "score_threshold", None)
    if s is None:
        raise ValueError(f"{type(det).__name__} has no score_threshold of its own: pass min_score")
    return float(s)


def _track_rows(k: int, t: float, o) -> list[tuple]:
    """One frame's tracks (a :class:`harborwatch.Tracks`) as rows of :data:`TRACK_CSV_COLUMNS`."""
    from harborwatch.types import CLASSES

    c = o.covariances
    return [(k, t, int(o.ids[i]), CLASSES[int(o.classes[i])], *o.boxes[i], *o.velocities[i], float(o.scores[i]),
             c[i, 0, 0], c[i, 0, 1], c[i, 1, 1]) for i in range(len(o))]


def _detections_rows(k: int, t: float, d) -> list[tuple]:
    from harborwatch.types import CLASSES

    return [(k, t, CLASSES[int(d.classes[i])], *map(float, d.boxes[i]), float(d.scores[i])) for i in range(len(d))]


def with_n_init(tparams: dict, n_init: int | None) -> dict:
    """Tracker parameters ``tparams`` with ``n_init`` replaced (None: unchanged), the second stage's track births
    (``low_n_init``, if set) never confirmed after fewer hits than it.

    >>> with_n_init({"n_init": 3, "low_score": 0.7, "low_n_init": 10}, 12)
    {'n_init': 12, 'low_score': 0.7, 'low_n_init': 12}
    """
    if n_init is None:
        return dict(tparams)
    out = {**tparams, "n_init": int(n_init)}
    if out.get("low_n_init") is not None:
        out["low_n_init"] = max(int(out["low_n_init"]), int(n_init))
    return out


def detector_tracker_params(det_fn: Any) -> dict:
    """The tracker settings that go with a detector: a learned model's calibrated ones
    (:func:`calibrated_tracker_params`), or for the simulated truth-noise detections (``det_fn`` None)
    :data:`harborwatch.track.noise.TRACKER_PARAMS` (whole truth boxes: no completion of boxes cut by the
    border)."""
    from harborwatch.track.noise import TRACKER_PARAMS

    return {**({} if det_fn is not None else TRACKER_PARAMS), **calibrated_tracker_params(det_fn)}


def track_scenario(scenario_dir: Path, preset: str, seed: int, *, cmc: bool = True, min_score: float | None = None,
                   tracker_params: dict | None = None, noise_seed: int | None = None, detector: str = "noise",
                   model: Any = None, progress: bool = False, detections_csv: Path | None = None,
                   cmc_tilt: str = "estimate", offline: bool = False) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    """Detections of one simulated scenario through the tracker.

    ``detector``: ``"noise"`` (noisy truth, :mod:`harborwatch.track.noise`) or ``"model"`` (the learned
    detector on every frame of ``video.mp4``; ``model`` a path or a ready detector, see :func:`load_detector`).
    ``min_score`` None: the detector's default (:func:`resolve_min_score`; the model's: its calibrated
    threshold).  ``tracker_params`` override the tracker's defaults and the detector's (:func:`harborwatch.detect.calibration.tracker_params`).  ``progress``: a tqdm bar over
    frames.  ``detections_csv``: where to write the detections fed to the tracker
    (:data:`DETECTION_CSV_COLUMNS`).  ``cmc_tilt``: ``"estimate"`` (the compensation fits the camera's tilt
    on the way, :mod:`harborwatch.track.motion`), ``"telemetry"`` (the scenario's gimbal tilt and field of
    view given to it, :func:`harborwatch.io.sources.scenario_camera_tilt`, as a drone's telemetry would) or
    ``"sizes"`` (recorded video: a first pass with the tilt estimated keeps the vessels' whole boxes and hulls,
    the tilt under which they keep their lengths, :mod:`harborwatch.track.size_tilt`, is given to the second
    pass when determined, :func:`size_tilt_settings`; the detector runs in the first pass only).
    ``offline``: the tracks' boxes, velocities and velocity covariances are the offline smoother's
    (:func:`harborwatch.track.offline.smoothed_frame`) at the frames and ids of the online output: the same
    association, each state from the whole sequence.

    Returns ``(tracks, truth, info)``: tracks with :data:`TRACK_CSV_COLUMNS`, the truth table, and run info
    (frames, seconds, tracker warnings; with the model, ``detector_ms_median`` / ``detector_ms_p90`` per frame).
    Raises ``ValueError`` when the model's video has fewer frames than the scenario, and ``ModelError``.
    """
    from tqdm import tqdm

    from harborwatch.eval.mot import TRUTH_COLUMNS
    from harborwatch.io.sources import read_scenario_meta
    from harborwatch.io.tables import read_csv_checked
    from harborwatch.sim import build_scenario
    from harborwatch.track import Tracker
    from harborwatch.track.noise import NoiseModel, detections_from_truth

    min_score = resolve_min_score(detector, min_score)
    scenario_dir = Path(scenario_dir)
    meta = read_scenario_meta(scenario_dir)
    truth = read_csv_checked(scenario_dir / "truth" / "objects.csv", TRUTH_COLUMNS, "truth")
    fps, n_frames = float(meta["fps"]), int(meta["frames"])
    scenario = build_scenario(preset, seed=seed)
    frames = [(k, k / fps) for k in range(n_frames)]
    video = scenario_dir / "video.mp4"
    if detector == "model":
        det_fn = load_detector(model, min_score)
        if min_score is None:
            min_score = _own_threshold(det_fn)
        images = _video_frames(video)          # read once: the detector's input and the tracker's CMC frames
        dets = None
    else:
        det_fn = None
        occluders = scenario.world.occluders
        if noise_seed is None:
            noise_seed = seed * 1000 + (PRESETS.index(preset) if preset in PRESETS else 99)
        from harborwatch.sim.truth import projected_outlines

        index = {int(i): k for k, i in enumerate(scenario.world.ids)}

        def outlines(frame: int, t: float, rows: pd.DataFrame) -> list:  # the mask hulls a segmenter would give
            o = projected_outlines(scenario.world, scenario.camera, t)
            return [o[index[int(i)]] if int(i) in index else None for i in rows["id"]]

        dets = detections_from_truth(truth, seed=noise_seed, model=NoiseModel(), occluders=occluders,
                                     image_size=(int(meta["width"]), int(meta["height"])), frames=frames, outlines=outlines)
        images = _video_frames(video) if cmc else iter(lambda: None, 0)
    params = {"min_score": min_score, "camera_motion": cmc, **detector_tracker_params(det_fn),
              **(tracker_params or {})}
    tilt_info = cmc_settings(meta, cmc_tilt, params)
    det_ms: list[float] = []
    det_model = det_fn

    def frame_detections(i_frame: int, k: int, img: Any):
        """Frame ``i_frame``'s detections: the model's on ``img`` (timed into ``det_ms``), else ``dets``'."""
        if det_fn is None:
            return dets[i_frame][2]
        if img is None:
            raise ValueError(f"{video}: video ends after {k} frames, the scenario has {n_frames}")
        t0 = time.perf_counter()
        d = det_fn(img)
        det_ms.append(1000 * (time.perf_counter() - t0))
        return d

    if cmc_tilt == "sizes":                # a first pass, the tilt estimated on the way, for the vessels' sizes
        if not cmc:
            raise ValueError("cmc_tilt 'sizes' needs the camera-motion compensation (cmc=True)")
        first = Tracker(**params, record_sizes=True)
        seen = []
        t_first = time.perf_counter()
        for i_frame, ((k, t), img) in enumerate(zip(tqdm(frames, desc=f"{detector} {preset} (tilt pass)",
                                                         unit="frame", disable=not progress, leave=False),
                                                    images)):
            d = frame_detections(i_frame, k, img)
            seen.append((k, t, d))
            first.update(d, t, img, image_size=(int(meta["width"]), int(meta["height"])))
        tilt_info.update(size_tilt_settings(first, params),
                         size_tilt_pass_seconds=round(time.perf_counter() - t_first, 3))
        # the second pass: the same detections (timed in the first), the fitted tilt given
        dets, det_model, det_fn = seen, det_fn, None
        images = _video_frames(video)
    trk = Tracker(**params, offline=offline)
    outputs: list[tuple] = []              # (frame, time, Tracks) per frame
    det_rows: list[tuple] = []
    n_dets = 0
    grid = cmc_grid(int(meta["width"]), int(meta["height"]))
    first_inv = np.linalg.inv(scenario.camera.homography(0.0))
    cmc_err: list[np.ndarray] = []          # per frame: (G, 2) reference px of the grid's water points
    tracker_s = 0.0
    t_start = time.perf_counter()
    bar = tqdm(frames, desc=f"{detector} {preset}", unit="frame", disable=not progress, leave=False)
    for i_frame, ((k, t), img) in enumerate(zip(bar, images)):
        d = frame_detections(i_frame, k, img)
        n_dets += len(d)
        if detections_csv is not None:
            det_rows.extend(_detections_rows(k, t, d))
        t0 = time.perf_counter()
        o = trk.update(d, t, img if cmc else None, image_size=(int(meta["width"]), int(meta["height"])))
        tracker_s += time.perf_counter() - t0
        if cmc:
            cmc_err.append(cmc_drift(trk.first_from_current, scenario.camera.homography(t) @ first_inv, grid))
        outputs.append((k, t, o))
    bar.close()
    if offline:
        from harborwatch.track.offline import smoothed_frame, smoothed_tracks

        smoothed = smoothed_tracks(trk)
        outputs = [(k, t, smoothed_frame(o, t, smoothed)) for k, t, o in outputs]
    tracks = pd.DataFrame([row for k, t, o in outputs for row in _track_rows(k, t, o)],
                          columns=list(TRACK_CSV_COLUMNS))
    info = {"frames": n_frames, "fps": fps, "tracker_seconds": tracker_s,
            "seconds": time.perf_counter() - t_start, "warnings": dict(trk.warnings), "detections": int(n_dets),
            "detector": detector, "min_score": min_score, "offline": bool(offline),
            "tracker_params": {k: v for k, v in params.items() if k not in ("min_score", "camera_motion", "cmc")},
            **tilt_info}
    if det_ms:
        info.update(detector_ms_median=float(np.median(det_ms)), detector_ms_p90=float(np.percentile(det_ms, 90)),
                    detector_model=str(getattr(det_model, "path", type(det_model).__name__)))
    if cmc_err:
        info["cmc"] = cmc_summary(np.stack(cmc_err), fps)
    if detections_csv is not None:
        pd.DataFrame(det_rows, columns=list(DETECTION_CSV_COLUMNS)).to_csv(detections_csv, index=False,
                                                                            float_format="%.6f")
    return tracks, truth, info


CMC_TILTS: tuple[str, ...] = ("estimate", "telemetry", "sizes")


def size_tilt_settings(first_pass, params: dict) -> dict[str, Any]:
    """``cmc_tilt`` "sizes", after the first pass (``first_pass``: a :class:`~harborwatch.track.Tracker` made with
    ``record_sizes``): the tilt fitted on its vessels' sizes goes into ``params["cmc"]`` when worth giving
    (:func:`harborwatch.track.size_tilt.decide`: determined well enough, and the view swept the scene; else the
    second pass estimates it on the way, as "estimate" does).  Returns what to record: ``cmc_tilt_deg`` (pitch,
    roll: the tilt given, or None) and :func:`~harborwatch.track.size_tilt.decide`'s record."""
    import dataclasses

    from harborwatch.track.motion import CMCParams
    from harborwatch.track.size_tilt import decide

    fit, rec = decide(first_pass)
    if fit is not None:
        params["cmc"] = dataclasses.replace(params.get("cmc") or CMCParams(), tilt=(fit.pitch, fit.roll))
    return {"cmc_tilt_deg": rec["size_tilt_deg"] if fit is not None else None, **rec}


def check_cmc_tilt(cmc_tilt: Any) -> str:
    """``cmc_tilt`` when it is one of :data:`CMC_TILTS`, else ``ValueError``."""
    if cmc_tilt not in CMC_TILTS:
        raise ValueError(f"cmc_tilt must be one of {', '.join(CMC_TILTS)}, got {cmc_tilt!r}")
    return cmc_tilt


def cmc_settings(meta: dict, cmc_tilt: str, params: dict) -> dict[str, Any]:
    """Puts the camera-motion compensation's tilt into the tracker ``params`` (``cmc``, a
    :class:`~harborwatch.track.motion.CMCParams`) for ``cmc_tilt`` (:data:`CMC_TILTS`): ``"estimate"`` leaves
    the default (the tilt fitted on the way), ``"telemetry"`` gives the scenario's gimbal tilt and field of view
    (``meta``: its ``scenario.json``), on top of any other settings ``params["cmc"]`` already holds.  Returns what
    to record: ``cmc_tilt`` and, with telemetry, ``cmc_tilt_deg`` (pitch, roll).  ``"sizes"`` leaves ``params``
    as "estimate" does: the tilt comes after a first pass (:func:`size_tilt_settings`).  ``ValueError`` for
    another mode."""
    if check_cmc_tilt(cmc_tilt) in ("estimate", "sizes"):
        return {"cmc_tilt": cmc_tilt}
    import dataclasses

    from harborwatch.io.sources import scenario_camera_tilt
    from harborwatch.track.motion import CMCParams

    pitch, roll, fov = scenario_camera_tilt(meta)
    params["cmc"] = dataclasses.replace(params.get("cmc") or CMCParams(), tilt=(pitch, roll), fov_deg=fov)
    return {"cmc_tilt": cmc_tilt, "cmc_tilt_deg": [round(float(np.degrees(pitch)), 4),
                                                    round(float(np.degrees(roll)), 4)]}


def cmc_grid(width: int, height: int) -> np.ndarray:
    """(54, 2) image px: a 9 x 6 grid over the frame where camera-motion compensation is scored."""
    gx, gy = np.meshgrid(np.linspace(0, width - 1, 9), np.linspace(0, height - 1, 6))
    return np.stack([gx.ravel(), gy.ravel()], axis=1)


def cmc_drift(first_from_current: np.ndarray, current_from_first_true: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """(G, 2) px: where the tracker's compensation (``first_from_current``) puts the water points seen at
    ``grid`` (first image px) now, minus ``grid`` (zero for a perfect compensation); the truth is the
    water-plane homography."""
    from harborwatch.track.motion import apply

    return apply(first_from_current, apply(current_from_first_true, grid)) - grid


def cmc_summary(drift: np.ndarray, fps: float) -> dict[str, float]:
    """Camera-motion compensation against the truth from per-frame drifts ``(F, G, 2)`` px: median / p90 /
    max over frames of the grid's mean drift (px), and the median / p90 of the fake water velocity it
    implies over 1 s windows (px/s)."""
    mean = np.linalg.norm(drift, axis=2).mean(axis=1)
    k = max(int(round(fps)), 1)
    out = {"median_px": float(np.median(mean)), "p90_px": float(np.percentile(mean, 90)),
           "max_px": float(mean.max())}
    if len(drift) > k:
        v = np.linalg.norm(drift[k:] - drift[:-k], axis=2).mean(axis=1) * fps / k
        out.update(median_velocity_px_s=float(np.median(v)), p90_velocity_px_s=float(np.percentile(v, 90)))
    return out


VELOCITY_REFERENCES: tuple[str, ...] = ("body", "box")


def velocity_errors(tracks: pd.DataFrame, truth: pd.DataFrame, mapping: pd.DataFrame, preset: str, seed: int,
                    min_age_s: float = 1.0, min_speed: float = 5.0, reference: str = "body") -> dict[str, Any]:
    """Speed and heading errors of matched tracks against the truth, relative to the water.

    ``reference`` says what the truth velocity is (:data:`VELOCITY_REFERENCES`):

    * ``"body"`` (default): the water-relative image velocity of the vessel's body point under the truth box's
      centre (:func:`harborwatch.sim.truth.water_velocities_at`: the camera's local map times the vessel's
      own velocity and turn), what the vessel does;
    * ``"box"`` (the former reference): the truth's ``vx, vy`` (the time derivative of the box centre, the
      drone's motion included) less the camera-induced image velocity at that centre
      (``project(unproject(c, t), t +- 5 ms)``).  Under a tilted camera the box centre is no fixed body
      point (the middle of a ship's image is not the image of its middle), so this one carries the
      perspective's sway: on moving-uav at seed 1, ±8 % on a constant-velocity 566 px ship, against which a
      perfect tracker of the ship scores 9.0 % (``tests/eval/test_table1.py``).

    Both are the same on a nadir camera.  Pairs from the MOT mapping (required truth, IoU >= 0.5), tracks at
    least ``min_age_s`` old, truth at least ``min_speed`` px/s relative to the water.

    Returns medians and 90th percentiles (percent, degrees) and counts over all such pairs, and the same with a
    ``cv_`` prefix over the constant-velocity vessels only (the scenario's :class:`~harborwatch.sim.world.Motion`
    has no acceleration and no turn; issue 4's target is stated for these): ``cv_n``,
    ``cv_median_speed_error_pct``, ...  When ``tracks`` has the velocity covariance
    (:data:`VELOCITY_COV_COLUMNS`), also whether it is honest: the normalised error ``e^T C^-1 e`` of each pair
    (``e = v - v_true``; chi-square with 2 degrees of freedom for a consistent ``C``), as its median
    (``velocity_nees_median``; :data:`CHI2_2_MEDIAN` = 1.39 if consistent, less if the covariance is
    conservative) and the percentage of pairs above the chi-square 95 % bound (``velocity_nees_over_95_pct``; 5 %
    if consistent, more if overconfident).
    """
    return velocity_errors_by_reference(tracks, truth, mapping, preset, seed, min_age_s, min_speed,
                                        (reference,))[reference]


def velocity_errors_by_reference(tracks: pd.DataFrame, truth: pd.DataFrame, mapping: pd.DataFrame, preset: str,
                                 seed: int, min_age_s: float = 1.0, min_speed: float = 5.0,
                                 references: tuple[str, ...] = VELOCITY_REFERENCES) -> dict[str, dict[str, Any]]:
    """:func:`velocity_errors` against each of ``references``, ``{reference: errors}``, from one pass over the
    matched pairs (the scenario is built and the pairs looked up once)."""
    from harborwatch.sim import build_scenario
    from harborwatch.sim.truth import water_velocities_at

    for reference in references:
        if reference not in VELOCITY_REFERENCES:
            raise ValueError(f"velocity reference must be 'body' or 'box', got {reference!r}")
    empty = {"n": 0, "median_speed_error_pct": None, "median_heading_error_deg": None,
             "cv_n": 0, "cv_median_speed_error_pct": None, "cv_median_heading_error_deg": None,
             "cv_median_velocity_error_px_s": None, "cv_median_true_speed_px_s": None,
             "cv_velocity_nees_median": None, "cv_velocity_nees_over_95_pct": None}
    m = mapping[mapping["required"].to_numpy(bool)]
    if not len(m):
        return {reference: dict(empty) for reference in references}
    scenario = build_scenario(preset, seed=seed)
    cam = scenario.camera
    constant = {int(v.id): v.motion.accel == 0.0 and v.motion.turn_rate == 0.0 for v in scenario.world.vessels}
    born = tracks.groupby("id")["time"].min()
    has_cov = all(c in tracks.columns for c in VELOCITY_COV_COLUMNS)
    cols = ["time", "vx", "vy"] + (list(VELOCITY_COV_COLUMNS) if has_cov else [])
    tv = tracks.set_index(["frame", "id"]).loc[list(zip(m["frame"], m["track_id"])), cols].to_numpy(float)
    cov = None
    if has_cov:
        cov = np.empty((len(tv), 2, 2))
        cov[:, 0, 0], cov[:, 0, 1], cov[:, 1, 1] = tv[:, 3], tv[:, 4], tv[:, 5]
        cov[:, 1, 0] = cov[:, 0, 1]
    g = truth.set_index(["frame", "id"]).loc[list(zip(m["frame"], m["truth_id"])), ["time", "cx", "cy", "vx", "vy"]]
    g = g.to_numpy(float)
    truth_ids = m["truth_id"].to_numpy()
    age = tv[:, 0] - born.loc[m["track_id"].to_numpy()].to_numpy(float)
    is_cv = np.array([constant.get(int(i), False) for i in truth_ids], dtype=bool)
    out = {}
    times = g[:, 0]
    dt = 0.005                                           # s: the camera's image velocity by central difference
    for reference in references:
        v_true = np.empty((len(g), 2))
        for t in np.unique(times):                       # one frame's pairs at a time
            rows = np.flatnonzero(times == t)
            t = float(t)
            if reference == "body":
                v_true[rows] = water_velocities_at(scenario.world, cam, t, truth_ids[rows], g[rows, 1:3])
            else:
                w = cam.unproject(g[rows, 1:3], t)
                v_true[rows] = g[rows, 3:5] - (cam.project(w, t + dt) - cam.project(w, t - dt)) / (2 * dt)
        out[reference] = _velocity_summary(tv[:, 1:3], v_true, age, is_cv, min_age_s, min_speed, empty, cov)
    return out


def velocity_nees(errors: np.ndarray, covariances: np.ndarray) -> np.ndarray:
    """``(P,)`` normalised errors ``e^T C^-1 e`` of 2-D velocity errors ``(P, 2)`` under their covariances
    ``(P, 2, 2)``; NaN where a covariance is not finite or not positive definite.

    >>> float(velocity_nees(np.array([[2.0, 0.0]]), np.array([[[4.0, 0.0], [0.0, 1.0]]]))[0])
    1.0
    """
    from harborwatch.track.kalman import quadratic_2x2

    e = np.asarray(errors, dtype=np.float64).reshape(-1, 2)
    c = np.asarray(covariances, dtype=np.float64).reshape(-1, 2, 2)
    c = 0.5 * (c + c.transpose(0, 2, 1))
    det = c[:, 0, 0] * c[:, 1, 1] - c[:, 0, 1] ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        q = quadratic_2x2(c, e[:, 0], e[:, 1])
    good = np.isfinite(q) & np.isfinite(det) & (det > 0) & (c[:, 0, 0] > 0)
    return np.where(good, q, np.nan)


def _velocity_summary(v: np.ndarray, v_true: np.ndarray, age: np.ndarray, is_cv: np.ndarray, min_age_s: float,
                      min_speed: float, empty: dict, cov: np.ndarray | None = None) -> dict[str, Any]:
    """Medians and 90th percentiles of the speed (%) and heading (deg) errors of ``v`` against ``v_true``
    (both ``(P, 2)``), the median length of the velocity error ``|v - v_true|`` (px/s) and the median true
    speed (px/s), over the pairs at least ``min_age_s`` old and ``min_speed`` fast, and over the
    constant-velocity ones (``is_cv``) with a ``cv_`` prefix.  The same error in px/s is a larger percentage
    of a slower vessel's speed: the absolute figure says which it is.  With ``cov`` ``(P, 2, 2)``, the
    velocity's covariance, also the consistency figures of :func:`velocity_errors`."""
    sp_true = np.hypot(v_true[:, 0], v_true[:, 1])
    with np.errstate(invalid="ignore"):
        ok = (age >= min_age_s) & (sp_true >= min_speed) & np.isfinite(v).all(axis=1)
    speed_err = np.abs(np.hypot(v[:, 0], v[:, 1]) / np.maximum(sp_true, 1e-12) - 1.0)
    dh = np.arctan2(v[:, 1], v[:, 0]) - np.arctan2(v_true[:, 1], v_true[:, 0])
    head_err = np.degrees(np.abs((dh + np.pi) % (2 * np.pi) - np.pi))
    vel_err = np.hypot(v[:, 0] - v_true[:, 0], v[:, 1] - v_true[:, 1])      # px/s: what a slow vessel's % hides
    nees = None if cov is None else velocity_nees(v - v_true, cov)
    out = dict(empty)
    for prefix, sel in (("", ok), ("cv_", ok & is_cv)):
        if not sel.any():
            continue
        out.update({f"{prefix}n": int(sel.sum()),
                    f"{prefix}median_speed_error_pct": float(100 * np.median(speed_err[sel])),
                    f"{prefix}median_heading_error_deg": float(np.median(head_err[sel])),
                    f"{prefix}p90_speed_error_pct": float(100 * np.percentile(speed_err[sel], 90)),
                    f"{prefix}p90_heading_error_deg": float(np.percentile(head_err[sel], 90)),
                    f"{prefix}median_velocity_error_px_s": float(np.median(vel_err[sel])),
                    f"{prefix}median_true_speed_px_s": float(np.median(sp_true[sel]))})
        if nees is not None and np.isfinite(nees[sel]).any():
            q = nees[sel][np.isfinite(nees[sel])]
            out.update({f"{prefix}velocity_nees_median": float(np.median(q)),
                        f"{prefix}velocity_nees_over_95_pct": float(100.0 * np.mean(q > CHI2_95_2))})
    return out


def _reused_scenario(scenarios: Path, preset: str, seed: int, frames: int | None) -> Path:
    """``scenarios/<preset>/scenario`` after checking it is the scenario asked for (ValueError otherwise)."""
    from harborwatch.io.sources import read_scenario_meta
    from harborwatch.sim import build_scenario

    sdir = Path(scenarios) / preset / "scenario"
    meta = read_scenario_meta(sdir)
    want = int(frames) if frames is not None else int(build_scenario(preset, seed=seed).frames)
    got = (meta.get("preset"), int(meta.get("seed", -1)), int(meta.get("frames", -1)))
    if got != (preset, int(seed), want):
        raise ValueError(f"{sdir}: preset/seed/frames {got} are not the requested {(preset, int(seed), want)}")
    return sdir


def run_table1(out: Path, frames: int | None = None, seed: int = 0, cmc: bool = True, min_score: float | None = None,
               presets: Sequence[str] = PRESETS, progress: bool = True, detector: str = "noise",
               model: Any = None, scenarios: Path | None = None, n_init: int | None = None,
               detector_options: dict | None = None, cmc_tilt: str = "estimate", offline: bool = False
               ) -> dict[str, Any]:
    """Simulate, track and score every preset; writes ``table1.json`` / ``table1.md`` into ``out``.

    ``detector`` ``"noise"`` / ``"model"`` and ``model`` (path or ready detector) as in :func:`track_scenario`;
    ``min_score`` None: the detector's default (:func:`resolve_min_score`); ``n_init`` None: the detector's
    tracker default (:func:`harborwatch.detect.calibration.tracker_params`, else the tracker's).  ``scenarios``: a folder holding
    ``<preset>/scenario`` already rendered for this seed and frame count (checked), used instead of rendering.
    ``detector_options``: more :class:`harborwatch.detect.Detector` keywords for ``model`` (``scale``,
    ``tiles``, ``fuse``, ``backend``, ``min_aspect``, ``merge_px``, ``flip``, ``refine``), recorded in ``settings.detector_options``.
    ``cmc_tilt``: the compensation's camera tilt, estimated, the scenario's telemetry or fitted on the vessels'
    sizes in a first pass (:func:`cmc_settings`, :func:`track_scenario`), recorded in ``settings.cmc_tilt``.  ``offline``: the tracks scored are the offline smoother's
    (:func:`track_scenario`), recorded in ``settings.offline``.  The report is rewritten after every preset
    (``settings.complete`` false until the last).  The model is loaded before anything is simulated, so a bad model file fails at once
    (``ModelError``).
    """
    import harborwatch as hw

    check_cmc_tilt(cmc_tilt)
    if cmc_tilt == "sizes" and not cmc:   # before any scenario is rendered
        raise ValueError("cmc_tilt 'sizes' needs the camera-motion compensation (cmc=True): its first pass fits "
                         "the tilt, the compensation uses it")
    min_score = resolve_min_score(detector, min_score)
    det_fn = load_detector(model, min_score, detector_options) if detector == "model" else None
    if det_fn is not None and min_score is None:
        min_score = _own_threshold(det_fn)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tparams = with_n_init(detector_tracker_params(det_fn), n_init)
    settings = {"seed": seed, "frames": frames, "camera_motion": cmc, "cmc_tilt": cmc_tilt, "offline": bool(offline),
                "min_score": min_score,
                "detector": detector, "detections": DETECTOR_LABELS[detector],
                "tracker": tracker_label(tparams),
                "tracker_params": tparams}
    if det_fn is not None:
        settings["detector_model"] = str(getattr(det_fn, "path", type(det_fn).__name__))
        if getattr(det_fn, "box_scale", None) is not None:
            # the (length, beam) calibration already in detections.csv: a replay must know it
            settings["box_scale"] = [float(v) for v in det_fn.box_scale]
        if getattr(det_fn, "box_margin", None) is not None:
            settings["box_margin"] = [float(v) for v in det_fn.box_margin]
        if getattr(det_fn, "min_aspect", None) is not None:
            settings["min_aspect"] = float(det_fn.min_aspect)     # boxes squatter than it are not in detections.csv
        if getattr(det_fn, "merge_px", None):
            settings["merge_px"] = int(det_fn.merge_px)           # small parts joined before NMS (no replay undoes it)
        if getattr(det_fn, "flip", False):
            settings["flip"] = det_fn.flip                        # the test-time flip (no replay undoes it)
        if getattr(det_fn, "refiner", None) is not None:
            # the box refiner's boxes are in detections.csv (no replay undoes it)
            settings["refine"] = {"model": det_fn.refiner.path.name, "fingerprint": det_fn.refiner.fingerprint,
                                  "iters": det_fn.refiner.iters, "max_length_px": det_fn.refiner.max_length_px}
        if hasattr(det_fn, "scale"):
            # None: the whole frame letterboxed (halved); a factor: tiled at it (the calibration's or the options')
            settings["detector_scale"] = det_fn.scale
        if detector_options:
            settings["detector_options"] = {k: (list(v) if isinstance(v, tuple) else v)
                                            for k, v in detector_options.items()}
    if scenarios is not None:
        settings["scenarios"] = str(scenarios)

    def track(preset: str) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
        (out / preset).mkdir(parents=True, exist_ok=True)
        if scenarios is not None:
            sdir = _reused_scenario(Path(scenarios), preset, seed, frames)
        else:
            sdir = hw.simulate(preset, out / preset / "scenario", seed=seed, frames=frames, progress=progress)
        return track_scenario(Path(sdir), preset, seed, cmc=cmc, min_score=min_score, detector=detector,
                              model=det_fn, progress=progress, tracker_params=tparams,
                              detections_csv=out / preset / "detections.csv", cmc_tilt=cmc_tilt, offline=offline)

    return score_presets(out, presets, seed, settings, track, progress)


def _seed_run(out: Path, seed: int, scenarios: Path | None, kwargs: dict) -> dict[str, Any]:
    """One seed of :func:`run_seeds` (a top-level function: it runs in a worker process with ``jobs`` > 1)."""
    sub = None if scenarios is None else Path(scenarios) / f"seed-{seed}"
    return run_table1(Path(out) / f"seed-{seed}", seed=seed, scenarios=sub, **kwargs)


def run_seeds(out: Path, seeds: Sequence[int], scenarios: Path | None = None, jobs: int = 1,
              **kwargs: Any) -> dict[str, Any]:
    """:func:`run_table1` once per seed into ``out/seed-S/`` (``scenarios``: ``scenarios/seed-S`` for each,
    e.g. an earlier run's ``out``; ``jobs`` > 1: that many seeds at once, each in its own process, without
    progress bars), and after each seed ``out/seeds.json`` / ``out/seeds.md``: the figures seed by seed and
    their median, mean and worst (:func:`harborwatch.eval.seed_spread.summarise_seeds`), so a run that fails
    midway keeps the seeds done (``settings.complete`` false until the last; with ``jobs`` > 1 the seeds
    already running are finished first).  ``kwargs`` go to :func:`run_table1`.  Returns ``{"seeds":
    summary, "settings": ...}``."""
    from harborwatch.eval.seed_spread import seeds_markdown, summarise_seeds

    seeds = [int(s) for s in seeds]
    if not seeds or len(set(seeds)) != len(seeds) or min(seeds) < 0:
        raise ValueError(f"seeds must be distinct whole numbers >= 0, got {seeds}")
    if int(jobs) < 1:
        raise ValueError(f"jobs must be >= 1, got {jobs}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    reports: dict[int, dict] = {}
    result: dict[str, Any] = {}

    def done(seed: int, report: dict) -> None:
        nonlocal result
        reports[seed] = report
        st = {k: v for k, v in report["settings"].items()
              if k not in ("seed", "complete", "presets_done", "scenarios")}
        st.update(seeds=seeds, seeds_done=[s for s in seeds if s in reports], complete=len(reports) == len(seeds))
        if scenarios is not None:
            st["scenarios"] = str(scenarios)
        result = {"seeds": summarise_seeds(reports), "settings": st}
        (out / "seeds.json").write_text(json.dumps(result, indent=1) + "\n")
        (out / "seeds.md").write_text(seeds_markdown(result["seeds"], st) + "\n")

    if int(jobs) == 1 or len(seeds) == 1:
        for seed in seeds:
            done(seed, _seed_run(out, seed, scenarios, kwargs))
        return result
    from concurrent.futures import ProcessPoolExecutor, as_completed

    kwargs = {**kwargs, "progress": False}
    failure: BaseException | None = None
    with ProcessPoolExecutor(min(int(jobs), len(seeds))) as pool:
        futures = {pool.submit(_seed_run, out, seed, scenarios, kwargs): seed for seed in seeds}
        for fut in as_completed(futures):
            try:
                done(futures[fut], fut.result())
            except Exception as exc:  # noqa: BLE001 - the other seeds finish and are kept; the first is raised
                failure = failure or exc
    if failure is not None:
        raise failure
    return result


def score_presets(out: Path, presets: Sequence[str], seed: int, settings: dict,
                  track: Callable[[str], tuple[pd.DataFrame, pd.DataFrame, dict]], progress: bool = False) -> dict:
    """Each preset in turn: ``track(preset)`` -> ``(tracks, truth, info)`` (:func:`track_scenario`), scored
    (:func:`score_preset`), and the report rewritten (:func:`write_report`; ``settings`` plus ``complete``,
    false until the last preset, ``presets_done`` and the median detector time), so that a run failing
    midway keeps the presets already scored.  Returns the last report."""
    results, per, det_ms = [], {}, []
    report: dict[str, Any] = {}
    for i, preset in enumerate(presets):
        tracks, truth, info = track(preset)
        res, per[preset] = score_preset(out, preset, seed, tracks, truth, info)
        results.append(res)
        if "detector_ms_median" in info:
            det_ms.append(info["detector_ms_median"])
        if progress:
            s = per[preset]
            print(f"{preset}: MOTA {s['mota']:.2f} MOTP {s['motp']:.2f} IDSW {s['idsw']}", file=sys.stderr)
        st = {**settings, "complete": i + 1 == len(presets), "presets_done": list(per)}
        if det_ms:
            st["detector_ms_median"] = float(np.median(det_ms))   # median of the per-preset medians
        report = write_report(out, per, results, st)
    return report


def score_preset(out: Path, preset: str, seed: int, tracks: pd.DataFrame, truth: pd.DataFrame,
                 info: dict) -> tuple[Any, dict]:
    """Writes ``out/<preset>/tracks.csv`` and scores it: ``(MotResult, the preset's report entry)`` (the
    public MOT summary, ``run`` = ``info``, ``velocity`` = :func:`velocity_errors` against the vessels' own
    motion, ``velocity_box_centre`` the same against the box centres' time derivative, the former reference)."""
    from harborwatch.eval.mot import mot_metrics, public_summary

    (out / preset).mkdir(parents=True, exist_ok=True)
    tracks.to_csv(out / preset / "tracks.csv", index=False, float_format="%.6f")
    res = mot_metrics(tracks, truth, name=preset, frames=range(info["frames"]))
    v = velocity_errors_by_reference(tracks, truth, res.mapping, preset, seed)
    return res, {**public_summary(res.summary), "run": info, "velocity": v["body"], "velocity_box_centre": v["box"]}


def write_report(out: Path, per: dict, results: list, settings: dict) -> dict:
    """``out/table1.json`` and ``table1.md`` from the presets scored so far (``per``, their MOT ``results``
    pooled into ``combined``); called after every preset, so a run that fails midway keeps what it scored."""
    from harborwatch.eval.mot import pool, public_summary

    report = {"presets": per, "combined": public_summary(pool(results)), "paper": PAPER, "settings": settings}
    (out / "table1.json").write_text(json.dumps(report, indent=1) + "\n")
    (out / "table1.md").write_text(markdown(report) + "\n")
    return report


def _fmt(v, col: str) -> str:
    if v is None:
        return "n/a"
    return f"{v:.2f}" if col in ("mota", "motp", "idf1", "hota") else str(int(v))


def markdown(report: dict) -> str:
    """The table, ours beside the paper's, as GitHub markdown."""
    head = "| scenario | " + " | ".join(c.upper() for c in COLUMNS) + " | paper MOTA | paper MOTP |"
    lines = [head, "|" + "---|" * (len(COLUMNS) + 3)]
    rows = list(report["presets"].items()) + [("combined", report["combined"])]
    for name, s in rows:
        p = report["paper"].get(name, {})
        lines.append(f"| {name} | " + " | ".join(_fmt(s.get(c), c) for c in COLUMNS)
                     + f" | {p.get('mota', 'n/a')} | {p.get('motp', 'n/a')} |")
    lines.append("")
    lines.append("| scenario | velocity pairs | median speed error % | median heading error deg | p90 speed % | "
                 "p90 heading deg | constant-velocity pairs | CV median speed % | CV median heading deg | "
                 "CV median velocity error px/s (CV median speed px/s) | "
                 "CV velocity NEES median / % over the 95 % bound | "
                 "CV against the box centres' derivative, % / deg |")
    lines.append("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name, s in report["presets"].items():
        v = s.get("velocity", {})
        b = s.get("velocity_box_centre", {})
        f = lambda x: "n/a" if x is None else f"{x:.2f}"  # noqa: E731
        lines.append(f"| {name} | {v.get('n', 0)} | {f(v.get('median_speed_error_pct'))} | "
                     f"{f(v.get('median_heading_error_deg'))} | {f(v.get('p90_speed_error_pct'))} | "
                     f"{f(v.get('p90_heading_error_deg'))} | {v.get('cv_n', 0)} | "
                     f"{f(v.get('cv_median_speed_error_pct'))} | {f(v.get('cv_median_heading_error_deg'))} | "
                     f"{f(v.get('cv_median_velocity_error_px_s'))} ({f(v.get('cv_median_true_speed_px_s'))}) | "
                     f"{f(v.get('cv_velocity_nees_median'))} / {f(v.get('cv_velocity_nees_over_95_pct'))} | "
                     f"{f(b.get('cv_median_speed_error_pct'))} / {f(b.get('cv_median_heading_error_deg'))} |")
    lines.append("")
    lines.append("Velocity relative to the water against the vessels' own motion (the body point under each truth "
                 "box centre); the last column against the former reference, the truth box centres' time "
                 "derivative, which under a tilted camera slides on the hull. NEES: each velocity error normalised "
                 "by the track's own velocity covariance (e^T C^-1 e); a consistent covariance gives a median of "
                 f"{CHI2_2_MEDIAN:.2f} and 5 % over the chi-square 95 % bound, an overconfident one more.")
    cmc_rows = [(name, s["run"]["cmc"]) for name, s in report["presets"].items() if s.get("run", {}).get("cmc")]
    if cmc_rows:
        lines.append("")
        lines.append("| scenario | CMC error median px | p90 px | max px | fake water velocity median px/s | p90 px/s |")
        lines.append("|---|---|---|---|---|---|")
        for name, c in cmc_rows:
            g = lambda x: "n/a" if x is None else f"{x:.2f}"  # noqa: E731
            lines.append(f"| {name} | {g(c.get('median_px'))} | {g(c.get('p90_px'))} | {g(c.get('max_px'))} | "
                         f"{g(c.get('median_velocity_px_s'))} | {g(c.get('p90_velocity_px_s'))} |")
    st = report["settings"]
    lines.append("")
    lines.append(f"seed {st['seed']}, frames {st['frames'] or 'preset default'}, camera-motion compensation "
                 f"{'on' if st['camera_motion'] else 'off'}"
                 + (" (camera tilt from the scenario's telemetry)" if st.get("cmc_tilt") == "telemetry" and
                    st["camera_motion"] else "")
                 + (" (camera tilt fitted on the vessels' sizes in a first pass: run.size_tilt_deg of each scenario "
                    "in table1.json)" if st.get("cmc_tilt") == "sizes" and st["camera_motion"] else "")
                 + f", min score {st['min_score']}; detections: "
                 f"{st['detections']}"
                 + ("; tracks: the offline smoother's (the same association, each state from the whole sequence)"
                    if st.get("offline") else "") + ".")
    if st.get("tracker_params"):
        lines.append("Tracker parameters: " + ", ".join(f"{k}={v}" for k, v in st["tracker_params"].items()) + ".")
    if "detector_scale" in st:
        sc = st["detector_scale"]
        lines.append("Detector input: " + ("the whole frame letterboxed (halved)." if sc is None else
                                           f"tiles of the frame resized by {sc:g}."))
    if st.get("detector_ms_median") is not None:
        lines.append(f"Detector time: median {st['detector_ms_median']:.1f} ms per frame.")
    if st.get("complete") is False:
        lines.append(f"INCOMPLETE run: only {', '.join(st.get('presets_done', []))} scored.")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m harborwatch.eval.table1", description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=None, help="frames per scenario (default: the preset's)")
    ap.add_argument("--out", type=Path, default=Path("runs/table1"), help="output folder (default runs/table1)")
    ap.add_argument("--seed", type=int, default=None, help="the scenes' seed (default 0)")
    ap.add_argument("--seeds", nargs="+", default=None, metavar="S",
                    help="run every seed (e.g. 0-4, 0,2,5 or 1 2) into OUT/seed-S/ and write OUT/seeds.md / "
                         "seeds.json: each figure seed by seed, its median, mean and worst (with --scenarios: "
                         "DIR/seed-S/<preset>/scenario)")
    ap.add_argument("--jobs", type=int, default=1,
                    help="--seeds: run this many seeds at once, each in its own process (default 1)")
    ap.add_argument("--no-cmc", action="store_true", help="no camera-motion compensation")
    ap.add_argument("--cmc-tilt", choices=list(CMC_TILTS), default="estimate",
                    help="the camera's tilt for the compensation: estimate (fitted on the way, default), telemetry "
                         "(the scenario's gimbal pitch and roll, as a drone's flight log gives them) or sizes (recorded "
                         "video: a first pass fits it on the vessels' box sizes, a hull being rigid, and the second "
                         "is given it; harborwatch.track.size_tilt)")
    ap.add_argument("--min-score", type=float, default=None,
                    help="detection score threshold (default: 0.5 for noise, the tracker's; for model the model "
                         "file's calibrated threshold, the detector's and the tracker's)")
    ap.add_argument("--presets", nargs="+", default=list(PRESETS), choices=list(PRESETS))
    ap.add_argument("--detector", choices=list(DETECTORS), default="noise",
                    help="noise: truth + realistic noise (default); model: the learned detector on the rendered video")
    ap.add_argument("--model", type=Path, default=None,
                    help="ONNX file for --detector model (default: the shipped models/detector.onnx)")
    ap.add_argument("--scenarios", type=Path, default=None,
                    help="reuse DIR/<preset>/scenario (an earlier run's --out) instead of rendering")
    ap.add_argument("--n-init", type=int, default=None,
                    help="tracker hits to confirm a track (default: the tracker's 3; for model the model file's "
                         "calibrated n_init)")
    ap.add_argument("--detector-scale", default=None, metavar="letterbox|calibrated|S",
                    help="--detector model: 'letterbox' (the whole frame halved), or overlapping tiles of the frame "
                         "resized by S (1 = full resolution); default: the model file's calibrated input scale")
    ap.add_argument("--detector-tiles", type=int, nargs=2, default=None, metavar=("COLS", "ROWS"),
                    help="--detector model: tile grid (default with --detector-scale: fewest with >= 32 px overlap)")
    ap.add_argument("--detector-fuse", action="store_true",
                    help="--detector model, tiled (a scale given or calibrated): also the halved map, max-fused")
    ap.add_argument("--detector-backend", default=None, choices=BACKENDS,
                    help="--detector model: inference backend (default onnxruntime; OpenVINO needs 'pip install "
                         "openvino')")
    ap.add_argument("--detector-min-aspect", type=float, default=None, metavar="R",
                    help="--detector model: drop boxes shorter than R x their beam unless the image border cut them "
                         "(1 = off; default: the model file's calibrated min_aspect)")
    ap.add_argument("--detector-merge-px", type=int, default=None, metavar="PX",
                    help="--detector model: instances under PX frame px that touch another one under PX join it "
                         "instead of being dropped (0 = off; default: the model file's calibrated merge_px, else 0)")
    ap.add_argument("--detector-flip", choices=("on", "boxes", "off"), default=None,
                    help="--detector model: the test-time flip (the mirrored frame's map averaged in, twice the "
                         "network time; boxes: for the masks only); default: the model file's calibrated flip, else off")
    ap.add_argument("--detector-refine", choices=("on", "off"), default=None,
                    help="--detector model: the box refiner (models/box_refiner.onnx) on the detector's boxes; "
                         "default: the model file's calibrated refine, else off")
    ap.add_argument("--offline", action="store_true",
                    help="score the offline smoother's tracks (harborwatch.track.offline: each state from the whole "
                         "sequence, the same association) instead of the online filter's")
    ap.add_argument("--quiet", action="store_true", help="no progress bars")
    args = ap.parse_args(argv)
    if args.frames is not None and args.frames <= 0:
        print("table1: --frames must be a positive number", file=sys.stderr)
        return 2
    if args.n_init is not None and args.n_init < 1:
        print("table1: --n-init must be at least 1", file=sys.stderr)
        return 2
    if args.model is not None and args.detector != "model":
        print("table1: --model needs --detector model", file=sys.stderr)
        return 2
    opts: dict = {}
    if args.detector_scale is not None:
        from harborwatch.detect.infer import parse_scale

        try:
            opts["scale"] = parse_scale(args.detector_scale)      # None: letterboxed; "calibrated": the file's
        except ValueError as exc:
            print(f"table1: --detector-scale {exc}", file=sys.stderr)
            return 1
    if args.detector_tiles is not None:
        opts["tiles"] = tuple(args.detector_tiles)
    if args.detector_fuse:
        opts["fuse"] = True
    if args.detector_backend is not None:
        opts["backend"] = args.detector_backend
    if args.detector_min_aspect is not None:
        opts["min_aspect"] = args.detector_min_aspect       # checked by the Detector (ValueError: exit 1)
    if args.detector_merge_px is not None:
        opts["merge_px"] = args.detector_merge_px           # checked by the Detector (ValueError: exit 1)
    if args.detector_flip is not None:
        from harborwatch.detect.infer import flip_option

        opts["flip"] = flip_option(args.detector_flip)
    if args.detector_refine is not None:
        opts["refine"] = args.detector_refine == "on"
    if opts and args.detector != "model":
        print("table1: --detector-scale/--detector-tiles/--detector-fuse/--detector-backend/--detector-min-aspect/"
              "--detector-merge-px/--detector-flip/--detector-refine need --detector model", file=sys.stderr)
        return 2
    seeds = None
    if args.seeds is not None:
        if args.seed is not None:
            print("table1: give --seed or --seeds, not both", file=sys.stderr)
            return 2
        from harborwatch.eval.seed_spread import parse_seeds, seeds_markdown

        try:
            seeds = parse_seeds(",".join(args.seeds))
        except ValueError as exc:
            print(f"table1: --seeds: {exc}", file=sys.stderr)
            return 2
    if args.jobs < 1 or (args.jobs > 1 and seeds is None):
        print("table1: --jobs must be >= 1, and more than 1 only with --seeds", file=sys.stderr)
        return 2
    from harborwatch.detect.infer import ModelError

    kwargs = dict(frames=args.frames, cmc=not args.no_cmc, min_score=args.min_score, presets=args.presets,
                  detector=args.detector, model=args.model, scenarios=args.scenarios, progress=not args.quiet,
                  n_init=args.n_init, detector_options=opts or None, cmc_tilt=args.cmc_tilt, offline=args.offline)
    try:
        if seeds is not None:
            result = run_seeds(args.out, seeds, jobs=args.jobs, **kwargs)
        else:
            report = run_table1(args.out, seed=0 if args.seed is None else args.seed, **kwargs)
    except (OSError, ValueError, ModelError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"table1: {msg}", file=sys.stderr)
        return 1
    if seeds is not None:
        print(seeds_markdown(result["seeds"], result["settings"]))
        print(f"\nwritten: {args.out / 'seeds.json'}, {args.out / 'seeds.md'} and {args.out}/seed-S/table1.*")
        return 0
    print(markdown(report))
    print(f"\nwritten: {args.out / 'table1.json'}, {args.out / 'table1.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
