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
    pipe = Pipeline(detector=det, tracker=Tracker(min_score=0.5), ttc_method="exact")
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


if __name__ == "__main__":
    import sys

    for r in run("--quick" in sys.argv):
        print(f"{r['name']:<45} {r['median_ms']:9.3f} ms  {r['note']}")
