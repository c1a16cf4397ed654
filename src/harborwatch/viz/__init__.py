"""Pictures: frame overlays (``draw``) and evaluation plots (:mod:`.plots`, e.g. ``plot_ttc_vs_truth``).

Nothing heavy is imported here; matplotlib loads only when a plot is made (with the Agg backend).
"""

from __future__ import annotations

import importlib

_LAZY = {"plot_ttc_vs_truth": "harborwatch.viz.plots", "ttc_series": "harborwatch.viz.plots",
         "draw_frame": "harborwatch.viz.draw", "DrawStyle": "harborwatch.viz.draw",
         "ttc_colour": "harborwatch.viz.draw", "track_colour": "harborwatch.viz.draw",
         "format_ttc_label": "harborwatch.viz.draw"}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'harborwatch.viz' has no attribute {name!r}")


__all__ = list(_LAZY)
