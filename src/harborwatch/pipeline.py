"""Video -> time-to-collision warnings: source -> detect -> track -> TTC, one frame at a time.

``Pipeline(detector, tracker=None, gsd=None, ttc_method="exact", horizon_s=60.0, appearance=None)`` and
``pipeline.run(source)`` -> iterator of :class:`FrameResult` ``(frame, detections, tracks, collisions,
timings)``.  Per frame:

1. ``detections = detector(frame.image, frame)`` (any callable returning :class:`harborwatch.Detections`);
2. with an ``appearance`` encoder (``encoder(image_bgr, boxes) -> (N, 128)``, e.g.
   :class:`harborwatch.track.appearance.AppearanceEncoder`), the detections get their descriptors;
3. ``tracks = tracker.update(detections, frame.time, frame.image)`` -- time is the frame's timestamp (s), so
   velocities (px/s) and TTCs use the real time between frames, even when frames are irregular;
4. :meth:`Pipeline.collisions` over the tracks with status ``confirmed`` (and ``lost``, i.e. coasting on the
   Kalman prediction for at most the tracker's ``report_lost_s``, unless ``ttc_on_coasting=False``), all
   pairs at once: :func:`harborwatch.ttc.ttc_matrix` (``return_details=True``: first contact point),
   :func:`harborwatch.ttc.ttc_interval` (5th-95th percentile TTC and probability of contact from the
   velocity covariances; it is the exact method on the boxes under sampling, whichever ``ttc_method``), and
   :func:`harborwatch.ttc.cpa` (TCPA s, DCPA px, or m with ``gsd``); pairs with ``ttc <= horizon_s`` are
   reported, ``a < b`` track ids.

**Hulls.**  With ``ttc_method="exact"`` and detections that carry mask hulls (``Detections.hulls``, kept by the
tracker as ``Tracks.hulls``), the TTC and contact point are those of the hulls
(:func:`harborwatch.ttc.ttc_polygons`; each hull moved to the track's current box centre; tracks without a hull
use their box); a box reaches another box before the pointed bow inside it does.  The truth-noise detector
gives boxes only.

**Stationary vessels and the corner method.**  ``corner`` takes a vessel's direction from its velocity, so a
moored vessel's noisy near-zero velocity would turn its box at random.  For ``corner`` a track whose speed is
below ``max(stationary_speed_px_s, stationary_sigmas * sigma)`` -- ``sigma`` the square root of the largest
eigenvalue of its velocity covariance, px/s -- is treated as stationary: velocity 0, so the method uses the
box's own axis.  ``exact`` does not need this (it is independent of direction); it uses the velocities as
they are.

``timings`` per frame, ms: ``read`` (decoding the frame from the source), ``detect`` (appearance included),
``track``, ``ttc``; :func:`run_folder` adds
``draw`` and ``write``.  Without a detector, :meth:`Pipeline.run` raises :class:`NoDetectorError`: no learned
vessel detector ships yet; on simulated scenario folders :class:`TruthNoiseDetector` stands in for one.

>>> import harborwatch as hw                                                       # doctest: +SKIP
>>> det = TruthNoiseDetector("runs/demo/scenario")                                 # doctest: +SKIP
>>> for res in hw.Pipeline(detector=det).run("runs/demo/scenario"):                # doctest: +SKIP
...     print(res.frame.time, res.collisions.pairs.tolist(), res.collisions.ttc)
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Optional, Union

import numpy as np

from harborwatch.types import Collisions, Detections, Frame, Tracks

__all__ = ["Pipeline", "FrameResult", "NoDetectorError", "TruthNoiseDetector", "TRUTH_NOISE_LABEL",
           "NO_DETECTOR_MESSAGE", "stationary_mask", "run_folder"]

#: How the simulated detector is labelled in every output (summary.json, video HUD, CLI).
TRUTH_NOISE_LABEL = "truth-noise (simulated from ground truth; no learned detector yet)"
NO_DETECTOR_MESSAGE = ("no vessel detector model is shipped yet; run on a simulated scenario folder with "
                       "--detector truth-noise")

Detector = Callable[[np.ndarray, Frame], Detections]


class NoDetectorError(ValueError):
    """The pipeline was asked to run without a detector (none is shipped yet)."""


@dataclass
class FrameResult:
    """What the pipeline made of one frame; ``timings`` ms per stage."""

    frame: Frame
    detections: Detections
    tracks: Tracks
    collisions: Collisions
    timings: dict = field(default_factory=dict)


def stationary_mask(velocities: np.ndarray, covariances: Optional[np.ndarray], floor_px_s: float = 0.5,
                    sigmas: float = 2.0) -> np.ndarray:
    """(N,) bool: speed below ``max(floor_px_s, sigmas * sigma)``, ``sigma`` = sqrt of the largest eigenvalue
    of each (2, 2) velocity covariance (px/s); non-finite covariances count as 0.

    >>> stationary_mask(np.array([[0.3, 0.0], [3.0, 0.0], [1.0, 0.0]]),
    ...                 np.array([np.zeros((2, 2)), np.zeros((2, 2)), np.eye(2)])).tolist()
    [True, False, True]
    """
    v = np.asarray(velocities, np.float64).reshape(-1, 2)
    speed = np.hypot(v[:, 0], v[:, 1])
    if covariances is None or len(v) == 0:
        sigma = np.zeros(len(v))
    else:
        c = np.asarray(covariances, np.float64).reshape(-1, 2, 2)
        c = np.where(np.isfinite(c).all(axis=(1, 2))[:, None, None], c, 0.0)
        sym = 0.5 * (c + np.swapaxes(c, 1, 2))
        sigma = np.sqrt(np.clip(np.linalg.eigvalsh(sym)[:, -1], 0.0, None))
    return speed < np.maximum(floor_px_s, sigmas * sigma)


class TruthNoiseDetector:
    """A stand-in detector for simulated scenario folders: noisy detections made from ``truth/objects.csv``
    by :func:`harborwatch.track.noise.detections_from_truth` (jitter per class, misses, partial visibility,
    clutter and occluder false positives), NOT a learned detector.  ``detector(image_bgr, frame)`` returns
    the detections of ``frame.index``; frames outside the scenario get none.

    ``scenario_dir`` a folder written by ``harborwatch simulate``; ``seed`` of the noise; ``model`` a
    :class:`harborwatch.track.noise.NoiseModel` (its defaults otherwise).
    """

    label = TRUTH_NOISE_LABEL

    def __init__(self, scenario_dir: Union[str, Path], seed: int = 0, model: Any = None) -> None:
        import pandas as pd

        from harborwatch.io.sources import read_scenario_meta
        from harborwatch.track.noise import NoiseModel, detections_from_truth

        folder = Path(scenario_dir)
        meta = read_scenario_meta(folder)
        truth_csv = folder / "truth" / "objects.csv"
        if not truth_csv.is_file():
            raise FileNotFoundError(f"the truth-noise detector needs {truth_csv} (a simulated scenario folder)")
        try:
            truth = pd.read_csv(truth_csv)
        except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
            raise ValueError(f"{truth_csv} is not a readable CSV: {str(exc).splitlines()[0]}") from None
        need = ("frame", "time", "id", "class", "cx", "cy", "length", "beam", "angle")
        missing = [c for c in need if c not in truth.columns]
        if missing:
            raise ValueError(f"{truth_csv} lacks column(s) {', '.join(missing)}")
        try:
            fps, n = float(meta["fps"]), int(meta["frames"])
        except (KeyError, TypeError, ValueError):
            raise ValueError(f"{folder / 'scenario.json'} lacks a valid fps and frames") from None
        self.warnings: list[str] = []
        occluders = self._occluders(meta)
        size = (int(meta.get("width", 0)), int(meta.get("height", 0))) if meta.get("width") else None
        frames = [(k, k / fps) for k in range(n)]
        made = detections_from_truth(truth, seed=seed, model=model or NoiseModel(), occluders=occluders,
                                     image_size=size, frames=frames)
        self._by_frame = {k: d for k, _, d in made}
        self.seed = seed

    def _occluders(self, meta: dict) -> list:
        """The scenario's occluders (birds, drones: false positives), rebuilt from its preset and options."""
        if not meta.get("occluders"):
            return []
        try:
            from harborwatch.sim import build_scenario

            opts = {k: v for k, v in (meta.get("options") or {}).items() if v is not None}
            return list(build_scenario(meta["preset"], seed=int(meta["seed"]), **opts).world.occluders)
        except Exception as exc:  # an older or edited scenario.json: clutter only, and say so
            self.warnings.append(f"truth-noise detector: occluder false positives off ({type(exc).__name__})")
            return []

    def __call__(self, image_bgr: np.ndarray, frame: Frame) -> Detections:
        d = self._by_frame.get(int(frame.index))
        return Detections.empty() if d is None else d


class Pipeline:
    """Detect, track and warn, frame by frame (module docstring).

    ``detector`` callable ``(image_bgr, frame) -> Detections`` (None: :meth:`run` raises
    :class:`NoDetectorError`); ``tracker`` an object with ``update(detections, time_s, image_bgr)`` (default
    ``harborwatch.Tracker()``); ``gsd`` m/px or None; ``ttc_method`` ``"exact"`` or ``"corner"``;
    ``horizon_s`` s, the longest TTC reported; ``appearance`` encoder ``(image, boxes) -> (N, D)`` or None;
    ``interval_samples`` velocity samples per pair for ``ttc_low/high``; ``stationary_speed_px_s`` and
    ``stationary_sigmas`` the speed floor of the corner method; ``ttc_on_coasting`` include coasting tracks;
    ``use_hulls`` exact TTC on the tracks' mask hulls when the detector gives them.
    """

    def __init__(self, detector: Optional[Detector] = None, tracker: Any = None, gsd: Optional[float] = None,
                 ttc_method: str = "exact", horizon_s: float = 60.0, appearance: Any = None, *,
                 interval_samples: int = 64, stationary_speed_px_s: float = 0.5, stationary_sigmas: float = 2.0,
                 ttc_on_coasting: bool = True, use_hulls: bool = True) -> None:
        from harborwatch.ttc import METHODS

        if ttc_method not in METHODS:
            raise ValueError(f"unknown TTC method {ttc_method!r}; expected one of {', '.join(METHODS)}")
        if gsd is not None and not (math.isfinite(float(gsd)) and float(gsd) > 0):
            raise ValueError(f"gsd (m/px) must be a finite number > 0, got {gsd!r}")
        if not (float(horizon_s) > 0):
            raise ValueError(f"horizon_s must be > 0, got {horizon_s!r}")
        self.detector = detector
        if tracker is None:
            from harborwatch.track import Tracker

            tracker = Tracker()
        self.tracker = tracker
        self.gsd = None if gsd is None else float(gsd)
        self.ttc_method = ttc_method
        self.horizon_s = float(horizon_s)
        self.appearance = appearance
        self.interval_samples = int(interval_samples)
        self.stationary_speed_px_s = float(stationary_speed_px_s)
        self.stationary_sigmas = float(stationary_sigmas)
        self.ttc_on_coasting = bool(ttc_on_coasting)
        self.use_hulls = bool(use_hulls)
        self.bad_detections = 0

    # ------------------------------------------------------------------ per frame
    def _detect(self, frame: Frame) -> Detections:
        det = self.detector(frame.image, frame)
        if det is None:
            return Detections.empty()
        if not isinstance(det, Detections):
            raise TypeError(f"the detector must return harborwatch.Detections, got {type(det).__name__}")
        if self.appearance is not None and len(det):
            emb = np.asarray(self.appearance(frame.image, det.boxes), dtype=np.float32)
            det = Detections(boxes=det.boxes, scores=det.scores, classes=det.classes, masks=det.masks,
                             mask_origins=det.mask_origins, hulls=det.hulls, embeddings=emb)
        return det

    def step(self, frame: Frame) -> FrameResult:
        """One frame through every stage."""
        t0 = time.perf_counter()
        det = self._detect(frame)
        t1 = time.perf_counter()
        tracks = self.tracker.update(det, frame.time, frame.image)
        t2 = time.perf_counter()
        col = self.collisions(tracks)
        t3 = time.perf_counter()
        timings = {"detect": 1e3 * (t1 - t0), "track": 1e3 * (t2 - t1), "ttc": 1e3 * (t3 - t2)}
        return FrameResult(frame=frame, detections=det, tracks=tracks, collisions=col, timings=timings)

    def run(self, source: Any) -> Iterator[FrameResult]:
        """Results frame by frame.  ``source``: anything :func:`harborwatch.io.open_source` opens (path,
        camera index, URL) or an iterable of :class:`harborwatch.Frame`."""
        if self.detector is None:
            raise NoDetectorError(NO_DETECTOR_MESSAGE)
        from harborwatch.io.sources import FrameListSource, open_source

        if isinstance(source, (str, Path, int)):
            source = open_source(source)
        elif not hasattr(source, "warnings"):
            source = FrameListSource(source)
        self.source = source
        return self._run(source)

    def _run(self, source) -> Iterator[FrameResult]:
        frames = iter(source)
        try:
            while True:
                t0 = time.perf_counter()
                try:
                    frame = next(frames)
                except StopIteration:
                    return
                read_ms = 1e3 * (time.perf_counter() - t0)
                res = self.step(frame)
                res.timings = {"read": read_ms, **res.timings}
                yield res
        finally:
            source.close()

    # ------------------------------------------------------------------ TTC
    def ttc_candidates(self, tracks: Tracks) -> np.ndarray:
        """Indices of the tracks that take part in the TTC: confirmed (and coasting), finite box and velocity."""
        n = len(tracks)
        if n == 0:
            return np.zeros(0, np.int64)
        ok = np.isfinite(tracks.boxes).all(axis=1) & np.isfinite(tracks.velocities).all(axis=1)
        ok &= (tracks.boxes[:, 2] > 0) & (tracks.boxes[:, 3] > 0)
        if tracks.status is not None:
            status = np.asarray(tracks.status).astype(str)
            allowed = ("confirmed", "lost") if self.ttc_on_coasting else ("confirmed",)
            ok &= np.isin(status, allowed)
        return np.flatnonzero(ok)

    @staticmethod
    def _hull_shapes(tracks: Tracks, idx: np.ndarray) -> Optional[list]:
        """Outlines for the exact TTC: each track's last mask hull moved to its current box centre (the hull's
        own minimum-area box centre onto the track's), its box polygon where it has no usable hull; None when
        no track has a hull (then the boxes are used directly)."""
        if tracks.hulls is None:
            return None
        from harborwatch.geometry import box_corners, min_area_box

        corners = box_corners(tracks.boxes[idx]).reshape(-1, 4, 2)
        shapes, any_hull = [], False
        for k, i in enumerate(idx):
            hull = tracks.hulls[i]
            h = None if hull is None else np.asarray(hull, np.float64).reshape(-1, 2)
            if h is not None and len(h) >= 3 and np.isfinite(h).all():
                ref = min_area_box(h)
                if np.isfinite(ref).all() and ref[3] > 0:
                    shapes.append(h + (tracks.boxes[i, :2] - ref[:2]))
                    any_hull = True
                    continue
            shapes.append(corners[k])
        return shapes if any_hull else None

    def collisions(self, tracks: Tracks) -> Collisions:
        """The pairs of ``tracks`` on a collision course within ``horizon_s`` (module docstring)."""
        from harborwatch.ttc import cpa, ttc_interval, ttc_matrix

        idx = self.ttc_candidates(tracks)
        if len(idx) < 2:
            return Collisions.empty(self.ttc_method)
        boxes = tracks.boxes[idx]
        vel = tracks.velocities[idx].copy()
        cov = None if tracks.covariances is None else tracks.covariances[idx]
        if cov is not None and not np.isfinite(cov).all():
            cov = np.where(np.isfinite(cov).all(axis=(1, 2))[:, None, None], cov, 0.0)
        vel_ttc = vel
        if self.ttc_method == "corner":
            still = stationary_mask(vel, cov, self.stationary_speed_px_s, self.stationary_sigmas)
            vel_ttc = np.where(still[:, None], 0.0, vel)
        shapes = self._hull_shapes(tracks, idx) if self.ttc_method == "exact" and self.use_hulls else None
        if shapes is not None:
            from harborwatch.ttc import ttc_polygons

            res = ttc_polygons(shapes, vel_ttc, horizon_s=self.horizon_s, return_details=True)
        else:
            res = ttc_matrix(boxes, vel_ttc, method=self.ttc_method, return_details=True, horizon_s=self.horizon_s)
        ii, jj = np.triu_indices(len(idx), 1)
        t = res.ttc[ii, jj]
        hit = np.isfinite(t) & (t >= 0) & (t <= self.horizon_s)
        ii, jj, t = ii[hit], jj[hit], t[hit]
        if not len(t):
            return Collisions.empty(self.ttc_method)
        pairs_local = np.stack([ii, jj], axis=1)
        low, high, prob = ttc_interval(boxes, vel_ttc, cov, pairs=pairs_local, horizon_s=self.horizon_s,
                                       n_samples=self.interval_samples)
        tcpa, dcpa = cpa(boxes[:, :2], vel_ttc)
        d = dcpa[ii, jj] * (self.gsd if self.gsd is not None else 1.0)
        ids = tracks.ids[idx]
        a, b = ids[ii], ids[jj]
        swap = a > b
        pairs = np.stack([np.where(swap, b, a), np.where(swap, a, b)], axis=1)
        order = np.lexsort((pairs[:, 1], pairs[:, 0]))
        return Collisions(pairs=pairs[order], ttc=t[order], ttc_low=low[order], ttc_high=high[order],
                          tcpa=tcpa[ii, jj][order], dcpa=d[order], contact=res.contact[ii, jj][order],
                          method=self.ttc_method, probability=prob[order])


# ---------------------------------------------------------------------------------------------- run folder

def _draw(image: np.ndarray, res: FrameResult, gsd: Optional[float], hud: dict) -> np.ndarray:
    """The annotated frame: :func:`harborwatch.viz.draw.draw_frame` when available, else the HUD text only."""
    try:
        from harborwatch.viz.draw import draw_frame
    except ImportError:
        draw_frame = None
    if draw_frame is not None:
        return draw_frame(image, detections=res.detections, tracks=res.tracks, collisions=res.collisions,
                          time_s=res.frame.time, gsd=gsd, info=hud)
    import cv2

    out = image.copy()
    lines = [f"t = {res.frame.time:.2f} s   tracks {len(res.tracks)}   warnings {len(res.collisions)}",
             *(f"{k}: {v}" for k, v in hud.items())]
    scale = max(0.35, out.shape[0] / 1400)
    for k, text in enumerate(lines):
        y = int((k + 1) * 24 * scale / 0.5)
        cv2.putText(out, text, (8, y), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(out, text, (8, y), cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 1, cv2.LINE_AA)
    return out


def run_folder(pipeline: Pipeline, source: Any, out_dir: Union[str, Path], *, video: bool = True,
               info: Optional[dict] = None, hud: Optional[dict] = None, progress: bool = True) -> dict:
    """Run ``pipeline`` on ``source`` into the run folder ``out_dir`` (:class:`harborwatch.io.RunWriter`);
    returns the final summary dict.  On any failure the rows written so far stay, ``summary.json`` says
    ``"completed": false`` with the error, and the exception propagates.  ``hud`` key/values are drawn on
    every frame of ``annotated.mp4`` (e.g. the detector's label); ``info`` goes into ``summary.json``."""
    from harborwatch.io.sinks import RunWriter
    from harborwatch.io.sources import FrameListSource, open_source

    if isinstance(source, (str, Path, int)):
        source = open_source(source)
    elif not hasattr(source, "warnings"):
        source = FrameListSource(source)
    results = pipeline.run(source)  # raises NoDetectorError before any file is written
    info = dict(info or {})
    info.setdefault("method", pipeline.ttc_method)
    info.setdefault("horizon_s", pipeline.horizon_s)
    info.setdefault("source", getattr(source, "name", None))
    info.setdefault("source_kind", getattr(source, "kind", None))
    info.setdefault("source_fps", getattr(source, "fps", None))
    writer = RunWriter(out_dir, gsd=pipeline.gsd, info=info,
                       video_fps=(getattr(source, "fps", None) or 30.0) if video else None)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=getattr(source, "total", None), unit="frame", desc="run", leave=False)
    t_start = time.perf_counter()
    completed, error = False, None
    try:
        for res in results:
            if video:
                t0 = time.perf_counter()
                img = _draw(res.frame.image, res, pipeline.gsd, hud or {})
                t1 = time.perf_counter()
                writer.write_image(img)
                res.timings["draw"] = 1e3 * (t1 - t0)
                t2 = time.perf_counter()
            else:
                t2 = time.perf_counter()
            writer.write(res.frame.index, res.frame.time, res.tracks, res.collisions, None)
            res.timings["write"] = 1e3 * (time.perf_counter() - t2)
            for k, v in res.timings.items():
                writer.add_timing(k, v)
            writer.add_timing("total", sum(res.timings.values()))
            if bar is not None:
                bar.update(1)
        completed = True
    except BaseException as exc:
        error = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
        raise
    finally:
        if bar is not None:
            bar.close()
        wall = time.perf_counter() - t_start
        writer.info["wall_seconds"] = wall
        writer.warnings = _warnings(source, pipeline)
        summary = writer.close(completed, error)
    return summary


def _warnings(source: Any, pipeline: Pipeline) -> list[str]:
    out = []
    if hasattr(source, "warning_lines"):
        out += source.warning_lines()
    out += list(getattr(pipeline.detector, "warnings", []) or [])
    for k, n in (getattr(pipeline.tracker, "warnings", {}) or {}).items():
        if n:
            out.append(f"tracker: {n} {k.replace('_', ' ')}")
    return out
