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
    rows = [row("network 640x384, 2 threads", median_ms(lambda: det.probabilities(img), repeat=repeat, number=1),
                n=1, note="letterbox + ONNX Runtime"),
            row("instance extraction", median_ms(lambda: extract_instances(probs[:3]), repeat=repeat, number=1),
                note="components + nearest-seed growth, model scale"),
            row("Detector letterboxed, 1280x720 frame", median_ms(lambda: det(img), repeat=repeat, number=1),
                target=20.0, n=n, note=f"{n} vessels found; network + instances + masks + boxes + NMS")]
    cal = Detector(threads=2)                           # the model's operating point (tiled when calibrated so)
    if cal.scale is not None:
        nc = len(cal(img))
        ys, xs = cal.tile_grid(*(int(round(v * cal.scale)) for v in img.shape[:2]))
        tiles = len(ys) * len(xs)
        rows.append(row(f"Detector tiled at scale {cal.scale:g} (the calibrated input), 1280x720 frame",
                        median_ms(lambda: cal(img), repeat=repeat, number=1), target=20.0, n=nc,
                        note=f"{tiles} network runs; {nc} vessels found"))
    rows += openvino_rows(img, probs, repeat, cal.scale)
    if not quick:
        det1 = Detector(threads=1, scale=None)
        rows.append(row("Detector letterboxed, 1 thread", median_ms(lambda: det1(img), repeat=repeat, number=1), n=n))
    return rows


def openvino_rows(img, probs_ref, repeat: int, scale) -> list[dict]:
    """The optional OpenVINO backends (``Detector(backend=...)``) on the same frame: the network alone, and the
    whole call at the calibrated input, with how far their probabilities are from ONNX Runtime's."""
    import numpy as np

    from harborwatch.detect import ModelError

    rows = []
    for backend in ("openvino", "openvino-bf16"):
        try:
            det = Detector(threads=2, scale=None, backend=backend)
        except ModelError as exc:
            rows.append(row(f"network 640x384, {backend}", float("nan"), note=str(exc)))
            continue
        diff = float(np.abs(det.probabilities(img)[0] - probs_ref).max())
        rows.append(row(f"network 640x384, {backend}, 2 threads",
                        median_ms(lambda: det.probabilities(img), repeat=repeat, number=1), n=1,
                        note=f"letterbox + OpenVINO; max |p - p_onnxruntime| = {diff:.2g}"))
        if scale is not None:
            cal = Detector(threads=2, backend=backend)
            nc = len(cal(img))
            rows.append(row(f"Detector tiled at scale {scale:g}, {backend}, 1280x720 frame",
                            median_ms(lambda: cal(img), repeat=repeat, number=1), target=20.0, n=nc,
                            note=f"{nc} vessels found"))
    return rows
