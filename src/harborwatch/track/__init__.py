"""Tracking: Deep SORT for oriented vessel boxes.

``Tracker(**params).update(detections, time_s, image_bgr=None) -> Tracks``; see :mod:`.tracker`.
Submodules: :mod:`.kalman` (constant-velocity filter on boxes), :mod:`.assign` (costs, gating, cascade,
Hungarian), :mod:`.motion` (camera-motion compensation), :mod:`.offline` (RTS smoother), :mod:`.noise`
(truth-to-detections simulator).  The appearance descriptor (``AppearanceEncoder``) is imported lazily, so
``import harborwatch.track`` never loads onnxruntime.
"""

from __future__ import annotations

import importlib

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
}


def __getattr__(name: str):
    if name in _LAZY:
        module_name, attr = _LAZY[name]
        module = importlib.import_module(module_name)
        value = module if attr is None else getattr(module, attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'harborwatch.track' has no attribute {name!r}")


__all__ = ["Tracker", "TrackerParams", "KalmanParams", "CHI2_95_5", "CameraMotion", "CMCParams",
           "transform_boxes", *_LAZY]
