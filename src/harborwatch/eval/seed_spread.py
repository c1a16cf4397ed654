"""Table 1 over several seeds: how far each figure moves when only the scene's random draw changes.

One seed's figures are one draw of the simulator (ships, water, wakes, the drone's path and tilt).  On the
flying drone most of the image is water, the camera-motion compensation's error is a random walk through its
keyframes, and the velocity figures move by several times their own size from seed to seed (moving-uav,
truth-noise detections, 2026-12-24: constant-velocity speed error 1.55 % at seed 0, 5.31 % at seed 3).  A claim
about them must say over which seeds it holds.

``python -m harborwatch.eval.table1 --seeds 0-4 --out DIR`` runs :func:`harborwatch.eval.table1.run_table1`
once per seed into ``DIR/seed-S/`` and, after each seed (a run that fails midway keeps the seeds done), writes
``DIR/seeds.json`` and ``DIR/seeds.md``: per preset and seed the figures of :data:`FIGURES`, and over the seeds
their median, mean and worst.  ``--scenarios DIR0`` takes ``DIR0/seed-S/<preset>/scenario`` (an earlier
``--seeds`` run's ``--out``).

Pure functions here (reports in, summary out); the running and the files are table1's.

Example::

    >>> rep = lambda mota, speed: {"presets": {"p": {"mota": mota, "velocity": {"cv_median_speed_error_pct": speed}}}}
    >>> s = summarise_seeds({0: rep(99.0, 1.0), 1: rep(97.0, 3.0)})
    >>> s["p"]["mota"]["worst"], s["p"]["cv_speed_pct"]["median"], s["p"]["cv_speed_pct"]["seeds"]
    (97.0, 2.0, [0, 1])
"""

from __future__ import annotations

import math
import re
from typing import Any, Mapping

import numpy as np

#: (name, where in a preset's table1 report entry, higher is better, label).
FIGURES: tuple[tuple[str, tuple[str, ...], bool, str], ...] = (
    ("mota", ("mota",), True, "MOTA"),
    ("motp", ("motp",), True, "MOTP"),
    ("idsw", ("idsw",), False, "IDSW"),
    ("cv_speed_pct", ("velocity", "cv_median_speed_error_pct"), False, "CV speed error %"),
    ("cv_heading_deg", ("velocity", "cv_median_heading_error_deg"), False, "CV heading error deg"),
    ("cv_velocity_px_s", ("velocity", "cv_median_velocity_error_px_s"), False, "CV velocity error px/s"),
    ("cv_velocity_nees_over_95_pct", ("velocity", "cv_velocity_nees_over_95_pct"), False,
     "CV velocity NEES, % over the 95 % bound"),
    ("cmc_px", ("run", "cmc", "median_px"), False, "CMC error median px"),
    ("fake_velocity_px_s", ("run", "cmc", "median_velocity_px_s"), False, "fake water velocity px/s"),
)


def parse_seeds(text: str) -> list[int]:
    """Seeds from ``"0,1,2"``, ``"0-4"`` or a mix (``"0-2,7"``): distinct, in the order given; ``ValueError``
    on anything else (negative, empty, a range running backwards).

    >>> parse_seeds("0-2,7"), parse_seeds("3")
    ([0, 1, 2, 7], [3])
    """
    out: list[int] = []
    for part in str(text).split(","):
        part = part.strip()
        m = re.fullmatch(r"(\d+)(?:-(\d+))?", part)
        if not m:
            raise ValueError(f"seeds must be whole numbers >= 0 or ranges like 0-4, got {part!r} in {text!r}")
        lo = int(m.group(1))
        hi = int(m.group(2)) if m.group(2) is not None else lo
        if hi < lo:
            raise ValueError(f"seed range {part!r} runs backwards")
        out.extend(s for s in range(lo, hi + 1) if s not in out)
    return out


def _figure(entry: Mapping[str, Any], path: tuple[str, ...]) -> float | None:
    """The number at ``path`` in a preset's report entry; None when absent or not finite."""
    v: Any = entry
    for key in path:
        if not isinstance(v, Mapping) or key not in v:
            return None
        v = v[key]
    try:
        v = float(v)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def summarise_seeds(reports: Mapping[int, Mapping[str, Any]]) -> dict[str, dict[str, dict[str, Any]]]:
    """Per preset and figure (:data:`FIGURES`) over the seeds' table1 ``reports`` (seed -> report):
    ``{"seeds": [...], "values": [...], "median", "mean", "worst", "best"}`` (the worst is the lowest MOTA or
    MOTP, the highest error); ``"combined"``, the presets pooled as table1 pools them (counts added), when
    the reports have it and more than one preset.  A seed whose report lacks a figure (no camera-motion
    compensation, no constant-velocity vessel) is left out of that figure; a figure no seed has is left out."""
    presets: list[str] = []
    for rep in reports.values():
        presets.extend(p for p in rep.get("presets", {}) if p not in presets)
    if len(presets) > 1 and any("combined" in rep for rep in reports.values()):
        presets.append("combined")                 # (one preset alone: its own figures again)

    def entry_of(rep: Mapping[str, Any], preset: str) -> Mapping[str, Any] | None:
        return rep.get("combined") if preset == "combined" else rep.get("presets", {}).get(preset)

    out: dict[str, dict[str, dict[str, Any]]] = {}
    for preset in presets:
        figs: dict[str, dict[str, Any]] = {}
        for name, path, higher_better, _ in FIGURES:
            seeds, vals = [], []
            for seed in sorted(reports):
                entry = entry_of(reports[seed], preset)
                v = None if entry is None else _figure(entry, path)
                if v is not None:
                    seeds.append(int(seed))
                    vals.append(v)
            if not vals:
                continue
            a = np.asarray(vals)
            figs[name] = {"seeds": seeds, "values": vals, "median": float(np.median(a)), "mean": float(a.mean()),
                          "worst": float(a.min() if higher_better else a.max()),
                          "best": float(a.max() if higher_better else a.min())}
        out[preset] = figs
    return out


def _count(x: float) -> str:
    """A count as a whole number, a median between two counts with its half."""
    return str(int(x)) if float(x).is_integer() else f"{x:.1f}"


def seeds_markdown(summary: Mapping[str, Mapping[str, Mapping[str, Any]]], settings: Mapping[str, Any]) -> str:
    """``seeds.md``: per preset a table of the figures seed by seed, then median, mean and worst."""
    lines = [f"Table 1 over seeds {', '.join(str(s) for s in settings.get('seeds', []))} "
             f"(detections: {settings.get('detections', 'n/a')}; camera tilt: {settings.get('cmc_tilt', 'n/a')})."]
    if settings.get("complete") is False:
        lines.append(f"INCOMPLETE run: only seeds {', '.join(str(s) for s in settings.get('seeds_done', []))} done.")
    for preset, figs in summary.items():
        seeds = sorted({s for f in figs.values() for s in f["seeds"]})
        lines += ["", f"**{preset}**", "",
                  "| figure | " + " | ".join(f"seed {s}" for s in seeds) + " | median | mean | worst |",
                  "|---|" + "---|" * (len(seeds) + 3)]
        for name, _, _, label in FIGURES:
            f = figs.get(name)
            if f is None:
                continue
            by_seed = dict(zip(f["seeds"], f["values"]))
            fmt = _count if name == "idsw" else (lambda x: f"{x:.2f}")
            cells = [fmt(by_seed[s]) if s in by_seed else "n/a" for s in seeds]
            lines.append(f"| {label} | " + " | ".join(cells) + f" | {fmt(f['median'])} | {f['mean']:.2f} | "
                         f"{fmt(f['worst'])} |")
    lines += ["", "CV: constant-velocity vessels, tracks at least 1 s old, against the vessels' own motion "
                  "(table1.velocity_errors). Worst: the lowest MOTA / MOTP, the highest error."]
    return "\n".join(lines)


__all__ = ["FIGURES", "parse_seeds", "seeds_markdown", "summarise_seeds"]
