"""The ``harborwatch`` command.

    harborwatch scenarios                                   list the simulator presets
    harborwatch simulate SCENARIO [--seed N] [--frames N] [--out DIR] [--preview] [--coco] [--option K=V ...]
    harborwatch demo [--out DIR]                            simulate all-vs-all, run, evaluate, print tables
    harborwatch run SOURCE [--out DIR] [--gsd M] [--fps F] [--detector model|truth-noise|none] [--method exact|corner]
                    [--no-video] [--appearance]             tracks and TTC warnings into a run folder
    harborwatch eval RUN_DIR TRUTH_DIR                      report.json, ttc_vs_truth.png, paper-style tables
    harborwatch bench [NAME ...] [--quick]                  run benchmarks/run.py from the repo checkout
    harborwatch train [--out MODEL] [--seed N] ...          train + evaluate + export the vessel detector

Each subcommand is one ``add_<name>(subparsers)`` function that registers its parser and sets
``func=<handler>``; a handler takes the parsed ``argparse.Namespace`` and returns an exit code.  Adding a
command (``run``, ``eval``, ``train``) means adding one such function and listing it in :data:`COMMANDS`.
Bad input exits with status 2 and a one-line ``harborwatch: error: ...`` message, never a traceback; an
unexpected failure exits 1 with a one-line ``internal error`` (``HARBORWATCH_DEBUG=1`` re-raises it).
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any, Callable, Sequence

__all__ = ["main", "build_parser", "CliError", "COMMANDS"]

DEFAULT_SCENARIO = "all-vs-all"


class CliError(Exception):
    """A user-facing error: printed as one line, exit status 2."""


def _parse_option(text: str) -> tuple[str, object]:
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    key, value = text.split("=", 1)
    key = key.strip().replace("-", "_")
    if not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    v: object = value
    for conv in (int, float):
        try:
            v = conv(value)
            break
        except ValueError:
            continue
    return key, v


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {v}")
    return v


def _seed(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {v}")
    return v


# ------------------------------------------------------------------------------------------- scenarios

def _cmd_scenarios(args: argparse.Namespace) -> int:
    from .sim import list_presets

    presets = list_presets()
    w = max(len(k) for k in presets)
    for name, desc in presets.items():
        print(f"{name:<{w}}  {desc}")
    return 0


def add_scenarios(sub) -> None:
    p = sub.add_parser("scenarios", help="list the simulator presets, one line each",
                       description="List the simulator presets (vessels pass through each other after first "
                                   "contact; truth records the first contact).")
    p.set_defaults(func=_cmd_scenarios)


# ------------------------------------------------------------------------------------------- simulate

def _simulate(scenario: str, out: Path, seed: int, frames: int | None, preview: bool, coco: bool,
              options: dict) -> Path:
    from .sim import simulate

    return simulate(scenario, out, seed=seed, frames=frames, preview=preview, coco=coco, **options)


#: ``simulate``'s own settings, which ``-o KEY=VALUE`` must not pass again (the flag that sets each).
_SIMULATE_FLAGS = {"frames": "--frames N", "seed": "--seed N", "preview": "--preview", "coco": "--coco",
                   "progress": None, "render_options": None, "out_dir": "--out DIR", "preset": "the scenario argument"}


def _cmd_simulate(args: argparse.Namespace) -> int:
    for key, _ in args.option or []:
        if key in _SIMULATE_FLAGS:
            flag = _SIMULATE_FLAGS[key]
            raise CliError(f"-o {key}=...: not a preset option" + (f"; use {flag}" if flag else ""))
    out = Path(args.out) if args.out else Path("runs") / f"{args.scenario}-s{args.seed}"
    path = _simulate(args.scenario, out, args.seed, args.frames, args.preview, args.coco, dict(args.option or []))
    print(f"scenario written to {path}")
    for name in ("video.mp4", "truth/objects.csv", "truth/ttc.csv", "truth/gt.txt", "truth/instances.json",
                 "preview.png"):
        if (path / name).is_file():
            print(f"  {path / name}")
    return 0


def add_simulate(sub) -> None:
    p = sub.add_parser("simulate", help="render a scenario with exact truth into a folder",
                       description="Render a simulator preset (see `harborwatch scenarios`) and write "
                                   "scenario.json, video.mp4 and truth/ (objects.csv, ttc.csv, gt.txt).")
    p.add_argument("scenario", help="preset name, e.g. all-vs-all, static-1, angle-60, random")
    p.add_argument("--seed", type=_seed, default=0, help="random seed (default 0)")
    p.add_argument("--frames", type=_positive_int, default=None, help="frames to render (default: the preset's)")
    p.add_argument("--out", default=None, help="scenario folder (default runs/SCENARIO-sSEED)")
    p.add_argument("--preview", action="store_true", help="also write preview.png (a contact sheet)")
    p.add_argument("--coco", action="store_true", help="also write truth/instances.json (COCO segmentation)")
    p.add_argument("--option", "-o", action="append", type=_parse_option, metavar="KEY=VALUE",
                   help="preset option, repeatable (e.g. -o vessels=8 -o camera=flying -o width=640)")
    p.set_defaults(func=_cmd_simulate)


# ------------------------------------------------------------------------------------------- run

#: Paper (Tøttrup et al. 2022) figures shown next to ours: Table 3 missed estimations / frames per pair,
#: and the worst mean absolute TTC error of Table 2.
PAPER_TABLE3: dict[tuple[int, int], tuple[int, int]] = {(1, 3): (3, 81), (2, 7): (2, 254), (4, 7): (0, 185),
                                                        (5, 6): (9, 177)}
PAPER_WORST_TTC = "0.358 s ± 0.114 s"
DETECTORS = ("model", "truth-noise", "none")
#: How the learned detector is labelled in summary.json and the CLI.
MODEL_LABEL = "model (learned vessel segmenter, models/detector.onnx; see detector.md)"
#: Whether the shipped learned detector is the default on videos, image folders, cameras and streams.  Off
#: while its held-out accuracy (models/detector.md) is too low to rely on: pass --detector model explicitly.
MODEL_IS_DEFAULT = False
NO_DEFAULT_MESSAGE = ("no default detector for this source: the learned model (models/detector.onnx) is "
                      "experimental (see its model card, detector.md); pass --detector model to use it, or run on "
                      "a simulated scenario folder (truth-noise)")
NONE_MESSAGE = ("--detector none: no detector chosen; use --detector model (the shipped learned model) or, on a "
                "simulated scenario folder, truth-noise")
_RUN_FILES = ("tracks.csv", "tracks_mot.txt", "collisions.csv", "summary.json", "annotated.mp4", "report.json",
              "ttc_vs_truth.png")


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (v > 0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return v


#: ``--camera-tilt`` limit, degrees: a downward-looking camera tilted further sees the horizon soon.
MAX_CAMERA_TILT_DEG = 60.0


def _camera_tilt(text: str) -> Any:
    """``--camera-tilt``: 'estimate', 'scenario', 'sizes', or 'PITCH,ROLL' in degrees (each within
    :data:`MAX_CAMERA_TILT_DEG`), returned as ``(pitch, roll)`` rad."""
    t = text.strip().lower()
    if t in ("estimate", "scenario", "sizes"):
        return t
    parts = t.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        vals = [float(v) for v in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected estimate, scenario, sizes or PITCH,ROLL in degrees, got "
                                         f"{text!r}") from None
    if not all(abs(v) <= MAX_CAMERA_TILT_DEG for v in vals):      # also refuses NaN
        raise argparse.ArgumentTypeError(f"pitch and roll must be finite and within +-{MAX_CAMERA_TILT_DEG:g} "
                                         f"degrees, got {text!r}")
    return tuple(math.radians(v) for v in vals)


def _camera_fov(text: str) -> float:
    """``--camera-fov``: the horizontal field of view, degrees in (0, 180)."""
    v = _positive_float(text)
    if not v < 180.0:
        raise argparse.ArgumentTypeError(f"the field of view must be under 180 degrees, got {text!r}")
    return v


def _cmc_params(camera_tilt: Any, camera_fov: float | None, meta: dict, scenario: bool) -> tuple[Any, dict]:
    """The tracker's camera-motion compensation settings for ``--camera-tilt`` / ``--camera-fov``:
    ``(CMCParams, what summary.json records)``.  ``scenario`` takes the tilt (and, unless given, the field of
    view) from the scenario's description, the drone's telemetry; with the tilt estimated the field of view is
    ``--camera-fov``, else the scenario's, else the compensation's default."""
    from .io.sources import SourceError, scenario_camera_tilt
    from .track.motion import CMCParams

    kw: dict = {}
    fov = camera_fov
    if camera_tilt == "scenario":
        if not scenario:
            raise CliError("--camera-tilt scenario needs a simulated scenario folder; give PITCH,ROLL in degrees "
                           "from the drone's gimbal telemetry instead")
        try:
            pitch, roll, scen_fov = scenario_camera_tilt(meta)
        except SourceError as e:
            raise CliError(str(e)) from None
        kw["tilt"] = (pitch, roll)
        fov = scen_fov if fov is None else fov
    elif isinstance(camera_tilt, tuple):
        kw["tilt"] = camera_tilt
    if fov is None and scenario:
        try:
            fov = scenario_camera_tilt(meta)[2]
        except SourceError:
            fov = None
    if fov is not None:
        kw["fov_deg"] = float(fov)
    params = CMCParams(**kw)
    info = {"camera_tilt_deg": ([round(math.degrees(v), 4) for v in params.tilt] if params.tilt else
                                "estimated"), "camera_fov_deg": params.fov_deg}
    return params, info


#: bytes of detections (boxes, masks, hulls) ``--camera-tilt sizes`` keeps from its first pass for the second
#: (:class:`_ReplayedDetector`); frames beyond it are detected again.
DETECTION_CACHE_BYTES = 1 << 30


def _detections_nbytes(det: Any) -> int:
    import numpy as np

    n = det.boxes.nbytes + det.scores.nbytes + det.classes.nbytes
    for seq in (det.masks, det.hulls):
        n += sum(np.asarray(m).nbytes for m in seq or [] if m is not None)
    return n + (0 if det.mask_origins is None else det.mask_origins.nbytes)


class _ReplayedDetector:
    """The first pass's detections of ``--camera-tilt sizes``, given again to the second pass by frame (index and
    time); a frame the first pass did not keep goes to ``detector``.  Its attributes are the detector's."""

    def __init__(self, detector: Any, recorded: dict) -> None:
        self._detector, self._recorded = detector, recorded

    def __call__(self, image_bgr: Any, frame: Any) -> Any:
        det = self._recorded.pop((frame.index, frame.time), None)
        return self._detector(image_bgr, frame) if det is None else det

    def __getattr__(self, name: str) -> Any:
        return getattr(self._detector, name)


def _size_tilt_pass(source: Any, detector: Any, tracker_kwargs: dict, cmc_params: Any) -> tuple[Any, dict, dict]:
    """``--camera-tilt sizes``: a first pass over the recorded ``source`` (detector and tracker, the tilt
    estimated on the way; nothing written) keeps the vessels' whole boxes, and the tilt under which they keep
    their lengths (:mod:`harborwatch.track.size_tilt`) is given to the second pass's compensation when worth
    giving (:func:`~harborwatch.track.size_tilt.decide`: determined, over a view that swept the scene).  A video
    that fails partway (an unreadable frame) is fitted on the frames before it, and the second pass, which
    writes the run, meets the failure where the first did (and records it in ``summary.json``).
    Returns ``(CMCParams, what summary.json records, the detections by (frame index, time))``, the detections
    up to :data:`DETECTION_CACHE_BYTES`, for the second pass (:class:`_ReplayedDetector`); consumes and closes
    ``source``."""
    import dataclasses
    import time

    import numpy as np
    from tqdm import tqdm

    from .track import Tracker
    from .track.size_tilt import decide
    from .types import Detections

    trk = Tracker(cmc=cmc_params, record_sizes=True, **tracker_kwargs)
    info: dict = {}
    frames, kept_bytes, det_ms = 0, 0, []
    recorded: dict = {}
    try:
        for frame in tqdm(source, total=getattr(source, "total", None), unit="frame", leave=False,
                          desc="camera tilt from the vessels' sizes (first pass)"):
            t0 = time.perf_counter()
            det = detector(frame.image, frame)
            det_ms.append(1000 * (time.perf_counter() - t0))
            det = det if det is not None else Detections.empty()
            if isinstance(det, Detections) and kept_bytes < DETECTION_CACHE_BYTES:
                recorded[(frame.index, frame.time)] = det
                kept_bytes += _detections_nbytes(det)
            trk.update(det, frame.time, frame.image)
            frames += 1
    except Exception as e:      # noqa: BLE001 -- the second pass meets it again, and records it
        info["size_tilt_pass_error"] = f"after {frames} frames: {type(e).__name__}: {e}"
        print(f"camera tilt from the vessels' sizes: the first pass stopped after {frames} frames ({e}); "
              f"fitting on those")
    finally:
        source.close()
    fit, rec = decide(trk)
    info.update(rec, size_tilt_pass_frames=frames,
                size_tilt_pass_detect_ms_median=round(float(np.median(det_ms)), 3) if det_ms else None)
    if fit is None and "size_tilt_error" in rec:
        print(f"camera tilt from the vessels' sizes: not fitted ({rec['size_tilt_error']}); estimated on the way "
              f"instead")
        return cmc_params, {**info, "camera_tilt_deg": "estimated"}, recorded
    deg, se = rec["size_tilt_deg"], rec["size_tilt_stderr_deg"]
    told = (f"pitch {deg[0]:.2f} +- {se[0]:.2f}, roll {deg[1]:.2f} +- {se[1]:.2f} deg ({rec['size_tilt_boxes']} "
            f"boxes of {rec['size_tilt_vessels']} vessels)")
    if fit is not None:
        print(f"camera tilt from the vessels' sizes: {told}, the view swept {rec['view_sweep_px']:.0f} px")
        return dataclasses.replace(cmc_params, tilt=(fit.pitch, fit.roll)), {**info, "camera_tilt_deg": deg}, recorded
    print(f"camera tilt from the vessels' sizes: not given ({rec['size_tilt_not_given']}; {told}); estimated on "
          f"the way instead")
    return cmc_params, {**info, "camera_tilt_deg": "estimated"}, recorded


def _check_run_out(out: Path) -> None:
    """Refuse to write into an existing folder that is neither empty nor an earlier run's."""
    if out.exists() and not out.is_dir():
        raise CliError(f"cannot write run folder {out}: it is a file")
    if out.is_dir():
        foreign = [p.name for p in out.iterdir() if p.name not in _RUN_FILES and not p.name.startswith(".")]
        if foreign and not (out / "summary.json").is_file():
            raise CliError(f"refusing to write into {out}: it holds other files ({', '.join(sorted(foreign)[:3])})")


def _detector_scale(text: str) -> Any:
    """``--detector-scale``: 'letterbox' (None), 'calibrated' (the model's own) or a factor in [0.05, 4]."""
    from .detect.infer import parse_scale

    try:
        return parse_scale(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _min_aspect(text: str) -> float:
    """``--detector-min-aspect``: a length / beam ratio in [1, 20] (1: no box-aspect filter)."""
    from .detect.infer import check_min_aspect

    try:
        return check_min_aspect(text, "--detector-min-aspect")
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _detector_backend(text: str) -> str:
    """``--detector-backend``: one of :data:`harborwatch.detect.backends.BACKENDS` (imported only when given)."""
    from .detect.backends import check_backend

    try:
        return check_backend(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _run_pipeline(source_spec: str, out: Path | None, *, gsd: float | None, fps: float | None,
                  detector: str | None, method: str, video: bool, appearance: bool, seed: int = 0,
                  hulls: bool = True, detector_scale: Any = "calibrated",
                  detector_backend: str | None = None, detector_min_aspect: float | None = None,
                  detector_flip: str | None = None, detector_refine: str | None = None,
                  camera_tilt: Any = "estimate", camera_fov: float | None = None,
                  ttc_frame: str = "ground", offline: bool = False) -> tuple[Path, dict]:
    """Open the source, build the pipeline and write the run folder; returns (folder, summary).  ``offline``:
    the tracker keeps each track's history, and once the video is over ``tracks_offline.csv`` and
    ``collisions_offline.csv`` are written from the smoother (:func:`harborwatch.pipeline.offline_frames`)."""
    from .io.sources import live_kind, open_source
    from .pipeline import TRUTH_NOISE_LABEL, Pipeline, TruthNoiseDetector, run_folder
    from .track import Tracker

    live = live_kind(source_spec)
    if camera_tilt == "sizes" and live is not None:
        raise CliError(f"--camera-tilt sizes needs a recorded video (a file, a folder of images or a scenario), "
                       f"not the live {live} {source_spec}: it fits the tilt in a first pass over the whole video; "
                       f"fit it on a recording of the same flight and give it as PITCH,ROLL")
    if offline and live is not None:
        raise CliError(f"--offline needs a recorded video (a file, a folder of images or a scenario), not the live "
                       f"{live} {source_spec}: it smooths once the video is over")
    source = open_source(int(source_spec) if source_spec.strip().isdigit() else source_spec, fps=fps)
    try:
        scenario = source.kind == "scenario"
        name = detector or ("truth-noise" if scenario else "model" if MODEL_IS_DEFAULT else None)
        if name is None:
            raise CliError(NO_DEFAULT_MESSAGE)
        if name == "none":
            raise CliError(NONE_MESSAGE)
        if detector_scale != "calibrated" and name != "model":
            raise CliError("--detector-scale needs --detector model")
        if detector_backend is not None and name != "model":
            raise CliError("--detector-backend needs --detector model")
        if detector_min_aspect is not None and name != "model":
            raise CliError("--detector-min-aspect needs --detector model")
        if detector_flip is not None and name != "model":
            raise CliError("--detector-flip needs --detector model")
        if detector_refine is not None and name != "model":
            raise CliError("--detector-refine needs --detector model")
        if name == "truth-noise" and not scenario:
            raise CliError(f"--detector truth-noise needs a simulated scenario folder (scenario.json, video.mp4, "
                           f"truth/objects.csv), not {source.kind} {source.name}; use --detector model")
        meta = getattr(source, "scenario", {})
        cmc_params, cmc_info = _cmc_params(camera_tilt, camera_fov, meta, scenario)
        if gsd is None and isinstance(meta.get("gsd"), (int, float)) and meta["gsd"] > 0:
            gsd = float(meta["gsd"])
        if name == "model":
            from .detect import Detector, ModelError
            from .detect.infer import flip_option

            from .detect.calibration import tracking_settings

            # the model's own operating point, chosen on held-out scenes (eval.table1_tune --calibrate)
            try:
                det = Detector(scale=detector_scale, backend=detector_backend or "onnxruntime",
                               min_aspect=detector_min_aspect,
                               flip=flip_option(detector_flip),
                               refine=None if detector_refine is None else detector_refine == "on")
            except (ModelError, ValueError) as e:
                raise CliError(str(e)) from None
            tracker_params = tracking_settings(det)
            min_score = tracker_params.pop("min_score")
            label, hud_label = MODEL_LABEL, "learned model (detector.onnx)"
        else:
            from .eval.table1 import DEFAULT_MIN_SCORE

            # hulls: the true outline moved by the box noise, as a mask detector gives (TTC on hulls, not boxes);
            # min_score 0.5: the tracker evaluation's setting (eval.table1); drops most clutter false positives;
            # the detector's own tracker settings (whole truth boxes: no completion of boxes cut by the border)
            det = TruthNoiseDetector(source.name, seed=seed, hulls=hulls)
            min_score, tracker_params = DEFAULT_MIN_SCORE["noise"], det.tracker_params
            label, hud_label = TRUTH_NOISE_LABEL, "truth-noise (simulated from ground truth, not a learned detector)"
        out = out if out is not None else Path("runs") / f"run-{Path(source.name).name}"
        _check_run_out(out)
        pipe_det = det
        if camera_tilt == "sizes":
            cmc_params, tilt_info, recorded = _size_tilt_pass(source, det, {"min_score": min_score,
                                                                            **tracker_params}, cmc_params)
            # the second pass: the same detections, not detected again (the detect stage's time in summary.json
            # is then the replay's; the detector's own is size_tilt_pass_detect_ms_median)
            cmc_info.update(tilt_info, size_tilt_replay_frames=len(recorded))
            pipe_det = _ReplayedDetector(det, recorded)
            source = open_source(int(source_spec) if source_spec.strip().isdigit() else source_spec, fps=fps)
        enc = None
        if appearance:
            from .track.appearance import AppearanceEncoder

            enc = AppearanceEncoder()
        pipe = Pipeline(detector=pipe_det, tracker=Tracker(min_score=min_score, cmc=cmc_params, offline=offline,
                                                      **tracker_params),
                        gsd=gsd, ttc_method=method, appearance=enc, ttc_frame=ttc_frame)
        print(f"detector: {label}")
        hud = {"detector": hud_label, "TTC method": method}
        info = {"detector": label, "appearance": bool(appearance), "tracker_min_score": min_score,
                "ttc_frame": ttc_frame,   # "ground" takes effect with a given, non-zero tilt only:
                "ttc_in_ground_frame": ttc_frame == "ground" and cmc_params.ground_frame,
                "offline": bool(offline),
                **{f"tracker_{k}": v for k, v in tracker_params.items()}, **cmc_info}
        if name == "truth-noise":
            info["detector_seed"] = seed
        else:
            info["detector_scale"] = det.scale          # None: letterboxed (halved); a factor: tiled at it
            info["detector_backend"] = det.backend
            info["detector_min_aspect"] = det.min_aspect  # 1: no box-aspect filter
            info["detector_flip"] = det.flip              # the test-time flip
            info["detector_refine"] = det.refiner is not None   # the box refiner (detect/refine.py)
        kept: list = []
        keep = (lambda res: kept.append((res.frame.index, res.frame.time, res.tracks))) if offline else None
        summary = run_folder(pipe, source, out, video=video, info=info, hud=hud, progress=True, on_frame=keep)
        if offline:
            from .io.sinks import write_offline_files
            from .pipeline import offline_frames

            print("offline: smoothing the tracks over the whole video, and their warnings ...")
            write_offline_files(out, offline_frames(pipe, kept), gsd)
    finally:
        source.close()
    return out, summary


def _print_run(out: Path, summary: dict) -> None:
    st = summary.get("stage_ms_median", {})
    stages = ", ".join(f"{k} {v:.2f}" for k, v in st.items() if v is not None)
    print(f"run written to {out}: {summary['frames']} frames in {summary.get('seconds', 0):.2f} s "
          f"({summary.get('fps') or 0:.1f} frames/s end to end), {summary.get('collision_rows', 0)} collision rows")
    print(f"  stage medians (ms/frame): {stages}")
    if summary.get("size_tilt_replay_frames"):
        print(f"  detections replayed from the camera-tilt pass ({summary['size_tilt_replay_frames']} frames); the "
              f"detector took {summary.get('size_tilt_pass_detect_ms_median') or 0:.2f} ms/frame there")
    for w in summary.get("warnings", []):
        print(f"  warning: {w}")
    for name in ("tracks.csv", "tracks_offline.csv", "tracks_mot.txt", "collisions.csv", "collisions_offline.csv",
                 "annotated.mp4", "summary.json"):
        if (out / name).is_file():
            print(f"  {out / name}")


def _cmd_run(args: argparse.Namespace) -> int:
    out, summary = _run_pipeline(args.source, Path(args.out) if args.out else None, gsd=args.gsd, fps=args.fps,
                                 detector=args.detector, method=args.method, video=not args.no_video,
                                 appearance=args.appearance, seed=args.seed, hulls=not args.boxes_only,
                                 detector_scale=args.detector_scale, detector_backend=args.detector_backend,
                                 detector_min_aspect=args.detector_min_aspect, detector_flip=args.detector_flip,
                                 detector_refine=args.detector_refine, camera_tilt=args.camera_tilt,
                                 camera_fov=args.camera_fov, ttc_frame=args.ttc_frame, offline=args.offline)
    _print_run(out, summary)
    return 0


def add_run(sub) -> None:
    p = sub.add_parser("run", help="video -> tracks and time-to-collision warnings in a run folder",
                       description="Detect, track and compute time to collision frame by frame; write tracks.csv, "
                                   "tracks_mot.txt, collisions.csv, annotated.mp4 and summary.json. Detectors: "
                                   "model (the shipped learned one, models/detector.onnx: instance segmentation "
                                   "-> rotated boxes; " + ("the default on videos, image folders, cameras and "
                                   "streams" if MODEL_IS_DEFAULT else "experimental, opt-in") + ") and "
                                   "truth-noise (the default on a simulated scenario folder: detections "
                                   "simulated from the folder's ground truth with realistic noise).")
    p.add_argument("source", help="scenario folder, video file, folder of images, camera index or stream URL")
    p.add_argument("--out", default=None, help="run folder (default runs/run-NAME)")
    p.add_argument("--gsd", type=_positive_float, default=None, metavar="M_PER_PX",
                   help="ground sample distance: DCPA in m and speeds in m/s and knots (default: the scenario's)")
    p.add_argument("--fps", type=_positive_float, default=None, help="frame rate: frame k at k/F s (overrides "
                   "the source's clock; needed for a folder of images)")
    p.add_argument("--detector", choices=DETECTORS, default=None,
                   help="model (the shipped learned detector" + ("; default except on scenario folders"
                        if MODEL_IS_DEFAULT else ", experimental") + "), truth-noise (default on scenario "
                        "folders: simulated from ground truth, not a learned detector) or none")
    p.add_argument("--detector-scale", type=_detector_scale, default="calibrated", metavar="letterbox|calibrated|S",
                   help="--detector model: the network's input: 'letterbox' (the whole frame halved, fastest) or "
                        "tiles of the frame resized by S (1 = full resolution; default: the scale the model's "
                        "operating point was chosen at, see detector.md; the threshold and n_init stay the ones chosen "
                        "at that scale)")
    p.add_argument("--detector-backend", type=_detector_backend, default=None,
                   metavar="onnxruntime|openvino|openvino-bf16",
                   help="--detector model: inference backend: onnxruntime (default), openvino (float32) or "
                        "openvino-bf16 (2-2.5x faster network runs on CPUs with bfloat16, probabilities within a few "
                        "0.01); the OpenVINO ones need 'pip install openvino'")
    p.add_argument("--detector-min-aspect", type=_min_aspect, default=None, metavar="R",
                   help="--detector model: drop boxes shorter than R x their beam unless the image border cut them "
                        "(1 = off; default: the model file's, see detector.md)")
    p.add_argument("--detector-flip", choices=("on", "boxes", "off"), default=None,
                   help="--detector model: the test-time flip: the mirrored frame's probabilities averaged in (twice the "
                        "network time, steadier boxes; boxes: for the masks only; default: the model file's, see "
                        "detector.md)")
    p.add_argument("--detector-refine", choices=("on", "off"), default=None,
                   help="--detector model: the box refiner (models/box_refiner.onnx) re-measures each box from the "
                        "frame around it (default: the model file's, see detector.md)")
    p.add_argument("--camera-tilt", type=_camera_tilt, default="estimate",
                   metavar="estimate|scenario|sizes|PITCH,ROLL",
                   help="the camera's fixed tilt for the camera-motion compensation: estimate (fitted on the way, "
                        "default), scenario (a simulated scenario's, as telemetry), sizes (recorded video: a first "
                        "pass fits it on the vessels' box sizes, a hull being rigid; the second replays its "
                        "detections) or the gimbal's pitch and roll in degrees (camera-to-world Rz(yaw) Rx(pitch) Ry(roll), as "
                        "harborwatch.sim.camera)")
    p.add_argument("--camera-fov", type=_camera_fov, default=None, metavar="DEG",
                   help="the camera's horizontal field of view the tilt's rectification assumes (default: the "
                        "scenario's, else 70)")
    p.add_argument("--method", choices=("exact", "corner"), default="exact", help="TTC method (default exact)")
    p.add_argument("--ttc-frame", choices=("ground", "image"), default="ground",
                   help="where the TTC is computed: ground (default: with the tilt given by --camera-tilt, the "
                        "tracks mapped through its rectification, where the water has no perspective; with the "
                        "tilt estimated, the image) or image (its px as they are)")
    p.add_argument("--no-video", action="store_true", help="do not write annotated.mp4")
    p.add_argument("--offline", action="store_true",
                   help="recorded video: also write tracks_offline.csv (the same tracks and rows as tracks.csv, "
                        "every box and velocity smoothed over the whole video) and collisions_offline.csv (the "
                        "warnings from them). Keeps each track's history and each frame's tracks in memory, about "
                        "2 kB a track a frame")
    p.add_argument("--appearance", action="store_true",
                   help="appearance descriptors (models/appearance.onnx) on the real frames for the tracker")
    p.add_argument("--seed", type=_seed, default=0, help="seed of the truth-noise detector (default 0)")
    p.add_argument("--boxes-only", action="store_true",
                   help="truth-noise detector: boxes only, no mask-like hull outlines (TTC then on boxes)")
    p.set_defaults(func=_cmd_run)


# ------------------------------------------------------------------------------------------- eval

def _f(v, spec: str = ".3f") -> str:
    return "-" if v is None else format(v, spec)


def mot_table(mot: dict) -> str:
    """The MOT metrics as a two-line text table."""
    cols = [("MOTA", "mota", ".2f"), ("MOTP", "motp", ".2f"), ("IDF1", "idf1", ".2f"), ("HOTA", "hota", ".2f"),
            ("TP", "tp", "d"), ("FP", "fp", "d"), ("FN", "fn", "d"), ("IDSW", "idsw", "d"), ("GT", "gt", "d")]
    cells = [(h, _f(mot.get(k), s)) for h, k, s in cols]
    w = [max(len(h), len(c)) for h, c in cells]
    return "\n".join(["  ".join(h.rjust(n) for (h, _), n in zip(cells, w)),
                      "  ".join(c.rjust(n) for (_, c), n in zip(cells, w))])


def ttc_error_grid(ttc: dict) -> str:
    """Paper Table 2 style: mean ± std TTC error (s) per colliding truth pair in an ids x ids grid."""
    pairs = ttc.get("pairs") or []
    if not pairs:
        return "(no colliding pairs in the truth)"
    ids = sorted({p["truth_a"] for p in pairs} | {p["truth_b"] for p in pairs})
    cell = {(p["truth_a"], p["truth_b"]): ("n/a" if p["mean_abs_error"] is None else
                                           f"{p['mean_abs_error']:.3f} ± {p['std_error']:.3f}") for p in pairs}
    w = max([len(c) for c in cell.values()] + [5])
    lines = ["ID".ljust(4) + "".join(str(b).rjust(w + 2) for b in ids[1:])]
    for a in ids[:-1]:
        row = str(a).ljust(4)
        for b in ids[1:]:
            row += (cell.get((a, b), "·" if b > a else "")).rjust(w + 2)
        lines.append(row)
    return "\n".join(lines)


def _pct(x) -> str:
    """A fraction as a whole percentage, ``-`` when unknown."""
    return "-" if x is None else f"{100 * float(x):.0f} %"


def missed_table(ttc: dict, paper: dict = PAPER_TABLE3, box: dict | None = None) -> str:
    """Paper Table 3 style: missed estimations / frames before contact per colliding pair, paper alongside,
    and how often the 5-95 % interval held the truth; with ``box`` (the section against true oriented boxes)
    its mean |error| as a last column."""
    boxed = {(p["truth_a"], p["truth_b"]): p for p in (box or {}).get("pairs") or []}
    lines = [f"{'pair':<8}{'missed/frames':>14}{'mean |err| s':>14}{'bias s':>9}{'paper':>9}{'in 5-95 %':>11}"
             + (f"{'vs true boxes':>15}" if box else "")]
    for p in ttc.get("pairs") or []:
        key = (p["truth_a"], p["truth_b"])
        ref = paper.get(key)
        lines.append(f"{p['truth_a']}\u2194{p['truth_b']:<6}{p['missed']:>7}/{p['frames']:<6}"
                     f"{_f(p['mean_abs_error']):>14}{_f(p.get('mean_error')):>9}"
                     f"{(f'{ref[0]}/{ref[1]}' if ref else '-'):>9}{_pct(p.get('interval_coverage')):>11}"
                     + (f"{_f((boxed.get(key) or {}).get('mean_abs_error')):>15}" if box else ""))
    lines.append(f"total missed {ttc.get('total_missed')} of {ttc.get('total_frames')} frames; worst mean |error| "
                 f"{_f(ttc.get('worst_mean_abs_error'))} s (paper: {PAPER_WORST_TTC})")
    if ttc.get("interval_coverage") is not None:
        lines.append(f"the 5-95 % interval held the true TTC in {_pct(ttc['interval_coverage'])} of the estimates "
                     f"(truth earlier than the interval: {_pct(ttc.get('truth_before_interval'))})")
    after = ttc.get("alarms_after_truth_end")
    lines.append(f"false alarms {ttc.get('false_alarms', 0)} (frame x pair)"
                 + ("" if after is None else f", {after} of them predict a contact after the truth ends "
                    "(unverifiable: the vessels keep moving)"))
    return "\n".join(lines)


def _truth_end(truth_dir: Path, tdir: Path) -> float | None:
    """The last time (s) the truth covers: the scenario's frames / fps, else the last truth row's time."""
    import json

    import pandas as pd

    for scen in (truth_dir / "scenario.json", tdir.parent / "scenario.json"):
        try:
            meta = json.loads(scen.read_text())
            return float(meta["frames"]) / float(meta["fps"])
        except (OSError, ValueError, KeyError, TypeError, ZeroDivisionError):
            continue
    try:
        return float(pd.read_csv(tdir / "objects.csv", usecols=["time"])["time"].max())
    except (OSError, ValueError):
        return None


def _alarms_after_truth_end(collisions, mapping, ttc: dict, end_s: float | None) -> int:
    """Of the false alarms (estimates for truth pairs that never collide in the truth), how many predict a
    contact after the truth ends (``time + ttc > end_s``): predictions the truth cannot confirm or refute
    (vessels keep moving after the scenario's last frame).  Counted per frame and truth pair."""
    import numpy as np

    if end_s is None or not len(collisions) or mapping is None or not len(mapping):
        return 0
    lut = {(int(f), int(t)): int(g) for f, t, g in zip(mapping["frame"], mapping["track_id"], mapping["truth_id"])}
    colliding = {(p["truth_a"], p["truth_b"]) for p in ttc.get("pairs") or []}
    seen = set()
    for f, t, a, b, x in zip(collisions["frame"], collisions["time"], collisions["a"], collisions["b"],
                             collisions["ttc"]):
        ga, gb = lut.get((int(f), int(a))), lut.get((int(f), int(b)))
        if ga is None or gb is None or ga == gb or not np.isfinite(x):
            continue
        key = (int(f), min(ga, gb), max(ga, gb))
        if key[1:] not in colliding and float(t) + float(x) > end_s:
            seen.add(key)
    return len(seen)


def _evaluate(run_dir: Path, truth_dir: Path) -> dict:
    """report.json and ttc_vs_truth.png in run_dir; prints the tables; returns the report."""
    import pandas as pd

    from .eval import evaluate, mot_metrics_dirs
    from .eval.ttc import evaluate_ttc, match_estimates
    from .viz.plots import plot_ttc_vs_truth

    if not run_dir.is_dir():
        raise FileNotFoundError(f"run folder not found: {run_dir}")
    if not truth_dir.is_dir():
        raise FileNotFoundError(f"truth folder not found: {truth_dir}")
    report = evaluate(run_dir, truth_dir, write=False)
    summary = {}
    if (run_dir / "summary.json").is_file():
        import json

        try:
            summary = json.loads((run_dir / "summary.json").read_text())
        except ValueError:
            summary = {}
    if summary.get("detector"):
        print(f"detector: {summary['detector']}")
    if summary and not summary.get("completed", True):
        print(f"warning: the run did not complete ({summary.get('error', 'unknown error')}); evaluated what it wrote")
    print("MOT (rotated IoU >= 0.5; MOTP = mean IoU x 100)")
    print(mot_table(report["mot"]))
    plot = run_dir / "ttc_vs_truth.png"
    if report.get("ttc") is not None:
        tdir = truth_dir / "truth" if (truth_dir / "truth").is_dir() else truth_dir
        mapping = mot_metrics_dirs(run_dir, truth_dir).mapping
        table = match_estimates(pd.read_csv(run_dir / "collisions.csv"), pd.read_csv(tdir / "ttc.csv"), mapping)
        plot_ttc_vs_truth(table, plot, title=f"TTC vs truth: {run_dir.name}")
        report["ttc"]["alarms_after_truth_end"] = _alarms_after_truth_end(
            pd.read_csv(run_dir / "collisions.csv"), mapping, report["ttc"], _truth_end(truth_dir, tdir))
        # the same errors against the true oriented boxes: what a box-based TTC can reach at best
        report["ttc_box"] = evaluate_ttc(run_dir / "collisions.csv", tdir / "ttc.csv", mapping=mapping,
                                         truth_column="ttc_box")
        print("\nTTC error per colliding pair: mean |error| ± std of the error (s), truth = hull outlines  [paper Table 2 style]")
        print(ttc_error_grid(report["ttc"]))
        print("\nMissed estimations per colliding pair  [paper Table 3 style; paper figures for reference]")
        print(missed_table(report["ttc"], box=report.get("ttc_box")))
    for w in report.get("warnings", []):
        print(f"warning: {w}")
    import json

    (run_dir / "report.json").write_text(json.dumps(report, indent=1, default=float))
    print(f"\nreport: {run_dir / 'report.json'}")
    if plot.is_file():
        print(f"plot:   {plot}")
    return report


def _cmd_eval(args: argparse.Namespace) -> int:
    _evaluate(Path(args.run_dir), Path(args.truth_dir))
    return 0


def add_eval(sub) -> None:
    p = sub.add_parser("eval", help="score a run folder against a simulated scenario's truth",
                       description="MOT metrics (MOTA, MOTP, IDF1, HOTA) and TTC errors per colliding pair of a "
                                   "run folder against a scenario folder (or its truth/); writes report.json and "
                                   "ttc_vs_truth.png into the run folder and prints the paper-style tables.")
    p.add_argument("run_dir", help="run folder (harborwatch run --out)")
    p.add_argument("truth_dir", help="scenario folder or its truth/ folder")
    p.set_defaults(func=_cmd_eval)


# ------------------------------------------------------------------------------------------- demo

def _cmd_demo(args: argparse.Namespace) -> int:
    out = Path(args.out)
    scen_dir, run_dir = out / "scenario", out / "run"
    _check_run_out(run_dir)
    path = _simulate(DEFAULT_SCENARIO, scen_dir, 0, args.frames, True, False, {})
    print(f"demo scenario ({DEFAULT_SCENARIO}, seed 0) written to {path}")
    run_out, summary = _run_pipeline(str(path), run_dir, gsd=None, fps=None, detector="truth-noise",
                                     method=args.method, video=not args.no_video, appearance=False)
    _print_run(run_out, summary)
    print()
    _evaluate(run_out, path)
    print("\nwhere to look:")
    if (run_out / "annotated.mp4").is_file():
        print(f"  annotated video: {run_out / 'annotated.mp4'}")
    print(f"  TTC plot:        {run_out / 'ttc_vs_truth.png'}")
    print(f"  report:          {run_out / 'report.json'}")
    print(f"  scenario:        {path} (video.mp4, truth/, preview.png)")
    print("  (detections simulated from ground truth with noise, not by the learned detector: it is experimental)")
    return 0


def add_demo(sub) -> None:
    p = sub.add_parser("demo", help=f"simulate {DEFAULT_SCENARIO}, run the pipeline, evaluate, report",
                       description=f"Simulate the default scenario ({DEFAULT_SCENARIO}, seed 0) into OUT/scenario, "
                                   "run the pipeline on it with the truth-noise detector (simulated from ground "
                                   "truth with noise, not the learned detector) into OUT/run, evaluate, and print the tables.")
    p.add_argument("--out", default="runs/demo", help="output folder (default runs/demo)")
    p.add_argument("--frames", type=_positive_int, default=None, help="frames to render (default: all)")
    p.add_argument("--method", choices=("exact", "corner"), default="exact", help="TTC method (default exact)")
    p.add_argument("--no-video", action="store_true", help="do not write annotated.mp4")
    p.set_defaults(func=_cmd_demo)


# ------------------------------------------------------------------------------------------- bench

def _repo_bench() -> Path | None:
    here = Path(__file__).resolve()
    for parent in [Path.cwd(), *here.parents]:
        cand = parent / "benchmarks" / "run.py"
        if cand.is_file():
            return cand
    return None


def _cmd_bench(args: argparse.Namespace) -> int:
    script = _repo_bench()
    if script is None:
        raise CliError("benchmarks/run.py not found: run `harborwatch bench` from a harborwatch repo checkout")
    cmd = [sys.executable, str(script), *args.names, *(["--quick"] if args.quick else [])]
    return subprocess.call(cmd)


def add_bench(sub) -> None:
    p = sub.add_parser("bench", help="run the benchmarks (benchmarks/run.py of the repo checkout)",
                       description="Run benchmarks/run.py from the repository checkout and print its table.")
    p.add_argument("names", nargs="*", help="benchmark names (bench_NAME.py); default all")
    p.add_argument("--quick", action="store_true", help="smaller problem sizes")
    p.set_defaults(func=_cmd_bench)


# ------------------------------------------------------------------------------------------- train

def _cmd_train(args: argparse.Namespace) -> int:
    from .detect.train import config_from_args, run

    try:
        cfg = config_from_args(args)
    except ValueError as e:
        raise CliError(str(e)) from None
    try:
        import torch  # noqa: F401  (training only)
    except ImportError as e:
        raise CliError(f"training needs torch (pip install torch): {e}") from None
    info = run(cfg, "harborwatch train " + " ".join(sys.argv[2:]))
    ev = info["heldout"]
    print(f"model written to {cfg.out} ({info['steps']} steps, {info['total_seconds'] / 60:.1f} min); held out: "
          f"precision {ev['precision']}, recall {ev['recall']}, F1 {ev['f1']}, mask IoU {ev['mask_iou']}, "
          f"{ev['median_ms']} ms/frame")
    return 0


def add_train(sub) -> None:
    from .detect.train import add_arguments

    p = sub.add_parser("train", help="train the vessel detector on the simulator and export it to ONNX",
                       description="Train the learned vessel detector (same as python -m harborwatch.detect.train): "
                                   "simulated data, training, held-out evaluation, ONNX export (ONNX Runtime "
                                   "checked against torch) and the model card beside the model. Needs torch.")
    add_arguments(p)
    p.set_defaults(func=_cmd_train)


# ------------------------------------------------------------------------------------------- main

#: Subcommand registrars, in the order shown by --help.
COMMANDS: list[Callable] = [add_demo, add_run, add_eval, add_simulate, add_scenarios, add_bench, add_train]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2 (argparse's default prints usage first)
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="harborwatch", description="Time-to-collision warnings between vessels seen from a drone.")
    from . import __version__

    ap.add_argument("--version", action="version", version=f"harborwatch {__version__}")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for add in COMMANDS:
        add(sub)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (0 ok, 2 bad input, 1 internal error, 130 interrupted)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("harborwatch: interrupted", file=sys.stderr)
        return 130
    except (CliError, ValueError, OSError) as exc:
        msg = " ".join(str(exc).split()) or type(exc).__name__
        print(f"harborwatch: error: {msg}", file=sys.stderr)
        return 2
    except ImportError as exc:
        print(f"harborwatch: error: a required module is missing ({exc})", file=sys.stderr)
        return 2
    except Exception as exc:  # a bug, not bad input: still one line unless asked for the traceback
        if os.environ.get("HARBORWATCH_DEBUG"):
            raise
        msg = " ".join(str(exc).split())
        print(f"harborwatch: internal error: {type(exc).__name__}: {msg} (set HARBORWATCH_DEBUG=1 for the "
              "traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
