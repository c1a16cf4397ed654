"""Evaluation plots.  ``plot_ttc_vs_truth``: predicted against true TTC over time, one colour per colliding
pair, like the paper's Figure 7 (missed estimates are gaps in the predicted line).

Input is the per-frame table of :func:`harborwatch.eval.ttc.match_estimates` (columns ``frame, time,
truth_a, truth_b, truth_ttc, est_ttc``; ``est_ttc`` NaN where missed)::

    from harborwatch.eval.ttc import match_estimates
    table = match_estimates(collisions, truth, mapping)
    plot_ttc_vs_truth(table, "run/ttc_vs_truth.png")
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional, Union

import numpy as np
import pandas as pd

__all__ = ["ttc_series", "plot_ttc_vs_truth"]

_NEEDED = ("frame", "time", "truth_a", "truth_b", "truth_ttc", "est_ttc")


def ttc_series(table: pd.DataFrame) -> dict[tuple[int, int], dict[str, np.ndarray]]:
    """Per truth pair ``(a, b)``: arrays ``time`` (s), ``truth`` and ``estimate`` (s), in frame order, with a
    NaN row inserted wherever frames skip (so that lines break there too); ``estimate`` is NaN where missed.

    >>> t = pd.DataFrame({"frame": [0, 1, 3], "time": [0, .1, .3], "truth_a": 1, "truth_b": 2,
    ...                   "truth_ttc": [.3, .2, 0.], "est_ttc": [.3, np.nan, .1]})
    >>> ttc_series(t)[(1, 2)]["estimate"].tolist()
    [0.3, nan, nan, 0.1]
    """
    missing = [c for c in _NEEDED if c not in table.columns]
    if missing:
        raise ValueError(f"TTC table lacks column(s) {', '.join(missing)}")
    out = {}
    for (a, b), g in table.groupby(["truth_a", "truth_b"], sort=True):
        g = g.sort_values("frame", kind="stable")
        frame = g["frame"].to_numpy(np.int64)
        cols = [g[c].to_numpy(np.float64) for c in ("time", "truth_ttc", "est_ttc")]
        breaks = np.flatnonzero(np.diff(frame) > 1) + 1
        cols = [np.insert(c, breaks, np.nan) for c in cols]
        out[(int(a), int(b))] = {"time": cols[0], "truth": cols[1], "estimate": cols[2]}
    return out


def plot_ttc_vs_truth(table: pd.DataFrame, path: Union[str, Path], title: Optional[str] = None,
                      max_pairs: int = 12) -> Path:
    """Write a PNG of predicted (dashed, dots) and true (solid) TTC against time for each colliding pair.

    ``table`` as described in the module docstring; ``max_pairs`` the most pairs drawn (the ones with the
    most frames), the rest are named in the title.  Returns the path.  An empty table gives a figure saying
    so.  Non-finite values are not drawn.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    series = ttc_series(table)
    keys = sorted(series, key=lambda k: (-int(np.isfinite(series[k]["truth"]).sum()), k))
    shown, hidden = keys[:max_pairs], keys[max_pairs:]
    fig, ax = plt.subplots(figsize=(9, 5))
    cmap = plt.get_cmap("tab10" if len(shown) <= 10 else "tab20")
    for n, key in enumerate(shown):
        s = series[key]
        colour = cmap(n % cmap.N)
        truth = np.where(np.isfinite(s["truth"]), s["truth"], np.nan)
        est = np.where(np.isfinite(s["estimate"]), s["estimate"], np.nan)
        missed = int(np.sum(np.isfinite(truth) & np.isnan(est)))
        ax.plot(s["time"], truth, "-", color=colour, lw=1.6, label=f"ID {key[0]} \u2194 ID {key[1]} truth")
        ax.plot(s["time"], est, "--", color=colour, lw=1.2, marker=".", ms=3,
                label=f"ID {key[0]} \u2194 ID {key[1]} predicted ({missed} missed)")
    if not shown:
        ax.text(0.5, 0.5, "no colliding pairs in the truth", ha="center", va="center", transform=ax.transAxes)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("time to collision (s)")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    head = title or "Predicted and true TTC per collision pair (gaps: missed estimates)"
    if hidden:
        head += f"\n(+{len(hidden)} more pairs not drawn)"
    ax.set_title(head, fontsize=10)
    if shown:
        ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
