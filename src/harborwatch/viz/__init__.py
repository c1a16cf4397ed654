"""Pictures: frame overlays (``draw``) and evaluation plots (:mod:`.plots`, e.g. ``plot_ttc_vs_truth``).

Nothing heavy is imported here; matplotlib loads only when a plot is made (with the Agg backend).
"""

from __future__ import annotations

from .._lazy import lazy_getattr
_LAZY = {name: (f".{module}", name) for name, module in {
    "plot_ttc_vs_truth": "plots", "ttc_series": "plots",
    "draw_frame": "draw", "DrawStyle": "draw", "ttc_colour": "draw", "track_colour": "draw",
    "format_ttc_label": "draw"}.items()}


__getattr__ = lazy_getattr(__name__, _LAZY, globals())

__all__ = list(_LAZY)
