"""Frame-overlay benchmark: draw_frame on a 1280x720 frame with 20 tracks (with hulls and headings), 20
detections with cropped masks, and 10 collision pairs; the same with box fills only; and a rendered
all-vs-all simulator frame with truth-based tracks and exact-TTC collisions.

    python benchmarks/run.py draw [--quick]
    python benchmarks/bench_draw.py --png /tmp/bench_draw.png              # also writes the random scene
    python benchmarks/bench_draw.py --sim /tmp/sim.png [--t 2.0] [--seed 0]   # a simulator frame, annotated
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


def sim_scene(t: float = 2.0, seed: int = 0, preset: str = "all-vs-all", horizon_s: float = 60.0):
    """(image, tracks, collisions, gsd) of a rendered simulator frame at ``t`` s: tracks are the truth boxes,
    velocities (px/s), classes, headings and hulls; collisions the exact TTC of those boxes with a
    5-95 % interval from a 0.3 px²/s² velocity covariance, contact points, and DCPA in metres."""
    from harborwatch.sim import build_scenario
    from harborwatch.sim.hulls import KIND_CLASS
    from harborwatch.sim.render import Renderer
    from harborwatch.sim.truth import box_velocities, projected_boxes, projected_outlines
    from harborwatch.ttc import cpa, ttc_interval, ttc_matrix

    sc = build_scenario(preset, seed=seed)
    image = Renderer(sc.world, sc.camera, seed=seed).render(t, int(round(t * sc.fps))).image
    outlines = projected_outlines(sc.world, sc.camera, t)
    boxes = projected_boxes(sc.world, sc.camera, t)
    vel = box_velocities(sc.world, sc.camera, t, boxes=boxes, outlines=outlines)
    ids = np.array([v.id for v in sc.world.vessels])
    classes = np.array([hw.CLASSES.index(KIND_CLASS[v.kind]) for v in sc.world.vessels])
    with np.errstate(invalid="ignore"):
        moving = np.hypot(vel[:, 0], vel[:, 1]) > 0.5
    headings = np.where(moving, np.arctan2(vel[:, 1], vel[:, 0]), np.nan)
    hulls = [cv2.convexHull(o.astype(np.float32)).reshape(-1, 2).astype(float) if np.isfinite(o).all()
             else None for o in outlines]
    tracks = hw.Tracks(ids=ids, boxes=boxes, velocities=vel, classes=classes, headings=headings, hulls=hulls,
                       status=["confirmed"] * len(ids))
    res = ttc_matrix(boxes, vel, return_details=True, horizon_s=horizon_s)
    i, j = np.nonzero(np.triu(np.isfinite(res.ttc), 1))
    gsd = float(sc.camera.gsd(t))
    cov = np.tile(np.eye(2) * 0.3, (len(ids), 1, 1))
    low, high, prob = ttc_interval(boxes, vel, cov, pairs=np.column_stack([i, j]), horizon_s=horizon_s)
    _, dcpa = cpa(boxes[:, :2], vel)
    coll = hw.Collisions(pairs=np.column_stack([ids[i], ids[j]]), ttc=res.ttc[i, j], ttc_low=low, ttc_high=high,
                         dcpa=dcpa[i, j] * gsd, contact=res.contact[i, j], probability=prob)
    return image, tracks, coll, gsd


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
    ]
    simg, strk, scol, gsd = sim_scene(2.0)
    rows += [
        row("draw all-vs-all sim frame (truth tracks)",
            median_ms(lambda: draw_frame(simg, tracks=strk, collisions=scol, time_s=2.0, gsd=gsd, info=info),
                      repeat=repeat), 5.0, len(strk), f"{len(scol)} pairs, hull fills"),
        row("copy of the frame alone", median_ms(lambda: image.copy(), repeat=repeat), None, 1, "lower bound"),
    ]
    return rows


def _arg(name: str, default):
    return type(default)(sys.argv[sys.argv.index(name) + 1]) if name in sys.argv else default


if __name__ == "__main__":
    if "--sim" in sys.argv:
        t_s = _arg("--t", 2.0)
        simg, strk, scol, gsd = sim_scene(t_s, seed=_arg("--seed", 0))
        out = draw_frame(simg, tracks=strk, collisions=scol, time_s=t_s, gsd=gsd,
                         info={"method": scol.method, "source": "all-vs-all truth"})
        cv2.imwrite(_arg("--sim", "/tmp/harborwatch_sim.png"), out)
        print("wrote", _arg("--sim", ""))
        sys.exit(0)
    if "--png" in sys.argv:
        image, det, trk, col = scene()
        out = draw_frame(image, detections=det, tracks=trk, collisions=col, time_s=1.0, gsd=0.2)
        cv2.imwrite(sys.argv[sys.argv.index("--png") + 1], out)
    for r in run(quick="--quick" in sys.argv):
        print(f"{r['name']:<50} {r['median_ms']:8.3f} ms  (target {r['target_ms']})  {r['note']}")
