"""harborwatch: time-to-collision warnings between vessels seen from a drone's downward-looking camera.

``import harborwatch as hw`` offers the records (``hw.Frame``, ``hw.Detections``, ``hw.Tracks``,
``hw.Collisions``, ``hw.CLASSES``) and the stages (``hw.simulate``, ``hw.Tracker``, ``hw.ttc``, ...).
Stages are imported lazily so that ``import harborwatch`` stays light.
"""

from __future__ import annotations

from ._lazy import lazy_getattr
from .types import CLASSES, TRACK_STATUS, Collisions, Detections, Frame, Tracks, class_index

__version__ = "0.1.0"

# public name -> (module, attribute or None for the module itself)
_LAZY = {
    "simulate": ("harborwatch.sim", "simulate"),
    "sim": ("harborwatch.sim", None),
    "ttc": ("harborwatch.ttc", None),
    "geometry": ("harborwatch.geometry", None),
    "Tracker": ("harborwatch.track", "Tracker"),
    "track": ("harborwatch.track", None),
    "eval": ("harborwatch.eval", None),
    "evaluate": ("harborwatch.eval", "evaluate"),
    "Pipeline": ("harborwatch.pipeline", "Pipeline"),
    "Detector": ("harborwatch.detect", "Detector"),
}


__getattr__ = lazy_getattr(__name__, _LAZY, globals())


def __dir__():
    return sorted(set(globals()) | set(_LAZY))


__all__ = ["CLASSES", "TRACK_STATUS", "class_index", "Frame", "Detections", "Tracks", "Collisions", *_LAZY]
