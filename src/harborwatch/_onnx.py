"""One way to open a shipped ONNX file on the CPU with ONNX Runtime (the detector, the box refiner and the
appearance encoder), and one line of its error for the callers' messages."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Union


def cpu_session(model: Union[bytes, str, Path], threads: int, spin: bool = True) -> Any:
    """An ``onnxruntime.InferenceSession`` of ``model`` (the file's bytes or its path) on the CPU provider:
    ``threads`` intra-op threads (ONNX Runtime's meaning: 0 is its own choice), one inter-op thread, errors
    only in its log; ``spin`` False lets idle worker threads sleep instead of spinning (for a stage that
    shares the cores with others).  ONNX Runtime's own exceptions pass through (a damaged file raises
    several types): the caller names its model (:func:`first_line`)."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = int(threads)
    opts.inter_op_num_threads = 1
    opts.log_severity_level = 3
    if not spin:
        opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
    data = model if isinstance(model, bytes) else str(model)
    return ort.InferenceSession(data, sess_options=opts, providers=["CPUExecutionProvider"])


def first_line(exc: BaseException, limit: int = 200) -> str:
    """The first line of ``exc``'s message (at most ``limit`` characters), or its type's name when empty."""
    text = str(exc).strip()
    return text.splitlines()[0][:limit] if text else type(exc).__name__
