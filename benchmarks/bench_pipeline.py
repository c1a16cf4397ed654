"""End-to-end speed of the pipeline (read -> detect -> track -> TTC -> draw -> write) on the demo scenario.

Scenario: ``all-vs-all`` seed 0, the ``harborwatch demo`` scene (1280 x 720, 30 fps, 300 frames, seven
vessels; ``--quick``: 90 frames), simulated once into a temporary folder.  Detector: the truth-noise
stand-in (simulated from ground truth; there is no learned detector yet), so ``detect`` is a lookup and the
figures are those of everything around a detector.  Each configuration is one :func:`harborwatch.pipeline.
run_folder` (tracker ``min_score=0.5`` as the CLI; camera-motion compensation on, as the CLI): with and
without writing ``annotated.mp4``, with boxes-only detections and with mask-like hulls (exact TTC on
polygons).  Rows per configuration: the per-stage median ms per frame from ``summary.json``
(``stage_ms_median``: read, detect, track, ttc, draw, write, total) and one ``end-to-end`` row whose
``median_ms`` is the wall time per frame (1000 / fps) with the frames per second in its note.  One run per
configuration: the stage figures are already medians over the frames.

    python benchmarks/run.py pipeline [--quick]
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from harness import row
from harborwatch.pipeline import Pipeline, TruthNoiseDetector, run_folder
from harborwatch.sim import simulate
from harborwatch.track import Tracker

STAGES = ("read", "detect", "track", "ttc", "draw", "write", "total")


def _one(scenario: Path, out: Path, video: bool, hulls: bool) -> dict:
    det = TruthNoiseDetector(scenario, seed=0, hulls=hulls)
    pipe = Pipeline(detector=det, tracker=Tracker(min_score=0.5, **det.tracker_params), ttc_method="exact")
    return run_folder(pipe, scenario, out, video=video, progress=False)


def run(quick: bool = False) -> list[dict]:
    frames = 90 if quick else 300
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_pipeline_") as tmp:
        scenario = simulate("all-vs-all", Path(tmp) / "scenario", seed=0, frames=frames, progress=False)
        for video in (False, True):
            for hulls in (False, True):
                tag = f"{'hulls' if hulls else 'boxes'}, {'video' if video else 'no video'}"
                s = _one(scenario, Path(tmp) / f"run_{int(video)}{int(hulls)}", video, hulls)
                med = s.get("stage_ms_median", {})
                for k in STAGES:
                    if med.get(k) is not None:
                        rows.append(row(f"pipeline {k} ({tag})", med[k], None, frames, "median ms/frame"))
                fps = s.get("fps") or 0.0
                rows.append(row(f"pipeline end-to-end ({tag})", 1e3 / fps if fps else float("nan"), None, frames,
                                f"{fps:.1f} frames/s, {s.get('collision_rows', 0)} collision rows"))
    return rows




# ----------------------------------------------------------------------------------- TTC accuracy table
# Not a timing: ``python benchmarks/bench_pipeline.py --ttc-table [--seeds 0,1,2,3,4]`` simulates all-vs-all
# at each seed (1280 x 720, 30 fps, 300 frames), runs the pipeline (truth-noise detector seed 0, tracker
# min_score 0.5 as the CLI, no video) in several configurations, and prints per colliding pair the mean
# |error| (mean over seeds, +- the within-run std of the error averaged over seeds) and missed/total frames,
# against the true hull contact (``ttc``) and the true box contact (``ttc_box``), then how often the 5-95 %
# interval held the true hull contact (estimates pooled over seeds).

TABLE_CONFIGS = {
    "exact, boxes, no age rule": dict(method="exact", hulls=False, min_track_age_s=0.0),
    "exact, boxes, age 0.5 s": dict(method="exact", hulls=False, min_track_age_s=0.5),
    "exact, hulls, no age rule": dict(method="exact", hulls=True, min_track_age_s=0.0),
    "exact, hulls, age 0.5 s": dict(method="exact", hulls=True, min_track_age_s=0.5),
    "corner, no age rule": dict(method="corner", hulls=False, min_track_age_s=0.0),
    "corner, age 0.5 s": dict(method="corner", hulls=False, min_track_age_s=0.5),
}


def ttc_table(seeds=(0, 1, 2, 3, 4), configs=None) -> dict:
    """{config: {column: {pair: (mean_abs, mean_std, missed, frames, held, with_interval)}}} over ``seeds``
    (see above; ``held`` of ``with_interval`` estimates had the truth inside their 5-95 % interval)."""
    import numpy as np

    from harborwatch.eval import mot_metrics_dirs
    from harborwatch.eval.ttc import evaluate_ttc

    configs = configs or TABLE_CONFIGS
    acc: dict = {}
    with tempfile.TemporaryDirectory(prefix="ttc_table_") as tmp:
        for seed in seeds:
            scenario = simulate("all-vs-all", Path(tmp) / f"sc{seed}", seed=seed, progress=False)
            for name, cfg in configs.items():
                out = Path(tmp) / f"run{seed}_{len(acc.get(name, {}))}_{abs(hash(name))}"
                det = TruthNoiseDetector(scenario, seed=0, hulls=cfg["hulls"])
                pipe = Pipeline(detector=det, tracker=Tracker(min_score=0.5, **det.tracker_params), ttc_method=cfg["method"],
                                min_track_age_s=cfg["min_track_age_s"])
                run_folder(pipe, scenario, out, video=False, progress=False)
                mapping = mot_metrics_dirs(out, scenario).mapping
                for column in ("ttc", "ttc_box"):
                    rep = evaluate_ttc(out / "collisions.csv", scenario / "truth" / "ttc.csv", mapping=mapping,
                                       truth_column=column)
                    for p in rep["pairs"]:
                        key = f"{p['truth_a']}-{p['truth_b']}"
                        cov, k = p.get("interval_coverage"), p.get("interval_frames") or 0
                        acc.setdefault(name, {}).setdefault(column, {}).setdefault(key, []).append(
                            (p["mean_abs_error"], p["std_error"], p["missed"], p["frames"],
                             0.0 if cov is None else cov * k, k if cov is not None else 0))
    table: dict = {}
    for name, cols in acc.items():
        for column, pairs in cols.items():
            for key, rows in pairs.items():
                m = [r[0] for r in rows if r[0] is not None]
                s = [r[1] for r in rows if r[1] is not None]
                table.setdefault(name, {}).setdefault(column, {})[key] = (
                    float(np.mean(m)) if m else None, float(np.mean(s)) if s else None,
                    int(sum(r[2] for r in rows)), int(sum(r[3] for r in rows)),
                    float(sum(r[4] for r in rows)), int(sum(r[5] for r in rows)))
    return table


def _print_table(table: dict) -> None:
    for column in ("ttc", "ttc_box"):
        pairs = sorted({k for cols in table.values() for k in cols.get(column, {})})
        print(f"\nvs {column}: mean |error| +- std of the error (s), missed/total")
        print(f"{'configuration':<28}" + "".join(f"{p:>26}" for p in pairs))
        for name, cols in table.items():
            cells = []
            for p in pairs:
                m, s, missed, n = cols[column][p][:4]
                cells.append(f"{m:.3f} +- {s:.3f} {missed:>4}/{n:<5}" if m is not None else f"- {missed}/{n}")
            print(f"{name:<28}" + "".join(f"{c:>26}" for c in cells))
    pairs = sorted({k for cols in table.values() for k in cols.get("ttc", {})})
    print("\nthe 5-95 % interval holds the true hull contact: share of the estimates")
    print(f"{'configuration':<28}" + "".join(f"{p:>10}" for p in pairs) + f"{'all':>10}")
    for name, cols in table.items():
        rows = [cols["ttc"][p] for p in pairs]
        cells = [f"{100 * r[4] / r[5]:.0f} %" if r[5] else "-" for r in rows]
        held, n = sum(r[4] for r in rows), sum(r[5] for r in rows)
        print(f"{name:<28}" + "".join(f"{c:>10}" for c in cells) + f"{(f'{100 * held / n:.0f} %' if n else '-'):>10}")


if __name__ == "__main__":
    import sys

    if "--ttc-table" in sys.argv:
        seeds = (0, 1, 2, 3, 4)
        if "--seeds" in sys.argv:
            seeds = tuple(int(x) for x in sys.argv[sys.argv.index("--seeds") + 1].split(","))
        _print_table(ttc_table(seeds))
    else:
        for r in run("--quick" in sys.argv):
            print(f"{r['name']:<45} {r['median_ms']:9.3f} ms  {r['note']}")
