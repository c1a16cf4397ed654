"""Write a simulated scenario directory (DESIGN.md "Files"): video, exact truth, optional COCO and preview.

```
scenario.json          name, seed, fps, width, height, frames, gsd (m/px), vessels, camera path, contacts
video.mp4              the rendered frames (cv2.VideoWriter, mp4v)
truth/objects.csv      frame,time,id,class,cx,cy,length,beam,angle,vx,vy,visibility   (every vessel, every frame)
truth/ttc.csv          frame,time,a,b,ttc,ttc_box   (every pair that touches, every frame before contact)
truth/gt.txt           MOTChallenge: frame (1-based), id, bb_left, bb_top, bb_width, bb_height, conf=1,
                       class (1-based index into harborwatch.CLASSES), visibility; bb_left/bb_top are 1-based
                       pixel indices (MOTChallenge) of the top-left pixel of the VISIBLE mask's axis-aligned
                       box, width/height in pixels; only vessels with at least one visible pixel
truth/instances.json   COCO instance segmentation (only when asked): uncompressed column-major RLE of each
                       visible mask, bbox [x, y, w, h] 0-based, category_id = class index + 1, plus
                       track_id (truth id) and visibility; images refer to video frames by index
preview.png            contact sheet of a few frames with the truth boxes (only when asked)
```

Positions, sizes and velocities are written with 6 decimals (px, px/s), angles with 9 (rad), times and TTC with
9 (s); ``inf`` where a pair never touches.  Everything is written into a hidden sibling folder and renamed at
the end, so a failure leaves nothing that looks like a complete scenario.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..types import CLASSES
from .scenarios import Scenario, ScenarioError, build_scenario
from .truth import (VELOCITY_DT, box_velocities, full_pixel_counts, outline_boxes, projected_outlines, ttc_table,
                    visible_boxes)

__all__ = ["simulate", "write_scenario", "FrameTruth", "frame_truth", "OBJECT_COLUMNS", "TTC_COLUMNS"]

OBJECT_COLUMNS = ("frame", "time", "id", "class", "cx", "cy", "length", "beam", "angle", "vx", "vy", "visibility")
TTC_COLUMNS = ("frame", "time", "a", "b", "ttc", "ttc_box")


@dataclasses.dataclass
class FrameTruth:
    """Truth of one frame, rows in the order of ``world.vessels``: ``ids`` (N,), ``boxes`` (N, 5) px,
    ``velocities`` (N, 2) px/s, ``full_px`` / ``visible_px`` (N,) pixel counts, ``visibility`` (N,) in
    [0, 1], ``aabb`` (N, 4) visible axis-aligned boxes ``(x0, y0, w, h)`` 0-based (NaN when invisible),
    ``outlines`` N projected hull outlines (K, 2) px."""

    ids: np.ndarray
    boxes: np.ndarray
    velocities: np.ndarray
    full_px: np.ndarray
    visible_px: np.ndarray
    visibility: np.ndarray
    aabb: np.ndarray
    outlines: list


def frame_truth(scenario: Scenario, t: float, labels: np.ndarray) -> FrameTruth:
    """Truth at time ``t`` s given the rendered frame's ``labels`` (H, W) (truth id per pixel, 0 = none)."""
    world, cam = scenario.world, scenario.camera
    ids = world.ids
    outlines = projected_outlines(world, cam, t)
    boxes = outline_boxes(outlines)
    vel = box_velocities(world, cam, t, VELOCITY_DT, boxes=boxes, outlines=outlines)
    full = full_pixel_counts(outlines, (cam.width, cam.height))
    visible, aabb = visible_boxes(labels, ids, outlines)
    with np.errstate(divide="ignore", invalid="ignore"):
        vis = np.where(full > 0, visible / np.maximum(full, 1), 0.0)
    return FrameTruth(ids, boxes, vel, full, visible, np.clip(vis, 0.0, 1.0), aabb, outlines)


def _renderer(scenario: Scenario, render_options=None):
    from .render import Renderer

    return Renderer(scenario.world, scenario.camera, seed=scenario.seed, options=render_options)


def _rle(mask: np.ndarray) -> list[int]:
    """Uncompressed COCO RLE counts (column-major, starting with a run of zeros) of a boolean mask."""
    flat = np.asarray(mask, dtype=bool).ravel(order="F")
    change = np.flatnonzero(np.diff(flat.astype(np.int8))) + 1
    bounds = np.concatenate([[0], change, [flat.size]])
    counts = np.diff(bounds).tolist()
    if flat.size and flat[0]:
        counts = [0] + counts
    return [int(c) for c in counts]


def _fmt(v: float, digits: int) -> str:
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    if math.isnan(v):
        return "nan"
    s = f"{v:.{digits}f}"
    return "0." + "0" * digits if s == "-0." + "0" * digits else s


def _jsonable(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: _jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return f if math.isfinite(f) else str(f)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    return obj


def _check_target(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise ScenarioError(f"output {out} exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not (out / "scenario.json").is_file():
        raise ScenarioError(f"output folder {out} is not empty and holds no scenario; refusing to replace it")


def write_scenario(scenario: Scenario, out_dir, *, preview: bool = False, coco: bool = False,
                   progress: bool = True, render_options=None) -> Path:
    """Render ``scenario`` and write its directory (module docstring) to ``out_dir``; returns the path.

    Raises :class:`ScenarioError` (bad target) or ``OSError`` (not writable, video writer did not open);
    on any failure nothing is left at ``out_dir`` that was not there before.
    """
    out = Path(out_dir)
    _check_target(out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.parent / f".{out.name}.partial-{os.getpid()}"
        if tmp.exists():
            shutil.rmtree(tmp)
        (tmp / "truth").mkdir(parents=True)
    except OSError as exc:
        raise OSError(f"cannot write into {out.parent}: {exc.strerror or exc}") from None
    try:
        _write_all(scenario, tmp, preview=preview, coco=coco, progress=progress, render_options=render_options)
        old = None
        if out.exists():
            old = out.parent / f".{out.name}.old-{os.getpid()}"
            out.rename(old)
        tmp.rename(out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def _write_all(sc: Scenario, tmp: Path, *, preview: bool, coco: bool, progress: bool, render_options) -> None:
    from tqdm import tqdm

    renderer = _renderer(sc, render_options)
    video_path = tmp / "video.mp4"
    writer = cv2.VideoWriter(str(video_path), cv2.VideoWriter_fourcc(*"mp4v"), float(sc.fps),
                             (sc.width, sc.height))
    if not writer.isOpened():
        raise OSError(f"cv2.VideoWriter (mp4v) could not open {video_path}")
    cls_of = {v.id: v.cls for v in sc.world.vessels}
    n_prev = min(8, sc.frames) if preview else 0
    prev_idx = set(np.unique(np.linspace(0, sc.frames - 1, n_prev).round().astype(int)).tolist()) if n_prev else set()
    prev_frames: list[tuple[int, float, np.ndarray, FrameTruth]] = []
    obj_lines = [",".join(OBJECT_COLUMNS)]
    gt_lines = []
    images, annotations = [], []
    try:
        for k in tqdm(range(sc.frames), desc=f"simulate {sc.name}", unit="frame", disable=not progress,
                      leave=False):
            t = k / sc.fps
            rf = renderer.render(t, k)
            img = np.ascontiguousarray(rf.image)
            if img.shape != (sc.height, sc.width, 3) or img.dtype != np.uint8:
                raise RuntimeError(f"renderer returned an image of {img.shape} {img.dtype} for frame {k}")
            writer.write(img)
            ft = frame_truth(sc, t, rf.labels)
            ts = _fmt(t, 9)
            for i, vid in enumerate(ft.ids):
                b, v = ft.boxes[i], ft.velocities[i]
                obj_lines.append(",".join([str(k), ts, str(int(vid)), cls_of[int(vid)],
                                           *(_fmt(x, 6) for x in b[:4]), _fmt(b[4], 9), _fmt(v[0], 6),
                                           _fmt(v[1], 6), _fmt(ft.visibility[i], 6)]))
                if ft.visible_px[i] > 0:
                    x0, y0, w, h = (int(a) for a in ft.aabb[i])
                    gt_lines.append(f"{k + 1},{int(vid)},{x0 + 1},{y0 + 1},{w},{h},1,"
                                    f"{CLASSES.index(cls_of[int(vid)]) + 1},{_fmt(ft.visibility[i], 6)}")
                    if coco:
                        full = np.zeros((sc.height, sc.width), bool)
                        full[y0:y0 + h, x0:x0 + w] = rf.labels[y0:y0 + h, x0:x0 + w] == vid
                        annotations.append({
                            "id": len(annotations) + 1, "image_id": k + 1,
                            "category_id": CLASSES.index(cls_of[int(vid)]) + 1,
                            "segmentation": {"size": [sc.height, sc.width], "counts": _rle(full)},
                            "area": int(ft.visible_px[i]), "bbox": [x0, y0, w, h], "iscrowd": 0,
                            "track_id": int(vid), "visibility": round(float(ft.visibility[i]), 6)})
            if coco:
                images.append({"id": k + 1, "frame": k, "time": round(t, 9), "width": sc.width,
                               "height": sc.height, "file_name": f"video.mp4#frame={k}"})
            if k in prev_idx:
                prev_frames.append((k, t, img.copy(), ft))
    finally:
        writer.release()
    (tmp / "truth" / "objects.csv").write_text("\n".join(obj_lines) + "\n")
    (tmp / "truth" / "gt.txt").write_text("\n".join(gt_lines) + ("\n" if gt_lines else ""))
    rows = ttc_table(sc.contacts, sc.times)
    ttc_lines = [",".join(TTC_COLUMNS)]
    for r in rows:
        ttc_lines.append(f"{int(r[0])},{_fmt(r[1], 9)},{int(r[2])},{int(r[3])},{_fmt(r[4], 9)},{_fmt(r[5], 9)}")
    (tmp / "truth" / "ttc.csv").write_text("\n".join(ttc_lines) + "\n")
    if coco:
        doc = {"info": {"description": f"harborwatch {sc.name} seed {sc.seed}", "version": "1"},
               "categories": [{"id": i + 1, "name": c, "supercategory": "vessel"} for i, c in enumerate(CLASSES)],
               "images": images, "annotations": annotations}
        (tmp / "truth" / "instances.json").write_text(json.dumps(doc, separators=(",", ":")))
    meta = sc.to_dict()
    meta["contacts"] = [{"a": c.a, "b": c.b, "t_hull": c.t_hull, "t_box": c.t_box} for c in sc.contacts]
    meta["files"] = {"video": "video.mp4", "objects": "truth/objects.csv", "ttc": "truth/ttc.csv",
                     "mot_gt": "truth/gt.txt", **({"coco": "truth/instances.json"} if coco else {}),
                     **({"preview": "preview.png"} if preview else {})}
    meta["mot_gt_columns"] = ["frame (1-based)", "id", "bb_left (1-based px)", "bb_top (1-based px)", "bb_width",
                              "bb_height", "conf (1)", "class (1-based index into classes)", "visibility"]
    meta["classes"] = list(CLASSES)
    meta["velocity_dt"] = VELOCITY_DT
    (tmp / "scenario.json").write_text(json.dumps(_jsonable(meta), indent=1, sort_keys=False) + "\n")
    if preview:
        from .preview import write_preview

        write_preview(tmp / "preview.png", prev_frames, title=f"{sc.name}  seed {sc.seed}")
    if not video_path.is_file() or video_path.stat().st_size == 0:
        raise OSError(f"the video {video_path} was not written")


def simulate(preset: str, out_dir, seed: int = 0, frames: int | None = None, *, preview: bool = False,
             coco: bool = False, progress: bool = True, render_options=None, **options) -> Path:
    """Build ``preset`` (see :func:`harborwatch.sim.list_presets`) and write its directory to ``out_dir``.

    ``frames`` overrides how many frames are rendered: fewer cut the video short (truth still covers the
    preset's duration, e.g. a contact after the last frame), more rebuild the scene with ``duration = frames
    / fps``; ``options`` go to the preset.  Returns the scenario directory.  Raises :class:`ScenarioError`
    (a ``ValueError``) on bad input, ``OSError`` when the output cannot be written.

    Example: ``simulate("all-vs-all", "runs/ava", seed=0, frames=30)`` -> ``Path("runs/ava")``.
    """
    if frames is not None:
        if isinstance(frames, bool) or not isinstance(frames, (int, np.integer)) or frames <= 0:
            raise ScenarioError(f"frames must be a positive whole number, got {frames!r}")
    sc = build_scenario(preset, seed=seed, **options)
    if frames is not None and frames > sc.frames and options.get("duration") is None:
        # more frames than the preset's duration: build the scene for the longer duration, so that its
        # guarantees (in view, on water, which pairs collide) hold over every rendered frame
        sc = build_scenario(preset, seed=seed, **{**options, "duration": frames / sc.fps})
    if frames is not None:
        sc.frames = int(frames)
        sc._contacts = None
    return write_scenario(sc, out_dir, preview=preview, coco=coco, progress=progress, render_options=render_options)
