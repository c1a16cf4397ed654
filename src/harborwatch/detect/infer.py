"""Vessel detector at run time: ONNX Runtime segmentation -> instances -> oriented boxes (no torch).

    >>> from harborwatch.detect import Detector
    >>> det = Detector()                                    # the shipped model, 2 threads
    >>> import numpy as np
    >>> len(det(np.zeros((720, 1280, 3), np.uint8)))        # a black frame holds no vessel
    0

Steps per frame (H x W x 3 uint8 BGR, any size):

1. letterbox into the model's 640 x 384 input (:func:`harborwatch.detect.data.letterbox`; a 1280 x 720 frame
   is halved) — or, with ``Detector(scale=s)`` or a calibration holding ``scale`` (tiled inference), the frame resized by ``s`` (1 = full
   resolution) and cut into overlapping 640 x 384 tiles (3 x 2 for 1280 x 720 at ``s=1``; ``tiles=(cols,
   rows)`` to choose), one network run per tile (the graph's batch is fixed at 1), the probabilities
   stitched by a weighted average (weights ramp down over 32 px towards tile edges inside the image), and
   ``fuse=True`` also runs the halved frame and keeps, per pixel, the map with the larger foreground
   probability; steps 3-5 then run on the stitched map;
2. the network gives per pixel P(background), P(interior), P(boundary) and 4 class probabilities;
3. :func:`extract_instances`: interiors (argmax) split into 4-connected components are the seeds; every
   foreground pixel (P(interior) + P(boundary) > 0.5) joins the nearest seed of its own foreground
   component, so touching vessels separated by a predicted boundary band stay apart; a foreground
   component without a seed is one instance;
4. masks at full resolution: the foreground probability upsampled bilinearly, each pixel given the label of
   the nearest model-scale instance (so edges are not blocky);
5. per instance: score = mean foreground probability, class = the largest summed class probability,
   box + hull by rotating calipers (:func:`harborwatch.geometry.box_from_mask`); instances below
   ``min_area`` px are dropped; rotated NMS at ``nms_iou`` (0.1, the paper's) and ``score_threshold`` (or
   ``low_score`` below it, for a tracker's second stage);
6. box calibration (``box_scale``, ``box_margin``): the network's foreground bleeds a few px past the hull
   on every side, so each kept box's length and beam are multiplied by fixed factors and then shortened by
   fixed margins in image px (about its centre, never below half the scaled size; the hull is moved with
   it, the mask is left as segmented).  A bleed of so many px a side is a margin: it fits a small craft and
   a large ship alike, where one factor fits only one size;
7. (``refine``, or a calibration with ``"refine": true``) the boxes the aspect filter (``min_aspect``) kept are
   re-measured from the frame by the box refiner (:mod:`harborwatch.detect.refine`: a small CNN on a patch
   aligned with each box, two passes; boxes over 200 px long or touching the image border are left as they
   are), their hulls moved with them.

The box factors and margins, the score threshold and the tracker's ``n_init`` for this model's detections are the model's
own operating point, chosen on held-out scenes (seeds other than the Table 1 ones; ``python -m
harborwatch.eval.table1_tune --calibrate``) and stored in the ONNX file (:mod:`harborwatch.detect.calibration`);
``Detector.calibration`` holds it, explicit arguments override it, ``box_scale=(1, 1)`` gives the raw boxes
(an explicit ``box_scale`` replaces the whole box calibration: its margin is then ``box_margin`` or 0).
A model trained with scale augmentation (``train --zoom``) may be calibrated at a tiled input scale; it then
runs tiled at that scale unless given ``scale=None`` (letterboxed) or another one.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional, Union

import cv2
import numpy as np
from scipy import ndimage

from ..geometry import box_from_mask, move_outline, normalize_boxes, rotated_nms
from ..types import Detections
from .backends import BackendError, check_backend, make_runner
from .calibration import FALLBACK_SCORE_THRESHOLD, box_factors, box_margins, read_calibration

if TYPE_CHECKING:
    from .refine import BoxRefiner

#: The shipped model.
DEFAULT_MODEL = Path(__file__).resolve().parent.parent / "models" / "detector.onnx"

#: Minimum instance mask area, image px, of a model whose calibration does not set one.
MIN_AREA = 12
#: A box with an end within this many px of the image border is exempt from ``min_aspect`` (the border cut
#: it short; the tracker completes it): the tracker's :class:`~harborwatch.track.TrackerParams` ``border_px``.
ASPECT_BORDER_PX = 3.0

__all__ = ["Detector", "ModelError", "extract_instances", "DEFAULT_MODEL", "MIN_AREA", "scale_boxes", "parse_scale",
           "vessel_shaped", "check_min_aspect", "check_merge_px", "check_flip", "flip_option", "ASPECT_BORDER_PX"]


class ModelError(RuntimeError):
    """The detector's model file is missing, unreadable or not a vessel-segmentation model."""


def extract_instances(probs: np.ndarray, fg_threshold: float = 0.5, min_seed_px: int = 2,
                      min_part_px: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Instance label maps from semantic probabilities ``probs`` (3, h, w): background, interior, boundary.

    Returns ``(labels, nearest)``, both (h, w) int32: ``labels`` the instance id (1..K) of each foreground
    pixel (0 elsewhere); ``nearest`` the id of the nearest foreground pixel's instance for every pixel (0 when
    there is no instance), used to give full-resolution pixels a label.  Seeds are the 4-connected
    components of the interior (argmax) with at least ``min_seed_px`` pixels; each foreground pixel takes the
    nearest seed within its own 8-connected foreground component; a component without a seed is one instance.
    ``min_part_px`` (default 0: off): an instance with fewer pixels joins the neighbour under that size it
    touches along the most pixels (smallest first, a merged part counting with its new size), so that a
    small vessel whose interior the network breaks into two specks is not cut into parts too small to be
    reported; an instance of ``min_part_px`` or more is never changed (a small craft beside a ship stays
    apart from it).

    >>> p = np.zeros((3, 5, 9)); p[0] = 1
    >>> p[:, 1:4, 1:8] = np.array([0, 0, 1.0])[:, None, None]     # one blob, boundary everywhere ...
    >>> p[:, 2, 2:4] = np.array([0, 1.0, 0])[:, None]; p[:, 2, 5:7] = np.array([0, 1.0, 0])[:, None]
    >>> labels, _ = extract_instances(p); labels[2].tolist()     # ... two interiors -> two instances
    [0, 1, 1, 1, 1, 2, 2, 2, 0]
    """
    p = np.asarray(probs, dtype=np.float32)
    if p.ndim != 3 or p.shape[0] != 3:
        raise ValueError(f"probs must have shape (3, h, w), got {p.shape}")
    p = np.nan_to_num(p, nan=0.0)
    h, w = p.shape[1:]
    fg = (p[1] + p[2]) > fg_threshold
    if not fg.any():
        z = np.zeros((h, w), np.int32)
        return z, z.copy()
    seeds = fg & (p[1] >= p[0]) & (p[1] >= p[2])
    n_seed, seed_lab = cv2.connectedComponents(seeds.astype(np.uint8), connectivity=4, ltype=cv2.CV_32S)
    if n_seed > 1:
        counts = np.bincount(seed_lab.ravel(), minlength=n_seed)
        small = counts < min_seed_px
        small[0] = False
        if small.any():
            seed_lab[small[seed_lab]] = 0
    n_comp, comp = cv2.connectedComponents(fg.astype(np.uint8), connectivity=8, ltype=cv2.CV_32S)
    # foreground components without any seed become one seed each (ids after the interior seeds)
    seeded = np.zeros(n_comp, bool)
    seeded[np.unique(comp[seed_lab > 0])] = True
    seeded[0] = True
    orphan = ~seeded[comp]
    if orphan.any():
        seed_lab[orphan] = comp[orphan] + n_seed
    if not (seed_lab > 0).any():
        z = np.zeros((h, w), np.int32)
        return z, z.copy()
    # nearest seed of every pixel; a foreground pixel keeps it only within its own foreground component
    _, (iy, ix) = ndimage.distance_transform_edt(seed_lab == 0, return_indices=True)
    near = seed_lab[iy, ix]
    labels = np.where(fg & (comp[iy, ix] == comp), near, 0)
    # renumber 1..K
    ids = np.unique(labels)
    ids = ids[ids > 0]
    lut = np.zeros(int(max(seed_lab.max(), labels.max())) + 1, np.int32)
    lut[ids] = np.arange(1, len(ids) + 1, dtype=np.int32)
    labels = lut[labels]
    if len(ids) == 0:
        return labels, np.zeros_like(labels)
    if min_part_px > 0 and len(ids) > 1:
        labels = _merge_small_parts(labels, int(min_part_px))
    _, (jy, jx) = ndimage.distance_transform_edt(labels == 0, return_indices=True)
    return labels, labels[jy, jx]


def _merge_small_parts(labels: np.ndarray, min_part_px: int) -> np.ndarray:
    """``labels`` (1..K) with every instance under ``min_part_px`` pixels that touches another one under that
    size (8-neighbours, so within one foreground component) merged into the one it shares the most contacts
    with, smallest first (a merged instance counts with its new area); renumbered 1..K'."""
    k = int(labels.max())
    area = np.bincount(labels.ravel(), minlength=k + 1)
    small = np.flatnonzero(area[1:] < min_part_px) + 1
    if len(small) == 0:
        return labels
    slices = ndimage.find_objects(labels)
    root = np.arange(k + 1)
    h, w = labels.shape
    box = {i: [sl[0].start, sl[0].stop, sl[1].start, sl[1].stop]          # (y0, y1, x0, x1) per instance
           for i, sl in enumerate(slices, start=1) if sl is not None}
    for i in small[np.argsort(area[small], kind="stable")]:
        if root[i] != i or area[i] >= min_part_px:
            continue
        y0, y1, x0, x1 = box[i]
        y0, x0, y1, x1 = max(0, y0 - 1), max(0, x0 - 1), min(h, y1 + 1), min(w, x1 + 1)
        win = root[labels[y0:y1, x0:x1]]
        own = win == i
        ring = cv2.dilate(own.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool) & ~own & (win > 0)
        if not ring.any():
            continue
        touch = np.bincount(win[ring], minlength=k + 1)
        touch[area >= min_part_px] = 0                 # a reportable instance is never enlarged
        if not touch.any():
            continue
        j = int(np.argmax(touch))
        root[root == i] = j
        area[j] += area[i]
        bj = box[j]
        box[j] = [min(bj[0], box[i][0]), max(bj[1], box[i][1]), min(bj[2], box[i][2]), max(bj[3], box[i][3])]
    ids = np.unique(root[1:])
    lut = np.zeros(k + 1, np.int32)
    lut[ids] = np.arange(1, len(ids) + 1, dtype=np.int32)
    return lut[root][labels]


def check_min_aspect(value: Any, name: str = "min_aspect") -> float:
    """``value`` as a box-aspect limit: a length / beam ratio in [1, 20] (1: no filter), else ``ValueError``
    naming ``name``.

    >>> check_min_aspect("2.5")
    2.5
    """
    return _bounded(value, name, 1.0, 20.0, "a length / beam ratio in [1, 20] (1: off)")


def check_merge_px(value: Any, name: str = "merge_px") -> int:
    """``value`` as a ``merge_px`` setting: an integer px count in 0..100000 (0: off; bools and text refused),
    else ``ValueError`` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 0 <= value <= 100_000:
        raise ValueError(f"{name} must be an integer px count in 0..100000, got {value!r}")
    return int(value)


def _refiner(value: Any, threads: int):
    """``Detector(refine=...)``: False / None -> None; True -> the shipped :class:`BoxRefiner`; a path -> that
    model; a :class:`BoxRefiner` as it is.  A missing or damaged refiner model is a :class:`ModelError`."""
    from .refine import BoxRefiner, RefinerError

    if value is None or value is False:
        return None
    if isinstance(value, BoxRefiner):
        return value
    if value is True or isinstance(value, (str, os.PathLike)):
        try:
            return BoxRefiner(None if value is True else value, threads=threads)
        except RefinerError as e:
            raise ModelError(str(e)) from None
    raise ValueError(f"refine must be True, False, a model path or a BoxRefiner, got {value!r}")


def check_flip(value: Any, name: str = "flip") -> Union[bool, str]:
    """``value`` as a test-time flip mode: False, True or ``"boxes"`` (:class:`Detector`), else ``ValueError``."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if value == "boxes":
        return "boxes"
    raise ValueError(f"{name} must be true, false or 'boxes', got {value!r}")


def flip_option(text: Optional[str]) -> Union[bool, str, None]:
    """A command line's ``--detector-flip`` (``on``, ``boxes``, ``off``, or None when not given) as
    :class:`Detector`'s ``flip`` (True, ``"boxes"``, False; None: the calibration's).

    >>> [flip_option(t) for t in ("on", "boxes", "off", None)]
    [True, 'boxes', False, None]
    """
    if text is None:
        return None
    try:
        return {"on": True, "boxes": "boxes", "off": False}[text]
    except KeyError:
        raise ValueError(f"--detector-flip must be on, boxes or off, got {text!r}") from None


def vessel_shaped(boxes, min_aspect: float, image_size: tuple[int, int],
                  border_px: float = ASPECT_BORDER_PX) -> np.ndarray:
    """Which of the oriented boxes ``(N, 5)`` could be a vessel seen from above: (N,) bool, true where length
    >= ``min_aspect`` x beam, or where the image border (``image_size`` (width, height) px) cut an end of the
    box (:func:`harborwatch.track.border.cut_ends` with ``border_px``: a vessel half out of view is squat).
    The detector tests its calibrated boxes, as the tracker's completion of cut boxes does
    (:class:`~harborwatch.track.TrackerParams` ``border_px``), so that a squat box kept here is one the tracker
    completes.  Hulls are long and narrow (the simulator's classes 2.6-7.8 x their beam, real ones alike),
    while the persistent false positives of a learned model are squat blobs (a quay's bollard, a pontoon's
    end, a bird flying over).  Non-finite boxes are not vessel-shaped; ``min_aspect`` outside [1, 20] is a
    ``ValueError``.

    >>> boxes = np.array([[50.0, 40, 30, 10, 0], [50, 40, 14, 12, 0], [7, 40, 14, 12, 0]])
    >>> vessel_shaped(boxes, 2.0, (100, 80)).tolist()     # long; squat; squat but cut by the left border
    [True, False, True]
    """
    from harborwatch.track.border import cut_ends

    limit = check_min_aspect(min_aspect)
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
    finite = np.isfinite(b).all(axis=1)
    with np.errstate(invalid="ignore"):
        long = finite & (b[:, 2] >= limit * b[:, 3])
    squat = np.flatnonzero(~long & finite)
    if len(squat):
        long[squat] = cut_ends(b[squat], image_size, border_px).any(axis=(1, 2))
    return long


def scale_boxes(boxes: np.ndarray, hulls, box_scale: tuple[float, float],
                box_margin: tuple[float, float] = (0.0, 0.0)) -> tuple[np.ndarray, list]:
    """Boxes (N, 5) with length and beam multiplied by ``box_scale`` and then shortened by ``box_margin``
    (length, beam) px, each never below half its scaled value (about their centres, then normalised so that
    length >= beam), and the hulls moved with them (:func:`harborwatch.geometry.boxes.move_outline`).

    >>> b, _ = scale_boxes(np.array([[10.0, 5, 20, 10, 0.3]]), None, (0.9, 0.6)); b.round(3).tolist()
    [[10.0, 5.0, 18.0, 6.0, 0.3]]
    >>> b, _ = scale_boxes(np.array([[10.0, 5, 20, 10, 0.3], [0, 0, 8, 3, 0]]), None, (1, 1), (3, 4)); b.round(3).tolist()
    [[10.0, 5.0, 17.0, 6.0, 0.3], [0.0, 0.0, 5.0, 1.5, 0.0]]
    """
    fl, fb = float(box_scale[0]), float(box_scale[1])
    ml, mb = float(box_margin[0]), float(box_margin[1])
    src = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
    if (fl, fb, ml, mb) == (1.0, 1.0, 0.0, 0.0) or len(src) == 0:
        return src.copy(), hulls
    dst = src.copy()
    for k, f, m in ((2, fl, ml), (3, fb, mb)):
        scaled = src[:, k] * f
        dst[:, k] = np.maximum(scaled - m, 0.5 * scaled)
    if hulls is not None:       # (before normalising: a box whose beam now exceeds its length is stretched, not turned)
        hulls = [move_outline(h, a, b) for h, a, b in zip(hulls, src, dst)]
    return normalize_boxes(dst), hulls


def _bounded(value: Any, name: str, lo: float, hi: float, what: str) -> float:
    """``value`` (a number or its text, not a bool) as a finite float in ``[lo, hi]``, else ``ValueError``
    ("``name`` must be ``what``")."""
    try:
        v = float("nan") if isinstance(value, bool) else float(value)
    except (TypeError, ValueError):
        v = float("nan")
    if not (np.isfinite(v) and lo <= v <= hi):
        raise ValueError(f"{name} must be {what}, got {value!r}")
    return v


def _check_image(image) -> np.ndarray:
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise ValueError(f"detector: image must be H x W x 3 uint8 (BGR), got {img.shape} {img.dtype}")
    return img


def parse_scale(text: str) -> Union[float, None, str]:
    """A command line's detector input: ``"letterbox"`` -> None, ``"calibrated"`` -> ``"calibrated"``, else a
    factor in [0.05, 4] (``ValueError`` otherwise).

    >>> parse_scale("letterbox"), parse_scale("calibrated"), parse_scale("0.75")
    (None, 'calibrated', 0.75)
    """
    t = str(text).strip().lower()
    if t in ("letterbox", "calibrated"):
        return None if t == "letterbox" else "calibrated"
    return _bounded(t, "scale", 0.05, 4.0, "'letterbox', 'calibrated' or a number in [0.05, 4] (network px per "
                    "frame px)")


class Detector:
    """Learned vessel detector (instance segmentation -> rotated boxes), ONNX Runtime on the CPU.

    ``model``: path of an ONNX file (default: the shipped ``models/detector.onnx``); ``threads``: the
    backend's inference threads (ONNX Runtime intra-op, OpenVINO ``INFERENCE_NUM_THREADS``); ``score_threshold``: minimum instance score (mean foreground probability;
    default: the model's calibration, else
    :data:`~harborwatch.detect.calibration.FALLBACK_SCORE_THRESHOLD`);
    ``nms_iou``: rotated NMS IoU threshold; ``min_area``: minimum instance mask area in image px (default:
    the model's calibration, else :data:`MIN_AREA`);
    ``box_scale``: (length, beam) factors of the box calibration (default: the model's calibration,
    ``box_scale`` or with ``scale`` ``box_scale_tiled``; else ``(1, 1)``, the raw rotating-calipers boxes);
    ``box_margin``: (length, beam) image px taken off after the factors (default: the calibration's
    ``box_margin`` / ``box_margin_tiled`` when ``box_scale`` is not given, else ``(0, 0)``: an explicit
    ``box_scale`` replaces the whole box calibration, an explicit ``box_margin`` only the margins).  A bleed
    is so many network px, so a tiled run at another scale than the calibration's takes the calibrated
    margins times (calibrated scale / its scale).
    ``calibration``: the operating point read from the file (:mod:`harborwatch.detect.calibration`; ``{}``
    when it has none), e.g. its ``n_init`` for the tracker.  ``scale``: ``"calibrated"`` (default) takes
    the calibration's ``scale`` (the input scale its operating point was chosen at), else letterboxes; None
    letterboxes the whole frame into one network input (1280 x 720 is halved); a factor in [0.05, 4] runs the network on
    overlapping tiles of the frame resized by it (1.0 = full resolution, ~6x the network time for 1280 x 720); ``tiles``: (columns, rows) of that
    grid (default: the fewest tiles with >= 32 px overlap; implies ``scale=1`` when there is no scale);
    ``fuse``: with ``scale``, also the halved map, max-fused by foreground probability.  ``min_aspect``:
    the smallest length / beam of a returned box after the box calibration, except for boxes the image border
    cut (:func:`vessel_shaped`); default the calibration's, else 1 (off).  ``merge_px``: an instance under
    that many frame px that touches another one under it joins it instead of both being dropped by
    ``min_area`` (a small craft the network cuts in two; :func:`extract_instances` ``min_part_px``); default
    the calibration's, else 0 (off; measured in ``models/detector.md``).  ``low_score``
    (default None: off): also return the instances scoring in ``[low_score, score_threshold)``, for a
    tracker's second association stage (:class:`harborwatch.track.TrackerParams` ``low_score``; the
    calibrated one is set by :func:`harborwatch.detect.calibration.use_second_stage`); settable, and None
    when not below the threshold.  ``backend``: ``"onnxruntime"`` (default), ``"openvino"`` or
    ``"openvino-bf16"`` (optional, ``pip install openvino``; see :mod:`harborwatch.detect.backends`).
    ``flip``: test-time flip, the network also run on the left-right mirrored frame and the two probability
    maps averaged (twice the network time; the network was trained with flips, so each is as good an
    estimate and their mean is steadier: see ``models/detector.md``): True uses the mean for everything,
    ``"boxes"`` only for the masks the boxes are fitted to (the instances, their scores and classes come
    from the frame's own map, so the same vessels are found as without the flip, with steadier boxes);
    default the calibration's ``flip``, else False.  ``refine``: the box refiner (step 7 above): True runs
    the shipped :class:`~harborwatch.detect.refine.BoxRefiner`, a path another refiner model, a
    ``BoxRefiner`` itself; default the calibration's ``refine``, else off.  ``refiner``: the one in use, or None.
    Bad values raise ``ValueError``.
    ``detector(image_bgr, frame=None)`` -> :class:`harborwatch.Detections` with masks (cropped, with
    ``mask_origins``) and convex hulls; ``embeddings`` None.  Raises :class:`ModelError` for a missing or
    damaged model file and ``ValueError`` for an image that is not H x W x 3 uint8.
    """

    def __init__(self, model: Union[str, os.PathLike, None] = None, threads: int = 2,
                 score_threshold: Optional[float] = None, nms_iou: float = 0.1, min_area: Optional[int] = None,
                 box_scale: Optional[tuple[float, float]] = None, scale: Union[float, None, str] = "calibrated",
                 tiles: Optional[tuple[int, int]] = None, fuse: bool = False,
                 low_score: Optional[float] = None, box_margin: Optional[tuple[float, float]] = None,
                 backend: str = "onnxruntime", min_aspect: Optional[float] = None,
                 merge_px: Optional[int] = None, flip: Union[bool, str, None] = None,
                 refine: Union[bool, str, os.PathLike, "BoxRefiner", None] = None) -> None:
        check_backend(backend)                 # before the file is read: a wrong name is the caller's error
        path = Path(model) if model is not None else DEFAULT_MODEL
        if not path.is_file():
            raise ModelError(f"detector model not found: {path}")
        from .._onnx import cpu_session, first_line

        try:
            model_bytes = path.read_bytes()
            self.session = cpu_session(model_bytes, threads)
        except Exception as e:  # onnxruntime raises several types for damaged files
            raise ModelError(f"detector model {path} could not be loaded: {first_line(e)}") from None
        inp = self.session.get_inputs()
        out = self.session.get_outputs()
        shape = inp[0].shape if len(inp) == 1 else None
        oshape = out[0].shape if len(out) == 1 else None
        if (shape is None or len(shape) != 4 or shape[0] != 1 or shape[3] != 3 or not isinstance(shape[1], int)
                or not isinstance(shape[2], int) or inp[0].type != "tensor(uint8)" or oshape is None
                or len(oshape) != 4 or oshape[1] != 7):
            raise ModelError(f"detector model {path} is not a vessel segmenter (expected one (1, H, W, 3) uint8 "
                             f"input and one (1, 7, H, W) output)")
        try:
            self.calibration = read_calibration(self.session)
        except ValueError as e:
            raise ModelError(f"detector model {path} carries a damaged calibration: {e}") from None
        self.path = path
        self.input_name = inp[0].name
        #: the inference backend (:data:`harborwatch.detect.backends.BACKENDS`)
        self.backend = backend
        try:
            self._run = make_runner(backend, model_bytes, self.session, self.input_name, int(threads))
        except BackendError as e:
            raise ModelError(str(e)) from None
        self.height, self.width = int(shape[1]), int(shape[2])
        if score_threshold is None:
            score_threshold = self.calibration.get("score_threshold", FALLBACK_SCORE_THRESHOLD)
        self.score_threshold = float(score_threshold)
        self.low_score = low_score
        self._blend_cache: dict = {}     # tiled inference: blend weights per image size
        self.nms_iou = float(nms_iou)
        self.min_area = int(self.calibration.get("min_area", MIN_AREA) if min_area is None else min_area)
        self.min_aspect = self.calibration.get("min_aspect", 1.0) if min_aspect is None else min_aspect
        #: instances under this many frame px that touch another one under it join the one they touch most
        #: instead of being dropped by ``min_area`` (:func:`extract_instances` ``min_part_px``; 0: off)
        self.merge_px = check_merge_px(self.calibration.get("merge_px", 0) if merge_px is None else merge_px)
        #: test-time flip (False, True: the mean of the frame's and its mirror image's probabilities for
        #: everything, "boxes": for the masks only)
        self.flip = check_flip(self.calibration.get("flip", False) if flip is None else flip)
        if isinstance(scale, str):
            if scale != "calibrated":
                raise ValueError(f"scale must be 'calibrated', None or a number, got {scale!r}")
            scale = self.calibration.get("scale")             # (tiles without one: scale 1, below)
        if scale is None and tiles is not None:
            scale = 1.0
        if scale is not None:
            scale = _bounded(scale, "scale", 0.05, 4.0, "a number in [0.05, 4] (image px -> network px; 1 = full "
                             "resolution) or None")
        if tiles is not None:
            try:
                tl = tuple(int(v) for v in tiles)
                ok = len(tl) == 2 and all(v >= 1 and v <= 16 and float(v) == float(t) for v, t in zip(tl, tiles))
            except (TypeError, ValueError):
                ok = False
            if not ok:
                raise ValueError(f"tiles must be (columns, rows), two integers in 1..16, got {tiles!r}")
            tiles = tl
        if fuse and scale is None:
            raise ValueError("fuse=True needs scale= or tiles= (it fuses the tiled map with the halved one)")
        #: None: the whole frame letterboxed into one network input (the model card's setting); a factor: the
        #: frame resized by it (1.0 = full resolution) and cut into overlapping network-sized tiles.
        self.scale = scale
        self.tiles = tiles
        self.fuse = bool(fuse)
        tiled = "" if scale is None else "_tiled"
        default_bs = self.calibration.get("box_scale" + tiled, (1.0, 1.0))
        #: (length, beam) factors of the box calibration
        self.box_scale = box_factors(default_bs if box_scale is None else box_scale)
        if box_margin is None:
            box_margin = self.calibration.get("box_margin" + tiled, (0.0, 0.0)) if box_scale is None else (0.0, 0.0)
            if scale is not None and "scale" in self.calibration:      # margins are network px at its scale
                box_margin = tuple(float(v) * self.calibration["scale"] / scale for v in box_margin)
        #: (length, beam) image px the box calibration takes off after the factors
        self.box_margin = box_margins(box_margin)
        #: the box refiner run on the calibrated boxes the aspect filter kept (None: off)
        self.refiner = _refiner(self.calibration.get("refine", False) if refine is None else refine, threads)

    def tile_grid(self, h: int, w: int) -> tuple[list[int], list[int]]:
        """Top-left corners (ys, xs) of the network-sized tiles that cover an h x w (already scaled) image:
        ``tiles`` (columns, rows) if given, else the fewest tiles with at least 32 px overlap; tiles spread
        evenly, the last one flush with the image edge (an image smaller than a tile: one tile, padded)."""
        def starts(n_px: int, t: int, n: Optional[int]) -> list[int]:
            if n_px <= t:
                return [0]
            if n is None:
                n = int(np.ceil((n_px - 32) / (t - 32)))
            n = max(n, int(np.ceil(n_px / t)))
            if n == 1:
                return [0]
            return [int(round(i * (n_px - t) / (n - 1))) for i in range(n)]
        cols, rows = (None, None) if self.tiles is None else self.tiles
        return starts(h, self.height, rows), starts(w, self.width, cols)

    def _letterboxed(self, img: np.ndarray) -> tuple[np.ndarray, float]:
        from .data import letterbox

        box, scale = letterbox(img, self.width, self.height)
        out = self._run(box[None])[0]
        h, w = img.shape[:2]
        nh = max(1, min(self.height, int(round(h * scale))))
        nw = max(1, min(self.width, int(round(w * scale))))
        return np.ascontiguousarray(out[:, :nh, :nw]), scale

    def _tiled(self, img: np.ndarray) -> tuple[np.ndarray, float]:
        orig = img
        H, W = img.shape[:2]
        s = float(self.scale)
        h, w = max(1, int(round(H * s))), max(1, int(round(W * s)))
        if (h, w) != (H, W):
            img = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR)
        th, tw = self.height, self.width
        acc = np.zeros((7, h, w), np.float32)
        for y, x, wt in self._blend_weights(h, w):
            ch, cw = wt.shape
            tile = np.zeros((th, tw, 3), np.uint8)
            tile[:ch, :cw] = img[y:y + th, x:x + tw]
            out = self._run(tile[None])[0][:, :ch, :cw]
            acc[:, y:y + ch, x:x + cw] += out * wt
        if self.fuse:
            # both scales: where the halved (letterboxed) map is more confident of foreground, take it
            small, _ = self._letterboxed(orig)
            up = cv2.resize(np.ascontiguousarray(small.transpose(1, 2, 0)), (w, h),
                            interpolation=cv2.INTER_LINEAR).transpose(2, 0, 1)
            take = (up[1] + up[2]) > (acc[1] + acc[2])
            acc = np.where(take[None], up, acc)
        return acc, s

    def _blend_weights(self, h: int, w: int) -> list:
        """Per tile of an (h, w) image ``(y, x, weights (ch, cw))``, made once per size, the weights of every
        pixel summing to 1 over the tiles: a ramp over 32 px from each tile edge that lies inside the image
        (overlaps are averaged with most weight on the tile further from its own border; borders of the image
        keep 1)."""
        cache = self._blend_cache
        if (h, w) not in cache:
            th, tw = self.height, self.width
            ys, xs = self.tile_grid(h, w)
            ramp = 32.0
            tiles, wsum = [], np.zeros((h, w), np.float32)
            for y in ys:
                for x in xs:
                    ch, cw = min(th, h - y), min(tw, w - x)
                    wy = np.ones(ch, np.float32)
                    wx = np.ones(cw, np.float32)
                    r = (np.arange(ch, dtype=np.float32) + 1) / ramp
                    if y > 0:
                        wy = np.minimum(wy, r)
                    if y + ch < h:
                        wy = np.minimum(wy, r[::-1])
                    r = (np.arange(cw, dtype=np.float32) + 1) / ramp
                    if x > 0:
                        wx = np.minimum(wx, r)
                    if x + cw < w:
                        wx = np.minimum(wx, r[::-1])
                    wt = np.clip(wy[:, None] * wx[None, :], 1e-3, 1.0)
                    tiles.append((y, x, wt))
                    wsum[y:y + ch, x:x + cw] += wt
            cache[(h, w)] = [(y, x, wt / wsum[y:y + wt.shape[0], x:x + wt.shape[1]]) for y, x, wt in tiles]
        return cache[(h, w)]

    @property
    def min_aspect(self) -> float:
        """The smallest length / beam of a returned box not cut by the image border (1: no filter); settable."""
        return self._min_aspect

    @min_aspect.setter
    def min_aspect(self, value: float) -> None:
        self._min_aspect = check_min_aspect(value)

    @property
    def low_score(self) -> Optional[float]:
        """The floor of the second-stage detections (None: only those at ``score_threshold`` or above)."""
        return self._low_score

    @low_score.setter
    def low_score(self, value: Optional[float]) -> None:
        v = None if value is None else _bounded(value, "low_score", 0.0, 1.0, "a score in [0, 1] or None")
        self._low_score = v if v is not None and v < self.score_threshold else None

    @property
    def _floor(self) -> float:
        """The lowest instance score returned (the threshold may have been changed after ``low_score``)."""
        return self.score_threshold if self._low_score is None else min(self.score_threshold, self._low_score)

    def probabilities(self, image_bgr: np.ndarray) -> tuple[np.ndarray, float]:
        """(7, h, w) float32 network-scale probabilities of the image and the scale (network px per image
        px): the letterboxed frame (``scale`` None), or the stitched tiles of the frame resized by ``scale``;
        with a ``flip``, the mean of the frame's and its mirror image's (the map the masks are cut from)."""
        return self._probabilities(_check_image(image_bgr))

    def _probabilities(self, img: np.ndarray) -> tuple[np.ndarray, float]:
        return self._maps(img)[1:]

    def _maps(self, img: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """``(instances, masks, scale)``: the probabilities the instances, scores and classes are taken from,
        those the masks are cut from (the same array unless ``flip == "boxes"``), and the scale."""
        one = self._letterboxed if self.scale is None else self._tiled
        probs, scale = one(img)
        if not self.flip:
            return probs, probs, scale
        mirrored, _ = one(np.ascontiguousarray(img[:, ::-1]))       # mirrored back, averaged in
        mean = np.ascontiguousarray((probs + mirrored[:, :, ::-1]) * np.float32(0.5))
        return (probs if self.flip == "boxes" else mean), mean, scale

    def __call__(self, image_bgr: np.ndarray, frame=None) -> Detections:
        img = _check_image(image_bgr)
        if img.size == 0 or int(img.max()) == int(img.min()):
            return Detections.empty()      # a uniform (e.g. black) frame shows nothing
        probs, mask_probs, _ = self._maps(img)              # checked above
        H, W = img.shape[:2]
        h, w = probs.shape[1:]
        part = int(np.ceil(self.merge_px * (h * w) / (H * W)))      # frame px -> network px
        labels, nearest = extract_instances(probs[:3], min_part_px=part)
        n = int(labels.max())
        if n == 0:
            return Detections.empty()
        fg_small = probs[1] + probs[2]
        flat = labels.ravel()
        counts = np.bincount(flat, minlength=n + 1)
        score = np.bincount(flat, weights=fg_small.ravel(), minlength=n + 1) / np.maximum(counts, 1)
        cls_sum = np.stack([np.bincount(flat, weights=probs[3 + c].ravel(), minlength=n + 1) for c in range(4)], 1)
        # full-resolution masks: upsampled foreground probability, each pixel labelled by the nearest instance
        same = (h, w) == (H, W)
        fg_mask = fg_small if mask_probs is probs else mask_probs[1] + mask_probs[2]
        fg_full = (fg_mask if same else cv2.resize(fg_mask, (W, H), interpolation=cv2.INTER_LINEAR)) > 0.5
        near_full = nearest if same else cv2.resize(nearest, (W, H), interpolation=cv2.INTER_NEAREST)
        near_ok = cv2.dilate((labels > 0).astype(np.uint8), np.ones((3, 3), np.uint8))
        near_ok = (near_ok if same else cv2.resize(near_ok, (W, H), interpolation=cv2.INTER_NEAREST)) > 0
        sx, sy = W / w, H / h
        mx, my = int(np.ceil(2 * sx)) + 1, int(np.ceil(2 * sy)) + 1
        boxes, scores, classes, masks, origins, hulls = [], [], [], [], [], []
        for k, sl in enumerate(ndimage.find_objects(labels), start=1):
            if sl is None or score[k] < self._floor:
                continue      # scored at model scale: no full-resolution work for rejected instances
            y0, y1 = max(0, int(sl[0].start * sy) - my), min(H, int(np.ceil(sl[0].stop * sy)) + my)
            x0, x1 = max(0, int(sl[1].start * sx) - mx), min(W, int(np.ceil(sl[1].stop * sx)) + mx)
            m = fg_full[y0:y1, x0:x1] & near_ok[y0:y1, x0:x1] & (near_full[y0:y1, x0:x1] == k)
            if int(m.sum()) < max(self.min_area, 1):       # (an instance may keep no full-resolution pixel)
                continue
            ys, xs = np.nonzero(m.any(axis=1))[0], np.nonzero(m.any(axis=0))[0]
            m = m[ys[0]:ys[-1] + 1, xs[0]:xs[-1] + 1]
            origin = (x0 + int(xs[0]), y0 + int(ys[0]))
            box, hull = box_from_mask(m, origin)
            if not np.isfinite(box).all() or box[3] <= 0:
                continue
            boxes.append(box), scores.append(float(np.clip(score[k], 0.0, 1.0)))
            classes.append(int(np.argmax(cls_sum[k]))), masks.append(m), origins.append(origin), hulls.append(hull)
        if not boxes:
            return Detections.empty()
        det = Detections(boxes=np.array(boxes), scores=np.array(scores), classes=np.array(classes), masks=masks,
                         mask_origins=np.array(origins, np.int64), hulls=hulls)
        keep = rotated_nms(det.boxes, det.scores, self.nms_iou, self._floor)
        det = det.select(keep)
        if (self.box_scale != (1.0, 1.0) or self.box_margin != (0.0, 0.0)) and len(det):
            det.boxes, det.hulls = scale_boxes(det.boxes, det.hulls, self.box_scale, self.box_margin)
        if self.min_aspect > 1.0 and len(det):
            # the border test on the boxes the tracker gets: a box exempt here is one the tracker completes
            det = det.select(np.flatnonzero(vessel_shaped(det.boxes, self.min_aspect, (W, H))))
        if self.refiner is not None and len(det):
            # after the aspect filter: the refiner was trained on vessels, and a squat blob it elongated would
            # pass the filter (held-out occlusion scenes: 226 false positives on birds and drones)
            old = det.boxes
            det.boxes = self.refiner(img, old)
            if det.hulls is not None:
                det.hulls = [move_outline(h, o, n) for h, o, n in zip(det.hulls, old, det.boxes)]
        return det
