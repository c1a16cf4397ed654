"""Synthetic constant-velocity vessels for tracker tests (no simulator needed)."""

from __future__ import annotations

import numpy as np
import pandas as pd


def cv_truth(n: int = 6, seconds: float = 4.0, fps: float = 30.0, seed: int = 0, spacing: float = 400.0,
             speed: tuple[float, float] = (20.0, 50.0), classes=("large", "ferry", "tug", "small")) -> pd.DataFrame:
    """Truth rows (columns of truth/objects.csv) for ``n`` vessels in constant-velocity straight motion."""
    rng = np.random.default_rng(seed)
    sizes = {"large": (300, 600), "ferry": (150, 300), "tug": (60, 120), "small": (25, 60)}
    rows = []
    times = np.arange(int(round(seconds * fps))) / fps
    for i in range(n):
        cls = classes[i % len(classes)]
        length = rng.uniform(*sizes[cls])
        beam = length / rng.uniform(3.0, 7.0)
        sp = rng.uniform(*speed)
        h = rng.uniform(-np.pi, np.pi)
        x0, y0 = (i % 4) * spacing * 2 + 500, (i // 4) * spacing * 2 + 500
        vx, vy = sp * np.cos(h), sp * np.sin(h)
        ang = (h + np.pi / 2) % np.pi - np.pi / 2
        for f, t in enumerate(times):
            rows.append({"frame": f, "time": float(t), "id": i + 1, "class": cls, "cx": x0 + vx * t,
                         "cy": y0 + vy * t, "length": length, "beam": beam, "angle": ang, "vx": vx, "vy": vy,
                         "visibility": 1.0})
    return pd.DataFrame(rows)


def match_to_truth(tracks, truth_frame: pd.DataFrame, min_iou: float = 0.5) -> list[tuple[int, int]]:
    """(row in tracks, row in truth_frame) pairs of the best rotated-IoU match above ``min_iou``."""
    from harborwatch.geometry import rotated_iou

    if len(tracks) == 0 or len(truth_frame) == 0:
        return []
    iou = rotated_iou(tracks.boxes, truth_frame[["cx", "cy", "length", "beam", "angle"]].to_numpy(float))
    j = iou.argmax(axis=1)
    return [(i, int(j[i])) for i in range(len(tracks)) if iou[i, j[i]] >= min_iou]
