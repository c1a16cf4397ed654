"""Tracking: Deep SORT for oriented vessel boxes.

``Tracker(**params).update(detections, time_s, image_bgr=None, image_size=None) -> Tracks``; see :mod:`.tracker`.
Submodules: :mod:`.kalman` (constant-velocity filter on boxes), :mod:`.assign` (costs, gating, cascade,
Hungarian), :mod:`.motion` (camera-motion compensation), :mod:`.size_tilt` (the camera's tilt from the vessels'
sizes), :mod:`.offline` (RTS smoother), :mod:`.border` (boxes cut by the image border), :mod:`.noise`
(truth-to-detections simulator).  The appearance descriptor (``AppearanceEncoder``) is imported lazily, so
``import harborwatch.track`` never loads onnxruntime.
"""

from __future__ import annotations

from .._lazy import lazy_getattr
from .kalman import CHI2_95_5, KalmanParams
from .motion import CameraMotion, CMCParams, transform_boxes
from .tracker import Tracker, TrackerParams

_LAZY = {
    "AppearanceEncoder": ("harborwatch.track.appearance", "AppearanceEncoder"),
    "appearance": ("harborwatch.track.appearance", None),
    "smooth": ("harborwatch.track.offline", "smooth"),
    "rts_smooth": ("harborwatch.track.offline", "rts_smooth"),
    "smoothed_tracks": ("harborwatch.track.offline", "smoothed_tracks"),
    "offline": ("harborwatch.track.offline", None),
    "NoiseModel": ("harborwatch.track.noise", "NoiseModel"),
    "noisy_detections": ("harborwatch.track.noise", "noisy_detections"),
    "noise": ("harborwatch.track.noise", None),
    "fit_tilt_from_sizes": ("harborwatch.track.size_tilt", "fit_tilt_from_sizes"),
    "size_tilt": ("harborwatch.track.size_tilt", None),
}


__getattr__ = lazy_getattr(__name__, _LAZY, globals())

__all__ = ["Tracker", "TrackerParams", "KalmanParams", "CHI2_95_5", "CameraMotion", "CMCParams",
           "transform_boxes", *_LAZY]
