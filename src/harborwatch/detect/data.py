"""Training and evaluation samples for the vessel segmenter, rendered by the project's simulator.

A *scene* is ``(preset, seed, options)``; from each, a few frames at spread-out times are rendered at
1280 x 720 and brought to the model scale (:data:`MODEL_W` x :data:`MODEL_H` letterbox, i.e. halved).  Per
pixel of the model-scale label map (truth vessel ids, occluded parts unlabelled):

* ``sem``: 0 background, 1 vessel interior, 2 vessel boundary — a foreground pixel whose 3 x 3 neighbourhood
  holds another label (water or *another vessel*), so touching vessels (moored side by side, colliding) are
  split by a boundary band and their interiors stay separate connected components;
* ``cls``: the vessel's class index into :data:`harborwatch.CLASSES` on foreground, 255 (ignored) elsewhere.

Scenes are drawn deterministically from a seed (:func:`scene_list`): mostly ``random`` traffic with varied
ground sample distance, harbor style, weather, camera motion, moored count and occluders, plus the paper's
presets.  Training and held-out scenes use disjoint seed ranges (:data:`HELDOUT_SEED0`).

*Zoom* (scale augmentation): :func:`render_samples` with ``image_scale=1`` keeps the frames at full
resolution with their label maps, and :func:`random_crops` with ``zoom=(lo, hi)`` resizes each crop so that
one network px covers ``1 / z`` frame px, ``z`` drawn log-uniformly in ``[lo, hi]`` (0.5 = the halved frame
the letterboxed detector sees, 1 = full resolution, as tiled inference ``Detector(scale=1)`` sees it).  The
targets are then computed from the resized label map, so the boundary band stays one network px wide at
every zoom.

>>> s = scene_list(3, seed=0); len(s), s[0][0] in PRESET_WEIGHTS
(3, True)
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Iterable, Optional

import cv2
import numpy as np

from ..types import CLASSES

#: Model input size (width, height): a 1280 x 720 frame is halved to 640 x 360 and padded below to 384.
MODEL_W, MODEL_H = 640, 384
#: Scene seeds at or above this are never used for training (held-out evaluation).
HELDOUT_SEED0 = 100_000
#: Training scene seeds start here: seeds below are the evaluation scenes of the presets (Table 1 at seed 0,
#: detector tuning at seeds 1-2, TTC at seeds 0-4, ...), which training must never see.
TRAIN_SEED0 = 1_000
#: Scene kind -> its default relative share of the training scenes (``scene_list(weights=...)`` replaces it).
#: ``quay`` (none by default): a random port under a hovering or still drone with 3-6 vessels moored at
#: its quays, grey patrol boats at eight times their weight in the traffic under way
#: (:data:`QUAY_MOORED_KINDS`).
PRESET_WEIGHTS = {"random": 0.72, "static-1": 0.05, "static-2": 0.05, "occlusion": 0.05, "moving-uav": 0.05,
                  "all-vs-all": 0.04, "angle": 0.04, "quay": 0.0}
#: The moored kinds of a ``quay`` scene (the ``random`` preset's ``moored_kinds``): the traffic's weights
#: with patrol boats at 4 instead of 0.5.  Grey patrol boats moored along a grey quay were the ferries the
#: detector missed in every held-out frame (``models/detector.md``); the other scene kinds moor one in ~20
#: scenes.
QUAY_MOORED_KINDS = "container=1,tanker=0.6,bulk=0.4,ferry=1,patrol=4,tug=1.5,yacht=1.2,small=1.5"

__all__ = ["MODEL_W", "MODEL_H", "HELDOUT_SEED0", "TRAIN_SEED0", "Samples", "scene_list", "render_samples",
           "targets_from_labels", "letterbox", "PRESET_WEIGHTS", "QUAY_MOORED_KINDS", "random_crops", "crop_resized",
           "scene_shares"]


@dataclass
class Samples:
    """Training arrays: ``images`` (N, h, w, 3) uint8 BGR, ``sem`` (N, h, w) uint8 in {0, 1, 2}, ``cls``
    (N, h, w) uint8 class index or 255; ``frames`` a list of (preset, seed, options, t) per sample.

    ``image_scale``: stored px per frame px (0.5: model scale, the letterboxed halved frame; 1: full
    resolution).  ``labels`` (N, h, w) uint16 vessel ids (0 = none), kept for zoomed crops
    (:func:`random_crops`), which recompute ``sem`` from them; None when not kept."""

    images: np.ndarray
    sem: np.ndarray
    cls: np.ndarray
    frames: list
    image_scale: float = 0.5
    labels: Optional[np.ndarray] = None

    def __len__(self) -> int:
        return len(self.images)


def scene_shares(weights: dict[str, float]) -> np.ndarray:
    """The relative ``weights`` of scene kinds as one share per kind of :data:`PRESET_WEIGHTS` (in its order,
    0 for kinds left out, the largest 1); ``ValueError`` on an unknown kind or weights that are not finite
    numbers >= 0, or all zero.

    >>> scene_shares({"static-1": 2, "random": 4}).tolist()
    [1.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    """
    unknown = sorted(set(weights) - set(PRESET_WEIGHTS))
    if unknown:
        raise ValueError(f"unknown scene kind {', '.join(unknown)}; expected among {', '.join(PRESET_WEIGHTS)}")
    try:
        p = np.array([float(weights.get(k, 0.0)) for k in PRESET_WEIGHTS])
    except (TypeError, ValueError):
        p = np.array([np.nan])
    if not (np.all(np.isfinite(p)) and np.all(p >= 0) and p.sum() > 0):
        raise ValueError(f"scene weights must be finite numbers >= 0, not all zero; got {dict(weights)}")
    return p / p.max()                                # (huge finite weights must not overflow a sum)


def scene_list(n: int, seed: int = 0, heldout: bool = False,
               weights: Optional[dict[str, float]] = None) -> list[tuple[str, int, dict]]:
    """``n`` scenes ``(preset, scene_seed, options)`` drawn deterministically from ``seed``.

    ``weights`` (default :data:`PRESET_WEIGHTS`) gives the relative share of each scene kind, keys among
    :data:`PRESET_WEIGHTS`'s; kinds left out are not drawn.  Raises ``ValueError`` on an unknown kind or
    weights that are negative, non-finite or all zero.

    Scene seeds are ``TRAIN_SEED0 + seed * 10007 + k`` (training) or ``HELDOUT_SEED0 + seed * 10007 + k``
    (held out); both stay clear of the preset seeds below :data:`TRAIN_SEED0` that the evaluations use.

    >>> min(s for _, s, _ in scene_list(50, seed=0)) >= TRAIN_SEED0
    True
    """
    p = scene_shares(PRESET_WEIGHTS if weights is None else weights)
    rng = np.random.default_rng([seed, 4242, int(heldout)])
    names = list(PRESET_WEIGHTS)
    out = []
    base = (HELDOUT_SEED0 if heldout else TRAIN_SEED0) + seed * 10007
    for k in range(n):
        preset = str(rng.choice(names, p=p / p.sum()))
        opts: dict = {}
        if preset == "random":
            harbor = str(rng.choice(["port", "marina", "open"], p=[0.4, 0.4, 0.2]))
            opts = {"harbor": harbor, "gsd": float(np.round(rng.uniform(0.15, 0.5), 3)),
                    "weather": str(rng.choice(["clear", "haze", "fog", "dusk", "random"])),
                    "camera": str(rng.choice(["still", "hover", "flying"], p=[0.3, 0.5, 0.2])),
                    "vessels": int(rng.integers(1, 12)),
                    "occluders": bool(rng.random() < 0.3), "collisions": int(rng.integers(0, 3))}
            if harbor != "open":
                opts["moored"] = int(rng.integers(0, 10 if harbor == "marina" else 5))
        elif preset == "quay":
            preset = "random"
            opts = {"harbor": "port", "gsd": float(np.round(rng.uniform(0.25, 0.45), 3)),
                    "weather": str(rng.choice(["clear", "haze", "dusk", "random"])),
                    "camera": str(rng.choice(["still", "hover"], p=[0.3, 0.7])),
                    "vessels": int(rng.integers(1, 7)), "moored": int(rng.integers(3, 7)),
                    "occluders": bool(rng.random() < 0.2), "collisions": int(rng.integers(0, 2)),
                    "moored_kinds": QUAY_MOORED_KINDS}
        elif preset == "angle":
            preset = f"angle-{int(rng.integers(10, 171))}"
        out.append((preset, base + k, opts))
    return out


def letterbox(image: np.ndarray, width: int = MODEL_W, height: int = MODEL_H,
              interpolation: int = cv2.INTER_AREA) -> tuple[np.ndarray, float]:
    """Resize ``image`` (H, W[, C]) to fit ``width`` x ``height`` keeping its aspect, pad below/right with 0.

    Returns ``(padded, scale)`` with model px = image px * scale (pixel centres: ``(x + 0.5) * scale - 0.5``).
    """
    h, w = image.shape[:2]
    scale = min(width / w, height / h)
    nw, nh = max(1, min(width, int(round(w * scale)))), max(1, min(height, int(round(h * scale))))
    small = cv2.resize(image, (nw, nh), interpolation=interpolation)
    out = np.zeros((height, width) + image.shape[2:], dtype=image.dtype)
    out[:nh, :nw] = small
    return out, scale


def targets_from_labels(labels: np.ndarray, classes_by_id: dict[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """``sem`` (h, w) uint8 and ``cls`` (h, w) uint8 from a label map (h, w) of vessel ids (0 = none).

    >>> lab = np.zeros((5, 8), np.uint16); lab[1:4, 1:4] = 1; lab[1:4, 4:7] = 2
    >>> sem, cls = targets_from_labels(lab, {1: 0, 2: 3}); sem[2].tolist()
    [0, 2, 1, 2, 2, 1, 2, 0]
    """
    lab = np.ascontiguousarray(labels, dtype=np.uint16)
    k = np.ones((3, 3), np.uint8)
    hi = cv2.dilate(lab, k, borderType=cv2.BORDER_REPLICATE)
    lo = cv2.erode(lab, k, borderType=cv2.BORDER_REPLICATE)
    fg = lab > 0
    sem = np.where(fg, np.where(hi != lo, 2, 1), 0).astype(np.uint8)
    lut = np.full(int(lab.max()) + 1, 255, np.uint8)
    for vid, c in classes_by_id.items():
        if 0 < vid < len(lut):
            lut[vid] = c
    cls = lut[lab]
    return sem, cls


def _render_scene(preset: str, seed: int, opts: dict, n_frames: int, rng: np.random.Generator):
    from ..sim import build_scenario
    from ..sim.render import Renderer

    sc = build_scenario(preset, seed=seed, **opts)
    r = Renderer(sc.world, sc.camera, seed=seed)
    classes = {int(v.id): CLASSES.index(v.cls) for v in sc.world.vessels}
    dur = float(sc.horizon)
    times = np.sort(rng.uniform(0.0, max(dur - 1.0 / sc.fps, 0.0), n_frames))
    for t in times:
        idx = int(round(t * sc.fps))
        f = r.render(idx / sc.fps, idx)
        yield sc, classes, idx / sc.fps, f


def render_samples(scenes: Iterable[tuple[str, int, dict]], frames_per_scene: int = 3, seed: int = 0,
                   progress: bool = True, full: bool = False, image_scale: float = 0.5) -> Samples | list:
    """Render every scene's frames; :class:`Samples` letterboxed at ``image_scale`` (0.5: model scale; 1:
    full resolution, with the label maps kept for zoomed crops), or (``full=True``) a list of full-resolution
    ``(image, labels, classes_by_id, (preset, seed, options, t))`` for evaluation.  A scene the simulator
    cannot lay out (:class:`~harborwatch.sim.scenarios.ScenarioError`) is skipped with a warning; more than
    a tenth of them (at least two) raise ``ValueError``."""
    from tqdm import tqdm

    scenes = list(scenes)
    if not (isinstance(image_scale, (int, float)) and 0.5 <= image_scale <= 1.0):
        raise ValueError(f"image_scale must be in [0.5, 1] (stored px per frame px), got {image_scale!r}")
    keep_labels = image_scale != 0.5
    box_w, box_h = int(round(MODEL_W * image_scale / 0.5)), int(round(MODEL_H * image_scale / 0.5))
    rng = np.random.default_rng([seed, 99])
    images, sems, clss, frames, full_out, labs = [], [], [], [], [], []
    from ..sim.scenarios import ScenarioError

    skipped = []
    for preset, s, opts in tqdm(scenes, desc="render scenes", disable=not progress, leave=False):
        try:
            rendered = list(_render_scene(preset, s, opts, frames_per_scene, rng))
        except ScenarioError as e:
            # a drawn combination the simulator cannot lay out (e.g. too many collisions for the area)
            skipped.append((preset, s, str(e)))
            continue
        for sc, classes, t, f in rendered:
            meta = (preset, s, opts, t)
            if full:
                full_out.append((f.image, f.labels, classes, meta))
                continue
            img, _ = letterbox(f.image, box_w, box_h)
            lab, _ = letterbox(f.labels, box_w, box_h, interpolation=cv2.INTER_NEAREST)
            sem, cls = targets_from_labels(lab, classes)
            images.append(img), sems.append(sem), clss.append(cls), frames.append(meta)
            if keep_labels:
                labs.append(np.ascontiguousarray(lab, dtype=np.uint16))
    if skipped:
        what = (f"{len(skipped)} of {len(scenes)} scenes could not be laid out, e.g. {skipped[0][0]} seed "
                f"{skipped[0][1]}: {skipped[0][2]}")
        if len(skipped) > max(1, len(scenes) // 10):
            raise ValueError(what)     # more than the odd unlucky draw: a bug in the scene options, not bad luck
        warnings.warn(what + " (skipped)", stacklevel=2)
    if full:
        return full_out
    return Samples(np.stack(images), np.stack(sems), np.stack(clss), frames, float(image_scale),
                   np.stack(labs) if keep_labels else None)


def crop_resized(samples: Samples, i: int, y0: int, x0: int, region: int, out: int, with_labels: bool = False
                 ) -> tuple[np.ndarray, ...]:
    """Sample ``i``'s square ``region`` (stored px, top-left ``y0, x0``) resized to ``out`` px: image by area
    averaging, class map by nearest, ``sem`` recomputed from the nearest-resized label map (so its boundary
    band is one output px wide); the stored arrays themselves when ``region == out``.  ``with_labels``: the
    (nearest-resized) label map as a fourth array (needs ``samples.labels``)."""
    sl = (i, slice(y0, y0 + region), slice(x0, x0 + region))
    im, cl = samples.images[sl], samples.cls[sl]
    if with_labels and samples.labels is None:
        raise ValueError("label crops need samples rendered with their label maps (image_scale > 0.5)")
    if region == out:
        return (im, samples.sem[sl], cl) + ((samples.labels[sl],) if with_labels else ())
    if samples.labels is None:
        raise ValueError("resized crops need samples rendered with their label maps (image_scale > 0.5)")
    im = cv2.resize(im, (out, out), interpolation=cv2.INTER_AREA)
    cl = cv2.resize(cl, (out, out), interpolation=cv2.INTER_NEAREST)
    lab = cv2.resize(samples.labels[sl], (out, out), interpolation=cv2.INTER_NEAREST)
    return (im, targets_from_labels(lab, {})[0], cl) + ((lab,) if with_labels else ())


def random_crops(samples: Samples, n: int, size: int, rng: np.random.Generator,
                 p_vessel: float = 0.8, augment: bool = True,
                 zoom: Optional[tuple[float, float]] = None,
                 centres: Optional[list[Optional[tuple[int, int, int]]]] = None,
                 with_labels: bool = False) -> tuple[np.ndarray, ...]:
    """``n`` square crops ``size`` px (``(n, size, size, 3)`` uint8, ``(n, size, size)`` sem, cls), each centred
    near a vessel pixel with probability ``p_vessel`` (of a class drawn uniformly among the frame's); with
    ``augment``: flips, 90 degree turns, brightness/contrast, blur and noise.

    ``centres``: ``n`` entries, each None (drawn as above) or ``(sample, y, x)``, a stored px that crop must
    hold (placed as a drawn vessel pixel is).  ``with_labels``: two more arrays, the crops' vessel ids ``(n,
    size, size)`` uint16 (turned and flipped with them) and the sample index of each crop ``(n,)``.

    ``zoom``: ``(lo, hi)`` network px per frame px, each crop's drawn log-uniformly (None: the samples' own
    ``image_scale``, no resizing).  A crop at zoom ``z`` covers ``size * image_scale / z`` stored px, resized
    to ``size`` (area averaging for the image, nearest for the label map, from which ``sem`` is recomputed).
    Zooming above the stored scale is refused (it would upsample), and zooming needs ``samples.labels``."""
    N, H, W = samples.sem.shape
    if zoom is not None:
        lo, hi = (float(v) for v in zoom)
        if not (0 < lo <= hi <= samples.image_scale + 1e-9):
            raise ValueError(f"zoom must be (lo, hi) with 0 < lo <= hi <= the samples' image_scale "
                             f"{samples.image_scale}, got {zoom!r}")
        if samples.labels is None and (lo, hi) != (samples.image_scale, samples.image_scale):
            raise ValueError("zoomed crops need samples rendered with their label maps (image_scale > 0.5)")
    imgs = np.empty((n, min(size, H, W), min(size, H, W), 3), np.uint8)
    sems = np.empty(imgs.shape[:3], np.uint8)
    clss = np.empty(imgs.shape[:3], np.uint8)
    if centres is not None and len(centres) != n:
        raise ValueError(f"centres must have one entry per crop ({n}), got {len(centres)}")
    labs = np.empty(imgs.shape[:3], np.uint16) if with_labels else None
    frames = np.empty(n, np.int64)
    for j in range(n):
        given = None if centres is None else centres[j]
        i = int(rng.integers(N)) if given is None else int(given[0])
        # this crop's extent in stored px: `size` network px at zoom z
        f = 1.0 if zoom is None else float(np.exp(rng.uniform(np.log(lo), np.log(hi)))) / samples.image_scale
        region = min(int(round(size / f)), H, W)
        fg = None if given is None else (int(given[1]), int(given[2]))
        if given is None and rng.random() < p_vessel:
            # a class drawn uniformly among those in the frame, then one of its pixels: small craft (few
            # pixels each) are centred as often as large ships
            present = np.unique(samples.cls[i])
            present = present[present != 255]
            if len(present):
                ys, xs = np.nonzero(samples.cls[i] == present[int(rng.integers(len(present)))])
                q = int(rng.integers(len(ys)))
                fg = (ys[q], xs[q])
        if fg is None:
            y0, x0 = int(rng.integers(H - region + 1)), int(rng.integers(W - region + 1))
        else:
            y0 = int(np.clip(fg[0] - rng.integers(region // 8, region - region // 8), 0, H - region))
            x0 = int(np.clip(fg[1] - rng.integers(region // 8, region - region // 8), 0, W - region))
        im, se, cl, *lab = crop_resized(samples, i, y0, x0, region, imgs.shape[1], with_labels=with_labels)
        if augment:
            k = int(rng.integers(4))
            im, se, cl, *lab = (np.rot90(a, k) for a in (im, se, cl, *lab))
            if rng.random() < 0.5:
                im, se, cl, *lab = (a[:, ::-1] for a in (im, se, cl, *lab))
            im = im.astype(np.float32)
            im = (im - 128.0) * rng.uniform(0.75, 1.3) + 128.0 + rng.uniform(-30, 30)
            im *= rng.uniform(0.9, 1.1, size=3).astype(np.float32)  # colour cast
            if rng.random() < 0.25:
                im = cv2.GaussianBlur(im, (0, 0), float(rng.uniform(0.5, 1.3)))
            if rng.random() < 0.3:
                im += rng.normal(0.0, rng.uniform(2, 8), im.shape).astype(np.float32)
            im = np.clip(im, 0, 255).astype(np.uint8)
        imgs[j], sems[j], clss[j], frames[j] = im, se, cl, i
        if with_labels:
            labs[j] = lab[0]
    return (imgs, sems, clss) + ((labs, frames) if with_labels else ())
