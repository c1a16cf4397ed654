"""Speed of the paper's corner TTC method (``harborwatch.ttc.corner.ttc_matrix_corner``).

Target (issue): 200 vessels (19,900 pairs) under 10 ms, median.  Also the growth from 10 to 1000 vessels
(the work is all-pairs, so ~N²), the details variant, the kernel on all pairs without the bounding-circle
pruning (the worst case, every pair close), and ``exact`` on the same scene for comparison.
Scene: vessels 20-120 px long, aspect 3-6, in a 2000 x 2000 px basin, heading along their velocity
(1-8 px/s), 10 % at rest — a crowded harbour seen from a drone.

    python benchmarks/run.py corner [--quick]
"""

from __future__ import annotations

import numpy as np

from harness import median_ms, row
from harborwatch.ttc.corner import ttc_matrix_corner
from harborwatch.ttc.exact import ttc_exact


def scene(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``n`` vessels: boxes (n, 5) px and velocities (n, 2) px/s, deterministic given ``seed``."""
    rng = np.random.default_rng(seed)
    th = rng.uniform(-np.pi, np.pi, n)
    length = rng.uniform(20, 120, n)
    boxes = np.column_stack([rng.uniform(0, 2000, (n, 2)), length, length / rng.uniform(3, 6, n),
                             (th + np.pi / 2) % np.pi - np.pi / 2])
    speed = np.where(rng.random(n) < 0.1, 0.0, rng.uniform(1, 8, n))
    return boxes, speed[:, None] * np.column_stack([np.cos(th), np.sin(th)])


def run(quick: bool) -> list[dict]:
    rows = []
    b, v = scene(200)
    rows.append(row("corner 200 vessels", median_ms(lambda: ttc_matrix_corner(b, v), repeat=15), target=10.0,
                    n=200, note="19,900 pairs"))
    rows.append(row("corner 200 vessels, no pruning", median_ms(lambda: ttc_matrix_corner(b, v, prune=False),
                                                            repeat=15), target=10.0, n=200,
                    note="all 19,900 pairs through the kernel (worst case)"))
    rows.append(row("corner 200 vessels, details", median_ms(lambda: ttc_matrix_corner(b, v, True), repeat=5),
                    n=200, note="TTCResult"))
    rows.append(row("exact 200 vessels (same scene)", median_ms(lambda: ttc_exact(b, v), repeat=15), n=200,
                    note="for comparison"))
    sizes = (10, 50, 200, 500) if quick else (10, 30, 100, 200, 300, 500, 1000)
    prev = None
    for n in sizes:
        b, v = scene(n, seed=n)
        ms = median_ms(lambda: ttc_matrix_corner(b, v), repeat=3 if n >= 500 else 7)
        growth = "" if prev is None else f"x{ms / prev[1]:.1f} for x{(n * (n - 1)) / (prev[0] * (prev[0] - 1)):.1f} pairs"
        rows.append(row(f"corner growth N={n}", ms, n=n, note=growth))
        prev = (n, ms)
    return rows


if __name__ == "__main__":
    for r in run(quick=False):
        print(r)
