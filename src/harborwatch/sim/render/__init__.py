"""Rendering of the virtual harbor as seen by a nadir drone camera, with exact per-pixel vessel labels.

Public API (see ``/work/sim_contract.md``)::

    Environment, random_environment          # sun, time of day, haze, water colour (environment.py)
    OccluderSpec, make_occluders             # birds, drones, cloud shadows in image space (occluders.py)
    RenderOptions, RenderedFrame, Renderer   # Renderer(world, camera, seed).render(t, index) (renderer.py)
    label_polygon, fill_label                # THE rasterisation convention of a vessel's label region

The renderer module (OpenCV-heavy) is imported lazily on first use of its names.
"""

from __future__ import annotations

from ..._lazy import lazy_getattr
from .environment import WATER_PALETTES, Environment, random_environment
from .occluders import OCCLUDER_KINDS, OCCLUDING_KINDS, OccluderSpec, make_occluders

_LAZY = {name: (f".{module}", name) for name, module in {
    "Renderer": "renderer", "RenderedFrame": "renderer", "RenderOptions": "renderer",
    "label_polygon": "labels", "fill_label": "labels", "LABEL_SHIFT": "labels",
}.items()}


__getattr__ = lazy_getattr(__name__, _LAZY, globals())

__all__ = ["Environment", "random_environment", "WATER_PALETTES", "OccluderSpec", "make_occluders",
           "OCCLUDER_KINDS", "OCCLUDING_KINDS", *_LAZY]
