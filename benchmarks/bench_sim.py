"""Simulator speed: render + exact truth per frame at 1280x720 on ONE core (cv2.setNumThreads(1)).

Target (issue 2): >= 30 fps, i.e. <= 33.3 ms per frame for the renderer plus the per-frame truth (projected
min-area boxes, box-centre velocities, visibility, visible boxes).  The pairwise contact times are computed
once per scenario and reported separately.  Renderer defaults (noise, blur, wakes, glint, occluders on).
"""

from __future__ import annotations

import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import cv2  # noqa: E402

from bench_render import cycling_render  # noqa: E402
from harness import median_ms, row  # noqa: E402

from harborwatch.sim.export import frame_truth  # noqa: E402
from harborwatch.sim.render import Renderer  # noqa: E402
from harborwatch.sim.scenarios import build_scenario  # noqa: E402
from harborwatch.sim.truth import pair_contacts  # noqa: E402

TARGET_MS = 1000.0 / 30


def _frame_cost(preset: str, seed: int, frames: int) -> tuple[float, float, float, int]:
    sc = build_scenario(preset, seed=seed)
    r = Renderer(sc.world, sc.camera, seed=seed)
    times = sc.times[: max(frames, 2)]
    last = r.render(float(times[0]), 0)

    def truth_only():
        return frame_truth(sc, float(times[1]), last.labels)

    render_only = cycling_render(r, times, frames)
    both = cycling_render(r, times, frames, after=lambda t, f: frame_truth(sc, t, f.labels))

    rep = 5 if frames <= 10 else 9
    return (median_ms(both, repeat=rep, number=3), median_ms(render_only, repeat=rep, number=3),
            median_ms(truth_only, repeat=rep, number=3), len(sc.world.vessels))


def run(quick: bool) -> list[dict]:
    cv2.setNumThreads(1)
    rows = []
    frames = 6 if quick else 30
    presets = [("all-vs-all", 0), ("moving-uav", 0)] + ([] if quick else [("static-1", 0), ("occlusion", 0)])
    for preset, seed in presets:
        both, render, truth, n = _frame_cost(preset, seed, frames)
        note = f"1280x720, 1 thread; render {render:.1f} ms + truth {truth:.1f} ms; {1000 / both:.1f} fps"
        rows.append(row(f"sim frame {preset}", both, TARGET_MS, n, note))
    sc = build_scenario("all-vs-all", seed=0)
    t0 = time.perf_counter()
    contacts = pair_contacts(sc.world.vessels, 0.0, sc.world.duration)
    ms = (time.perf_counter() - t0) * 1e3
    rows.append(row("sim contacts all-vs-all (once)", ms, None, 21, f"{len(contacts)} pairs touch, 21 pairs"))
    return rows
