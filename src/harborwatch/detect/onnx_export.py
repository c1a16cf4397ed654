"""Export a torch module to ONNX and check it against torch (training time only; imports torch lazily).

Shared by the detector's (:mod:`harborwatch.detect.train`) and the appearance model's
(:mod:`harborwatch.track.appearance_train`) training scripts.  Usage (returns the largest absolute difference
between ONNX Runtime's and torch's outputs on the example input)::

    max_abs_diff = export_checked(model, example_input_array, Path("model.onnx"), "image", "probs")
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Mapping, Optional

import numpy as np

__all__ = ["export_checked"]


def export_checked(module, sample: np.ndarray, path: Path, input_name: str, output_name: str,
                   metadata: Optional[Mapping[str, object]] = None, dynamic_axes: Optional[dict] = None,
                   ignore: tuple[type[Warning], ...] = (DeprecationWarning, FutureWarning)) -> float:
    """Export ``module`` (already in eval mode) on input ``sample`` to ``path`` (ONNX opset 17, TorchScript
    exporter), add ``metadata`` as metadata props, check the model, and return the max abs difference
    between ONNX Runtime (CPU) and torch outputs on ``sample``.  Warnings of the ``ignore`` categories from
    the exporter are silenced.  Written through ``<path stem>.tmp.onnx`` so a failed export leaves no model."""
    import onnx
    import onnxruntime as ort
    import torch

    x = torch.from_numpy(np.ascontiguousarray(sample))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.onnx")
    with warnings.catch_warnings():
        # the TorchScript exporter (dynamo=False) is deprecated in torch 2.x but needs no onnxscript
        for category in ignore:
            warnings.simplefilter("ignore", category)
        torch.onnx.export(module, (x,), str(tmp), input_names=[input_name], output_names=[output_name],
                          dynamic_axes=dynamic_axes, opset_version=17, dynamo=False)
    model = onnx.load(str(tmp))
    for k, v in (metadata or {}).items():
        model.metadata_props.add(key=str(k), value=str(v))
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    tmp.unlink(missing_ok=True)
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    got = sess.run(None, {input_name: x.numpy()})[0]
    with torch.no_grad():
        ref = module(x).numpy()
    return float(np.abs(got - ref).max())
