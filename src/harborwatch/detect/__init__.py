"""Learned vessel detector: instance segmentation from the top view -> rotated boxes (paper section 3.1).

Run time needs only ONNX Runtime (:class:`Detector`, :func:`extract_instances`, :class:`BoxRefiner`, the box
refiner its operating point runs); training and export (``python -m harborwatch.detect.train``, ``python -m
harborwatch.detect.refine_train``) need torch.

>>> from harborwatch.detect import BoxRefiner, Detector, ModelError
"""

from .infer import DEFAULT_MODEL, Detector, ModelError, extract_instances
from .refine import BoxRefiner, RefinerError

__all__ = ["Detector", "ModelError", "extract_instances", "DEFAULT_MODEL", "BoxRefiner", "RefinerError"]
