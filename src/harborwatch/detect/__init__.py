"""Learned vessel detector: instance segmentation from the top view -> rotated boxes (paper section 3.1).

Run time needs only ONNX Runtime (:class:`Detector`, :func:`extract_instances`); training and export
(``python -m harborwatch.detect.train``) need torch.

>>> from harborwatch.detect import Detector, ModelError
"""

from .infer import DEFAULT_MODEL, Detector, ModelError, extract_instances

__all__ = ["Detector", "ModelError", "extract_instances", "DEFAULT_MODEL"]
