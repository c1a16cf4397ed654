"""Frame sources: where :class:`harborwatch.Frame` records come from.

``open_source(spec, fps=None)`` opens, by what ``spec`` is:

* a **scenario folder** (``scenario.json`` + ``video.mp4``, from ``harborwatch simulate``): frame ``k`` at
  ``k / fps`` s with the scenario's fps (exactly the truth's clock); ``fps`` overrides;
* a **video file**: timestamps from the container (``CAP_PROP_POS_MSEC`` of each decoded frame) while they are
  *sane* (finite, >= 0, strictly increasing; counted in ``warnings`` otherwise), else ``index / fps`` from the
  file's fps; a given ``fps`` overrides both (``index / fps``);
* a **folder of images** (``.png .jpg .jpeg .bmp .tif .tiff .webp``, sorted by name): needs ``fps``; an
  image that cannot be decoded is skipped and counted (its index and time slot stay unused);
* a **camera index** (``int`` or a string of digits) or a **network stream URL** (``scheme://...``), through
  ``cv2.VideoCapture``; timestamps as for a video file, else the wall clock since the first frame.

Every source is an iterable of ``Frame`` (``index`` 0-based position in the input, ``time`` s) with
``name``, ``kind``, ``fps`` (nominal frames per second, or None), ``total`` (frames expected, or None),
``warnings`` (``dict`` of counters: ``unreadable_frames``, ``bad_timestamps``) and ``close()``.  Bad input
gives a one-line :class:`SourceError` (a ``ValueError``) or ``FileNotFoundError`` when opening, never later:
frames that fail mid-stream are counted and skipped; a video stops after ``max_consecutive_failures`` failed
reads in a row (a truncated file), which is counted too.

Usage, on the scenario folder ``make demo`` writes::

    src = open_source("runs/demo/scenario")
    next(iter(src)).time          # 0.0 s
"""

from __future__ import annotations

import json
import math
import re
import time as _time
from pathlib import Path
from typing import Iterator, Optional, Union

import numpy as np

from harborwatch.types import Frame

__all__ = ["SourceError", "FrameSource", "VideoSource", "ImageFolderSource", "FrameListSource", "open_source",
           "IMAGE_SUFFIXES", "read_scenario_meta", "scenario_camera_tilt"]

IMAGE_SUFFIXES: tuple[str, ...] = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")
_URL = re.compile(r"^[a-zA-Z][a-zA-Z0-9+.-]*://")

SourceSpec = Union[str, Path, int]


class SourceError(ValueError):
    """An input that cannot be read as frames (one-line message)."""


def _check_fps(fps: Optional[float]) -> Optional[float]:
    if fps is None:
        return None
    f = float(fps)
    if not math.isfinite(f) or f <= 0:
        raise SourceError(f"fps must be a finite number > 0, got {fps!r}")
    return f


def _as_bgr(img: np.ndarray) -> Optional[np.ndarray]:
    """A decoded image as H x W x 3 uint8 BGR, or None if it is not an image."""
    import cv2

    if img is None or not isinstance(img, np.ndarray) or img.size == 0 or img.ndim not in (2, 3):
        return None
    if img.dtype != np.uint8:
        if img.dtype == np.uint16:
            img = (img >> 8).astype(np.uint8)
        else:
            return None
    if img.ndim == 2:
        return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    if img.shape[2] == 4:
        return cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
    if img.shape[2] == 1:
        return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    return img if img.shape[2] == 3 else None


class FrameSource:
    """Base of the sources: iterate for frames; ``warnings`` counts what was skipped."""

    kind = "frames"

    def __init__(self, name: str, fps: Optional[float], total: Optional[int]) -> None:
        self.name = name
        self.fps = fps
        self.total = total
        self.warnings: dict[str, int] = {"unreadable_frames": 0, "bad_timestamps": 0}

    def __iter__(self) -> Iterator[Frame]:  # pragma: no cover - overridden
        raise NotImplementedError

    def close(self) -> None:
        """Release the device or file (idempotent)."""

    def warning_lines(self) -> list[str]:
        """Human-readable lines for the non-zero counters."""
        text = {"unreadable_frames": "unreadable frame(s) skipped",
                "bad_timestamps": "frame(s) with an unusable container timestamp (time from index / fps instead)",
                "truncated": "read failures in a row ended the video early"}
        return [f"{n} {text.get(k, k)}" for k, n in self.warnings.items() if n]

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class FrameListSource(FrameSource):
    """Frames already in memory (tests, or any iterable of :class:`Frame`)."""

    kind = "frames"

    def __init__(self, frames, name: str = "frames", fps: Optional[float] = None) -> None:
        frames = list(frames) if not hasattr(frames, "__next__") else frames
        super().__init__(name, fps, len(frames) if isinstance(frames, list) else None)
        self._frames = frames

    def __iter__(self) -> Iterator[Frame]:
        for f in self._frames:
            if not isinstance(f, Frame):
                raise TypeError(f"a frame source must yield harborwatch.Frame records, got {type(f).__name__}")
            yield f


def _quiet_opencv() -> None:
    """OpenCV's own log lines (``[ WARN:0@...] can't open camera``) would break our one-line errors."""
    import os

    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")  # FFmpeg's "[tcp @ ...]" lines (read at each open)
    import cv2

    try:
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
    except AttributeError:  # pragma: no cover - older builds
        pass


class VideoSource(FrameSource):
    """A video file, camera or stream through ``cv2.VideoCapture`` (see the module docstring)."""

    kind = "video"

    def __init__(self, target: Union[str, int], name: str, fps: Optional[float] = None, *, kind: str = "video",
                 use_container_time: bool = True, max_consecutive_failures: int = 25) -> None:
        import cv2

        self.kind = kind
        _quiet_opencv()
        self._cap = cv2.VideoCapture(target)
        if not self._cap.isOpened():
            self._cap.release()
            what = {"video": "cannot open video (corrupt, truncated or unsupported format)",
                    "camera": "cannot open camera", "stream": "cannot open stream"}[kind]
            raise SourceError(f"{what}: {name}")
        file_fps = self._cap.get(cv2.CAP_PROP_FPS)
        file_fps = float(file_fps) if math.isfinite(file_fps) and 0 < file_fps < 1000 else None
        count = self._cap.get(cv2.CAP_PROP_FRAME_COUNT)
        total = int(count) if kind == "video" and math.isfinite(count) and count > 0 else None
        self._fixed_fps = fps  # given: index / fps, no container time
        super().__init__(name, fps if fps is not None else file_fps, total)
        self._use_container = use_container_time and fps is None
        self._max_fail = int(max_consecutive_failures)
        # the first frame must decode, or the file is not a video we can read
        ok, img = self._cap.read()
        img = _as_bgr(img) if ok else None
        if img is None:
            self._cap.release()
            raise SourceError(f"no readable frame in {kind} {name} (empty, corrupt or unsupported)")
        self._first = (img, self._container_ms())
        self._started = False

    def _container_ms(self) -> float:
        import cv2

        return float(self._cap.get(cv2.CAP_PROP_POS_MSEC))

    def close(self) -> None:
        self._cap.release()

    def __iter__(self) -> Iterator[Frame]:
        if self._started:
            raise RuntimeError(f"source {self.name} can be iterated only once")
        self._started = True
        last_t = -math.inf
        wall0 = None
        index, failures = 0, 0
        pending = self._first
        while True:
            if pending is not None:
                img, ms = pending
                pending = None
            else:
                ok, raw = self._cap.read()
                if not ok:
                    if self.total is not None and index < self.total and failures < self._max_fail:
                        failures += 1  # a damaged frame inside the file: skip it
                        self.warnings["unreadable_frames"] += 1
                        index += 1
                        continue
                    if failures >= self._max_fail:
                        self.warnings["truncated"] = self.warnings.get("truncated", 0) + 1
                    break
                img, ms = _as_bgr(raw), self._container_ms()
                if img is None:
                    self.warnings["unreadable_frames"] += 1
                    index += 1
                    continue
            failures = 0
            t = self._timestamp(index, ms, last_t)
            if t is None:  # no fps and no clock: the wall clock (live sources)
                now = _time.monotonic()
                wall0 = now if wall0 is None else wall0
                t = now - wall0
                if t <= last_t:
                    t = last_t + 1e-6
            last_t = t
            yield Frame(index=index, time=t, image=img)
            index += 1
        self.close()

    def _timestamp(self, index: int, ms: float, last_t: float) -> Optional[float]:
        if self._fixed_fps is not None:
            return index / self._fixed_fps
        if self._use_container:
            t = ms / 1000.0
            if math.isfinite(t) and t >= 0 and t > last_t and not (index > 0 and t == 0.0):
                return t
            self.warnings["bad_timestamps"] += 1
        if self.fps is not None:
            t = index / self.fps
            return t if t > last_t else last_t + 1.0 / self.fps
        return None


class ImageFolderSource(FrameSource):
    """A folder of images, sorted by file name, frame ``k`` at ``k / fps`` s."""

    kind = "images"

    def __init__(self, folder: Path, fps: Optional[float]) -> None:
        files = sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)
        if not files:
            raise SourceError(f"no images ({', '.join(IMAGE_SUFFIXES)}) in folder {folder}")
        if fps is None:
            raise SourceError(f"a folder of images has no clock: give its frame rate with --fps ({folder})")
        super().__init__(str(folder), fps, len(files))
        self.files = files

    def __iter__(self) -> Iterator[Frame]:
        import cv2

        for k, path in enumerate(self.files):
            img = None
            try:
                data = np.fromfile(str(path), dtype=np.uint8)
                if data.size:
                    img = _as_bgr(cv2.imdecode(data, cv2.IMREAD_UNCHANGED))
            except (OSError, cv2.error):
                img = None
            if img is None:
                self.warnings["unreadable_frames"] += 1
                continue
            yield Frame(index=k, time=k / self.fps, image=img)


def read_scenario_meta(folder: Union[str, Path]) -> dict:
    """``scenario.json`` of a simulated scenario folder as a dict (one-line errors when unreadable)."""
    path = Path(folder) / "scenario.json"
    try:
        meta = json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"not a scenario folder (no scenario.json): {folder}") from None
    except (ValueError, UnicodeDecodeError) as exc:
        raise SourceError(f"{path} is not valid JSON: {exc}") from None
    if not isinstance(meta, dict):
        raise SourceError(f"{path} is not a scenario description")
    return meta


def scenario_camera_tilt(meta: dict) -> tuple[float, float, float]:
    """``(pitch, roll, fov_deg)`` of a simulated scenario's camera from its ``scenario.json`` (``meta``): the
    gimbal's fixed tilt (rad; the convention of :mod:`harborwatch.sim.camera`, camera-to-world
    ``Rz(yaw) Rx(pitch) Ry(roll)``) and the horizontal field of view, as a drone's telemetry gives them.  The
    pose's per-frame jitter (a tenth of a degree) is not in it, as it is not in a gimbal's set angles.
    ``SourceError`` when the description has no such camera."""
    try:
        cam = meta["camera"]
        pitch, roll = (float(v) for v in cam["path"]["pose0"][4:6])
        fov = float(cam["fov_deg"])
    except (KeyError, TypeError, ValueError) as exc:
        raise SourceError(f"the scenario description gives no camera tilt (camera.path.pose0, camera.fov_deg): "
                          f"{type(exc).__name__} {exc}") from None
    if not all(np.isfinite([pitch, roll, fov])) or not 0.0 < fov < 180.0:
        raise SourceError(f"the scenario's camera tilt is not finite or its field of view not in (0, 180): "
                          f"pitch {pitch}, roll {roll}, fov {fov}")
    return pitch, roll, fov


def _scenario_source(folder: Path, fps: Optional[float]) -> VideoSource:
    meta = read_scenario_meta(folder)
    video = folder / "video.mp4"
    if not video.is_file():
        raise FileNotFoundError(f"scenario folder {folder} has no video.mp4")
    f = fps if fps is not None else _check_fps(meta.get("fps")) if meta.get("fps") is not None else None
    if f is None:
        raise SourceError(f"{folder / 'scenario.json'} gives no fps; pass --fps")
    src = _open_video_file(video, f)
    src.kind = "scenario"
    src.name = str(folder)
    src.scenario = meta  # type: ignore[attr-defined]
    return src


def _open_video_file(path: Path, fps: Optional[float]) -> VideoSource:
    if path.stat().st_size == 0:
        raise SourceError(f"video file is empty (0 bytes): {path}")
    return VideoSource(str(path), str(path), fps, kind="video")


def live_kind(spec: SourceSpec) -> Optional[str]:
    """``"camera"`` for a camera index (an int or a string of digits), ``"stream"`` for a stream URL (not
    ``file://``), else None (a recorded source: a file, a folder, a scenario), as :func:`open_source` reads
    ``spec``; nothing is opened."""
    if isinstance(spec, bool):
        return None
    if isinstance(spec, (int, np.integer)) or (isinstance(spec, str) and spec.strip().isdigit()):
        return "camera"
    if isinstance(spec, str) and _URL.match(spec) and not spec.lower().startswith("file://"):
        return "stream"
    return None


def open_source(spec: SourceSpec, fps: Optional[float] = None) -> FrameSource:
    """Open a scenario folder, video file, image folder, camera index or stream URL (module docstring).

    ``fps`` (> 0) overrides the source's clock: frame ``k`` at ``k / fps`` s.  Raises ``FileNotFoundError``
    for a missing path and :class:`SourceError` (one line) for an empty, corrupt or unusable one.
    """
    fps = _check_fps(fps)
    if isinstance(spec, bool):
        raise SourceError(f"not a frame source: {spec!r}")
    live = live_kind(spec)
    if live == "camera":
        index = int(spec)
        return VideoSource(index, f"camera {index}", fps, kind="camera", use_container_time=False)
    if live == "stream":
        return VideoSource(spec, spec, fps, kind="stream")
    path = Path(str(spec)[7:] if str(spec).lower().startswith("file://") else spec)
    if not path.exists():
        raise FileNotFoundError(f"no such file or folder: {path}")
    if path.is_dir():
        if (path / "scenario.json").is_file():
            return _scenario_source(path, fps)
        return ImageFolderSource(path, fps)
    try:
        return _open_video_file(path, fps)
    except PermissionError:
        raise SourceError(f"cannot read {path}: permission denied") from None
