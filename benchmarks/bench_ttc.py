"""TTC benchmarks: exact for all pairs, corner (if present), uncertainty, turning, and growth with N.

Scene: N vessels in a square harbour of side 300 sqrt(N) px (constant density), lengths 20-250 px,
beams 15-30 % of the length, heading = box angle, speeds 0-15 px/s, no horizon unless stated.
    python benchmarks/run.py ttc [--quick]
"""

from __future__ import annotations

import numpy as np

from harness import median_ms, row

from harborwatch.ttc import ttc_matrix
from harborwatch.ttc.exact import candidate_pairs


def scene(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    side = 300.0 * np.sqrt(n)
    length = rng.uniform(20, 250, n)
    heading = rng.uniform(-np.pi, np.pi, n)
    boxes = np.column_stack([rng.uniform(0, side, (n, 2)), length, length * rng.uniform(0.15, 0.3, n), heading])
    speed = rng.uniform(0, 15, n)
    vel = np.column_stack([np.cos(heading), np.sin(heading)]) * speed[:, None]
    return boxes, vel


def _counts(boxes, vel, horizon=np.inf) -> str:
    i, _ = candidate_pairs(boxes[:, :2], 0.5 * np.hypot(boxes[:, 2], boxes[:, 3]), vel, horizon)
    t = ttc_matrix(boxes, vel, horizon_s=horizon)
    n = len(boxes)
    return f"{n * (n - 1) // 2} pairs, {len(i)} after pruning, {int(np.isfinite(t).sum() // 2)} contacts"


def run(quick: bool = False) -> list[dict]:
    rows = []
    repeat = 5 if quick else 15
    boxes, vel = scene(200)
    rows.append(row("exact 200 vessels", median_ms(lambda: ttc_matrix(boxes, vel), repeat=repeat), 2.0, 200,
                    _counts(boxes, vel)))
    rows.append(row("exact 200 vessels, horizon 60 s",
                    median_ms(lambda: ttc_matrix(boxes, vel, horizon_s=60.0), repeat=repeat), 2.0, 200,
                    _counts(boxes, vel, 60.0)))
    rows.append(row("exact 200 vessels + details",
                    median_ms(lambda: ttc_matrix(boxes, vel, return_details=True), repeat=repeat), None, 200,
                    "contact point, corner and side"))
    from harborwatch.ttc import ttc_polygons

    ang = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    unit = np.column_stack([np.cos(ang), np.sin(ang)])
    hulls = [box[:2] + (unit * [box[2] / 2, box[3] / 2]) @ np.array(
        [[np.cos(box[4]), np.sin(box[4])], [-np.sin(box[4]), np.cos(box[4])]]) for box in boxes]
    rows.append(row("exact 200 hulls of 16 vertices", median_ms(lambda: ttc_polygons(hulls, vel), repeat=repeat),
                    None, 200, "ttc_polygons (elliptical hulls)"))
    try:
        from harborwatch.ttc.corner import ttc_matrix_corner  # noqa: F401

        rows.append(row("corner 200 vessels", median_ms(lambda: ttc_matrix(boxes, vel, method="corner"),
                                                        repeat=repeat), 10.0, 200, "the paper's method"))
    except ImportError as exc:
        rows.append(row("corner 200 vessels", float("nan"), 10.0, 200, f"MISSING: {exc}"))

    try:
        from harborwatch.ttc.uncertainty import ttc_interval

        cov = np.tile(0.5 * np.eye(2), (200, 1, 1))
        pairs = np.column_stack([np.arange(100), np.arange(100, 200)])
        rows.append(row("uncertainty 100 pairs", median_ms(lambda: ttc_interval(boxes, vel, cov, pairs=pairs),
                                                           repeat=repeat), 5.0, 100, "64 antithetic samples per pair"))
        state = np.zeros((200, 4, 4))
        state[:, :2, :2], state[:, 2:, 2:] = 2.0 * np.eye(2), cov
        rows.append(row("uncertainty 100 pairs, centres too",
                        median_ms(lambda: ttc_interval(boxes, vel, None, pairs=pairs, state_covariances=state),
                                  repeat=repeat), 5.0, 100, "4-D samples"))
        shape = np.tile([1.0, 0.5, 0.01], (200, 1))
        rows.append(row("uncertainty 100 pairs, centres and shapes",
                        median_ms(lambda: ttc_interval(boxes, vel, None, pairs=pairs, state_covariances=state,
                                                       shape_stds=shape), repeat=repeat), 5.0, 100,
                        "4-D samples, boxes resized and turned per sample: what the pipeline runs"))
        from harborwatch.pipeline import to_ground
        from harborwatch.track.motion import tilt_rectifier

        G = tilt_rectifier(1280, 720, 70.0, np.radians(8.0), np.radians(-4.0))
        rows.append(row("tilted camera: 200 tracks into the ground frame",
                        median_ms(lambda: to_ground(G, boxes, vel, vel, cov, state, shape, hulls), repeat=repeat),
                        None, 200, "pipeline.to_ground: boxes, velocities, covariances, 16-vertex hulls "
                                   "(per frame, with a given tilt)"))
    except ImportError as exc:
        rows.append(row("uncertainty 100 pairs", float("nan"), 5.0, 100, f"MISSING: {exc}"))

    try:
        from harborwatch.ttc.turning import ttc_turning

        rates = np.random.default_rng(1).uniform(-0.02, 0.02, 200)
        rows.append(row("turning 200 vessels, horizon 60 s",
                        median_ms(lambda: ttc_turning(boxes, vel, rates, horizon_s=60.0), repeat=3, number=1),
                        None, 200, "bracketed root search on the separating distance"))
    except ImportError as exc:
        rows.append(row("turning 200 vessels", float("nan"), None, 200, f"MISSING: {exc}"))

    sizes = (10, 50, 200) if quick else (10, 50, 200, 1000)
    for n in sizes:
        b, v = scene(n, seed=n)
        rows.append(row(f"exact growth {n} vessels", median_ms(lambda: ttc_matrix(b, v), repeat=repeat), None, n,
                        _counts(b, v)))
    return rows
