"""The virtual harbor: vessels, drone camera, scenarios, exact truth (boxes, visibility, TTC) and export.

``simulate(preset, out_dir, seed=0, frames=None, **options)`` writes a scenario directory (DESIGN.md
"Files"); ``build_scenario(preset, seed=0, **options)`` returns the :class:`~.scenarios.Scenario` in memory;
``list_presets()`` names the presets.  Vessels never react to each other: after first contact two vessels
pass through each other and keep moving; the truth (``truth/ttc.csv``) records the first contact.

Modules: :mod:`.world` (Motion, VesselSpec, World), :mod:`.hulls` (outlines per kind), :mod:`.camera`
(pinhole Camera, CameraPath, water-plane homography), :mod:`.scenarios` (presets), :mod:`.truth` (boxes,
velocities, visibility, first contact), :mod:`.export` (files), :mod:`.preview` (contact sheet); B2's
:mod:`.harbor` and :mod:`.render`.  Submodules are imported on first use.

>>> import harborwatch.sim as sim
>>> "all-vs-all" in sim.list_presets()
True
"""

from __future__ import annotations

from pathlib import Path

from .._lazy import lazy_getattr

__all__ = ["simulate", "build_scenario", "list_presets", "Scenario", "ScenarioError", "World", "VesselSpec",
           "Motion", "Camera", "CameraPath"]

_LAZY = {"Scenario": (".scenarios", "Scenario"), "ScenarioError": (".scenarios", "ScenarioError"),
         "World": (".world", "World"), "VesselSpec": (".world", "VesselSpec"), "Motion": (".world", "Motion"),
         "Camera": (".camera", "Camera"), "CameraPath": (".camera", "CameraPath")}


__getattr__ = lazy_getattr(__name__, _LAZY, globals())


def build_scenario(preset: str, seed: int = 0, **options):
    """The scenario ``preset`` (see :func:`list_presets`) for ``seed`` and ``options``, in memory.

    Raises ``ScenarioError`` (a ``ValueError``, one-line message) on an unknown preset or bad options."""
    from .scenarios import build_scenario as _build

    return _build(preset, seed=seed, **options)


def list_presets() -> dict[str, str]:
    """Preset name -> one-line description (``angle-DEG`` stands for ``angle-1`` .. ``angle-179``)."""
    from .scenarios import list_presets as _list

    return _list()


def simulate(preset: str, out_dir, seed: int = 0, frames: int | None = None, **options) -> Path:
    """Build, render and write scenario ``preset`` into ``out_dir``; returns the scenario directory.

    ``frames`` overrides the number of frames; ``options`` are the preset's options plus ``preview=True``
    (preview.png), ``coco=True`` (truth/instances.json), ``progress=False`` (no tqdm bar) and
    ``render_options`` (a :class:`harborwatch.sim.render.RenderOptions`).  Raises ``ScenarioError`` on bad
    input and ``OSError`` when the folder cannot be written; a failure leaves no scenario folder behind.
    """
    from .export import simulate as _simulate

    return _simulate(preset, out_dir, seed=seed, frames=frames, **options)
