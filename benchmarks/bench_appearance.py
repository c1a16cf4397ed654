"""Appearance descriptor speed: crop extraction and ONNX Runtime inference for one frame's detections.

Target (the issues): the descriptor of 20 detections in <= 5 ms on 2 threads.
"""

from __future__ import annotations

import numpy as np

from harness import median_ms, row

from harborwatch.track.appearance import DEFAULT_MODEL, AppearanceEncoder, extract_crops


def _frame(n: int, rng: np.random.Generator, h: int = 1080, w: int = 1920):
    img = rng.integers(0, 255, (h, w, 3), dtype=np.uint8)
    length = rng.uniform(20, 250, n)
    boxes = np.column_stack([rng.uniform(0, w, n), rng.uniform(0, h, n), length,
                             length * rng.uniform(0.15, 0.35, n), rng.uniform(-np.pi / 2, np.pi / 2, n)])
    return img, boxes


def run(quick: bool) -> list[dict]:
    rng = np.random.default_rng(0)
    repeat = 5 if quick else 15
    img, boxes = _frame(20, rng)
    rows = [row("crop extraction, 20 boxes, 1080p", median_ms(lambda: extract_crops(img, boxes), repeat=repeat), n=20,
                note="cv2.warpAffine per box")]
    enc = AppearanceEncoder(DEFAULT_MODEL, threads=2)
    crops = extract_crops(img, boxes, enc.crop_size, enc.margin)
    rows.append(row("descriptor, 20 crops, 2 threads", median_ms(lambda: enc.embed_crops(crops), repeat=repeat),
                    target=5.0, n=20, note=f"ONNX Runtime, crops {enc.crop_size[0]}x{enc.crop_size[1]}"))
    rows.append(row("crops + descriptor, 20 boxes", median_ms(lambda: enc(img, boxes), repeat=repeat), n=20))
    if not quick:
        enc1 = AppearanceEncoder(DEFAULT_MODEL, threads=1)
        rows.append(row("descriptor, 20 crops, 1 thread", median_ms(lambda: enc1.embed_crops(crops), repeat=repeat),
                        n=20))
        img, boxes = _frame(60, rng)
        rows.append(row("crops + descriptor, 60 boxes", median_ms(lambda: enc(img, boxes), repeat=repeat), n=60))
    return rows
