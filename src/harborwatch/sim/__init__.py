"""The virtual harbor: vessels, drone camera, scenarios, exact truth (boxes, visibility, TTC) and export.

``simulate(preset, out_dir, seed=0, frames=None, **options)`` writes a scenario directory (DESIGN.md
"Files"); ``build_scenario(preset, seed=0, **options)`` returns the :class:`Scenario` in memory;
``list_presets()`` names the presets.  Submodules are imported on first use.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["simulate", "build_scenario", "list_presets"]


def build_scenario(preset: str, seed: int = 0, **options):
    """The scenario ``preset`` (see :func:`list_presets`) for ``seed`` and ``options``, in memory."""
    from .scenarios import build_scenario as _build

    return _build(preset, seed=seed, **options)


def list_presets() -> dict[str, str]:
    """Preset name -> one-line description."""
    from .scenarios import list_presets as _list

    return _list()


def simulate(preset: str, out_dir, seed: int = 0, frames: int | None = None, **options) -> Path:
    """Build, render and write scenario ``preset`` into ``out_dir``; returns the scenario directory."""
    from .export import simulate as _simulate

    return _simulate(preset, out_dir, seed=seed, frames=frames, **options)
