"""Run-folder writers (DESIGN.md "A run directory").

:class:`RunWriter` writes, as frames come (each row flushed, so a run that fails midway keeps what it wrote):

* ``tracks.csv``   ``frame,time,id,class,cx,cy,length,beam,angle,vx,vy,score`` (px, rad, px/s); with a ground
  sample distance also ``vx_mps,vy_mps,speed_mps,speed_kn`` (m/s, knots);
* ``tracks_mot.txt`` MOTChallenge: ``frame(1-based),id,bb_left,bb_top,bb_width,bb_height,conf,-1,-1,-1`` of the
  axis-aligned hull of each oriented box;
* ``collisions.csv`` ``frame,time,a,b,ttc,ttc_low,ttc_high,tcpa,dcpa,method`` then ``probability,contact_x,
  contact_y``: s, s, s, s, ``dcpa`` in m when a gsd is known else px (``summary.json`` ``units`` says which),
  contact point in px;
* ``annotated.mp4`` (optional) the frames as drawn by the caller;
* ``tracks_offline.csv``, ``collisions_offline.csv`` (optional, :func:`write_offline_files`, after the run)
  ``tracks.csv``'s rows with the offline smoother's boxes and velocities, and the warnings computed from them;
* ``summary.json`` written when the writer opens (``"completed": false``) and again on :meth:`RunWriter.close`
  with ``completed`` true or false (with ``error``) and the figures: ``frames`` processed, ``seconds`` wall
  time of the run and ``fps`` = frames / seconds (end-to-end throughput), ``video_seconds`` the span of the
  frame timestamps, ``source_fps`` the input's nominal rate, ``stage_ms_median`` the median ms per frame of
  each stage (read, detect, track, ttc, draw, write, total), ``warnings`` (lines), ``detector``, ``method``,
  ``gsd`` (m/px or null) and ``units`` of the columns.

Floats: times and TTCs with 9 decimals (1e-9 s), positions and sizes 6 decimals (1e-6 px), angles 9; ``inf``
and ``nan`` spelt so (pandas reads both).  Example::

    with RunWriter("runs/x", gsd=0.2) as w:
        for res in pipeline.run(source):
            w.write(res)
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path
from typing import Any, Optional, Sequence, Union

import numpy as np

from harborwatch.types import CLASSES, Collisions, Tracks

__all__ = ["TRACK_COLUMNS", "TRACK_GSD_COLUMNS", "COLLISION_COLUMNS", "COLLISION_EXTRA_COLUMNS", "KNOT_MPS",
           "RUN_FILES", "RunWriter", "VideoWriter", "mot_rows", "track_rows", "collision_rows", "fmt",
           "write_offline_files"]

TRACK_COLUMNS: tuple[str, ...] = ("frame", "time", "id", "class", "cx", "cy", "length", "beam", "angle", "vx",
                                  "vy", "score")
TRACK_GSD_COLUMNS: tuple[str, ...] = ("vx_mps", "vy_mps", "speed_mps", "speed_kn")
COLLISION_COLUMNS: tuple[str, ...] = ("frame", "time", "a", "b", "ttc", "ttc_low", "ttc_high", "tcpa", "dcpa",
                                      "method")
COLLISION_EXTRA_COLUMNS: tuple[str, ...] = ("probability", "contact_x", "contact_y")
#: metres per second in one knot (1852 m / 3600 s)
KNOT_MPS: float = 1852.0 / 3600.0
RUN_FILES: tuple[str, ...] = ("tracks.csv", "tracks_mot.txt", "collisions.csv", "summary.json")


def fmt(x: float, decimals: int) -> str:
    """A float as text: fixed ``decimals``, ``inf``/``-inf``/``nan`` spelt out.

    >>> fmt(1.23456789012, 6), fmt(float("inf"), 3), fmt(float("nan"), 3)
    ('1.234568', 'inf', 'nan')
    """
    x = float(x)
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.{decimals}f}"


def _col(arr: Optional[np.ndarray], n: int, fill: float = np.nan) -> np.ndarray:
    return np.full(n, fill) if arr is None else np.asarray(arr, np.float64)


def _track_header(gsd: Optional[float]) -> list[str]:
    """The columns of ``tracks.csv`` (and ``tracks_offline.csv``): m/s and knots with a ground sample distance."""
    return list(TRACK_COLUMNS) + (list(TRACK_GSD_COLUMNS) if gsd is not None else [])


def track_rows(frame: int, time_s: float, tracks: Tracks, gsd: Optional[float] = None) -> list[list[str]]:
    """Rows of ``tracks.csv`` for one frame (strings, :data:`TRACK_COLUMNS` (+ gsd columns))."""
    n = len(tracks)
    cls = tracks.classes if tracks.classes is not None else np.zeros(n, np.int64)
    score = _col(tracks.scores, n)
    rows = []
    for i in range(n):
        b, v = tracks.boxes[i], tracks.velocities[i]
        c = int(cls[i])
        row = [str(frame), fmt(time_s, 9), str(int(tracks.ids[i])), CLASSES[c] if 0 <= c < len(CLASSES) else "unknown",
               fmt(b[0], 6), fmt(b[1], 6), fmt(b[2], 6), fmt(b[3], 6), fmt(b[4], 9), fmt(v[0], 6), fmt(v[1], 6),
               fmt(score[i], 6)]
        if gsd is not None:
            vm = v * gsd
            speed = float(np.hypot(vm[0], vm[1]))
            row += [fmt(vm[0], 6), fmt(vm[1], 6), fmt(speed, 6), fmt(speed / KNOT_MPS, 6)]
        rows.append(row)
    return rows


def write_offline_files(out_dir: Union[str, Path], frames: Any, gsd: Optional[float] = None) -> tuple[Path, Path]:
    """``out_dir/tracks_offline.csv`` and ``collisions_offline.csv``: the columns and formats of ``tracks.csv``
    and ``collisions.csv``, from ``frames`` (an iterable of ``(frame, time_s, Tracks, Collisions)``: each frame's
    tracks smoothed over the whole video and the warnings recomputed from them; ``harborwatch run --offline``).
    Each file is written whole under a temporary name and then renamed, so a failure leaves no partial
    file.  Returns both paths."""
    out_dir = Path(out_dir)
    paths = (out_dir / "tracks_offline.csv", out_dir / "collisions_offline.csv")
    tmps = [p.with_suffix(".csv.part") for p in paths]
    heads = (_track_header(gsd), list(COLLISION_COLUMNS) + list(COLLISION_EXTRA_COLUMNS))
    try:
        with open(tmps[0], "w", newline="") as ft, open(tmps[1], "w", newline="") as fc:
            wt, wc = csv.writer(ft, lineterminator="\n"), csv.writer(fc, lineterminator="\n")
            wt.writerow(heads[0])
            wc.writerow(heads[1])
            for frame, time_s, tracks, collisions in frames:
                wt.writerows(track_rows(frame, time_s, tracks, gsd))
                wc.writerows(collision_rows(frame, time_s, collisions))
        for tmp, path in zip(tmps, paths):
            os.replace(tmp, path)
    finally:
        for tmp in tmps:
            if tmp.exists():
                tmp.unlink()
    return paths


def mot_rows(frame: int, tracks: Tracks) -> list[list[str]]:
    """MOTChallenge rows (1-based frame) of the axis-aligned extent of each finite oriented box."""
    from harborwatch.geometry import box_corners

    if not len(tracks):
        return []
    ok = np.isfinite(tracks.boxes).all(axis=1)
    corners = box_corners(np.where(ok[:, None], tracks.boxes, 0.0)).reshape(-1, 4, 2)
    lo, hi = corners.min(axis=1), corners.max(axis=1)
    score = _col(tracks.scores, len(tracks), 1.0)
    rows = []
    for i in np.flatnonzero(ok):
        conf = score[i] if np.isfinite(score[i]) else 1.0
        rows.append([str(frame + 1), str(int(tracks.ids[i])), fmt(lo[i, 0], 4), fmt(lo[i, 1], 4),
                     fmt(hi[i, 0] - lo[i, 0], 4), fmt(hi[i, 1] - lo[i, 1], 4), fmt(conf, 4), "-1", "-1", "-1"])
    return rows


def collision_rows(frame: int, time_s: float, col: Collisions) -> list[list[str]]:
    """Rows of ``collisions.csv`` for one frame (:data:`COLLISION_COLUMNS` + :data:`COLLISION_EXTRA_COLUMNS`)."""
    m = len(col)
    lo, hi, tc, dc, pr = (_col(getattr(col, k), m) for k in ("ttc_low", "ttc_high", "tcpa", "dcpa", "probability"))
    contact = np.full((m, 2), np.nan) if col.contact is None else col.contact
    return [[str(frame), fmt(time_s, 9), str(int(col.pairs[k, 0])), str(int(col.pairs[k, 1])), fmt(col.ttc[k], 9),
             fmt(lo[k], 9), fmt(hi[k], 9), fmt(tc[k], 9), fmt(dc[k], 6), col.method, fmt(pr[k], 6),
             fmt(contact[k, 0], 4), fmt(contact[k, 1], 4)] for k in range(m)]


class VideoWriter:
    """``annotated.mp4`` (mp4v) opened on the first frame; later frames of another size are resized."""

    def __init__(self, path: Union[str, Path], fps: float) -> None:
        self.path = Path(path)
        self.fps = float(fps) if fps and math.isfinite(fps) and fps > 0 else 30.0
        self._w = None
        self._size: Optional[tuple[int, int]] = None
        self.frames = 0

    def write(self, image_bgr: np.ndarray) -> None:
        import cv2

        h, w = image_bgr.shape[:2]
        if self._w is None:
            self._size = (w, h)
            self._w = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*"mp4v"), self.fps, (w, h))
            if not self._w.isOpened():
                raise OSError(f"cannot write video {self.path}")
        if (w, h) != self._size:
            image_bgr = cv2.resize(image_bgr, self._size, interpolation=cv2.INTER_AREA)
        self._w.write(np.ascontiguousarray(image_bgr))
        self.frames += 1

    def close(self) -> None:
        if self._w is not None:
            self._w.release()
            self._w = None


def _median(values: Sequence[float]) -> Optional[float]:
    v = [x for x in values if x is not None and math.isfinite(x)]
    return float(np.median(v)) if v else None


class RunWriter:
    """The files of one run folder (module docstring).  ``out_dir`` is created; ``info`` (detector, method,
    source, ...) goes into ``summary.json`` as given; ``video_fps`` None means no ``annotated.mp4``."""

    def __init__(self, out_dir: Union[str, Path], *, gsd: Optional[float] = None, info: Optional[dict] = None,
                 video_fps: Optional[float] = None) -> None:
        self.out = Path(out_dir)
        try:
            self.out.mkdir(parents=True, exist_ok=True)
            probe = self.out / ".write_test"
            probe.write_text("")
            probe.unlink()
        except OSError as exc:
            raise OSError(f"cannot write run folder {self.out}: {exc.strerror or exc}") from None
        self.gsd = gsd
        self.info = dict(info or {})
        self.frames = 0
        self.first_time: Optional[float] = None
        self.last_time: Optional[float] = None
        self.timings: dict[str, list[float]] = {}
        self.warnings: list[str] = []
        self.collision_rows = 0
        self.closed = False
        self._files = {}
        self._csv = {}
        header = {"tracks.csv": _track_header(gsd),
                  "tracks_mot.txt": None,
                  "collisions.csv": list(COLLISION_COLUMNS) + list(COLLISION_EXTRA_COLUMNS)}
        for name, cols in header.items():
            fh = open(self.out / name, "w", newline="")
            self._files[name] = fh
            self._csv[name] = csv.writer(fh, lineterminator="\n")
            if cols:
                self._csv[name].writerow(cols)
                fh.flush()
        self.video = VideoWriter(self.out / "annotated.mp4", video_fps) if video_fps else None
        if self.video is None and (self.out / "annotated.mp4").exists():
            (self.out / "annotated.mp4").unlink()  # a stale video from an earlier run would mislead
        self._write_summary(completed=False, error=None)

    # ------------------------------------------------------------------ rows
    def write(self, frame: int, time_s: float, tracks: Tracks, collisions: Collisions,
              timings: Optional[dict] = None) -> None:
        """Append one frame's tracks and collisions (flushed) and its stage timings (ms)."""
        for name, rows in (("tracks.csv", track_rows(frame, time_s, tracks, self.gsd)),
                           ("tracks_mot.txt", mot_rows(frame, tracks)),
                           ("collisions.csv", collision_rows(frame, time_s, collisions))):
            if rows:
                self._csv[name].writerows(rows)
            self._files[name].flush()
        self.collision_rows += len(collisions)
        self.frames += 1
        self.first_time = time_s if self.first_time is None else self.first_time
        self.last_time = time_s
        for k, v in (timings or {}).items():
            self.timings.setdefault(k, []).append(float(v))

    def write_image(self, image_bgr: np.ndarray) -> None:
        if self.video is not None:
            self.video.write(image_bgr)

    def add_timing(self, stage: str, ms: float) -> None:
        """Add a stage time (ms) to the last frame written."""
        self.timings.setdefault(stage, []).append(float(ms))

    # ------------------------------------------------------------------ summary
    def summary(self, completed: bool, error: Optional[str] = None, extra: Optional[dict] = None) -> dict:
        wall = self.info.get("wall_seconds")
        span = None if self.first_time is None else float(self.last_time - self.first_time)
        units = {"time": "s", "ttc": "s", "tcpa": "s", "positions": "px", "velocities": "px/s",
                 "dcpa": "m" if self.gsd is not None else "px", "contact": "px"}
        if self.gsd is not None:
            units.update(vx_mps="m/s", vy_mps="m/s", speed_mps="m/s", speed_kn="kn")
        out = {
            "completed": bool(completed),
            "frames": self.frames,
            "video_seconds": span,
            **{k: v for k, v in self.info.items()},
            "gsd": self.gsd,
            "units": units,
            "collision_rows": self.collision_rows,
            "stage_ms_median": {k: _median(v) for k, v in self.timings.items()},
            "warnings": list(self.warnings),
        }
        if wall:
            out["seconds"] = float(wall)
            out["fps"] = self.frames / float(wall) if wall > 0 else None
        if error:
            out["error"] = error
        if extra:
            out.update(extra)
        return out

    def _write_summary(self, completed: bool, error: Optional[str], extra: Optional[dict] = None) -> None:
        path = self.out / "summary.json"
        tmp = path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(self.summary(completed, error, extra), indent=1, default=_json_default) + "\n")
        os.replace(tmp, path)

    def close(self, completed: bool = True, error: Optional[str] = None, extra: Optional[dict] = None) -> dict:
        """Close the files and write the final ``summary.json``; returns it (idempotent)."""
        if not self.closed:
            for fh in self._files.values():
                fh.close()
            if self.video is not None:
                self.video.close()
            self.closed = True
        self._write_summary(completed, error, extra)
        return json.loads((self.out / "summary.json").read_text())

    def __enter__(self) -> "RunWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc is None:
            self.close(True)
        else:
            self.close(False, f"{type(exc).__name__}: {' '.join(str(exc).split())}")


def _json_default(o: Any):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        f = float(o)
        return f if math.isfinite(f) else None
    if isinstance(o, Path):
        return str(o)
    return str(o)
