"""Train, evaluate and export the vessel segmenter (torch; training only).

    python -m harborwatch.detect.train --out src/harborwatch/models/detector.onnx --seed 0 \
        [--scenes N] [--frames-per-scene K] [--steps S] [--batch B] [--crop PX] [--heldout-scenes M] \
        [--zoom LO HI] [--mix KIND=W,...] [--hard-crops F] [--init FILE] [--cache FILE]

1. Data (:mod:`harborwatch.detect.data`): ``--scenes`` simulated scenes (mostly ``random`` traffic with varied
   gsd, harbor, weather, camera, moored vessels, occluders and designed collisions, plus the paper's
   presets), ``--frames-per-scene`` frames each, halved to model scale, with per-pixel targets background /
   interior / boundary and the vessel class.
2. Training: ``--steps`` Adam steps (one-cycle learning rate) on random ``--crop`` px square crops (mostly
   centred on vessels; flips, 90 degree turns, brightness/contrast, colour cast, blur, noise); loss = class-
   weighted cross entropy of the 3 semantic channels (vessel pixels also weighted by class) + 0.5 x cross
   entropy of the vessel class on vessel pixels.  ``--hard-crops F`` centres the share F of the crops on
   vessels drawn in proportion to their running loss (:class:`InstanceHardness`).  ``--zoom LO HI`` (scale
   augmentation) keeps the frames at full resolution and takes each crop at a zoom drawn log-uniformly in
   [LO, HI] network px per frame px (0.5: the halved frame; 1: full resolution, as tiled inference sees it).
   ``--max-minutes`` stops the optimisation early (recorded in the card) on a slow machine; the learning-rate
   schedule follows whichever of steps or time runs out first, so it still anneals.
3. Export to ONNX (opset 17): input ``image`` (1, 384, 640, 3) uint8 BGR, output ``probs`` (1, 7, 384, 640)
   (softmax of both heads); ONNX Runtime is checked against torch (max abs difference).
4. Held-out evaluation (scene seeds never trained on) of the exported model through the run-time
   :class:`harborwatch.detect.Detector` on full 1280 x 720 frames (:func:`evaluate_detector`).
5. Model card (``.md`` beside the model): command, seed, data, training time, accuracy, speed.

The file is written uncalibrated.  Before it is used (or shipped as ``src/harborwatch/models/detector.onnx``),
choose and store its operating point on held-out scenes: ``python -m harborwatch.eval.table1_tune --out DIR
--model FILE --calibrate`` (:mod:`harborwatch.detect.calibration`).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from .._weights import parse_weights
from ..types import CLASSES
from .data import PRESET_WEIGHTS, scene_shares

__all__ = ["TrainConfig", "InstanceHardness", "train", "load_exported_weights", "unfold_batch_norms", "export_onnx",
           "evaluate_detector", "main"]

#: Loss weights of background / interior / boundary (the boundary band is rare and decides the split).
SEM_WEIGHTS = (1.0, 1.0, 2.5)
#: Extra loss weight of a vessel pixel by class (large, ferry, tug, small): small craft cover few pixels.
CLASS_PIXEL_WEIGHTS = (1.0, 1.0, 1.5, 3.0)
#: Truth instances with fewer visible pixels (full resolution) are neither required nor penalised.
MIN_TRUTH_PX = 40


@dataclass
class TrainConfig:
    out: str = "src/harborwatch/models/detector.onnx"
    seed: int = 0
    scenes: int = 150
    frames_per_scene: int = 3
    heldout_scenes: int = 16
    heldout_frames: int = 2
    steps: int = 420
    batch: int = 8
    crop: int = 256
    lr: float = 4e-3
    max_minutes: float = 15.0
    threads: int = 2
    card: bool = True
    p_vessel: float = 0.6
    checkpoint: Optional[str] = None
    init: Optional[str] = None
    cache: Optional[str] = None
    freeze_bn: bool = False
    #: with an ``.onnx`` init: re-estimate the folded batch norms' statistics on training crops
    #: (:func:`unfold_batch_norms`, the same function) so that they train again, instead of freezing them;
    #: the :data:`UNFOLD_BATCHES` crops are drawn from the training generator before the first step
    unfold_bn: bool = False
    #: (lo, hi) network px per frame px of the training crops, drawn log-uniformly; None = 0.5 (the halved
    #: frame, as the letterboxed detector sees it).  Any other zoom keeps the frames at full resolution.
    zoom: Optional[tuple[float, float]] = None
    #: relative share of each scene kind (keys of :data:`harborwatch.detect.data.PRESET_WEIGHTS`); None = those
    #: default weights.
    mix: Optional[dict[str, float]] = None
    #: share of the crops centred on a training vessel drawn in proportion to its running loss
    #: (:class:`InstanceHardness`; needs ``zoom``, whose samples keep their label maps); 0 = none
    hard_crops: float = 0.0

    @property
    def image_scale(self) -> float:
        """Stored px per frame px of the rendered training frames."""
        return 0.5 if self.zoom is None or tuple(self.zoom) == (0.5, 0.5) else 1.0


# ------------------------------------------------------------------------------------------------ training
def load_exported_weights(net, onnx_path: str | Path) -> int:
    """Load the weights of a shipped ``detector.onnx`` into ``net`` (a :class:`VesselNet`); returns how many
    convolutions were loaded.

    The exporter folds each batch norm into its convolution, so every conv of ``net`` gets the folded weight
    and its batch norm becomes the identity plus the folded bias (running mean 0, variance 1 - eps, scale 1).
    Train such a net with frozen batch norms (:attr:`TrainConfig.freeze_bn`): batch statistics would undo the
    folding.  Convolutions are matched in the order they run (the ONNX graph keeps the trace order); layers
    that ``net`` has and the file lacks (the ``fine2_*`` refinement of a 1/4-only model) keep their
    initialisation.  Raises ``ValueError`` when the shapes do not line up (another architecture)."""
    import onnx
    import torch
    from onnx import numpy_helper
    from torch import nn

    from .model import ExportWrapper

    try:
        model = onnx.load(str(onnx_path))
    except Exception as e:  # noqa: BLE001 - a damaged file: say which and why
        raise ValueError(f"cannot read {onnx_path}: {e}") from e
    inits = {t.name: numpy_helper.to_array(t) for t in model.graph.initializer}
    onnx_convs = [(inits[n.input[1]], inits[n.input[2]] if len(n.input) > 2 else None)
                  for n in model.graph.node if n.op_type == "Conv"]
    order: list[tuple[str, nn.Conv2d]] = []
    names = {m: k for k, m in net.named_modules()}
    hooks = [m.register_forward_hook(lambda mod, _i, _o: order.append((names[mod], mod)))
             for m in net.modules() if isinstance(m, nn.Conv2d)]
    was_training = net.training
    net.eval()
    with torch.no_grad():
        ExportWrapper(net)(torch.zeros(1, 64, 64, 3, dtype=torch.uint8))
    for h in hooks:
        h.remove()
    convs = order
    if len(convs) != len(onnx_convs):
        convs = [(k, m) for k, m in order if not k.startswith("fine2_")]   # a file without the 1/2 refinement
    if len(convs) != len(onnx_convs):
        raise ValueError(f"{onnx_path}: {len(onnx_convs)} convolutions, the network has {len(order)}")
    bn_of = {}
    for k, m in net.named_modules():
        if isinstance(m, nn.Sequential) and len(m) >= 2 and isinstance(m[0], nn.Conv2d) \
                and isinstance(m[1], nn.BatchNorm2d):
            bn_of[m[0]] = m[1]
    with torch.no_grad():
        for (k, conv), (w, b) in zip(convs, onnx_convs):
            if tuple(conv.weight.shape) != w.shape:
                raise ValueError(f"{onnx_path}: conv {k} has shape {tuple(conv.weight.shape)}, the file {w.shape}")
            conv.weight.copy_(torch.from_numpy(np.array(w)))    # onnx arrays are read-only
            bias = torch.zeros(w.shape[0]) if b is None else torch.from_numpy(np.array(b))
            bn = bn_of.get(conv)
            if bn is not None:
                bn.weight.fill_(1.0)
                bn.bias.copy_(bias)
                bn.running_mean.zero_()
                bn.running_var.fill_(1.0 - bn.eps)
            elif conv.bias is not None:
                conv.bias.copy_(bias)
            else:
                raise ValueError(f"{onnx_path}: conv {k} has a bias in the file but none in the network")
    net.train(was_training)
    return len(convs)


def unfold_batch_norms(net, batches) -> int:
    """Give the batch norms of a net loaded by :func:`load_exported_weights` (identity plus the folded bias)
    statistics again, without changing what the net computes, so that it can train with batch statistics.

    ``batches``: input tensors ``(B, 3, H, W)`` (normalised training crops).  For every batch norm, the mean
    ``m`` and variance ``v`` of its input over these batches (per channel) become its running statistics,
    its scale ``sqrt(v + eps)`` and its shift the folded bias plus ``m``: in eval mode the output is exactly the
    same (``scale * (x - m) / sqrt(v + eps) + shift = x + bias``), and in training mode, where a batch's own
    statistics stand in for ``m`` and ``v``, it is the same up to how far a batch's statistics stray from
    theirs.  Returns how many batch norms were unfolded."""
    import torch
    from torch import nn

    bns = [m for m in net.modules() if isinstance(m, nn.BatchNorm2d)]
    sums = {bn: [0.0, 0.0, 0] for bn in bns}

    def hook(mod, inputs, _out):
        x = inputs[0].detach().double()
        acc = sums[mod]
        acc[0] = acc[0] + x.sum(dim=(0, 2, 3))
        acc[1] = acc[1] + (x * x).sum(dim=(0, 2, 3))
        acc[2] += x.numel() // x.shape[1]

    hooks = [bn.register_forward_hook(hook) for bn in bns]
    was_training = net.training
    net.eval()
    try:
        with torch.no_grad():
            for x in batches:
                net(x)
    finally:
        for h in hooks:
            h.remove()
    unseen = [k for k, m in net.named_modules() if isinstance(m, nn.BatchNorm2d) and sums[m][2] == 0]
    if unseen:     # left folded, batch statistics would undo them: refuse rather than train them half-wrong
        raise ValueError(f"unfold_batch_norms: no input reached {', '.join(unseen)}")
    n_done = 0
    with torch.no_grad():
        for bn, (s1, s2, n) in sums.items():
            mean = s1 / n
            var = (s2 / n - mean * mean).clamp(min=0.0)
            bias = bn.bias.double() - bn.weight.double() * bn.running_mean.double() / \
                torch.sqrt(bn.running_var.double() + bn.eps)           # what the norm adds now (the folded bias)
            scale = bn.weight.double() / torch.sqrt(bn.running_var.double() + bn.eps)
            bn.running_mean.copy_(mean.float())
            bn.running_var.copy_(var.float())
            bn.weight.copy_((scale * torch.sqrt(var + bn.eps)).float())
            bn.bias.copy_((bias + scale * mean).float())
            n_done += 1
    net.train(was_training)
    return n_done


def _freeze_batch_norms(net) -> None:
    """Batch norms use (and keep) their running statistics; their scale and shift still learn."""
    from torch import nn

    for m in net.modules():
        if isinstance(m, nn.BatchNorm2d):
            m.eval()


#: Training batches whose statistics the unfolded batch norms start from (:attr:`TrainConfig.unfold_bn`).
UNFOLD_BATCHES = 16


def one_cycle_lr(max_lr: float, progress: float, warmup: float = 0.1) -> float:
    """Learning rate at ``progress`` in [0, 1]: linear warm-up from max_lr/25 over ``warmup``, then cosine to
    ~0.

    >>> round(one_cycle_lr(1.0, 0.0), 3), one_cycle_lr(1.0, 0.1), round(one_cycle_lr(1.0, 1.0), 6)
    (0.04, 1.0, 0.0)
    """
    p = min(max(progress, 0.0), 1.0)
    if p < warmup:
        return max_lr * (0.04 + 0.96 * p / warmup)
    return float(max_lr * 0.5 * (1.0 + np.cos(np.pi * (p - warmup) / (1.0 - warmup))))


#: vessel ids are uint16, so ``sample * _ID_SPAN + id`` is one sortable int64 key per (sample, vessel)
_ID_SPAN = 65536


def _pair_key(sample, vessel):
    return np.asarray(sample, np.int64) * _ID_SPAN + np.asarray(vessel, np.int64)


class InstanceHardness:
    """The running loss of every vessel of the training samples, to centre crops on those the network still
    gets wrong (hard-example mining at the level of vessels, not pixels).

    A vessel is ``(sample, id)`` of ``labels`` (N, H, W) uint16, counted if it has ``min_px`` stored px.  Its
    loss starts at ``prior`` (so that every vessel is visited) and, each time a crop shows it with at least
    ``min_crop_px`` px, becomes the mean per-pixel loss there (the first time) or moves towards it by
    ``1 - decay``.  :meth:`draw` picks a vessel with probability proportional to its loss, then one of its
    pixels.

    Measured on v12 (2026-12-24, full-resolution training frames): the worst 5 % of vessels held 56 % of the
    vessels' loss, and 12 % of the ferries had most of their interior called background."""

    def __init__(self, labels: np.ndarray, prior: float = 1.0, decay: float = 0.5, min_px: int = 40,
                 min_crop_px: int = 20):
        if labels is None or np.ndim(labels) != 3:
            raise ValueError("InstanceHardness needs the samples' label maps (N, H, W): train with --zoom")
        if not (prior > 0 and 0 <= decay < 1):
            raise ValueError("prior must be > 0 and decay in [0, 1)")
        self.labels, self.decay, self.min_crop_px = labels, float(decay), int(min_crop_px)
        frames, ids = [], []
        for i in range(len(labels)):
            v, c = np.unique(labels[i], return_counts=True)
            keep = (v > 0) & (c >= min_px)
            frames.append(np.full(int(keep.sum()), i))
            ids.append(v[keep])
        self.sample = np.concatenate(frames).astype(np.int64) if frames else np.zeros(0, np.int64)
        self.vessel = np.concatenate(ids).astype(np.int64) if ids else np.zeros(0, np.int64)
        if not len(self.sample):
            raise ValueError(f"no vessel of {min_px} px or more in the samples")
        self.loss = np.full(len(self.sample), float(prior))
        self.seen = np.zeros(len(self.sample), bool)
        self._key = _pair_key(self.sample, self.vessel)     # ascending: samples in order, ids sorted per sample

    def __len__(self) -> int:
        return len(self.sample)

    def index(self, sample: int, vessel: int) -> int:
        """Position of vessel ``vessel`` of sample ``sample`` in :attr:`loss`; ``KeyError`` if not counted."""
        key = _pair_key(sample, vessel)
        k = int(np.searchsorted(self._key, key))
        if k >= len(self._key) or self._key[k] != key:
            raise KeyError((sample, vessel))
        return k

    def draw(self, rng: np.random.Generator) -> tuple[int, int, int]:
        """``(sample, y, x)``: a pixel of a vessel drawn in proportion to its running loss."""
        k = int(rng.choice(len(self.loss), p=self.loss / self.loss.sum()))
        ys, xs = np.nonzero(self.labels[self.sample[k]] == self.vessel[k])
        q = int(rng.integers(len(ys)))
        return int(self.sample[k]), int(ys[q]), int(xs[q])

    def update(self, frames: np.ndarray, label_crops: np.ndarray, pixel_loss: np.ndarray) -> int:
        """Fold in one batch: ``frames`` (n,) sample index of each crop, ``label_crops`` (n, h, w) their vessel
        ids, ``pixel_loss`` (n, h, w) the per-pixel loss; returns how many vessels were updated."""
        n = len(frames)
        lab = label_crops.reshape(n, -1).astype(np.int64)
        fg = lab > 0
        crop_vessel = _pair_key(np.arange(n)[:, None], lab)[fg]        # (crop, vessel) of each vessel pixel
        keys, inv, cnt = np.unique(crop_vessel, return_inverse=True, return_counts=True)
        means = np.bincount(inv, weights=np.asarray(pixel_loss, np.float64).reshape(n, -1)[fg]) / cnt
        crop, vessel = np.divmod(keys, _ID_SPAN)
        wanted = _pair_key(np.asarray(frames, np.int64)[crop], vessel)
        k = np.searchsorted(self._key, wanted).clip(max=len(self._key) - 1)
        ok = (self._key[k] == wanted) & (cnt >= self.min_crop_px) & np.isfinite(means)
        k, means = k[ok], means[ok]
        # (a vessel shown by two crops of one batch takes the later crop's value)
        self.loss[k] = np.where(self.seen[k], self.decay * self.loss[k] + (1 - self.decay) * means, means)
        self.seen[k] = True
        done = len(k)
        np.maximum(self.loss, 1e-6, out=self.loss)        # a vessel learnt perfectly is still drawn, rarely
        return done

    def summary(self) -> dict:
        """Vessels, the share seen in a crop, and the quantiles of the running loss of those seen."""
        seen = self.loss[self.seen]
        q = np.quantile(seen, [0.5, 0.9, 0.99]).round(4).tolist() if len(seen) else [None] * 3
        return {"vessels": len(self), "seen": round(float(self.seen.mean()), 4), "loss_median": q[0],
                "loss_p90": q[1], "loss_p99": q[2]}


def train(cfg: TrainConfig, samples, progress: bool = True):
    """Train a :class:`~harborwatch.detect.model.VesselNet` on ``samples``; returns ``(net, info dict)``."""
    import torch
    import torch.nn.functional as F
    from tqdm import tqdm

    from .data import random_crops
    from .model import VesselNet, normalise

    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.threads)
    rng = np.random.default_rng([cfg.seed, 1234])
    net = VesselNet()
    onnx_init = bool(cfg.init) and str(cfg.init).endswith(".onnx")
    if onnx_init:
        load_exported_weights(net, cfg.init)
        if cfg.unfold_bn:
            unfold_batch_norms(net, [normalise(torch.from_numpy(random_crops(
                samples, cfg.batch, cfg.crop, rng, p_vessel=cfg.p_vessel, zoom=cfg.zoom)[0]))
                for _ in range(UNFOLD_BATCHES)])
    elif cfg.init:
        net.load_state_dict(torch.load(cfg.init, map_location="cpu"))
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr, weight_decay=1e-5)
    w = torch.tensor(SEM_WEIGHTS, dtype=torch.float32)
    cw = torch.tensor(CLASS_PIXEL_WEIGHTS, dtype=torch.float32)
    net.train()
    if cfg.freeze_bn or (onnx_init and not cfg.unfold_bn):   # folded batch norms: statistics would undo them
        _freeze_batch_norms(net)
    hardness = InstanceHardness(samples.labels) if cfg.hard_crops > 0 else None
    t0 = time.time()
    losses, steps_done = [], 0
    bar = tqdm(range(cfg.steps), desc="train", disable=not progress)
    budget = cfg.max_minutes * 60
    for step in bar:
        # progress: steps done, or the time budget used when that runs out first (the schedule still anneals)
        progress_fraction = max(step / max(cfg.steps, 1), (time.time() - t0) / budget)
        if progress_fraction >= 1.0:
            break
        if hardness is None:
            imgs, sem, cls = random_crops(samples, cfg.batch, cfg.crop, rng, p_vessel=cfg.p_vessel, zoom=cfg.zoom)
        else:
            centres = [hardness.draw(rng) if rng.random() < cfg.hard_crops else None for _ in range(cfg.batch)]
            imgs, sem, cls, lab, frames = random_crops(samples, cfg.batch, cfg.crop, rng, p_vessel=cfg.p_vessel,
                                                       zoom=cfg.zoom, centres=centres, with_labels=True)
        x = normalise(torch.from_numpy(imgs))
        out = net(x)
        sem_t = torch.from_numpy(sem.astype(np.int64))
        cls_t = torch.from_numpy(cls.astype(np.int64))
        cls_t[cls_t == 255] = -100
        # per-pixel weight: the semantic channel's weight, times the vessel class's (small craft are few px)
        pw = w[sem_t] * torch.where(cls_t >= 0, cw[cls_t.clamp(min=0)], torch.ones(()))
        pixel_loss = F.cross_entropy(out[:, :3], sem_t, reduction="none")
        loss = (pixel_loss * pw).sum() / pw.sum()
        if hardness is not None:
            hardness.update(frames, lab, pixel_loss.detach().numpy())
        if (cls_t >= 0).any():
            loss = loss + 0.5 * F.cross_entropy(out[:, 3:], cls_t, ignore_index=-100)
        opt.zero_grad()
        loss.backward()
        for g in opt.param_groups:
            g["lr"] = one_cycle_lr(cfg.lr, progress_fraction)
        opt.step()
        losses.append(float(loss.detach()))
        steps_done = step + 1
        bar.set_postfix(loss=f"{np.mean(losses[-20:]):.3f}")
    net.eval()
    if cfg.checkpoint:
        torch.save(net.state_dict(), cfg.checkpoint)
    info = {"steps": steps_done, "train_seconds": round(time.time() - t0, 1),
            "final_loss": round(float(np.mean(losses[-20:])), 4) if losses else None}
    if hardness is not None:
        info["hardness"] = hardness.summary()
    return net, info


def _model_input(image: np.ndarray, image_scale: float) -> np.ndarray:
    """A stored training image brought to the network's input size (the export's check sample)."""
    if image_scale == 0.5:
        return image
    from .data import MODEL_H, MODEL_W
    import cv2
    return cv2.resize(image, (MODEL_W, MODEL_H), interpolation=cv2.INTER_AREA)


def export_onnx(net, path: Path, sample_image: np.ndarray) -> float:
    """Export ``net`` wrapped by :class:`~harborwatch.detect.model.ExportWrapper` to ``path`` (opset 17);
    returns the max abs difference between ONNX Runtime and torch on ``sample_image`` (384, 640, 3) uint8."""
    from .data import MODEL_H, MODEL_W
    from .model import ExportWrapper
    from .onnx_export import export_checked

    wrapper = ExportWrapper(net).eval()
    x = np.ascontiguousarray(sample_image[None])
    assert x.shape == (1, MODEL_H, MODEL_W, 3)
    note = "vessel segmenter: probs = softmax(bg, interior, boundary) + softmax(" + ", ".join(CLASSES) + ")"
    return export_checked(wrapper, x, path, "image", "probs", {"harborwatch": note},
                          ignore=(DeprecationWarning, FutureWarning, UserWarning))


# ---------------------------------------------------------------------------------------------- evaluation
def _truth_instances(labels: np.ndarray, classes_by_id: dict) -> list[tuple[int, int, np.ndarray, np.ndarray, bool]]:
    """(id, class, box, mask (full frame bool), required) of every vessel visible in a label map."""
    from scipy import ndimage

    from ..geometry import box_from_mask

    out = []
    for vid, sl in enumerate(ndimage.find_objects(labels.astype(np.int64)), start=1):
        if sl is None or vid not in classes_by_id:
            continue
        m = labels[sl] == vid
        box, _ = box_from_mask(m, (sl[1].start, sl[0].start))
        out.append((vid, classes_by_id[vid], box, (sl, m), int(m.sum()) >= MIN_TRUTH_PX))
    return out


def _mask_iou(det_mask, det_origin, truth_slm) -> float:
    sl, tm = truth_slm
    x0, y0 = int(det_origin[0]), int(det_origin[1])
    dh, dw = det_mask.shape
    X0, Y0 = min(x0, sl[1].start), min(y0, sl[0].start)
    X1, Y1 = max(x0 + dw, sl[1].stop), max(y0 + dh, sl[0].stop)
    a = np.zeros((Y1 - Y0, X1 - X0), bool)
    b = np.zeros_like(a)
    a[y0 - Y0:y0 - Y0 + dh, x0 - X0:x0 - X0 + dw] = det_mask
    b[sl[0].start - Y0:sl[0].stop - Y0, sl[1].start - X0:sl[1].stop - X0] = tm
    return float((a & b).sum() / max((a | b).sum(), 1))


def evaluate_detector(detector, frames: list, iou_threshold: float = 0.5, progress: bool = True) -> dict:
    """Instance accuracy of ``detector`` on full-resolution ``frames`` ``(image, labels, classes_by_id, meta)``.

    Truth = each visible vessel's label mask and its rotated box; truths under :data:`MIN_TRUTH_PX` visible
    px are not required, and a detection overlapping mostly such a truth (or matching it) is not a false
    positive.  Detections and truths are matched one-to-one (Hungarian on rotated-box IoU, pairs with IoU >=
    ``iou_threshold``).  Returns precision, recall, F1, mean mask IoU, box centre error px, angle error deg
    (elongated truths, modulo 180), class accuracy of matches, per-class recall and the median detector ms.
    """
    from scipy.optimize import linear_sum_assignment
    from tqdm import tqdm

    from ..geometry import rotated_iou

    tp = fp = fn = 0
    mask_ious, centre_err, angle_err, cls_ok, ms = [], [], [], [], []
    per_cls = {c: [0, 0] for c in CLASSES}       # matched, required
    for image, labels, classes_by_id, _ in tqdm(frames, desc="evaluate", disable=not progress, leave=False):
        t0 = time.perf_counter()
        det = detector(image)
        ms.append((time.perf_counter() - t0) * 1e3)
        truths = _truth_instances(labels, classes_by_id)
        req = [t for t in truths if t[4]]
        ign = [t for t in truths if not t[4]]
        for t in req:
            per_cls[CLASSES[t[1]]][1] += 1
        matched_det = np.zeros(len(det), bool)
        if len(det) and req:
            iou = rotated_iou(det.boxes, np.array([t[2] for t in req]))
            r, c = linear_sum_assignment(-iou)
            for i, j in zip(r, c):
                if iou[i, j] < iou_threshold:
                    continue
                matched_det[i] = True
                t = req[j]
                tp += 1
                per_cls[CLASSES[t[1]]][0] += 1
                mask_ious.append(_mask_iou(det.masks[i], det.mask_origins[i], t[3]))
                centre_err.append(float(np.hypot(*(det.boxes[i, :2] - t[2][:2]))))
                if t[2][2] >= 1.5 * t[2][3]:
                    d = (det.boxes[i, 4] - t[2][4] + np.pi / 2) % np.pi - np.pi / 2
                    angle_err.append(abs(float(np.degrees(d))))
                cls_ok.append(int(det.classes[i]) == t[1])
        fn += len(req) - int(matched_det.sum())
        for i in np.flatnonzero(~matched_det):
            # a detection on a vessel too small to be required is not counted against the detector
            x0, y0 = det.mask_origins[i]
            m = det.masks[i]
            lab = labels[y0:y0 + m.shape[0], x0:x0 + m.shape[1]][m]
            ign_ids = {t[0] for t in ign}
            if ign_ids and np.isin(lab, list(ign_ids)).mean() > 0.5:
                continue
            fp += 1
    prec = tp / max(tp + fp, 1)
    rec = tp / max(tp + fn, 1)
    f = lambda v: round(float(np.mean(v)), 4) if len(v) else None  # noqa: E731
    return {"frames": len(frames), "truths": tp + fn, "tp": tp, "fp": fp, "fn": fn,
            "precision": round(prec, 4), "recall": round(rec, 4),
            "f1": round(2 * prec * rec / max(prec + rec, 1e-12), 4),
            "mask_iou": f(mask_ious), "centre_error_px": f(centre_err), "angle_error_deg": f(angle_err),
            "class_accuracy": f(cls_ok),
            "recall_per_class": {k: (round(v[0] / v[1], 4) if v[1] else None) for k, v in per_cls.items()},
            "truths_per_class": {k: v[1] for k, v in per_cls.items()},
            "median_ms": round(float(np.median(ms)), 1) if ms else None}


# ------------------------------------------------------------------------------------------------ the card
def _mix_text(mix: dict[str, float]) -> str:
    """``"scene kinds drawn in the shares static-1 25 %, random 75 % (--mix)"``: the kinds drawn, normalised."""
    total = sum(mix.values())
    kinds = ", ".join(f"{k} {100 * v / total:.0f} %" for k, v in mix.items() if v > 0)
    return f"scene kinds drawn in the shares {kinds} (`--mix`; `random` is varied traffic, the others presets)"


def _hardness_text(h: Optional[dict]) -> str:
    if not h:
        return "no summary"
    return (f"{h['vessels']} vessels, {h['seen']:.0%} seen in a crop, running loss median {h['loss_median']}, "
            f"90th percentile {h['loss_p90']}, 99th {h['loss_p99']}")


def write_card(path: Path, cfg: TrainConfig, command: str, info: dict) -> Path:
    from .calibration import FALLBACK_SCORE_THRESHOLD
    from .data import TRAIN_SEED0

    card = path.with_suffix(".md")
    ev = info["heldout"]
    lines = [
        "# detector.onnx — vessel instance segmentation (top view)", "",
        "Fast-SCNN-like network (`harborwatch.detect.model.VesselNet`, plain torch) predicting per pixel "
        "background / vessel interior / vessel boundary and the vessel class (" + ", ".join(CLASSES) + "). "
        "Instances: interior components grown over the foreground (`harborwatch.detect.infer.extract_instances`), "
        "boxes by rotating calipers, rotated NMS at IoU 0.1.", "",
        "- input `image` (1, 384, 640, 3) uint8 BGR (a frame letterboxed: 1280 x 720 is halved and padded); "
        "output `probs` (1, 7, 384, 640): softmax(bg, interior, boundary), softmax(classes)",
        f"- size {path.stat().st_size / 1e6:.2f} MB, {info['parameters']} parameters, opset 17; "
        f"ONNX Runtime vs torch max abs difference {info['ort_max_abs_diff']:.2e}", "",
        "## Training", "",
        f"- command: `{command}`",
        f"- seed {cfg.seed}; data: {info['train_frames']} frames from {cfg.scenes} simulated scenes "
        f"(`harborwatch.detect.data.scene_list`, seeds {TRAIN_SEED0} to {info['heldout_seed0'] - 1}: "
        + (_mix_text(cfg.mix) if cfg.mix is not None else "mostly `random` traffic with "
           "varied gsd 0.15-0.5 m/px, port/marina/open harbors, clear/haze/fog/dusk weather, still/hover/flying "
           "cameras, moored vessels, occluders, designed collisions; plus static-1, static-2, occlusion, moving-uav, "
           "all-vs-all, angle-DEG") + ")",
        f"- {info['steps']} Adam steps, batch {cfg.batch}, {cfg.crop} px crops"
        f"{'' if cfg.zoom is None else f' at zooms {cfg.zoom[0]}-{cfg.zoom[1]} network px per frame px'}, "
        f"one-cycle lr {cfg.lr}"
        + ("" if not cfg.hard_crops else
           f", {cfg.hard_crops:.0%} of the crops centred on a vessel drawn in proportion to its running loss "
           f"(`--hard-crops`; {_hardness_text(info.get('hardness'))})")
        + "; "
        f"data {info['data_seconds']:.0f} s + training {info['train_seconds']:.0f} s on {cfg.threads} CPU threads "
        f"(total {info['total_seconds'] / 60:.1f} min); final loss {info['final_loss']}", "",
        "## Held-out accuracy", "",
        f"{ev['frames']} full 1280 x 720 frames from {cfg.heldout_scenes} scenes with seeds >= "
        f"{info['heldout_seed0']} (never trained on), run through `harborwatch.detect.Detector` (ONNX Runtime, "
        f"2 threads). Instances matched one-to-one at rotated-box IoU >= 0.5; vessels with < {MIN_TRUTH_PX} visible "
        "px not required.", "",
        "| metric | value |", "|---|---|",
    ]
    for k in ("truths", "tp", "fp", "fn", "precision", "recall", "f1", "mask_iou", "centre_error_px",
              "angle_error_deg", "class_accuracy"):
        lines.append(f"| {k} | {ev[k]} |")
    lines += ["", "Recall per class (required truths): " + ", ".join(
        f"{k} {v} (n={ev['truths_per_class'][k]})" for k, v in ev["recall_per_class"].items()), "",
        "## Operating point", "",
        f"The file is written uncalibrated (raw boxes, score threshold {FALLBACK_SCORE_THRESHOLD}, the tracker's "
        "own `n_init`). Choose "
        "its operating point on held-out scenes and store it in the file: `python -m harborwatch.eval.table1_tune "
        f"--out DIR --model {path} --calibrate` (`harborwatch.detect.calibration`).", "",
        "## Speed", "",
        f"Median {ev['median_ms']} ms per 1280 x 720 frame (network + instances + boxes, 2 threads) measured during "
        "the evaluation on a shared 2-core machine; `python benchmarks/run.py detect` measures it alone.", "",
        "## Limits", "",
        "Trained on the project's simulator only; never seen real footage. Vessels only a few px wide at the "
        "model scale (small craft at gsd > 0.4 m/px) are found less reliably, touching vessels whose boundary "
        "band is not predicted merge into one instance.", ""]
    card.write_text("\n".join(lines))
    (path.with_suffix(".json")).unlink(missing_ok=True)
    return card


# ------------------------------------------------------------------------------------------------ main
def run(cfg: TrainConfig, command: str, progress: bool = True) -> dict:
    from .data import HELDOUT_SEED0, render_samples, scene_list
    from .infer import Detector

    from .data import Samples

    t0 = time.time()
    scenes = scene_list(cfg.scenes, cfg.seed, weights=cfg.mix)
    recipe = {"scenes": scenes, "frames_per_scene": cfg.frames_per_scene, "seed": cfg.seed}
    if cfg.image_scale != 0.5:      # (model-scale caches keep the recipe they were written with)
        recipe["image_scale"] = cfg.image_scale
    recipe = json.dumps(recipe)
    if cfg.cache and Path(cfg.cache).is_file():
        z = np.load(cfg.cache, allow_pickle=False)
        # a cache of other scenes (or of the seeds before TRAIN_SEED0, which held evaluation scenes) is refused
        if "recipe" not in z.files or str(z["recipe"]) != recipe:
            raise ValueError(f"{cfg.cache} was rendered for other scenes (or another resolution) than --scenes "
                             f"{cfg.scenes} --seed {cfg.seed} --frames-per-scene {cfg.frames_per_scene} --zoom "
                             f"{cfg.zoom} --mix {cfg.mix}; delete it or pass another --cache")
        samples = Samples(z["images"], z["sem"], z["cls"], [None] * len(z["images"]), cfg.image_scale,
                          z["labels"] if "labels" in z.files else None)
    else:
        samples = render_samples(scenes, cfg.frames_per_scene, seed=cfg.seed, progress=progress,
                                 image_scale=cfg.image_scale)
        if cfg.cache:
            extra = {} if samples.labels is None else {"labels": samples.labels}
            np.savez(cfg.cache, images=samples.images, sem=samples.sem, cls=samples.cls, recipe=np.array(recipe),
                     **extra)
    t_data = time.time() - t0
    net, info = train(cfg, samples, progress=progress)
    out = Path(cfg.out)
    info["ort_max_abs_diff"] = export_onnx(net, out, _model_input(samples.images[0], samples.image_scale))
    info["parameters"] = int(sum(p.numel() for p in net.parameters()))
    held = render_samples(scene_list(cfg.heldout_scenes, cfg.seed, heldout=True), cfg.heldout_frames,
                          seed=cfg.seed + 1, progress=progress, full=True)
    info["heldout"] = evaluate_detector(Detector(out, threads=cfg.threads), held, progress=progress)
    info.update(train_frames=len(samples), data_seconds=round(t_data, 1), heldout_seed0=HELDOUT_SEED0,
                total_seconds=round(time.time() - t0, 1), command=command, config=asdict(cfg))
    if cfg.card:
        write_card(out, cfg, command, info)
    return info


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """The training options (shared by this script and ``harborwatch train``)."""
    d = TrainConfig()
    ap.add_argument("--out", default=d.out, help=f"ONNX file to write; the model card goes beside it (default {d.out})")
    ap.add_argument("--seed", type=int, default=d.seed, help="seed of data, initialisation and crops (default 0)")
    ap.add_argument("--scenes", type=int, default=d.scenes, help=f"training scenes (default {d.scenes})")
    ap.add_argument("--frames-per-scene", type=int, default=d.frames_per_scene)
    ap.add_argument("--heldout-scenes", type=int, default=d.heldout_scenes)
    ap.add_argument("--heldout-frames", type=int, default=d.heldout_frames, help="frames per held-out scene")
    ap.add_argument("--steps", type=int, default=d.steps, help=f"optimiser steps (default {d.steps})")
    ap.add_argument("--batch", type=int, default=d.batch)
    ap.add_argument("--crop", type=int, default=d.crop, help="square training crop, px at model scale")
    ap.add_argument("--lr", type=float, default=d.lr)
    ap.add_argument("--max-minutes", type=float, default=d.max_minutes, help="stop optimising after this long")
    ap.add_argument("--threads", type=int, default=d.threads)
    ap.add_argument("--no-card", action="store_true", help="do not write the model card")
    ap.add_argument("--p-vessel", type=float, default=d.p_vessel, help="share of crops centred on a vessel")
    ap.add_argument("--checkpoint", default=None, help="save the torch state_dict here (to continue training)")
    ap.add_argument("--init", default=None, help="start from this torch state_dict (.pt) or shipped detector "
                                                 "(.onnx, batch norms folded: implies --freeze-bn unless --unfold-bn)")
    ap.add_argument("--unfold-bn", action="store_true",
                    help="with an .onnx --init: give the folded batch norms statistics from training crops (same "
                         "function) so that they train again")
    ap.add_argument("--freeze-bn", action="store_true", help="keep batch-norm statistics fixed while training")
    ap.add_argument("--zoom", type=float, nargs=2, metavar=("LO", "HI"), default=None,
                    help="scale augmentation: each crop at a zoom drawn log-uniformly in [LO, HI], network px per "
                         "frame px (0.5 = the halved frame the letterboxed detector sees, 1 = full resolution as tiled "
                         "inference sees it; LO >= crop / 720); renders the frames at full resolution (default: 0.5 "
                         "only, at model scale)")
    ap.add_argument("--mix", default=None, metavar="KIND=W,...",
                    help="relative share of each training scene kind, e.g. random=0.4,static-1=0.2 (kinds: "
                         + ", ".join(PRESET_WEIGHTS) + "; kinds left out are not drawn; default: "
                         + ",".join(f"{k}={v}" for k, v in PRESET_WEIGHTS.items()) + ")")
    ap.add_argument("--hard-crops", type=float, default=d.hard_crops, metavar="F",
                    help="share F in [0, 1] of the crops centred on a training vessel drawn in proportion to its "
                         "running loss (hard-example mining per vessel; needs --zoom; default 0)")
    ap.add_argument("--cache", default=None, help="npz of the rendered training samples: read if present, "
                                                  "else written (same --scenes/--seed/--frames-per-scene/--zoom/--mix)")


def parse_mix(text: str) -> dict[str, float]:
    """``{"random": 0.4, "static-1": 0.2}`` from ``"random=0.4,static-1=0.2"``; ``ValueError`` with a one-line
    reason on anything else (an unknown kind, a weight that is not a finite number >= 0, all weights zero).

    >>> parse_mix("random=0.5, static-2=0.5")
    {'random': 0.5, 'static-2': 0.5}
    """
    try:
        out = parse_weights(text)
    except ValueError as e:
        raise ValueError(f"--mix takes KIND=W,...: {e}") from None
    try:
        scene_shares(out)
    except ValueError as e:
        raise ValueError(f"--mix: {e}") from None
    return out


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    """Validated :class:`TrainConfig`; raises ``ValueError`` with a one-line reason."""
    for name in ("scenes", "frames_per_scene", "heldout_scenes", "heldout_frames", "steps", "batch", "threads"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name.replace('_', '-')} must be at least 1")
    if args.seed < 0:
        raise ValueError("--seed must be >= 0")
    if not 32 <= args.crop <= 384 or args.crop % 32:
        raise ValueError("--crop must be a multiple of 32 in [32, 384]")
    if not 0 <= args.p_vessel <= 1:
        raise ValueError("--p-vessel must be in [0, 1]")
    if not (args.lr > 0 and args.max_minutes > 0):
        raise ValueError("--lr and --max-minutes must be positive")
    zoom = None if args.zoom is None else tuple(float(v) for v in args.zoom)
    if zoom is not None and not (0.1 <= zoom[0] <= zoom[1] <= 1.0):
        raise ValueError("--zoom must be LO HI with 0.1 <= LO <= HI <= 1")
    if zoom is not None and zoom[0] < args.crop / 720:
        # a crop at zoom z covers crop / z frame px, which must fit the 720 px frame height (else it is clamped)
        raise ValueError(f"--zoom LO must be at least --crop / 720 = {args.crop / 720:.3f} (a crop must fit the frame)")
    mix = None if args.mix is None else parse_mix(args.mix)
    if not 0 <= args.hard_crops <= 1:
        raise ValueError("--hard-crops must be in [0, 1]")
    if args.hard_crops > 0 and zoom is None:
        raise ValueError("--hard-crops needs --zoom (the samples must keep their label maps)")
    if args.unfold_bn and not str(args.init or "").endswith(".onnx"):
        raise ValueError("--unfold-bn needs --init FILE.onnx (a .pt checkpoint has its batch-norm statistics)")
    return TrainConfig(out=args.out, seed=args.seed, scenes=args.scenes, frames_per_scene=args.frames_per_scene,
                       heldout_scenes=args.heldout_scenes, heldout_frames=args.heldout_frames, steps=args.steps,
                       batch=args.batch, crop=args.crop, lr=args.lr, max_minutes=args.max_minutes,
                       threads=args.threads, card=not args.no_card, p_vessel=args.p_vessel,
                       checkpoint=args.checkpoint, init=args.init, cache=args.cache,
                       freeze_bn=bool(args.freeze_bn), unfold_bn=bool(args.unfold_bn), zoom=zoom, mix=mix,
                       hard_crops=float(args.hard_crops))


def main(argv: Optional[list[str]] = None, prog: str = "python -m harborwatch.detect.train") -> int:
    ap = argparse.ArgumentParser(prog=prog, description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(ap)
    argv = list(sys.argv[1:] if argv is None else argv)
    args = ap.parse_args(argv)
    try:
        cfg = config_from_args(args)
    except ValueError as e:
        ap.error(str(e))
    info = run(cfg, f"{prog} " + " ".join(argv))
    print(json.dumps({k: info[k] for k in ("steps", "train_seconds", "total_seconds", "ort_max_abs_diff", "heldout")},
                     indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
