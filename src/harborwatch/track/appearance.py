"""Appearance descriptors for Deep SORT: rotated vessel crops -> 128-D unit vectors (ONNX Runtime).

Each oriented box is cut out of the frame with its long axis horizontal (one ``cv2.warpAffine`` per box), resized
to the model's crop size and fed, all detections of a frame in one batch, to the shipped CNN
(``harborwatch/models/appearance.onnx``, trained by :mod:`harborwatch.track.appearance_train`).  The cosine
distance ``1 - a @ b`` between two descriptors is small for the same vessel and large for different ones.

Run time needs only numpy, OpenCV and onnxruntime (no torch).

>>> import numpy as np
>>> enc = AppearanceEncoder()                                   # the shipped model
>>> frame_bgr = np.zeros((120, 200, 3), np.uint8)
>>> emb = enc(frame_bgr, np.array([[60.0, 50.0, 60.0, 16.0, 0.0], [140.0, 70.0, 40.0, 12.0, 0.5]]))
>>> emb.shape, emb.dtype, bool(np.allclose(np.linalg.norm(emb, axis=1), 1.0, atol=1e-5))
((2, 128), dtype('float32'), True)
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional, Union

import cv2
import numpy as np

from harborwatch.geometry import box_patch_transforms

#: Default crop size (height, width) in px: the box's long axis runs along the width.
CROP_SIZE: tuple[int, int] = (24, 72)
#: Fraction of the box added around it on every side (a little water gives the outline).
CROP_MARGIN: float = 0.1
EMBEDDING_DIM: int = 128
DEFAULT_MODEL: Path = Path(__file__).resolve().parent.parent / "models" / "appearance.onnx"


def crop_transforms(boxes: np.ndarray, size: tuple[int, int] = CROP_SIZE, margin: float = CROP_MARGIN) -> np.ndarray:
    """(N, 2, 3) affine maps from crop pixel (u, v) to image pixel (x, y) for boxes (N, 5).

    Crop column u runs along the box's long axis ``e = (cos a, sin a)``, row v along ``n = (-sin a, cos a)``;
    the crop spans ``length * (1 + 2 margin)`` by ``beam * (1 + 2 margin)`` px of the image, centred on the box.
    Sizes below 1 px are taken as 1 px.  Pixel centres: crop pixel (u, v) samples the image at
    ``c + ((u + 0.5) / W - 0.5) * L * e + ((v + 0.5) / H - 0.5) * B * n``.
    """
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
    length = np.maximum(np.abs(b[:, 2]), 1.0) * (1 + 2 * margin)
    beam = np.maximum(np.abs(b[:, 3]), 1.0) * (1 + 2 * margin)
    return box_patch_transforms(b, size, length, beam)


def extract_crops(image_bgr: np.ndarray, boxes: np.ndarray, size: tuple[int, int] = CROP_SIZE,
                  margin: float = CROP_MARGIN) -> np.ndarray:
    """Crops (N, H, W, 3) uint8 of the oriented boxes (N, 5) in an (h, w, 3) BGR image, long axis horizontal.

    Parts outside the frame are black (zero padding).  Boxes with a non-finite value give an all-black crop;
    zero-size boxes are sampled as 1 px wide.  ``size`` is (H, W) of the crops.

    >>> img = np.zeros((100, 100, 3), np.uint8); img[40:60, 20:80] = 255
    >>> crops = extract_crops(img, np.array([[50.0, 50.0, 60.0, 20.0, 0.0]]), size=(8, 24), margin=0.0)
    >>> crops.shape, int(crops.min())
    ((1, 8, 24, 3), 255)
    """
    image = np.asarray(image_bgr)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"image must be H x W x 3 uint8 (BGR), got {image.shape} {image.dtype}")
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
    h, w = int(size[0]), int(size[1])
    if h <= 0 or w <= 0:
        raise ValueError(f"crop size must be positive, got {size}")
    out = np.zeros((len(b), h, w, 3), np.uint8)
    if len(b) == 0:
        return out
    ok = np.isfinite(b).all(axis=1)
    maps = crop_transforms(np.where(ok[:, None], b, 0.0), (h, w), margin)
    flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
    for i in np.flatnonzero(ok):
        cv2.warpAffine(image, maps[i], (w, h), dst=out[i], flags=flags, borderMode=cv2.BORDER_CONSTANT,
                       borderValue=(0, 0, 0))
    return out


class ModelError(RuntimeError):
    """The appearance model file is missing or cannot be loaded."""


class AppearanceEncoder:
    """128-D L2-normalised appearance descriptors of oriented boxes, batched per frame with ONNX Runtime.

    ``model_path``: an ONNX file taking ``crops`` (N, H, W, 3) uint8 BGR and giving ``embeddings`` (N, 128);
    default the shipped ``harborwatch/models/appearance.onnx``.  The crop size is read from the model's
    metadata (``crop_height``, ``crop_width``), else from its input shape.  ``threads``: ONNX Runtime intra-op
    threads; ``spin``: let idle ONNX Runtime threads busy-wait (faster on an idle machine, much slower when the
    cores are shared: 20 crops took 12.5 ms spinning vs 8.6 ms not, on 2 busy cores).  A missing or damaged file raises :class:`ModelError` with a one-line reason.

    ``encoder(image_bgr, boxes (N, 5)) -> (N, 128) float32``, rows of unit length; ``(0, 128)`` for no boxes;
    NaN rows for boxes with a non-finite value.
    """

    def __init__(self, model_path: Optional[Union[str, Path]] = None, threads: int = 2, spin: bool = False) -> None:
        from harborwatch._onnx import cpu_session, first_line

        path = Path(model_path) if model_path is not None else DEFAULT_MODEL
        if not path.is_file():
            raise ModelError(f"appearance model not found: {path} (train one with "
                             f"python -m harborwatch.track.appearance_train --out {path})")
        try:  # spin False: idle worker threads sleep, they share the cores with the other stages
            self.session = cpu_session(path, max(1, int(threads)), spin=spin)
        except Exception as exc:  # onnxruntime raises its own exception types for damaged files
            raise ModelError(f"appearance model {path} cannot be loaded: {first_line(exc)}") from None
        inputs, outputs = self.session.get_inputs(), self.session.get_outputs()
        if len(inputs) != 1 or len(inputs[0].shape) != 4 or inputs[0].type != "tensor(uint8)":
            raise ModelError(f"appearance model {path} must take one (N, H, W, 3) uint8 input")
        self.input_name = inputs[0].name
        self.output_name = outputs[0].name
        meta = self.session.get_modelmeta().custom_metadata_map
        shape = inputs[0].shape
        try:
            h = int(meta.get("crop_height", shape[1]))
            w = int(meta.get("crop_width", shape[2]))
            self.margin = float(meta.get("crop_margin", CROP_MARGIN))
        except (TypeError, ValueError):
            raise ModelError(f"appearance model {path} does not say its crop size") from None
        self.crop_size: tuple[int, int] = (h, w)
        self.path = path
        self.dim = int(outputs[0].shape[-1]) if isinstance(outputs[0].shape[-1], int) else EMBEDDING_DIM

    def embed_crops(self, crops: np.ndarray) -> np.ndarray:
        """Descriptors (N, D) float32 of crops (N, H, W, 3) uint8 at the model's crop size."""
        crops = np.ascontiguousarray(crops, dtype=np.uint8)
        if len(crops) == 0:
            return np.zeros((0, self.dim), np.float32)
        if crops.shape[1:] != (*self.crop_size, 3):
            raise ValueError(f"crops must be (N, {self.crop_size[0]}, {self.crop_size[1]}, 3), got {crops.shape}")
        emb = np.asarray(self.session.run([self.output_name], {self.input_name: crops})[0], dtype=np.float32)
        norm = np.linalg.norm(emb, axis=1, keepdims=True)
        return np.divide(emb, norm, out=np.zeros_like(emb), where=norm > 0)

    def __call__(self, image_bgr: np.ndarray, boxes: np.ndarray) -> np.ndarray:
        """Descriptors (N, 128) float32, unit rows, of the oriented boxes (N, 5) in one BGR frame.

        A box with a non-finite value has no descriptor: its row is NaN (the tracker skips such rows).
        """
        b = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
        if len(b) == 0:
            return np.zeros((0, self.dim), np.float32)
        ok = np.isfinite(b).all(axis=1)
        out = np.full((len(b), self.dim), np.nan, np.float32)
        if ok.any():
            out[ok] = self.embed_crops(extract_crops(image_bgr, b[ok], self.crop_size, self.margin))
        return out


def cosine_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, M) cosine distance ``1 - a_i . b_j`` between unit descriptors a (N, D) and b (M, D), in [0, 2]."""
    a = np.asarray(a, dtype=np.float32).reshape(len(a), -1)
    b = np.asarray(b, dtype=np.float32).reshape(len(b), -1)
    return np.clip(1.0 - a @ b.T, 0.0, 2.0)


__all__ = ["CROP_SIZE", "CROP_MARGIN", "EMBEDDING_DIM", "DEFAULT_MODEL", "AppearanceEncoder", "ModelError",
           "cosine_distance", "crop_transforms", "extract_crops"]
