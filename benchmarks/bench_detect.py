"""Learned vessel detector speed per 1280 x 720 frame (ONNX Runtime, 2 threads; OpenVINO beside it when installed).

Rows: the network alone (letterbox + ONNX Runtime), instance extraction on its output, the box-aspect filter
(``vessel_shaped``, 50 boxes), the box refiner (``BoxRefiner``, 20 boxes), and the whole
``Detector`` call (network + instances + full-resolution masks + boxes + NMS) on a simulated harbor frame,
letterboxed and, when the model's calibration asks for it, tiled at its input scale.
Target: real time at 30 fps would be 33 ms per frame for the whole pipeline; the detector's share ~ 20 ms.
"""

from __future__ import annotations

from harness import median_ms, row

from harborwatch.detect import Detector, extract_instances
from harborwatch.detect.infer import vessel_shaped


def _frame():
    from harborwatch.sim import build_scenario
    from harborwatch.sim.render import Renderer

    sc = build_scenario("random", seed=123_456, harbor="marina", vessels=6, moored=6)
    return Renderer(sc.world, sc.camera, seed=123_456).render(2.0, 60).image


def run(quick: bool) -> list[dict]:
    repeat = 5 if quick else 15
    img = _frame()
    det = Detector(threads=2, scale=None)               # the whole frame letterboxed (halved)
    n = len(det(img))
    probs, _ = det.probabilities(img)
    rows = backend_rows(img, probs, repeat, "onnxruntime")
    rows[1:1] = [row("instance extraction", median_ms(lambda: extract_instances(probs[:3]), repeat=repeat, number=1),
                     note="components + nearest-seed growth, model scale"),
                 row("Detector letterboxed, 1280x720 frame", median_ms(lambda: det(img), repeat=repeat, number=1),
                     target=20.0, n=n, note=f"{n} vessels found; network + instances + masks + boxes + NMS"
                                           + (f"; test-time flip {det.flip!r} (the calibration's)" if det.flip else ""))]
    rows.insert(2, aspect_row(repeat))
    rows.insert(3, refine_row(img, det(img).boxes, repeat))
    for backend in ("openvino", "openvino-bf16"):
        rows += backend_rows(img, probs, repeat, backend)
    if not quick:
        det1 = Detector(threads=1, scale=None)
        rows.append(row("Detector letterboxed, 1 thread", median_ms(lambda: det1(img), repeat=repeat, number=1), n=n))
    return rows


def backend_rows(img, probs_ref, repeat: int, backend: str) -> list[dict]:
    """One backend (``Detector(backend=...)``) on the frame: the network alone (letterboxed; with how far its
    probabilities are from ONNX Runtime's ``probs_ref``), and the whole call at the model's operating point
    when that is tiled.  A backend that is not installed gets one row saying so."""
    import numpy as np

    from harborwatch.detect import ModelError

    try:
        det = Detector(threads=2, scale=None, backend=backend)
    except ModelError as exc:
        return [row(f"network 640x384, {backend}", float("nan"), note=str(exc))]
    diff = float(np.abs(det.probabilities(img)[0] - probs_ref).max())
    rows = [row(f"network 640x384, {backend}, 2 threads",
                median_ms(lambda: det.probabilities(img), repeat=repeat, number=1), n=1,
                note=f"letterbox + {backend}; max |p - p_onnxruntime| = {diff:.2g}")]
    cal = Detector(threads=2, backend=backend)           # the model's operating point (tiled when calibrated so)
    if cal.scale is not None:
        nc = len(cal(img))
        ys, xs = cal.tile_grid(*(int(round(v * cal.scale)) for v in img.shape[:2]))
        flip = f", flip={cal.flip}" if cal.flip else ""
        ms = median_ms(lambda: cal(img), repeat=repeat, number=1)
        runs = len(ys) * len(xs) * (2 if cal.flip else 1)
        rows.append(row(f"Detector tiled at scale {cal.scale:g} (the calibrated input{flip}), {backend}, 1280x720 frame",
                        ms, target=20.0, n=nc, note=f"{runs} network runs; {nc} vessels found"))
        if cal.flip:        # what the calibrated test-time flip costs: the same call without it
            plain = Detector(threads=2, backend=backend, flip=False)
            ms0 = median_ms(lambda: plain(img), repeat=repeat, number=1)
            rows.append(row(f"the same without the flip, {backend}", ms0, target=20.0, n=len(plain(img)),
                            note=f"{runs // 2} network runs; the flip costs {ms / ms0:.2f}x"))
    return rows


def refine_row(img, boxes, repeat: int) -> dict:
    """The box refiner (``harborwatch.detect.refine``, two passes) on a frame's detected boxes, and on 20."""
    import numpy as np

    from harborwatch.detect.refine import BoxRefiner, refinable

    ref = BoxRefiner(threads=2)
    twenty = np.resize(boxes, (20, 5)) if len(boxes) else np.tile([[640.0, 360, 40, 10, 0.3]], (20, 1))
    ms = median_ms(lambda: ref(img, twenty), repeat=repeat, number=3)
    n_ok = int(refinable(twenty, (img.shape[1], img.shape[0])).sum())
    return row("box refiner, 20 boxes, 2 passes", ms, n=20,
               note=f"{n_ok} of them refinable (the frame's {len(boxes)} detections repeated); patches + ONNX Runtime")


def aspect_row(repeat: int, n: int = 50) -> dict:
    """The box-aspect filter on ``n`` boxes of a 1280 x 720 frame, a third of them squat and a few of those on
    the border (the border check runs on the squat ones only)."""
    import numpy as np

    rng = np.random.default_rng(7)
    boxes = np.column_stack([rng.uniform(0, 1280, n), rng.uniform(0, 720, n), rng.uniform(12, 120, n),
                             np.zeros(n), rng.uniform(-np.pi / 2, np.pi / 2, n)])
    boxes[:, 3] = boxes[:, 2] / np.where(np.arange(n) % 3 == 0, rng.uniform(1.0, 1.9, n), rng.uniform(2.6, 7.0, n))
    kept = int(vessel_shaped(boxes, 2.0, (1280, 720)).sum())
    return row(f"box-aspect filter, {n} boxes", median_ms(lambda: vessel_shaped(boxes, 2.0, (1280, 720)),
                                                          repeat=repeat, number=200),
               n=n, note=f"vessel_shaped at min_aspect 2 (the shipped calibration's); {kept} kept")
