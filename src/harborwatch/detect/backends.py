"""Inference backends for the detector's network: ONNX Runtime (always) and OpenVINO (optional).

Every backend runs the same ONNX file on the CPU and maps one ``(1, H, W, 3)`` uint8 input to its
``(1, 7, H, W)`` float32 output (:func:`make_runner`).  The ONNX Runtime session is opened in every case:
it checks the file and holds its metadata (the calibration), whichever backend then runs it.

- ``"onnxruntime"`` (default): ONNX Runtime's CPU provider, float32.
- ``"openvino"``: OpenVINO's CPU plugin in float32 (``pip install openvino``); the same probabilities to
  ~1e-6, 1.15-1.3x faster per network run on the development machine.
- ``"openvino-bf16"``: OpenVINO with bfloat16 inference (on CPUs with AVX-512 BF16 or AMX; elsewhere
  OpenVINO runs float32).  2-2.5x ONNX Runtime's speed per network run on the development machine (AVX-512
  BF16, no AMX), with probabilities off by up to a few 0.01, so detections near the score threshold can
  change: the operating point stored in the model was chosen on float32 outputs.

A runner holds one OpenVINO infer request: call it from one thread at a time (a Detector per thread).

The backends' speed and agreement are measured by ``python benchmarks/run.py detect``.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

#: Backend names accepted by :func:`make_runner` (and ``Detector(backend=...)``, ``--detector-backend``).
BACKENDS = ("onnxruntime", "openvino", "openvino-bf16")

Runner = Callable[[np.ndarray], np.ndarray]


class BackendError(RuntimeError):
    """A backend that is not installed or cannot compile the model."""


def check_backend(name: str) -> str:
    """``name`` if it is one of :data:`BACKENDS`, else ``ValueError`` naming them."""
    if name not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {name!r}")
    return name


def make_runner(backend: str, model_bytes: bytes, session, input_name: str, threads: int) -> Runner:
    """A function ``(1, H, W, 3) uint8 -> (1, 7, H, W) float32`` (a fresh array each call) running the model.

    ``session`` is the model's open ONNX Runtime session (used as is by ``"onnxruntime"``);
    ``model_bytes`` the ONNX file's bytes (compiled by OpenVINO).  Raises ``ValueError`` for an unknown
    backend and :class:`BackendError` when OpenVINO is missing or fails on the model.
    """
    if check_backend(backend) == "onnxruntime":
        return lambda x: session.run(None, {input_name: x})[0]
    try:
        import openvino as ov
    except ImportError:
        raise BackendError(f"detector backend {backend!r} needs OpenVINO: pip install openvino") from None
    precision = "bf16" if backend == "openvino-bf16" else "f32"
    try:
        core = ov.Core()
        model = core.read_model(model=model_bytes, weights=b"")
        compiled = core.compile_model(model, "CPU", {"INFERENCE_PRECISION_HINT": precision,
                                                     "INFERENCE_NUM_THREADS": int(threads),
                                                     "PERFORMANCE_HINT": "LATENCY"})
        request = compiled.create_infer_request()
    except Exception as e:  # noqa: BLE001 - OpenVINO raises its own RuntimeError subclasses
        raise BackendError(f"OpenVINO could not compile the detector: {str(e).splitlines()[0][:200]}") from None

    def run(x: np.ndarray) -> np.ndarray:
        # share_outputs=False (the default, spelled out): a copy, not a view of the buffer the next call rewrites
        return request.infer({0: x}, share_outputs=False)[0]

    return run


__all__ = ["BACKENDS", "BackendError", "Runner", "check_backend", "make_runner"]
