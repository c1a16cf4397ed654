"""Learned vessel detector speed per 1280 x 720 frame (ONNX Runtime, 2 threads; OpenVINO beside it when installed).

Rows: the network alone (letterbox + ONNX Runtime), instance extraction on its output, and the whole
``Detector`` call (network + instances + full-resolution masks + boxes + NMS) on a simulated harbor frame,
letterboxed and, when the model's calibration asks for it, tiled at its input scale.
Target: real time at 30 fps would be 33 ms per frame for the whole pipeline; the detector's share ~ 20 ms.
"""

from __future__ import annotations

from harness import median_ms, row

from harborwatch.detect import Detector, extract_instances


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
                     target=20.0, n=n, note=f"{n} vessels found; network + instances + masks + boxes + NMS")]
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
        rows.append(row(f"Detector tiled at scale {cal.scale:g} (the calibrated input), {backend}, 1280x720 frame",
                        median_ms(lambda: cal(img), repeat=repeat, number=1), target=20.0, n=nc,
                        note=f"{len(ys) * len(xs)} network runs; {nc} vessels found"))
    return rows
