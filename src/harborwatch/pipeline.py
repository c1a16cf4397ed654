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
   tracks' centre and velocity covariances, ``Tracks.state_covariances``, or the velocity covariances alone
   when a tracker gives no more, and the boxes' size and angle std, ``Tracks.box_stds``; it is the exact
   method on the boxes under sampling, whichever
   ``ttc_method``), and
   :func:`harborwatch.ttc.cpa` (TCPA s, DCPA px, or m with ``gsd``); pairs with ``ttc <= horizon_s`` are
   reported, ``a < b`` track ids.

**Hulls.**  With ``ttc_method="exact"`` and detections that carry mask hulls (``Detections.hulls``, kept by the
tracker as ``Tracks.hulls``), the TTC and contact point are those of the hulls
(:func:`harborwatch.ttc.ttc_polygons`, with the same velocities as the boxes; tracks without a hull use their
box); a box reaches another box before the pointed bow inside it does.  Each hull, that of the track's last
matched mask, is laid onto the track's CURRENT pose (:func:`harborwatch.geometry.move_outline` from the
hull's minimum-area box onto the track's box: translation, the turn of the box angle since the mask -- the
smallest one modulo pi, so the mask's bow stays the bow; a box cannot tell bow from stern -- and a stretch to
the track's smoothed length and beam).  ``ttc_low``/``ttc_high``/``probability`` stay those of the boxes
under centre and velocity sampling (and, with ``interval_shapes``, the default, of their length, beam and
angle from ``Tracks.box_stds``), moved later by the hulls' TTC minus the boxes' (at the mean velocities), so the
interval holds the hull TTC.  :class:`TruthNoiseDetector` gives hulls with ``hulls=True`` (boxes only by default).

**Young tracks.**  A track's first moments after confirmation have a velocity estimated from a few frames,
whose TTC spikes.  A pair is not reported while either track was first given to the TTC stage less than
``min_track_age_s`` (default 0.5 s) ago (age from the frame timestamps, per run; ``0`` turns the rule off),
unless (``young_interval_ratio``, default off) its 5-95 % TTC interval (:func:`harborwatch.ttc.ttc_interval`)
is at most that many times the TTC; optionally (``max_interval_ratio``, default off) any pair, young or not,
whose interval is wider than ``max_interval_ratio`` times the TTC (or unbounded: contact below 95 %) is held
back too.  :attr:`Pipeline.young_suppressed` counts the pair-frames held back.  Measured on all-vs-all seeds
0-4 (exact, truth-noise hulls; ``python benchmarks/bench_pipeline.py --ttc-table``): the worst pair's mean
|error| against the true hull contact 0.361 s without the rule, 0.229 s with 0.5 s (2026-12-21), for 14-15
more missed frames per pair (each track's first half second: 385 of 3449 frames missed); with
``young_interval_ratio=1`` 356, at the same worst error (a scratch run of the same pipeline; with an earlier
tracker, whose intervals sampled only the velocities and were narrower, it gave back 42 frames instead of 29).

**Tilted cameras.**  A TTC extrapolates straight, uniform motion.  Under a tilted camera a vessel at constant
velocity on the water does not move uniformly in the image: the image's scale changes across the frame, so a
vessel's px/s measured here and the px it has still to go (there) disagree, and the TTC is biased by about
``(gradient of the log scale) x (half the distance to the contact)``: two vessels crossing 15 s ahead under a
camera pitched 10 deg (``tests/test_pipeline_ground.py``) get 16.47 s in the image against the true 15.20.
With ``ttc_frame="ground"`` (the default) the tracks' boxes, hulls, velocities and covariances are first
mapped (:func:`to_ground`) through the tracker's ``ground_from_image``: the rectification of the camera's
tilt (:func:`harborwatch.track.motion.tilt_rectifier`), in which the water is a similarity of the ground and
the motions are what the TTC assumes; times (TTC, its interval, TCPA) are the same in any such frame, the
contact point is mapped back to the image, DCPA is given in px of the image at the pair's midpoint.  The
tracker gives the rectification only for a tilt it is GIVEN (``--camera-tilt scenario`` or ``PITCH,ROLL``,
gimbal telemetry); with the tilt estimated, or a nadir or still camera, it is the identity and nothing changes
(the estimate is degrees off: see :attr:`harborwatch.track.motion.CameraMotion.ground_from_image`).  Random
traffic with a flying drone (``harborwatch simulate random -o camera=flying -o collisions=3 -o vessels=8``,
then ``harborwatch run --camera-tilt scenario`` and ``harborwatch eval``; 2026-12-25), image -> ground: seed 0
interval coverage 55 -> 90 %, worst pair's mean |error| 0.198 -> 0.155 s (biases +0.19, -0.20, -0.11 ->
+0.05, -0.15, +0.01 s); seed 1 57 -> 64 %, 0.328 -> 0.320 s (+0.32, -0.11, +0.16 -> +0.25, -0.09, +0.08 s);
with the tracker filtering in that frame too (as it now does with a given tilt) 94 % and 0.135 s, 69 % and
0.259 s.
Mapped through the estimated tilt instead it helped less on those scenes (52 -> 58 %, 58 -> 61 %) and cost a
hovering nadir drone's scene 95 -> 92 %: hence the given tilt only.  The tracker's filter runs in the same
frame for the same reason (:class:`harborwatch.track.Tracker`, step 3).

**Stationary vessels and the corner method.**  ``corner`` takes a vessel's direction from its velocity, so a
moored vessel's noisy near-zero velocity would turn its box at random.  For ``corner`` a track whose speed is
below ``max(stationary_speed_px_s, stationary_sigmas * sigma)`` -- ``sigma`` the square root of the largest
eigenvalue of its velocity covariance, px/s -- is treated as stationary: velocity 0, so the method uses the
box's own axis.  ``exact`` does not need this (it is independent of direction); it uses the velocities as
they are.

``timings`` per frame, ms: ``read`` (decoding the frame from the source), ``detect`` (appearance included),
``track``, ``ttc``; :func:`run_folder` adds ``draw`` and ``write`` (the rows, and the annotated frame's
encoding when writing the video).  Without a detector, :meth:`Pipeline.run` raises
:class:`NoDetectorError`: the shipped learned detector (:class:`harborwatch.detect.Detector`) is experimental
and must be chosen explicitly; on simulated scenario folders :class:`TruthNoiseDetector` stands in for one.
Usage, on the scenario folder ``make demo`` writes::

    import harborwatch as hw
    det = TruthNoiseDetector("runs/demo/scenario")
    for res in hw.Pipeline(detector=det).run("runs/demo/scenario"):
        print(res.frame.time, res.collisions.pairs.tolist(), res.collisions.ttc)
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Optional, Sequence, Union

import numpy as np

from harborwatch.types import Collisions, Detections, Frame, Tracks

__all__ = ["Pipeline", "FrameResult", "NoDetectorError", "TruthNoiseDetector", "TRUTH_NOISE_LABEL", "to_ground",
           "NO_DETECTOR_MESSAGE", "stationary_mask", "run_folder"]

#: How the simulated detector is labelled in every output (summary.json, video HUD, CLI).
#: px: the exact TTC's hulls are simplified to within this distance (:func:`simplify_hull`).
HULL_SIMPLIFY_PX = 0.5


def simplify_hull(hull: np.ndarray, eps_px: float = HULL_SIMPLIFY_PX) -> np.ndarray:
    """A convex polygon ``(K, 2)`` px with fewer vertices ``(K', 2)``, ``K' <= K``, for the exact TTC.

    ``cv2.approxPolyDP`` (Douglas-Peucker, closed, tolerance ``eps_px``) keeps a subset of the vertices, and
    the convex hull of those is taken again.  The result lies inside ``hull`` and every point of ``hull`` is
    within ``eps_px`` of it (Hausdorff distance <= ``eps_px``; the kept vertices are ``hull``'s own, exact),
    so the gap between two simplified shapes is at most ``2 eps_px`` wider than between the
    originals, never narrower: a pair's TTC never comes earlier, and is later by about ``2 eps_px / s_n``,
    ``s_n`` the closing speed along the contact normal (px/s; exact when the gap closes at that constant
    rate, e.g. face-on or centre-on); a grazing pass (contact normal almost across the relative motion) can
    be later by more, and one that was within ``2 eps_px`` of touching may become a miss.  The 59-vertex
    mask hulls of the demo scene become 7-21 vertices (the polygon TTC's cost grows with the square of the
    vertex count).  Measured on the demo scene (all-vs-all seed 0, 300 frames, hulls, eps 0.5 px, same
    tracks, medians on a loaded machine): ``ttc_polygons`` 4.7 -> 2.3 ms/frame, the whole TTC stage 6.0 ->
    3.8 ms/frame; of ~1100 collision rows 0-2 grazing ones dropped, the others' TTC change median 0.01 s,
    max +0.18 to +0.26 s (slow closing), never earlier (all changes >= -1e-6 s).  Fewer than 4 vertices, a
    non-finite or non-positive ``eps_px``, or non-finite vertices: ``hull`` unchanged (as float64).

    >>> t = np.linspace(0, 2 * np.pi, 60, endpoint=False)
    >>> circle = np.column_stack([50 * np.cos(t), 50 * np.sin(t)])
    >>> s = simplify_hull(circle, 0.5)
    >>> len(s) < 40, bool(np.hypot(s[:, 0], s[:, 1]).max() <= 50.0 + 1e-3)
    (True, True)
    """
    import cv2

    h = np.asarray(hull, np.float64).reshape(-1, 2)
    if len(h) < 4 or not np.isfinite(eps_px) or eps_px <= 0 or not np.isfinite(h).all():
        return h
    c = h.mean(axis=0)                        # about the centre: float32 keeps ~1e-5 px there for DP
    p = (h - c).astype(np.float32).reshape(-1, 1, 2)
    a = cv2.approxPolyDP(p, float(eps_px), True)
    if a is None or len(a) < 3:
        return h
    kept = cv2.convexHull(a).reshape(-1, 2)
    if len(kept) < 3:
        return h
    # back to the exact float64 vertices the float32 ones came from (a subset of ``hull``'s)
    idx = np.argmin(np.abs(kept[:, None, :] - p.reshape(1, -1, 2)).sum(axis=2), axis=1)
    return h[idx]


TRUTH_NOISE_LABEL = "truth-noise (simulated from ground truth with noise; not the learned detector)"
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

    ``hulls=True`` (off by default: boxes only, the old behaviour): like a mask detector, each vessel detection also carries its instance hull --
    the exact projected hull outline of the vessel at the frame time, jittered with its box's own noise
    (so box and hull agree), convex.  The outlines come from the world rebuilt from ``scenario.json``
    (``build_scenario(preset, seed, **options)``, deterministic); an outline is used only where its
    minimum-area box matches the truth row (centre within ``0.5 px + 1 %`` of the length), others get no
    hull (counted in ``hull_mismatches``).  When the world cannot be rebuilt (an older or edited
    ``scenario.json``) the detector falls back to boxes only and says so in :attr:`warnings`.  The boxes are
    identical with ``hulls=False``: the hulls use no random draws.
    :attr:`has_hulls` says which one it is.  :attr:`tracker_params` are the tracker settings for these
    whole truth boxes (no completion of boxes cut by the image border); :class:`Pipeline`'s default tracker
    takes them.
    """

    label = TRUTH_NOISE_LABEL

    @property
    def tracker_params(self) -> dict:
        from harborwatch.track.noise import TRACKER_PARAMS

        return dict(TRACKER_PARAMS)

    def __init__(self, scenario_dir: Union[str, Path], seed: int = 0, model: Any = None, hulls: bool = False) -> None:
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
        self.hull_mismatches = 0
        scenario = self._rebuild(meta, hulls or bool(meta.get("occluders")))
        occluders = self._occluders(meta, scenario)
        outlines = None
        if hulls and scenario is not None:
            outlines = self._outline_source(scenario)
        elif hulls:
            self.warnings.append("truth-noise detector: boxes only, no hulls (the world could not be rebuilt "
                                 "from scenario.json)")
        size = (int(meta.get("width", 0)), int(meta.get("height", 0))) if meta.get("width") else None
        frames = [(k, k / fps) for k in range(n)]
        made = detections_from_truth(truth, seed=seed, model=model or NoiseModel(), occluders=occluders,
                                     image_size=size, frames=frames, outlines=outlines)
        self._by_frame = {k: d for k, _, d in made}
        self.seed = seed
        self.has_hulls = outlines is not None
        if self.hull_mismatches:
            self.warnings.append(f"truth-noise detector: {self.hull_mismatches} truth rows without a hull (the "
                                 "rebuilt outline does not match the truth box)")

    def _rebuild(self, meta: dict, wanted: bool) -> Any:
        """The scenario rebuilt from its preset, seed and options (None, with a counted reason, if it fails)."""
        if not wanted:
            return None
        try:
            from harborwatch.sim import build_scenario

            opts = {k: v for k, v in (meta.get("options") or {}).items() if v is not None}
            return build_scenario(meta["preset"], seed=int(meta["seed"]), **opts)
        except Exception as exc:  # an older or edited scenario.json: no occluders and no hulls, and say so
            self.rebuild_error = f"{type(exc).__name__}: {' '.join(str(exc).split())[:120]}"
            return None

    def _occluders(self, meta: dict, scenario: Any) -> list:
        """The scenario's occluders (birds, drones: false positives), from the rebuilt scenario."""
        if not meta.get("occluders"):
            return []
        if scenario is None:
            self.warnings.append("truth-noise detector: occluder false positives off "
                                 f"({getattr(self, 'rebuild_error', 'no scenario')})")
            return []
        return list(scenario.world.occluders)

    def _outline_source(self, scenario: Any) -> Callable:
        """``outlines(frame, time_s, rows)``: each truth row's projected hull outline (px) at ``time_s``, None
        where the vessel is unknown or its outline's box does not match the row's box (counted)."""
        from harborwatch.geometry import min_area_box
        from harborwatch.sim.truth import projected_outlines

        world, camera = scenario.world, scenario.camera
        index = {int(v.id): k for k, v in enumerate(world.vessels)}

        def outlines(frame: int, time_s: float, rows: Any) -> list:
            if not len(rows):
                return []
            px = projected_outlines(world, camera, float(rows["time"].iloc[0]))
            out = []
            for vid, cx, cy, length in rows[["id", "cx", "cy", "length"]].to_numpy(np.float64):
                k = index.get(int(vid)) if np.isfinite(vid) else None
                p = None if k is None else px[k]
                ok = p is not None and np.isfinite(p).all() and len(p) >= 3
                if ok:
                    box = min_area_box(p)
                    ok = bool(np.hypot(box[0] - cx, box[1] - cy) <= 0.5 + 0.01 * abs(length))
                if not ok and np.isfinite([cx, cy, length]).all():
                    self.hull_mismatches += 1
                out.append(p if ok else None)
            return out

        return outlines

    def __call__(self, image_bgr: np.ndarray, frame: Frame) -> Detections:
        d = self._by_frame.get(int(frame.index))
        return Detections.empty() if d is None else d


class Pipeline:
    """Detect, track and warn, frame by frame (module docstring).

    ``detector`` callable ``(image_bgr, frame) -> Detections`` (None: :meth:`run` raises
    :class:`NoDetectorError`); ``tracker`` an object with ``update(detections, time_s, image_bgr)`` (default:
    for a learned :class:`harborwatch.detect.Detector`, a ``harborwatch.Tracker`` at the model file's
    operating point, as ``harborwatch run --detector model`` builds it
    (:func:`harborwatch.detect.calibration.tracking_settings`: its threshold as ``min_score``, the second stage
    and its births; the detector's ``low_score`` is set); else
    ``harborwatch.Tracker(**detector.tracker_params)``, the detector's settings for the tracker where it has
    them, else the defaults); ``gsd`` m/px or None; ``ttc_method`` ``"exact"`` or ``"corner"``;
    ``horizon_s`` s, the longest TTC reported; ``appearance`` encoder ``(image, boxes) -> (N, D)`` or None;
    ``interval_samples`` velocity samples per pair for ``ttc_low/high``; ``interval_shapes`` sample the boxes'
    length, beam and angle too, from the tracker's ``Tracks.box_stds`` where it gives them;
    ``stationary_speed_px_s`` and ``stationary_sigmas`` the speed floor of the corner method;
    ``ttc_on_coasting`` include coasting tracks; ``use_hulls`` exact TTC on the tracks' mask hulls when the
    detector gives them; ``min_track_age_s`` and ``max_interval_ratio``, ``young_interval_ratio`` the
    young-track rule (module docstring); ``ttc_frame`` ``"ground"`` (default): the TTC is computed with the
    tracks mapped into the tracker's ``ground_from_image`` frame, without the camera's tilt, or ``"image"``:
    in the image's px as they are (module docstring, *Tilted cameras*).
    """

    def __init__(self, detector: Optional[Detector] = None, tracker: Any = None, gsd: Optional[float] = None,
                 ttc_method: str = "exact", horizon_s: float = 60.0, appearance: Any = None, *,
                 interval_samples: int = 64, interval_shapes: bool = True, stationary_speed_px_s: float = 0.5,
                 stationary_sigmas: float = 2.0,
                 ttc_on_coasting: bool = True, use_hulls: bool = True, min_track_age_s: float = 0.5,
                 max_interval_ratio: Optional[float] = None, young_interval_ratio: Optional[float] = None,
                 ttc_frame: str = "ground") -> None:
        from harborwatch.ttc import METHODS

        if ttc_frame not in ("ground", "image"):
            raise ValueError(f"ttc_frame must be 'ground' or 'image', got {ttc_frame!r}")
        self.ttc_frame = ttc_frame
        if ttc_method not in METHODS:
            raise ValueError(f"unknown TTC method {ttc_method!r}; expected one of {', '.join(METHODS)}")
        if gsd is not None and not (math.isfinite(float(gsd)) and float(gsd) > 0):
            raise ValueError(f"gsd (m/px) must be a finite number > 0, got {gsd!r}")
        if not (float(horizon_s) > 0):
            raise ValueError(f"horizon_s must be > 0, got {horizon_s!r}")
        self.detector = detector
        if tracker is None:
            from harborwatch.track import Tracker

            if hasattr(detector, "calibration") and hasattr(detector, "score_threshold"):
                # a learned Detector: its file's operating point for the tracker, as `harborwatch run` takes it
                from harborwatch.detect.calibration import tracking_settings

                tracker = Tracker(**tracking_settings(detector))
            else:
                tracker = Tracker(**getattr(detector, "tracker_params", {}))   # e.g. TruthNoiseDetector's
        self.tracker = tracker
        self.gsd = None if gsd is None else float(gsd)
        self.ttc_method = ttc_method
        self.horizon_s = float(horizon_s)
        self.appearance = appearance
        self.interval_samples = int(interval_samples)
        self.interval_shapes = bool(interval_shapes)
        self.stationary_speed_px_s = float(stationary_speed_px_s)
        self.stationary_sigmas = float(stationary_sigmas)
        self.ttc_on_coasting = bool(ttc_on_coasting)
        self.use_hulls = bool(use_hulls)
        if not (math.isfinite(float(min_track_age_s)) and float(min_track_age_s) >= 0):
            raise ValueError(f"min_track_age_s must be a finite number >= 0, got {min_track_age_s!r}")
        for name, r in (("max_interval_ratio", max_interval_ratio), ("young_interval_ratio", young_interval_ratio)):
            if r is not None and not (float(r) > 0):
                raise ValueError(f"{name} must be > 0 or None, got {r!r}")
        self.young_interval_ratio = None if young_interval_ratio is None else float(young_interval_ratio)
        self.min_track_age_s = float(min_track_age_s)
        self.max_interval_ratio = None if max_interval_ratio is None else float(max_interval_ratio)
        self.first_seen: dict[int, float] = {}
        self.young_suppressed = 0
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
        ground = getattr(self.tracker, "ground_from_image", None) if self.ttc_frame == "ground" else None
        col = self.collisions(tracks, frame.time, ground_from_image=ground)
        t3 = time.perf_counter()
        timings = {"detect": 1e3 * (t1 - t0), "track": 1e3 * (t2 - t1), "ttc": 1e3 * (t3 - t2)}
        return FrameResult(frame=frame, detections=det, tracks=tracks, collisions=col, timings=timings)

    def run(self, source: Any) -> Iterator[FrameResult]:
        """Results frame by frame.  ``source``: anything :func:`harborwatch.io.open_source` opens (path,
        camera index, URL) or an iterable of :class:`harborwatch.Frame`."""
        if self.detector is None:
            raise NoDetectorError(NO_DETECTOR_MESSAGE)
        source = _as_source(source)
        self.source = source
        self.first_seen = {}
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
        """Outlines for the exact TTC: each track's last mask hull laid onto its current box
        (:func:`harborwatch.geometry.move_outline` from the hull's own minimum-area box: translation to the
        box centre, rotation by the turn of the box angle since the mask, the smallest one modulo pi so the
        mask's bow stays the bow, and stretch to the track's smoothed length and beam, at most 2x), its box
        polygon where it has no usable hull; None when no track has a hull (then the boxes are used).  Each
        laid hull is simplified (:func:`simplify_hull`, ``HULL_SIMPLIFY_PX``) before the TTC."""
        if tracks.hulls is None:
            return None
        from harborwatch.geometry import box_corners, min_area_box
        from harborwatch.geometry import move_outline

        corners = box_corners(tracks.boxes[idx]).reshape(-1, 4, 2)
        shapes, any_hull = [], False
        for k, i in enumerate(idx):
            hull = tracks.hulls[i]
            h = None if hull is None else np.asarray(hull, np.float64).reshape(-1, 2)
            if h is not None and len(h) >= 3 and np.isfinite(h).all():
                ref = min_area_box(h)
                if np.isfinite(ref).all() and ref[3] > 0:
                    laid = move_outline(h, ref, tracks.boxes[i], max_scale=2.0)
                    shapes.append(simplify_hull(laid, HULL_SIMPLIFY_PX))
                    any_hull = True
                    continue
            shapes.append(corners[k])
        return shapes if any_hull else None

    @staticmethod
    def _narrow(t: np.ndarray, low: np.ndarray, high: np.ndarray, ratio: Optional[float]) -> np.ndarray:
        """(M,) bool: the 5-95 % interval is at most ``ratio`` times the TTC; a NaN interval (unknown) counts
        as narrow, an unbounded one (high = inf: contact below 95 %) as wide; ``ratio`` None: none is."""
        if ratio is None:
            return np.zeros(len(t), bool)
        with np.errstate(invalid="ignore"):
            return ~np.isfinite(low) | (np.isfinite(high) & (high - low <= ratio * t))

    def track_ages(self, tracks: Tracks, time_s: float) -> np.ndarray:
        """(N,) s since each track id was first given to the TTC stage (first seen in :meth:`collisions` with
        a time), recording the new ids at ``time_s``; a clock going back gives age 0, never negative."""
        ages = np.zeros(len(tracks))
        for k, tid in enumerate(tracks.ids.tolist()):
            t0 = self.first_seen.setdefault(int(tid), float(time_s))
            ages[k] = max(float(time_s) - t0, 0.0)
        return ages

    def collisions(self, tracks: Tracks, time_s: Optional[float] = None,
                   ground_from_image: Optional[np.ndarray] = None) -> Collisions:
        """The pairs of ``tracks`` on a collision course within ``horizon_s`` (module docstring); ``time_s``
        the frame's time (s), needed by the young-track rule's ``min_track_age_s`` (without it, no age rule);
        ``ground_from_image`` 3 x 3 (None or the identity: the image itself): the frame the TTC is computed
        in (:func:`to_ground`); contact points come back in the image's px, DCPA in px of the image at the
        pair's midpoint."""
        from harborwatch.ttc import ttc_interval, ttc_matrix
        from harborwatch.ttc.cpa import cpa_pairs

        idx = self.ttc_candidates(tracks)
        ages = None
        if time_s is not None and math.isfinite(float(time_s)):
            ages = self.track_ages(tracks, float(time_s))
        if len(idx) < 2:
            return Collisions.empty(self.ttc_method)
        boxes = tracks.boxes[idx]
        vel = tracks.velocities[idx].copy()
        cov, bad = _finite_rows(tracks.covariances, idx)
        shape_std = tracks.box_stds[idx] if self.interval_shapes and tracks.box_stds is not None else None
        state_cov, bad_state = _finite_rows(tracks.state_covariances, idx)
        if state_cov is not None and cov is not None:
            # a damaged 4 x 4 keeps what is known: its velocity covariance, an exact centre
            state_cov[bad_state, 2:, 2:] = cov[bad_state]
        vel_ttc = vel
        if self.ttc_method == "corner":
            still = stationary_mask(vel, cov, self.stationary_speed_px_s, self.stationary_sigmas)
            vel_ttc = np.where(still[:, None], 0.0, vel)
        shapes = self._hull_shapes(tracks, idx) if self.ttc_method == "exact" and self.use_hulls else None
        G = None if ground_from_image is None else np.asarray(ground_from_image, np.float64).reshape(3, 3)
        if G is not None and (np.allclose(G / G[2, 2], np.eye(3)) or not np.isfinite(G).all()):
            G = None
        if G is not None:
            boxes, vel, vel_ttc, cov, state_cov, shape_std, shapes = to_ground(
                G, boxes, vel, vel_ttc, cov, state_cov, shape_std, shapes)
        if shapes is not None:
            from harborwatch.ttc import ttc_polygons

            res = ttc_polygons(shapes, vel_ttc, horizon_s=self.horizon_s, return_details=True)
        else:
            res = ttc_matrix(boxes, vel_ttc, method=self.ttc_method, return_details=True, horizon_s=self.horizon_s)
        ii, jj = np.triu_indices(len(idx), 1)
        t = res.ttc[ii, jj]
        hit = np.isfinite(t) & (t >= 0) & (t <= self.horizon_s)
        young = np.zeros(len(ii), bool)
        if ages is not None and self.min_track_age_s > 0:
            old = ages[idx] >= self.min_track_age_s
            young = ~(old[ii] & old[jj])
        if self.young_interval_ratio is None and self.max_interval_ratio is None:
            self.young_suppressed += int((hit & young).sum())    # the interval is not needed to decide
            hit &= ~young
        ii, jj, t, young = ii[hit], jj[hit], t[hit], young[hit]
        if not len(t):
            return Collisions.empty(self.ttc_method)
        pairs_local = np.stack([ii, jj], axis=1)
        low, high, prob = ttc_interval(boxes, vel_ttc, cov, pairs=pairs_local, horizon_s=self.horizon_s,
                                       n_samples=self.interval_samples, state_covariances=state_cov,
                                       shape_stds=shape_std)
        if shapes is not None:  # the boxes' interval moved by the hulls' lag behind the boxes at the mean velocity
            box_ttc = ttc_matrix(boxes, vel_ttc, method="exact", horizon_s=self.horizon_s)  # only on frames with hits
            lag = t - box_ttc[ii, jj]
            lag = np.where(np.isfinite(lag) & (lag > 0), lag, 0.0)
            low, high = low + lag, high + lag
        if self.young_interval_ratio is not None or self.max_interval_ratio is not None:
            drop = young & ~self._narrow(t, low, high, self.young_interval_ratio)
            if self.max_interval_ratio is not None:
                drop |= ~self._narrow(t, low, high, self.max_interval_ratio)
            self.young_suppressed += int(drop.sum())
            keep = ~drop
            ii, jj, t, low, high, prob = ii[keep], jj[keep], t[keep], low[keep], high[keep], prob[keep]
            if not len(t):
                return Collisions.empty(self.ttc_method)
        tcpa, dcpa = cpa_pairs(boxes[ii, :2], boxes[jj, :2], vel_ttc[ii], vel_ttc[jj])  # the kept pairs only
        contact = res.contact[ii, jj]
        if G is not None:                      # back to the image: the contact points, DCPA at the pair's scale
            from harborwatch.geometry.homography import apply, apply_with_jacobian

            Ginv = np.linalg.inv(G)
            _, J = apply_with_jacobian(Ginv, 0.5 * (boxes[ii, :2] + boxes[jj, :2]))
            dcpa = dcpa * np.sqrt(np.abs(np.linalg.det(J)))
            good = np.isfinite(contact).all(axis=1)
            contact = contact.copy()
            contact[good] = apply(Ginv, contact[good])
        d = dcpa * (self.gsd if self.gsd is not None else 1.0)
        ids = tracks.ids[idx]
        a, b = ids[ii], ids[jj]
        swap = a > b
        pairs = np.stack([np.where(swap, b, a), np.where(swap, a, b)], axis=1)
        order = np.lexsort((pairs[:, 1], pairs[:, 0]))
        return Collisions(pairs=pairs[order], ttc=t[order], ttc_low=low[order], ttc_high=high[order],
                          tcpa=tcpa[order], dcpa=d[order], contact=contact[order],
                          method=self.ttc_method, probability=prob[order])


def to_ground(G: np.ndarray, boxes: np.ndarray, velocities: np.ndarray, velocities_ttc: np.ndarray,
              covariances: Optional[np.ndarray], state_covariances: Optional[np.ndarray],
              shape_stds: Optional[np.ndarray], shapes: Optional[list]) -> tuple:
    """The TTC's inputs (image px) seen through the homography ``G`` (ground frame <- image): boxes ``(N, 5)``
    (:func:`harborwatch.track.motion.transform_boxes`: centres mapped, sides by the local linear map),
    velocities ``(N, 2)`` and ``velocities_ttc`` by the local linear map ``J`` at each centre, covariances
    ``(N, 2, 2)`` by ``J C J^T``, state covariances ``(N, 4, 4)`` by the block-diagonal ``J``, the length and
    beam std of ``shape_stds`` ``(N, 3)`` by ``sqrt|det J|``, and the outlines ``shapes`` point by point.  A
    time to collision is a time: the same in any frame where the vessels' motions are what the TTC assumes
    (straight, uniform), which under a tilted camera is the ground frame, not the image.

    >>> G = np.diag([2.0, 2.0, 1.0])
    >>> b, v, _, c, _, _, _ = to_ground(G, np.array([[10.0, 0, 4, 2, 0]]), np.array([[1.0, 0]]),
    ...                                 np.array([[1.0, 0]]), np.eye(2)[None], None, None, None)
    >>> b.tolist(), v.tolist(), c[0].tolist()
    ([[20.0, 0.0, 8.0, 4.0, 0.0]], [[2.0, 0.0]], [[4.0, 0.0], [0.0, 4.0]])
    """
    from harborwatch.geometry.homography import apply, jacobian
    from harborwatch.track.motion import motion_through_jacobians, transform_boxes

    J = jacobian(G, boxes[:, :2])
    out_boxes = transform_boxes(boxes, G)
    vel, cov, state_cov, shape = motion_through_jacobians(J, velocities, covariances, state_covariances, shape_stds)
    vel_ttc = vel if velocities_ttc is velocities else motion_through_jacobians(J, velocities_ttc)[0]
    mapped = None
    if shapes is not None:                     # every outline through G at once, then cut back into outlines
        polys = [np.asarray(sh, np.float64).reshape(-1, 2) for sh in shapes]
        cuts = np.cumsum([len(p) for p in polys])[:-1]
        mapped = np.split(apply(G, np.concatenate(polys)), cuts) if polys else []
    return out_boxes, vel, vel_ttc, cov, state_cov, shape, mapped


def _finite_rows(covs: Optional[np.ndarray], idx: np.ndarray) -> tuple[Optional[np.ndarray], np.ndarray]:
    """Rows ``idx`` of per-track covariances (or None), those with a non-finite entry set to 0 (no
    uncertainty known), and which rows those were."""
    if covs is None:
        return None, np.zeros(len(idx), bool)
    c = np.array(covs[idx], dtype=np.float64)
    bad = ~np.isfinite(c).all(axis=tuple(range(1, c.ndim)))
    c[bad] = 0.0
    return c, bad


# ---------------------------------------------------------------------------------------------- run folder

def _as_source(source: Any) -> Any:
    """``source`` as a frame source: a path, camera index or URL opened by
    :func:`harborwatch.io.open_source`, an iterable of :class:`harborwatch.Frame` wrapped in a
    :class:`harborwatch.io.sources.FrameListSource`; an object that already is a source (has ``warnings``)
    as it is."""
    from harborwatch.io.sources import FrameListSource, open_source

    if isinstance(source, (str, Path, int)):
        return open_source(source)
    if not hasattr(source, "warnings"):
        return FrameListSource(source)
    return source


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
               info: Optional[dict] = None, hud: Optional[dict] = None, progress: bool = True,
               on_frame: Optional[Callable[[FrameResult], None]] = None) -> dict:
    """Run ``pipeline`` on ``source`` into the run folder ``out_dir`` (:class:`harborwatch.io.RunWriter`);
    returns the final summary dict.  On any failure the rows written so far stay, ``summary.json`` says
    ``"completed": false`` with the error, and the exception propagates.  ``hud`` key/values are drawn on
    every frame of ``annotated.mp4`` (e.g. the detector's label); ``info`` goes into ``summary.json``, with
    ``min_track_age_s``, ``detector_hulls`` (whether the detector gave hulls) and ``young_pairs_held_back``
    (pair-frames the young-track rule did not report).  ``on_frame``: called with each frame's result once it
    is written."""
    from harborwatch.io.sinks import RunWriter

    source = _as_source(source)
    results = pipeline.run(source)  # raises NoDetectorError before any file is written
    info = dict(info or {})
    info.setdefault("method", pipeline.ttc_method)
    info.setdefault("horizon_s", pipeline.horizon_s)
    info.setdefault("source", getattr(source, "name", None))
    info.setdefault("source_kind", getattr(source, "kind", None))
    info.setdefault("source_fps", getattr(source, "fps", None))
    info.setdefault("min_track_age_s", getattr(pipeline, "min_track_age_s", None))
    info.setdefault("detector_hulls", bool(getattr(pipeline.detector, "has_hulls", False)))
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
            t2 = time.perf_counter()
            if video:
                img = _draw(res.frame.image, res, pipeline.gsd, hud or {})
                t1 = time.perf_counter()
                res.timings["draw"] = 1e3 * (t1 - t2)
                writer.write_image(img)
                t2 = t1
            writer.write(res.frame.index, res.frame.time, res.tracks, res.collisions, None)
            res.timings["write"] = 1e3 * (time.perf_counter() - t2)   # video frame encoding included
            for k, v in res.timings.items():
                writer.add_timing(k, v)
            writer.add_timing("total", sum(res.timings.values()))
            if on_frame is not None:
                on_frame(res)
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
        writer.info["young_pairs_held_back"] = int(getattr(pipeline, "young_suppressed", 0))
        writer.warnings = _warnings(source, pipeline)
        summary = writer.close(completed, error)
    return summary


def offline_frames(pipeline: Pipeline, frames: Sequence[tuple[int, float, Tracks]]) -> Iterator[tuple]:
    """After a run whose tracker kept its histories (``Tracker(offline=True)``): each kept frame ``(index,
    time_s, online tracks)`` again as ``(index, time_s, tracks, collisions)``, the tracks smoothed over the
    whole video (:func:`harborwatch.track.offline.smoothed_frame`) and the collisions computed from them by
    the pipeline's own TTC stage (in the ground frame where the run's was).  The young-track rule keeps the
    ages the run gave the ids; its count of held-back pairs is the run's."""
    from harborwatch.track.offline import smoothed_frame, smoothed_tracks

    smoothed = smoothed_tracks(pipeline.tracker)
    ground = getattr(pipeline.tracker, "ground_from_image", None) if pipeline.ttc_frame == "ground" else None
    held = pipeline.young_suppressed
    try:
        for index, time_s, tracks in frames:
            s = smoothed_frame(tracks, time_s, smoothed)
            yield index, time_s, s, pipeline.collisions(s, time_s, ground_from_image=ground)
    finally:
        pipeline.young_suppressed = held


def _warnings(source: Any, pipeline: Pipeline) -> list[str]:
    out = []
    if hasattr(source, "warning_lines"):
        out += source.warning_lines()
    out += list(getattr(pipeline.detector, "warnings", []) or [])
    for k, n in (getattr(pipeline.tracker, "warnings", {}) or {}).items():
        if n:
            out.append(f"tracker: {n} {k.replace('_', ' ')}")
    return out
