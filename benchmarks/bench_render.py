"""Renderer speed alone: median ms per 1280x720 frame on ONE core (cv2.setNumThreads(1)), default options
(noise, gust blur, glint, wakes, shadows, occluders on).

Scenes: the busy presets from ``harborwatch.sim.scenarios`` plus a dense random port (20 moving vessels) and a
fine-scale marina.  Target: <= 20 ms per frame, leaving room for truth within 33 ms (30 fps).  Also reports
the one-off ``Renderer.__init__`` cost (static canvas, vessel textures, tiles).
"""

from __future__ import annotations

import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import cv2  # noqa: E402

from harness import median_ms, row  # noqa: E402

from harborwatch.sim.render import Renderer  # noqa: E402
from harborwatch.sim.scenarios import build_scenario  # noqa: E402

TARGET_MS = 20.0


def cycling_render(r: Renderer, times, frames: int, after=None):
    """A no-argument callable for ``median_ms``: each call renders the next of the first ``max(frames, 2)``
    frame times (s) of ``times`` with renderer ``r`` (cycling), so no call redraws the frame before it.
    ``after(t, frame)``, if given, is called on each rendered frame and its result returned instead."""
    times = times[: max(frames, 2)]
    state = {"k": 0}

    def one():
        k = state["k"] % len(times)
        state["k"] += 1
        f = r.render(float(times[k]), k)
        return f if after is None else after(float(times[k]), f)

    return one


def _scene_rows(label: str, preset: str, seed: int, frames: int, **options) -> list[dict]:
    sc = build_scenario(preset, seed=seed, **options)
    t0 = time.perf_counter()
    r = Renderer(sc.world, sc.camera, seed=seed)
    init_ms = (time.perf_counter() - t0) * 1e3
    ms = median_ms(cycling_render(r, sc.times, frames), repeat=7 if frames > 10 else 5, number=3)
    note = f"{len(sc.world.vessels)} vessels, {sc.world.harbor.style}, gsd {sc.camera.gsd(0.0):.2f} m/px"
    return [row(f"render {label}", ms, TARGET_MS, n=len(sc.world.vessels), note=note),
            row(f"init {label}", init_ms, None, n=len(sc.world.vessels), note="one-off: canvas, textures, tiles")]


def run(quick: bool) -> list[dict]:
    cv2.setNumThreads(1)
    frames = 6 if quick else 30
    rows = []
    rows += _scene_rows("static-1 (busy port)", "static-1", 0, frames)
    rows += _scene_rows("random port, 20 moving", "random", 1, frames, vessels=20, harbor="port")
    if not quick:
        rows += _scene_rows("moving-uav", "moving-uav", 0, frames)
        rows += _scene_rows("occlusion", "occlusion", 0, frames)
        rows += _scene_rows("marina gsd 0.08", "random", 2, frames, harbor="marina", gsd=0.08)
    return rows
