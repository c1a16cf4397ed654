"""Box refinement: a small CNN re-measures each oriented box from the frame around it (ONNX Runtime, no torch).

The segmentation network's boxes come from thresholded masks, and a small craft's mask is a few px wide: its
box was about a pixel off in every part (centre, length, beam, angle; ``models/detector.md``), which held the
tracker's MOTP under 90.  :class:`BoxRefiner` cuts a patch out of the frame aligned with each box (the box's
long axis along the patch's width, :func:`patch_transforms`), covering :func:`patch_spans` of the image
around it (1.5 x the length + 12 px by 2.5 x the beam + 12 px: the whole hull, its wake and shadow, and the
water around), and the shipped network (``models/box_refiner.onnx``, trained by
:mod:`harborwatch.detect.refine_train` on the simulator's truth boxes, perturbed) predicts where the true box
lies in that patch: :func:`encode` and :func:`decode` give the offsets' meaning.  It runs ``iters`` times (each
pass re-cuts the patch around the last estimate).  All boxes of a frame go through one batch.

Only boxes the refiner was trained for are changed: finite, at least ``MIN_SIZE_PX`` long and wide, at most
``max_length_px`` long (a large ship's patch is shrunk so much that its edges blur; measured with a first
model: worse above 300 px, neutral at 100-200), and with every corner at least ``border_px`` inside the
image (a box the image border cut is completed by the tracker from its track, ``harborwatch.track.border``).  Each pass's change is
clipped to the range the network was trained on (:data:`MAX_STEP`), and a non-finite output leaves the box
as it was.

    >>> import numpy as np
    >>> ref = BoxRefiner()                                          # the shipped model
    >>> boxes = np.array([[60.0, 50.0, 30.0, 8.0, 0.3]])
    >>> ref(np.zeros((120, 200, 3), np.uint8), boxes).shape
    (1, 5)
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Optional, Union

import cv2
import numpy as np

from ..geometry import box_axes, box_corners, box_patch_transforms, normalize_boxes, wrap_angle

#: The shipped model.
DEFAULT_MODEL: Path = Path(__file__).resolve().parent.parent / "models" / "box_refiner.onnx"
#: Patch (height, width) px: the box's long axis runs along the width.
PATCH_SIZE: tuple[int, int] = (32, 64)
#: The patch spans ``ALONG_GROW * length + ALONG_PAD`` px of the image along the box and
#: ``ACROSS_GROW * beam + ACROSS_PAD`` across it.
ALONG_GROW, ALONG_PAD = 1.5, 12.0
ACROSS_GROW, ACROSS_PAD = 2.5, 12.0
#: Boxes shorter or narrower than this (px) are left as they are.
MIN_SIZE_PX = 2.0
#: Largest change of one pass: centre along / across (fractions of the patch's span), log length and log
#: beam ratios, angle (rad).  The training perturbations lie well inside (``refine_train``).
MAX_STEP = np.array([0.25, 0.25, 0.5, 0.7, 0.2])
#: Defaults of :class:`BoxRefiner` (measured on the held-out scenes: ``models/detector.md``, *Box refiner*).
ITERS = 2
MAX_LENGTH_PX = 200.0
#: Corners closer than this to the image edge (``track.border``'s outline, half a pixel outside the outermost
#: pixel centres) leave a box as it is: 3 px from the outermost pixel centres.
BORDER_PX = 3.5

__all__ = ["BoxRefiner", "RefinerError", "patch_spans", "patch_transforms", "extract_patches", "encode",
           "decode", "refinable", "DEFAULT_MODEL", "PATCH_SIZE"]


class RefinerError(RuntimeError):
    """The box refiner's model file is missing, unreadable or not a box-refinement model."""


def patch_spans(boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Image px each box's patch spans, along and across the box: two (N,) arrays."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
    return ALONG_GROW * b[:, 2] + ALONG_PAD, ACROSS_GROW * b[:, 3] + ACROSS_PAD


def patch_transforms(boxes: np.ndarray, size: tuple[int, int] = PATCH_SIZE) -> np.ndarray:
    """(N, 2, 3) affine maps from patch pixel (u, v) to image pixel (x, y), for boxes (N, 5): the patches of
    :func:`patch_spans` (:func:`harborwatch.geometry.box_patch_transforms`; column u along the box's long
    axis), so the box centre lies at the patch's centre.

    >>> m = patch_transforms(np.array([[100.0, 50.0, 20.0, 4.0, 0.0]]))
    >>> (m[0] @ [31.5, 15.5, 1.0]).round(6).tolist()                 # the patch centre
    [100.0, 50.0]
    """
    along, across = patch_spans(boxes)
    return box_patch_transforms(boxes, size, along, across)


def extract_patches(image_bgr: np.ndarray, boxes: np.ndarray, size: tuple[int, int] = PATCH_SIZE) -> np.ndarray:
    """(N, H, W, 3) uint8 patches of ``image_bgr`` (h, w, 3) aligned with ``boxes`` (N, 5), bilinear, the
    image's edge pixels repeated beyond it."""
    h, w = size
    maps = patch_transforms(boxes, size)
    out = np.empty((len(maps), h, w, 3), np.uint8)
    for i, m in enumerate(maps):
        out[i] = cv2.warpAffine(image_bgr, m, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                borderMode=cv2.BORDER_REPLICATE)
    return out


def encode(ref: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Where ``truth`` boxes (N, 5) lie in the patches of ``ref`` boxes (N, 5): (N, 5) offsets ``(along,
    across, log length ratio, log beam ratio, angle)``: the centre's shift along and across the ref box as
    fractions of the patch's spans, ``log(L_truth / L_ref)``, ``log(B_truth / B_ref)`` and the turn (rad,
    modulo pi, in [-pi/2, pi/2)).  A truth box turned by more than pi/4 has its length and beam swapped so
    that its length lies along the ref's.  :func:`decode` inverts it.

    >>> ref = np.array([[10.0, 5, 20, 4, 0.0]]); truth = np.array([[11.0, 5, 22, 4, 0.1]])
    >>> np.allclose(decode(ref, encode(ref, truth)), truth)
    True
    """
    r, t = np.asarray(ref, np.float64).reshape(-1, 5), np.asarray(truth, np.float64).reshape(-1, 5)
    along, across = patch_spans(r)
    e, n = box_axes(r[:, 4])
    d = t[:, :2] - r[:, :2]
    turn = wrap_angle(t[:, 4] - r[:, 4])
    swap = np.abs(turn) > np.pi / 4
    turn = np.where(swap, wrap_angle(turn - np.pi / 2), turn)
    length, beam = np.where(swap, t[:, 3], t[:, 2]), np.where(swap, t[:, 2], t[:, 3])
    return np.stack([(d * e).sum(1) / along, (d * n).sum(1) / across, np.log(length / r[:, 2]),
                     np.log(beam / r[:, 3]), turn], 1)


def decode(ref: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Boxes (N, 5) from ``ref`` boxes and :func:`encode`'s offsets (N, 5), normalised (length >= beam,
    angle in [-pi/2, pi/2))."""
    r, o = np.asarray(ref, np.float64).reshape(-1, 5), np.asarray(offsets, np.float64).reshape(-1, 5)
    along, across = patch_spans(r)
    e, n = box_axes(r[:, 4])
    c = r[:, :2] + (o[:, 0] * along)[:, None] * e + (o[:, 1] * across)[:, None] * n
    out = np.column_stack([c, r[:, 2] * np.exp(o[:, 2]), r[:, 3] * np.exp(o[:, 3]), r[:, 4] + o[:, 4]])
    return normalize_boxes(out)


def refinable(boxes: np.ndarray, image_size: tuple[int, int], max_length_px: float = MAX_LENGTH_PX,
              border_px: float = BORDER_PX) -> np.ndarray:
    """(N,) bool: which boxes :class:`BoxRefiner` changes: finite, at least :data:`MIN_SIZE_PX` long and
    wide, at most ``max_length_px`` long, every corner at least ``border_px`` inside the image
    (``image_size`` (width, height) px; :func:`harborwatch.track.border.outside_distance`, the border the
    tracker's completion of cut boxes measures against).

    >>> refinable(np.array([[50.0, 40, 30, 8, 0], [2.0, 40, 30, 8, 0], [50, 40, 300, 8, 0], [50, 40, np.nan, 8, 0]]),
    ...           (100, 80)).tolist()
    [True, False, False, False]
    """
    from harborwatch.track.border import outside_distance      # the tracker's own image-border geometry

    b = np.asarray(boxes, np.float64).reshape(-1, 5)
    finite = np.isfinite(b).all(1)
    safe = np.where(finite[:, None], b, 0.0)
    inside = outside_distance(box_corners(safe), image_size).max(axis=1) <= -border_px
    return finite & inside & (safe[:, 3] >= MIN_SIZE_PX) & (safe[:, 2] >= MIN_SIZE_PX) & (safe[:, 2] <= max_length_px)


class BoxRefiner:
    """The shipped (or a given) box-refinement model: ``refiner(image_bgr, boxes) -> boxes``.

    ``iters`` passes (default :data:`ITERS`); only :func:`refinable` boxes change.  ``threads``: ONNX
    Runtime intra-op threads.  Raises :class:`RefinerError` for a missing, damaged or foreign model file.
    """

    def __init__(self, model: Union[str, Path, None] = None, threads: int = 2, iters: int = ITERS,
                 max_length_px: float = MAX_LENGTH_PX, border_px: float = BORDER_PX) -> None:
        from .._onnx import cpu_session, first_line

        path = Path(model) if model is not None else DEFAULT_MODEL
        if isinstance(iters, bool) or not isinstance(iters, (int, np.integer)) or not 1 <= iters <= 5:
            raise ValueError(f"iters must be an integer in 1..5, got {iters!r}")
        if not (np.isfinite(max_length_px) and max_length_px > 0 and np.isfinite(border_px) and border_px >= 0):
            raise ValueError(f"max_length_px must be > 0 and border_px >= 0, got {max_length_px!r}, {border_px!r}")
        try:
            data = path.read_bytes()
        except OSError as e:
            raise RefinerError(f"box refiner model {path} cannot be read: {e}") from None
        try:
            self.session = cpu_session(data, threads)
        except Exception as e:  # onnxruntime raises its own exception types for a damaged file
            raise RefinerError(f"box refiner model {path} is not a readable ONNX model: {first_line(e)}") from None
        inp, out = self.session.get_inputs(), self.session.get_outputs()
        h, w = PATCH_SIZE
        if (len(inp) != 1 or len(out) != 1 or list(inp[0].shape[1:]) != [h, w, 3] or inp[0].type != "tensor(uint8)"
                or out[0].shape[-1] != 5):
            raise RefinerError(f"box refiner model {path} is not a box-refinement model: input "
                               f"{[(i.name, i.shape, i.type) for i in inp]}, output {[(o.name, o.shape) for o in out]}; "
                               f"expected (N, {h}, {w}, 3) uint8 -> (N, 5)")
        meta = self.session.get_modelmeta().custom_metadata_map
        self.info = json.loads(meta["harborwatch"]) if "harborwatch" in meta else {}
        self.path, self.input_name = path, inp[0].name
        self.iters, self.max_length_px, self.border_px = int(iters), float(max_length_px), float(border_px)
        self.fingerprint = hashlib.sha256(data).hexdigest()[:16]

    def offsets(self, image_bgr: np.ndarray, boxes: np.ndarray) -> np.ndarray:
        """One pass: the network's :func:`encode` offsets (N, 5) for ``boxes`` (N, 5), clipped to
        :data:`MAX_STEP`; non-finite ones set to 0."""
        b = np.asarray(boxes, np.float64).reshape(-1, 5)
        if len(b) == 0:
            return np.zeros((0, 5))
        o = self.session.run(None, {self.input_name: extract_patches(image_bgr, b)})[0].astype(np.float64)
        o = np.where(np.isfinite(o), o, 0.0)
        return np.clip(o, -MAX_STEP, MAX_STEP)

    def __call__(self, image_bgr: np.ndarray, boxes: np.ndarray, mask: Optional[np.ndarray] = None) -> np.ndarray:
        """``boxes`` (N, 5) refined (a new array); ``mask`` (N,) bool limits it further to those rows."""
        img = np.asarray(image_bgr)
        if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
            raise ValueError(f"image must be (H, W, 3) uint8 BGR, got {img.shape} {img.dtype}")
        b = np.array(boxes, dtype=np.float64).reshape(-1, 5)
        sel = refinable(b, (img.shape[1], img.shape[0]), self.max_length_px, self.border_px)
        if mask is not None:
            sel &= np.asarray(mask, bool).reshape(-1)
        idx = np.flatnonzero(sel)
        if len(idx) == 0:
            return b
        cur = b[idx]
        for _ in range(self.iters):
            cur = decode(cur, self.offsets(img, cur))
        ok = np.isfinite(cur).all(1) & (cur[:, 3] > 0)
        b[idx[ok]] = cur[ok]
        return b
