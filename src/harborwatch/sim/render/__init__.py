"""Rendering of the virtual harbor as seen by a nadir drone camera, with exact per-pixel vessel labels.

Public API (see ``/work/sim_contract.md``)::

    Environment, random_environment          # sun, time of day, haze, water colour (environment.py)
    OccluderSpec, make_occluders             # birds, drones, cloud shadows in image space (occluders.py)
    RenderOptions, RenderedFrame, Renderer   # Renderer(world, camera, seed).render(t, index) (renderer.py)
    label_polygon, fill_label                # THE rasterisation convention of a vessel's label region

The renderer module (OpenCV-heavy) is imported lazily on first use of its names.
"""

from __future__ import annotations

import importlib

from .environment import WATER_PALETTES, Environment, random_environment
from .occluders import OCCLUDER_KINDS, OCCLUDING_KINDS, OccluderSpec, make_occluders

_LAZY = {
    "Renderer": "renderer", "RenderedFrame": "renderer", "RenderOptions": "renderer",
    "label_polygon": "labels", "fill_label": "labels", "LABEL_SHIFT": "labels",
}


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["Environment", "random_environment", "WATER_PALETTES", "OccluderSpec", "make_occluders",
           "OCCLUDER_KINDS", "OCCLUDING_KINDS", *_LAZY]
