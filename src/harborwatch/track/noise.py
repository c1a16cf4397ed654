"""A detector simulator: truth boxes -> realistic noisy :class:`harborwatch.Detections`.

Used to evaluate the tracker before (and independently of) the real detector.  Per frame, for each truth
vessel (a row of ``truth/objects.csv``):

* it is *missed* with probability ``miss_rate`` when fully visible, rising linearly to 1 at
  ``min_visibility`` (a half-hidden vessel is often lost by a segmentation network); never detected below;
* its box gets Gaussian jitter, per class (:data:`CLASS_NOISE`, std per px of length plus a floor): small
  craft are noisier in relative terms than ships, whose long straight sides fix the box well; jitter grows
  as ``1 / visibility`` when partly hidden; the length/beam read of a nearly square box may flip naturally
  (the result is normalised, ``length >= beam``);
* its score is drawn from ``Beta(score_a, score_b)`` (mostly 0.8-1), its class is confused with
  ``class_confusion`` probability.

Plus false positives: ``clutter_rate`` (Poisson mean per frame) isolated one-frame blobs the size of small
craft (glint, wake, buoys), and, in scenes with occluders (a bird or drone close to the lens, like the paper's
detector that took the flying occluder for class 1), a detection on each active occluder with probability
``occluder_rate`` per frame, its box the occluder's footprint with large jitter.  False-positive scores are
drawn from ``Uniform(*fp_score)``.

**Hulls** (what a mask detector gives besides the box): with ``hulls`` (the exact projected hull outline of
each truth row, px), each detected vessel also gets an instance hull: its true outline moved by the SAME
jitter as its box (:func:`harborwatch.geometry.move_outline` from the true box onto the noisy one: shift, rotation, and scale
along the box axes), so box and hull agree (the noisy box is the hull's enclosing box at the box's angle),
then its convex hull (:func:`harborwatch.geometry.convex_hull`).  False positives get no hull (``None``).  The
random draws are those of the boxes-only model, so the boxes are identical with and without hulls.

Deterministic given the seed.  Example::

    >>> import pandas as pd
    >>> truth = pd.DataFrame({"frame": [0], "time": [0.0], "id": [1], "class": ["tug"], "cx": [100.0],
    ...                       "cy": [80.0], "length": [60.0], "beam": [18.0], "angle": [0.3], "vx": [0.0],
    ...                       "vy": [0.0], "visibility": [1.0]})
    >>> frames = detections_from_truth(truth, seed=1, model=NoiseModel(miss_rate=0.0, clutter_rate=0.0))
    >>> frames[0][0], len(frames[0][2])
    (0, 1)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Sequence

import numpy as np
import pandas as pd

from harborwatch.types import CLASSES, Detections


@dataclass(frozen=True)
class ClassNoise:
    """Box jitter of one class: centre std ``pos_rel * length + pos_px`` px, size std ``size_rel * size +
    pos_px`` px, angle std ``angle_deg`` degrees."""

    pos_rel: float
    pos_px: float
    size_rel: float
    angle_deg: float


#: Tracker settings for these detections: they are whole truth boxes, reaching past the image border where
#: the vessel does, which a border never cuts; the tracker's completion of boxes cut by the border
#: (:mod:`.border`) is for detectors that see only the image.
TRACKER_PARAMS: dict = {"border_px": None}

#: Per-class jitter (the mask edge of a 200 m ship moves by a fraction of a percent of its length between
#: frames; a yacht's outline, a few dozen px, is dominated by blur and its wake).
CLASS_NOISE: dict[str, ClassNoise] = {
    "large": ClassNoise(pos_rel=0.003, pos_px=0.5, size_rel=0.006, angle_deg=0.3),
    "ferry": ClassNoise(pos_rel=0.005, pos_px=0.5, size_rel=0.01, angle_deg=0.5),
    "tug": ClassNoise(pos_rel=0.008, pos_px=0.5, size_rel=0.015, angle_deg=0.8),
    "small": ClassNoise(pos_rel=0.012, pos_px=0.5, size_rel=0.025, angle_deg=1.5),
}


@dataclass(frozen=True)
class NoiseModel:
    """Settings of the detector simulator (see the module docstring)."""

    miss_rate: float = 0.05
    min_visibility: float = 0.5
    class_noise: dict[str, ClassNoise] = field(default_factory=lambda: dict(CLASS_NOISE))
    scale: float = 1.0                   # multiplies every jitter std
    class_confusion: float = 0.02
    score_a: float = 12.0
    score_b: float = 1.5
    clutter_rate: float = 0.05           # Poisson mean of clutter false positives per frame
    clutter_size: tuple[float, float] = (10.0, 40.0)  # px length range of clutter blobs
    occluder_rate: float = 0.5           # chance per frame that an active bird/drone occluder is detected
    occluder_kinds: tuple[str, ...] = ("bird", "drone")
    fp_score: tuple[float, float] = (0.3, 0.75)


def _jitter_std(cls_names: Sequence[str], length: np.ndarray, beam: np.ndarray, model: NoiseModel
                ) -> np.ndarray:
    """(N, 5) std of (cx, cy, length, beam, angle)."""
    default = model.class_noise.get("tug", CLASS_NOISE["tug"])
    rows = []
    for name, l, b in zip(cls_names, length, beam):
        c = model.class_noise.get(str(name), default)
        pos = c.pos_rel * l + c.pos_px
        rows.append((pos, pos, c.size_rel * l + c.pos_px, c.size_rel * b + c.pos_px, np.radians(c.angle_deg)))
    return np.asarray(rows, dtype=np.float64).reshape(-1, 5) * model.scale


def _normalise(boxes: np.ndarray) -> np.ndarray:
    from harborwatch.geometry import normalize_boxes

    return np.asarray(normalize_boxes(boxes), dtype=np.float64).reshape(-1, 5)


def _jittered_hulls(hulls: Sequence[Any], boxes: np.ndarray, noisy: np.ndarray) -> list:
    """Each outline (K, 2) or None moved from its true box (N, 5) onto its noisy box (N, 5), convex hull."""
    from harborwatch.geometry import convex_hull, move_outline

    out = []
    for h, b, nb in zip(hulls, boxes, noisy):
        pts = None if h is None else np.asarray(h, dtype=np.float64).reshape(-1, 2)
        if pts is None or len(pts) < 3 or not np.isfinite(pts).all():
            out.append(None)
            continue
        hull = convex_hull(move_outline(pts, b, nb))
        out.append(hull if len(hull) >= 3 else None)
    return out


def noisy_detections(truth: pd.DataFrame, rng: np.random.Generator, model: NoiseModel = NoiseModel(),
                     occluders: Iterable[Any] = (), time_s: float | None = None,
                     image_size: tuple[int, int] | None = None,
                     hulls: Sequence[Any] | None = None) -> Detections:
    """Detections for ONE frame's truth rows (columns of ``truth/objects.csv``).

    ``occluders``: objects with ``kind``, ``size``, ``angle``, ``active(t)``, ``position(t)`` (the simulator's
    ``OccluderSpec``); ``time_s`` is needed for them.  ``image_size`` ``(width, height)`` bounds clutter (else
    the truth's extent).  ``hulls``: None (boxes only), or one true projected outline (K_i, 2) px per truth
    row, in the rows' order (None for a row without one).  Returns Detections with boxes (N, 5), scores,
    classes, no embeddings, and with ``hulls`` given N hulls (None for false positives and rows without an
    outline).
    """
    n = len(truth)
    boxes = truth[["cx", "cy", "length", "beam", "angle"]].to_numpy(np.float64).reshape(-1, 5)
    vis = truth["visibility"].to_numpy(np.float64) if "visibility" in truth else np.ones(n)
    vis = np.where(np.isfinite(vis), vis, 0.0)
    names = truth["class"].astype(str).to_numpy() if "class" in truth else np.full(n, "tug")
    # detection probability: (1 - miss_rate) when fully visible, down to 0 at min_visibility
    frac = np.clip((vis - model.min_visibility) / max(1.0 - model.min_visibility, 1e-9), 0.0, 1.0)
    p_det = (1.0 - model.miss_rate) * frac
    u = rng.random(n)
    std = _jitter_std(names, boxes[:, 2], boxes[:, 3], model) / np.maximum(vis, 0.3)[:, None]
    noise = rng.standard_normal((n, 5)) * std
    scores = rng.beta(model.score_a, model.score_b, n)
    cls = np.array([CLASSES.index(c) if c in CLASSES else 0 for c in names], dtype=np.int64)
    confuse = rng.random(n) < model.class_confusion
    cls = np.where(confuse, rng.integers(0, len(CLASSES), n), cls)
    keep = (u < p_det) & np.isfinite(boxes).all(axis=1)
    if hulls is not None and len(hulls) != n:
        raise ValueError(f"noisy_detections: {len(hulls)} hulls for {n} truth rows")
    out_boxes = [boxes[keep] + noise[keep]]
    out_hulls: list = []
    if hulls is not None:
        noisy = out_boxes[0].copy()
        noisy[:, 2:4] = np.maximum(np.abs(noisy[:, 2:4]), 0.5)
        out_hulls = _jittered_hulls([hulls[i] for i in np.flatnonzero(keep)], boxes[keep], noisy)
    out_scores = [scores[keep]]
    out_cls = [cls[keep]]

    # clutter false positives
    n_clutter = rng.poisson(model.clutter_rate)
    if n_clutter:
        if image_size is not None:
            w, h = image_size
            x0, y0, x1, y1 = 0.0, 0.0, float(w), float(h)
        elif n:
            x0, y0 = boxes[:, :2].min(axis=0) - 50
            x1, y1 = boxes[:, :2].max(axis=0) + 50
        else:
            x0, y0, x1, y1 = 0.0, 0.0, 640.0, 480.0
        length = rng.uniform(*model.clutter_size, n_clutter)
        out_boxes.append(np.stack([rng.uniform(x0, x1, n_clutter), rng.uniform(y0, y1, n_clutter), length,
                                   length * rng.uniform(0.25, 0.6, n_clutter),
                                   rng.uniform(-np.pi / 2, np.pi / 2, n_clutter)], axis=1))
        out_scores.append(rng.uniform(*model.fp_score, n_clutter))
        out_cls.append(np.full(n_clutter, CLASSES.index("small")))

    # false positives on occluders (birds, drones close to the lens)
    if time_s is not None:
        for occ in occluders:
            if getattr(occ, "kind", "") not in model.occluder_kinds or not occ.active(time_s):
                continue
            if rng.random() >= model.occluder_rate:
                continue
            x, y = occ.position(time_s)
            size = float(occ.size)
            box = np.array([x, y, size * rng.uniform(0.6, 0.9), size * rng.uniform(0.25, 0.5),
                            float(getattr(occ, "angle", 0.0)) + rng.normal(0, 0.15)])
            box[:2] += rng.normal(0, 0.05 * size, 2)
            out_boxes.append(box[None])
            out_scores.append(rng.uniform(*model.fp_score, 1))
            out_cls.append(np.array([1]))

    all_boxes = np.concatenate(out_boxes, axis=0)
    all_boxes[:, 2:4] = np.maximum(np.abs(all_boxes[:, 2:4]), 0.5)  # jitter never makes a size <= 0
    if hulls is not None:
        out_hulls += [None] * (len(all_boxes) - len(out_hulls))      # false positives: no mask hull
    return Detections(boxes=_normalise(all_boxes) if len(all_boxes) else np.zeros((0, 5)),
                      scores=np.clip(np.concatenate(out_scores), 0.0, 1.0),
                      classes=np.concatenate(out_cls).astype(np.int64),
                      hulls=out_hulls if hulls is not None else None)


def detections_from_truth(truth: pd.DataFrame, seed: int = 0, model: NoiseModel = NoiseModel(),
                          occluders: Iterable[Any] = (), image_size: tuple[int, int] | None = None,
                          frames: Sequence[tuple[int, float]] | None = None,
                          outlines: Callable[[int, float, pd.DataFrame], Sequence[Any] | None] | None = None
                          ) -> list[tuple[int, float, Detections]]:
    """Noisy detections for every frame of a truth table: a list of ``(frame, time_s, Detections)``.

    ``frames``: ``(frame, time_s)`` pairs to produce (so frames where no vessel is in view still appear,
    with only false positives); default every frame present in ``truth``, with its time.  ``outlines``:
    None (boxes only) or ``outlines(frame, time_s, rows)`` -> the true projected outline (K, 2) px of each of
    that frame's truth ``rows`` (None entries allowed), which the detections' hulls are made from
    (:func:`noisy_detections`); the boxes are the same either way.
    """
    rng = np.random.default_rng(seed)
    occluders = list(occluders)
    groups = {int(f): g for f, g in truth.groupby("frame", sort=True)}
    if frames is None:
        frames = [(int(f), float(t)) for f, t in truth.groupby("frame")["time"].first().items()]
    empty = truth.iloc[0:0]
    out = []
    for f, t in frames:
        rows = groups.get(int(f), empty)
        hulls = None if outlines is None else outlines(int(f), float(t), rows)
        if hulls is None and outlines is not None:
            hulls = [None] * len(rows)
        out.append((int(f), float(t), noisy_detections(rows, rng, model, occluders, float(t), image_size,
                                                       hulls=hulls)))
    return out


__all__ = ["ClassNoise", "CLASS_NOISE", "NoiseModel", "noisy_detections", "detections_from_truth", "TRACKER_PARAMS"]
