"""Frame-overlay benchmark: draw_frame on a 1280x720 frame with 20 tracks (with hulls and headings), 20
detections with cropped masks, and 10 collision pairs; and the same with box fills only.

    python benchmarks/run.py draw [--quick]
    python benchmarks/bench_draw.py --png /tmp/bench_draw.png     # also writes the benchmark scene
"""

from __future__ import annotations

import sys

import cv2
import numpy as np

from harness import median_ms, row

import harborwatch as hw
from harborwatch.geometry import box_corners
from harborwatch.viz.draw import draw_frame


def scene(n: int = 20, pairs: int = 10, seed: int = 0, w: int = 1280, h: int = 720):
    """(image, detections, tracks, collisions): n vessels 30-220 px long scattered over a textured frame."""
    rng = np.random.default_rng(seed)
    image = cv2.GaussianBlur(rng.integers(20, 90, (h, w, 3), dtype=np.uint8), (0, 0), 3)
    length = rng.uniform(30, 220, n)
    boxes = np.column_stack([rng.uniform(60, w - 60, n), rng.uniform(60, h - 60, n), length,
                             length * rng.uniform(0.15, 0.3, n), rng.uniform(-np.pi / 2, np.pi / 2, n)])
    heading = boxes[:, 4] + np.where(rng.random(n) < 0.5, 0.0, np.pi)
    vel = np.column_stack([np.cos(heading), np.sin(heading)]) * rng.uniform(2, 30, (n, 1))
    corners = box_corners(boxes)
    masks, origins = [], []
    for c in corners:
        x0, y0 = np.floor(c.min(axis=0)).astype(int)
        x1, y1 = np.ceil(c.max(axis=0)).astype(int) + 1
        m = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.fillPoly(m, [np.rint(c - (x0, y0)).astype(np.int32)], 1)
        masks.append(m.astype(bool))
        origins.append((x0, y0))
    ids = np.arange(1, n + 1)
    det = hw.Detections(boxes=boxes, scores=rng.uniform(0.5, 1, n), classes=rng.integers(0, 4, n), masks=masks,
                        mask_origins=np.array(origins))
    trk = hw.Tracks(ids=ids, boxes=boxes, velocities=vel, classes=det.classes, headings=heading,
                    hulls=list(corners), status=["confirmed"] * n)
    pi = rng.choice(n, size=(pairs, 2), replace=True)
    pi = pi[pi[:, 0] != pi[:, 1]]
    pr = np.sort(ids[pi], axis=1)
    ttc = rng.uniform(0, 60, len(pr))
    contact = 0.5 * (boxes[pi[:, 0], :2] + boxes[pi[:, 1], :2]) + rng.normal(0, 10, (len(pr), 2))
    col = hw.Collisions(pairs=pr, ttc=ttc, ttc_low=ttc * 0.9, ttc_high=ttc * 1.1, dcpa=rng.uniform(0, 20, len(pr)),
                        contact=contact)
    return image, det, trk, col


def run(quick: bool = False) -> list[dict]:
    repeat = 5 if quick else 15
    image, det, trk, col = scene()
    info = {"fps": 29.97, "method": "exact"}
    no_mask = hw.Tracks(ids=trk.ids, boxes=trk.boxes, velocities=trk.velocities, classes=trk.classes,
                        headings=trk.headings)
    rows = [
        row("draw 1280x720, 20 tracks + masks, 10 pairs",
            median_ms(lambda: draw_frame(image, detections=det, tracks=trk, collisions=col, time_s=1.0, gsd=0.2,
                                         info=info), repeat=repeat), 5.0, 20, "detection masks matched to tracks"),
        row("draw 1280x720, 20 tracks (box fills), 10 pairs",
            median_ms(lambda: draw_frame(image, tracks=no_mask, collisions=col, time_s=1.0, info=info),
                      repeat=repeat), 5.0, 20, "no masks or hulls"),
        row("copy of the frame alone", median_ms(lambda: image.copy(), repeat=repeat), None, 1, "lower bound"),
    ]
    return rows


if __name__ == "__main__":
    if "--png" in sys.argv:
        image, det, trk, col = scene()
        out = draw_frame(image, detections=det, tracks=trk, collisions=col, time_s=1.0, gsd=0.2)
        cv2.imwrite(sys.argv[sys.argv.index("--png") + 1], out)
    for r in run(quick="--quick" in sys.argv):
        print(f"{r['name']:<50} {r['median_ms']:8.3f} ms  (target {r['target_ms']})  {r['note']}")
