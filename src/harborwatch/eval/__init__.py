"""Evaluation against simulator truth: MOT metrics (:mod:`.mot`) and TTC errors (:mod:`.ttc`).

``evaluate(run_dir, truth_dir)`` returns the ``report.json`` dict of DESIGN.md::

    {"mot": {"mota", "motp", "idf1", "hota", "tp", "fp", "fn", "idsw", "gt", ...},   # percentages, counts
     "ttc": {"pairs": [...], "worst_mean_abs_error", "total_missed", ...} or null,  # harborwatch.eval.ttc
     "warnings": [...]}                                   # only when something was not evaluated

The TTC part maps each run track to its truth vessel frame by frame with the MOT matching
(:attr:`MotResult.mapping`: IoU >= 0.5, also on vessels less than half visible).

Usage, on the folders ``make demo`` writes::

    import harborwatch as hw
    report = hw.evaluate("runs/demo", "runs/demo/scenario")
    report["mot"]["mota"]
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Union

from .mot import MotResult, mot_metrics, mot_metrics_dirs, pool, public_summary

PathLike = Union[str, Path]


def _truth_folder(truth_dir: Path) -> Path:
    return truth_dir / "truth" if (truth_dir / "truth").is_dir() else truth_dir


def _ttc_section(run_dir: Path, truth_dir: Path, result: MotResult):
    """The "ttc" part (:func:`harborwatch.eval.ttc.evaluate_ttc`) with our per-frame track -> truth mapping.

    Returns ``(section or None, warning or None)``: None with a warning when ``collisions.csv`` or
    ``truth/ttc.csv`` does not exist; malformed files raise.
    """
    from .ttc import evaluate_ttc

    collisions, truth = run_dir / "collisions.csv", _truth_folder(truth_dir) / "ttc.csv"
    for path in (collisions, truth):
        if not path.is_file():
            return None, f"no TTC evaluation: {path} not found"
    return evaluate_ttc(collisions, truth, mapping=result.mapping), None


def evaluate(run_dir: PathLike, truth_dir: PathLike, write: bool = False) -> dict:
    """The report.json dict for a run directory against a scenario (or its ``truth/``) directory.

    ``run_dir`` holds ``tracks.csv`` (and ``collisions.csv`` for the TTC part); ``truth_dir`` holds
    ``truth/objects.csv`` (and ``truth/ttc.csv``).  With ``write=True`` the report is also written to
    ``run_dir/report.json``.  Missing or malformed files raise one-line ``FileNotFoundError``/``ValueError``.
    """
    run_dir, truth_dir = Path(run_dir), Path(truth_dir)
    result = mot_metrics_dirs(run_dir, truth_dir)
    report: dict = {"mot": result.table_row()}
    ttc, warning = _ttc_section(run_dir, truth_dir, result)
    report["ttc"] = ttc
    if warning:
        report["warnings"] = [warning]
    if write:
        (run_dir / "report.json").write_text(json.dumps(report, indent=1, default=float))
    return report


__all__ = ["MotResult", "evaluate", "mot_metrics", "mot_metrics_dirs", "pool", "public_summary"]
