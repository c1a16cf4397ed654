"""Train, evaluate and export the appearance descriptor (torch; training only).

    python -m harborwatch.track.appearance_train --out src/harborwatch/models/appearance.onnx --seed 0 \
        [--scenes N] [--epochs E] [--source sim|synthetic]

1. Data: ``--scenes`` simulated scenes (presets ``random``/``static-1``/``static-2`` with distinct seeds, via
   :func:`harborwatch.simulate`); in every few frames each vessel at least 70 % visible is cut out with
   :func:`harborwatch.track.appearance.extract_crops` from the rendered video (the same crops the tracker
   sees), its box jittered like a detector's, labelled by (scene, truth id).  ``--source synthetic`` draws
   simple textured hulls instead (for tests and when the simulator is unavailable).
2. Training: cosine-softmax cross entropy (Wojke & Bewley 2018), Adam, augmentations (180 degree turn —
   bow and stern are not told apart by the box —, brightness/contrast, noise).
3. Held-out scenes (identities never seen in training): rank-1 and mAP of retrieval within each scene, and
   the mean cosine distance between crops of the same and of different vessels.
4. Export to ONNX (opset 17, input ``crops`` (N, H, W, 3) uint8, output ``embeddings`` (N, 128)), check
   that ONNX Runtime agrees with torch to 1e-4, time 20 crops, write the model card next to the model.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Optional, Union

import cv2
import numpy as np

from .appearance import CROP_MARGIN, CROP_SIZE, extract_crops

#: Presets cycled over the scenes (random traffic most often: varied harbors, cameras, weather).
PRESETS = ("random", "static-1", "random", "static-2", "random", "moving-uav")


# ------------------------------------------------------------------------------------------------ data
@dataclass
class CropSet:
    """Crops (N, H, W, 3) uint8 with ``labels`` (N,) identity indices, ``groups`` (N,) scene indices and
    ``frames`` (N,) frame indices."""

    crops: np.ndarray
    labels: np.ndarray
    groups: np.ndarray
    frames: np.ndarray

    @classmethod
    def concat(cls, parts: list["CropSet"]) -> "CropSet":
        if not parts:
            h, w = CROP_SIZE
            return cls(np.zeros((0, h, w, 3), np.uint8), *(np.zeros(0, np.int64) for _ in range(3)))
        return cls(*(np.concatenate([getattr(p, k) for p in parts]) for k in ("crops", "labels", "groups", "frames")))

    def __len__(self) -> int:
        return len(self.labels)


def jitter_boxes(boxes: np.ndarray, rng: np.random.Generator, amount: float = 0.05) -> np.ndarray:
    """Boxes (N, 5) perturbed like a detector's: centre by ``amount`` x size, sizes by ``amount``, angle 2 deg."""
    b = np.array(boxes, dtype=float, copy=True).reshape(-1, 5)
    n = len(b)
    b[:, 0] += rng.normal(0, amount, n) * b[:, 2] * 0.5
    b[:, 1] += rng.normal(0, amount, n) * b[:, 3] * 0.5
    b[:, 2] *= np.exp(rng.normal(0, amount, n))
    b[:, 3] *= np.exp(rng.normal(0, amount, n))
    b[:, 4] += rng.normal(0, np.deg2rad(2.0), n)
    return b


def read_video_frames(path: Path, wanted: set[int]) -> dict[int, np.ndarray]:
    """The frames of a video whose indices are in ``wanted`` (index -> BGR image), read in one pass."""
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise RuntimeError(f"cannot open the simulated video {path}")
    out, i, last = {}, 0, max(wanted) if wanted else -1
    while i <= last:
        ok, img = cap.read()
        if not ok:
            break
        if i in wanted:
            out[i] = img
        i += 1
    cap.release()
    return out


def sim_scene_crops(preset: str, seed: int, group: int, label_offset: int, rng: np.random.Generator,
                    frames: int = 30, every: int = 1, fps: float = 2.0, copies: int = 2,
                    min_visibility: float = 0.7,
                    min_length: float = 8.0, size: tuple[int, int] = CROP_SIZE) -> CropSet:
    """Crops of every well-visible vessel of one simulated scene (labels ``label_offset + k``)."""
    from harborwatch.io.tables import read_csv_checked
    from harborwatch.sim import simulate

    with tempfile.TemporaryDirectory(prefix="hw-appearance-") as tmp:
        scen = Path(simulate(preset, Path(tmp) / "scene", seed=seed, frames=frames, fps=fps))
        truth = read_csv_checked(scen / "truth" / "objects.csv",
                                 ("frame", "id", "cx", "cy", "length", "beam", "angle", "visibility"), "truth")
        truth = truth[(truth["frame"] % every == 0) & (truth["visibility"] >= min_visibility)
                      & (truth["length"] >= min_length)]
        images = read_video_frames(scen / "video.mp4", set(truth["frame"].astype(int).tolist()))
    ids = {v: k for k, v in enumerate(sorted(truth["id"].unique()))}
    parts = []
    for f, rows in truth.groupby("frame"):
        img = images.get(int(f))
        if img is None:
            continue
        boxes = rows[["cx", "cy", "length", "beam", "angle"]].to_numpy(float)
        lab = np.array([label_offset + ids[i] for i in rows["id"]], np.int64)
        for c in range(copies):
            b = boxes if c == 0 and copies == 1 else jitter_boxes(boxes, rng)
            parts.append(CropSet(extract_crops(img, b, size, CROP_MARGIN), lab, np.full(len(lab), group),
                                 np.full(len(lab), int(f))))
    return CropSet.concat(parts)


def _vessel_identity(rng: np.random.Generator) -> dict:
    return {
        "hull": rng.integers(20, 235, 3), "deck": rng.integers(20, 235, 3),
        "blocks": [(rng.uniform(-0.35, 0.3), rng.uniform(0.08, 0.25), rng.uniform(0.3, 0.8), rng.integers(0, 255, 3))
                   for _ in range(rng.integers(1, 4))],
        "stripe": rng.uniform() < 0.5, "bow": rng.uniform(0.1, 0.3),
    }


def _draw_vessel(ident: dict, length: float, beam: float, angle: float, size: int, rng) -> np.ndarray:
    img = np.empty((size, size, 3), np.uint8)
    water = np.array([rng.integers(70, 120), rng.integers(60, 100), rng.integers(20, 50)])
    img[:] = np.clip(water + rng.normal(0, 6, (size, size, 3)), 0, 255).astype(np.uint8)
    e, n = np.array([np.cos(angle), np.sin(angle)]), np.array([-np.sin(angle), np.cos(angle)])
    c = np.array([size / 2, size / 2])

    def poly(pts):  # (K, 2) in (along, across) fractions of (length, beam)
        return np.round((c + pts[:, :1] * length * e + pts[:, 1:] * beam * n) * 16).astype(np.int32)

    bow = ident["bow"]
    hull = np.array([[0.5, 0], [0.5 - bow, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.5 - bow, -0.5]])
    cv2.fillPoly(img, [poly(hull)], [int(v) for v in ident["hull"]], cv2.LINE_AA, shift=4)
    cv2.fillPoly(img, [poly(hull * [0.9, 0.75])], [int(v) for v in ident["deck"]], cv2.LINE_AA, shift=4)
    for u, lw, bw, col in ident["blocks"]:
        r = np.array([[u + lw / 2, bw / 2], [u - lw / 2, bw / 2], [u - lw / 2, -bw / 2], [u + lw / 2, -bw / 2]])
        cv2.fillPoly(img, [poly(r)], [int(v) for v in col], cv2.LINE_AA, shift=4)
    if ident["stripe"]:
        cv2.polylines(img, [poly(np.array([[-0.45, 0.0], [0.3, 0.0]]))], False, (240, 240, 240), 2, cv2.LINE_AA, shift=4)
    return img


def synthetic_crops(n_ids: int, per_id: int, rng: np.random.Generator, group: int = 0, label_offset: int = 0,
                    size: tuple[int, int] = CROP_SIZE) -> CropSet:
    """Crops of ``n_ids`` drawn vessels, each seen ``per_id`` times at random heading, size and lighting."""
    crops, labels, frames = [], [], []
    for k in range(n_ids):
        ident = _vessel_identity(rng)
        length = rng.uniform(30, 110)
        beam = length * rng.uniform(0.2, 0.35)
        for j in range(per_id):
            ang = rng.uniform(-np.pi, np.pi)
            s = rng.uniform(0.85, 1.15)
            img = _draw_vessel(ident, length * s, beam * s, ang, 160, rng)
            img = cv2.convertScaleAbs(img, alpha=rng.uniform(0.8, 1.2), beta=rng.uniform(-20, 20))
            box = jitter_boxes(np.array([[80.0, 80.0, length * s, beam * s, ang]]), rng)
            crops.append(extract_crops(img, box, size, CROP_MARGIN)[0])
            labels.append(label_offset + k)
            frames.append(j)
    h, w = size
    return CropSet(np.array(crops, np.uint8).reshape(-1, h, w, 3), np.array(labels, np.int64),
                   np.full(len(labels), group, np.int64), np.array(frames, np.int64))


def build_data(source: str, scenes: int, seed: int, first_group: int = 0, frames: int = 30,
               every: int = 1, fps: float = 2.0, progress: bool = True) -> CropSet:
    """Crops of ``scenes`` scenes (seeds ``seed * 1000 + group``) from the simulator or the synthetic hulls."""
    from tqdm import tqdm

    rng = np.random.default_rng(seed * 7919 + first_group)
    parts, offset = [], 0
    for g in tqdm(range(first_group, first_group + scenes), desc=f"scenes ({source})", disable=not progress):
        if source == "sim":
            part = sim_scene_crops(PRESETS[g % len(PRESETS)], seed * 1000 + g, g, offset, rng, frames, every, fps)
        elif source == "synthetic":
            part = synthetic_crops(6, 12, rng, g, offset)
        else:
            raise ValueError(f"unknown data source {source!r}; expected sim or synthetic")
        if len(part):
            offset = int(part.labels.max()) + 1
        parts.append(part)
    return CropSet.concat(parts)


# ------------------------------------------------------------------------------------------------ training
def augment(batch, gen):
    """Random 180 degree turn, brightness/contrast and noise on a uint8 (B, H, W, 3) torch batch."""
    import torch

    x = batch.to(torch.float32)
    b = x.shape[0]
    turn = torch.rand(b, generator=gen) < 0.5
    x[turn] = torch.flip(x[turn], dims=(1, 2))
    alpha = 0.75 + 0.5 * torch.rand(b, 1, 1, 1, generator=gen)
    beta = 40 * (torch.rand(b, 1, 1, 1, generator=gen) - 0.5)
    x = x * alpha + beta + 6 * torch.randn(x.shape, generator=gen)
    return x.clamp(0, 255).round().to(torch.uint8)


@dataclass
class TrainConfig:
    out: str = "src/harborwatch/models/appearance.onnx"
    seed: int = 0
    source: str = "sim"
    scenes: int = 24
    test_scenes: int = 6
    frames: int = 30
    every: int = 1
    fps: float = 2.0
    epochs: int = 12
    batch: int = 128
    lr: float = 2e-3
    max_steps: Optional[int] = None
    threads: int = 2
    card: bool = True
    progress: bool = True
    extra: dict = field(default_factory=dict)


def retrieval_metrics(emb: np.ndarray, labels: np.ndarray, groups: np.ndarray, frames: np.ndarray,
                      min_frame_gap: int = 1) -> dict:
    """Rank-1, mAP and cosine-distance statistics of retrieval within each scene.

    Every crop is a query against the crops of its scene at least ``min_frame_gap`` frames away; a hit has
    the same label.  Queries without any same-label or any other-label candidate are skipped.
    """
    rank1, aps, same_d, diff_d = [], [], [], []
    for g in np.unique(groups):
        idx = np.flatnonzero(groups == g)
        e, lab, fr = emb[idx], labels[idx], frames[idx]
        d = 1.0 - e @ e.T
        valid = np.abs(fr[:, None] - fr[None, :]) >= max(1, min_frame_gap)
        same = (lab[:, None] == lab[None, :]) & valid
        diff = (lab[:, None] != lab[None, :]) & valid
        same_d.append(d[same])
        diff_d.append(d[diff])
        for q in range(len(idx)):
            if not same[q].any() or not diff[q].any():
                continue
            cand = np.flatnonzero(valid[q])
            order = cand[np.argsort(d[q, cand], kind="stable")]
            hits = same[q, order]
            rank1.append(bool(hits[0]))
            prec = np.cumsum(hits) / np.arange(1, len(hits) + 1)
            aps.append(float((prec * hits).sum() / hits.sum()))
    sd = np.concatenate(same_d) if same_d else np.zeros(0)
    dd = np.concatenate(diff_d) if diff_d else np.zeros(0)
    nan = float("nan")
    return {
        "queries": len(aps), "rank1": float(np.mean(rank1)) if rank1 else nan, "mAP": float(np.mean(aps)) if aps else nan,
        "same_distance": float(sd.mean()) if len(sd) else nan, "different_distance": float(dd.mean()) if len(dd) else nan,
        "gap": float(dd.mean() - sd.mean()) if len(sd) and len(dd) else nan,
        "same_p95": float(np.percentile(sd, 95)) if len(sd) else nan,
        "different_p05": float(np.percentile(dd, 5)) if len(dd) else nan,
    }


def pixel_descriptor(crops: np.ndarray) -> np.ndarray:
    """A baseline descriptor: the crop shrunk to 1/4 size, mean-removed, L2-normalised (N, h * w * 3 / 16)."""
    n, h, w, _ = crops.shape
    small = np.stack([cv2.resize(c, (max(1, w // 4), max(1, h // 4)), interpolation=cv2.INTER_AREA) for c in crops])
    x = small.reshape(n, -1).astype(np.float32)
    x -= x.mean(axis=1, keepdims=True)
    return x / np.maximum(np.linalg.norm(x, axis=1, keepdims=True), 1e-6)


def embed(net, crops: np.ndarray, batch: int = 512) -> np.ndarray:
    import torch

    net.eval()
    with torch.no_grad():
        out = [net(torch.from_numpy(crops[i:i + batch])).numpy() for i in range(0, len(crops), batch)]
    return np.concatenate(out) if out else np.zeros((0, net.dim), np.float32)


def train(cfg: TrainConfig, train_set: CropSet):
    """Train the network on ``train_set``; returns (net, history dict)."""
    import torch
    from tqdm import tqdm

    from .appearance_model import AppearanceNet, CosineSoftmax

    torch.manual_seed(cfg.seed)
    gen = torch.Generator().manual_seed(cfg.seed)
    labels = np.unique(train_set.labels, return_inverse=True)[1]
    net = AppearanceNet(crop_size=tuple(train_set.crops.shape[1:3]))
    head = CosineSoftmax(net.dim, int(labels.max()) + 1)
    params = list(net.parameters()) + list(head.parameters())
    opt = torch.optim.Adam(params, lr=cfg.lr, weight_decay=1e-4)
    n = len(labels)
    steps_per_epoch = max(1, n // cfg.batch)
    total = steps_per_epoch * cfg.epochs if cfg.max_steps is None else cfg.max_steps
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=cfg.lr, total_steps=max(total, 2))
    x_all = torch.from_numpy(train_set.crops)
    y_all = torch.from_numpy(labels.astype(np.int64))
    losses, step, t0 = [], 0, time.time()
    bar = tqdm(total=total, desc="training", disable=not cfg.progress)
    net.train()
    while step < total:
        perm = torch.randperm(n, generator=gen)
        for i in range(0, n - cfg.batch + 1 if n >= cfg.batch else 1, cfg.batch):
            if step >= total:
                break
            j = perm[i:i + cfg.batch]
            if len(j) < 2:
                j = perm[:2] if n >= 2 else perm.repeat(2)
            logits = head(net(augment(x_all[j], gen)))
            loss = torch.nn.functional.cross_entropy(logits, y_all[j])
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            losses.append(loss.item())
            step += 1
            bar.update(1)
            bar.set_postfix(loss=f"{np.mean(losses[-20:]):.3f}")
    bar.close()
    return net.eval(), {"steps": step, "final_loss": float(np.mean(losses[-20:])) if losses else float("nan"),
                        "train_seconds": time.time() - t0, "identities": int(labels.max()) + 1, "crops": n}


def export_onnx(net, path: Path, sample: np.ndarray, meta: dict) -> float:
    """Export to ONNX (opset 17, dynamic batch), add metadata; returns max |onnxruntime - torch| on ``sample``."""
    from harborwatch.detect.onnx_export import export_checked

    net.eval()
    x = np.ascontiguousarray(sample[: max(2, min(len(sample), 32))])
    if len(x) < 2:
        x = np.concatenate([x, x], axis=0)
    return export_checked(net, x, path, "crops", "embeddings", meta,
                          dynamic_axes={"crops": {0: "n"}, "embeddings": {0: "n"}})


def time_onnx(path: Path, crops: np.ndarray, threads: int = 2, repeat: int = 30) -> float:
    """Median ms of one ONNX Runtime call on ``crops`` with ``threads`` intra-op threads."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads, opts.inter_op_num_threads = threads, 1
    sess = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    for _ in range(3):
        sess.run(None, {"crops": crops})
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        sess.run(None, {"crops": crops})
        ts.append(time.perf_counter() - t)
    return float(np.median(ts) * 1e3)


def write_card(path: Path, cfg: TrainConfig, hist: dict, heldout: dict, train_eval: dict, max_diff: float,
               ms20: float, data_seconds: float, command: str, far: dict, baseline: dict) -> None:
    h, w = CROP_SIZE
    if cfg.source == "sim":
        data_text = (f"simulator (`harborwatch.simulate`), {cfg.scenes} training scenes and {cfg.test_scenes} "
                     f"held-out scenes (other seeds: identities never seen in training), presets "
                     f"{', '.join(PRESETS)} cycled, {cfg.frames} frames at {cfg.fps:g} fps each "
                     f"({cfg.frames / cfg.fps:g} s), every {cfg.every}. frame; vessels >= 70 % visible and >= 8 px "
                     f"long, cut from the rendered video.mp4 with detector-like box jitter, 2 crops per sighting")
    else:
        data_text = (f"synthetic drawn hulls (`--source synthetic`, not the simulator), {cfg.scenes} training groups "
                     f"and {cfg.test_scenes} held-out groups of 6 identities x 12 views")
    text = f"""# appearance.onnx — vessel appearance descriptor for Deep SORT

128-D L2-normalised descriptor of one oriented vessel box; cosine distance `1 - a.b` compares two.
Architecture (`harborwatch/track/appearance_model.py`): two 3x3 convolutions, max pooling, six residual
blocks (widths 16/32/64), fully connected layer to 128-D, batch norm, L2 normalisation (after Wojke & Bewley
2018); trained with the cosine-softmax loss.

- **Command**: `{command}`
- **Seed**: {cfg.seed}
- **Data**: {data_text};
  {hist['crops']} training crops of {hist['identities']} identities.
  Data generation took {data_seconds:.0f} s.
- **Training**: {hist['steps']} Adam steps (batch {cfg.batch}, one-cycle lr {cfg.lr}, {cfg.epochs} epochs),
  {hist['train_seconds']:.0f} s on this machine's CPU (2 threads, shared); final loss {hist['final_loss']:.3f}.
- **Input**: `crops` (N, {h}, {w}, 3) uint8 BGR, the box's long axis horizontal, {CROP_MARGIN:.0%} margin on each
  side (`harborwatch.track.appearance.extract_crops`); output `embeddings` (N, 128) float32.
- **Held-out accuracy** (retrieval within each held-out scene, queries against other frames;
  {heldout['queries']} queries): rank-1 **{heldout['rank1']:.3f}**, mAP **{heldout['mAP']:.3f}**; mean cosine distance
  same vessel {heldout['same_distance']:.3f}, different vessels {heldout['different_distance']:.3f}
  (gap {heldout['gap']:.3f}); 95th percentile of same-vessel distances {heldout['same_p95']:.3f}, 5th percentile of
  different-vessel distances {heldout['different_p05']:.3f} (a tracker's cosine gate belongs between them).
- Held-out, gallery only from frames >= 5 s away from the query{'' if cfg.source == 'sim' else ' (synthetic: any other view)'}
  ({far['queries']} queries): rank-1 **{far['rank1']:.3f}**, mAP **{far['mAP']:.3f}**, same {far['same_distance']:.3f} /
  different {far['different_distance']:.3f}.  Baseline without learning (shrunk raw pixels, same protocol):
  rank-1 {baseline['rank1']:.3f}, mAP {baseline['mAP']:.3f}.
- Training-set retrieval (for comparison): rank-1 {train_eval['rank1']:.3f}, mAP {train_eval['mAP']:.3f}.
- **Export**: ONNX opset 17; ONNX Runtime vs torch max abs difference {max_diff:.2e} (checked < 1e-4).
- **Speed**: {ms20:.2f} ms for 20 crops, ONNX Runtime, 2 threads (median, shared machine;
  `python benchmarks/run.py appearance` for the benchmark).
"""
    path.write_text(text)


def run(cfg: TrainConfig, command: str = "") -> dict:
    """The whole job: data, training, held-out evaluation, export, check, card.

    Returns the measured figures (``heldout``, ``train``, ``history``, ``onnx_max_abs_diff``, ``ms_20_crops``,
    ``data_seconds``, ``config``) and the trained ``net`` and held-out ``test_set``.
    """
    import torch

    torch.set_num_threads(max(1, cfg.threads))
    t0 = time.time()
    train_set = build_data(cfg.source, cfg.scenes, cfg.seed, 0, cfg.frames, cfg.every, cfg.fps, cfg.progress)
    test_set = build_data(cfg.source, cfg.test_scenes, cfg.seed, 10_000, cfg.frames, cfg.every, cfg.fps,
                          cfg.progress)
    data_seconds = time.time() - t0
    if len(train_set) < 2 or len(np.unique(train_set.labels)) < 2:
        raise RuntimeError(f"too little training data: {len(train_set)} crops")
    net, hist = train(cfg, train_set)
    test_emb = embed(net, test_set.crops)
    heldout = retrieval_metrics(test_emb, test_set.labels, test_set.groups, test_set.frames)
    gap_frames = max(1, int(round(5.0 * cfg.fps))) if cfg.source == "sim" else 1
    heldout_far = retrieval_metrics(test_emb, test_set.labels, test_set.groups, test_set.frames, gap_frames)
    baseline_far = retrieval_metrics(pixel_descriptor(test_set.crops) if len(test_set) else test_emb,
                                     test_set.labels, test_set.groups, test_set.frames, gap_frames)
    sub = np.random.default_rng(cfg.seed).permutation(len(train_set))[:3000]
    train_eval = retrieval_metrics(embed(net, train_set.crops[sub]), train_set.labels[sub], train_set.groups[sub],
                                   train_set.frames[sub])
    out = Path(cfg.out)
    h, w = CROP_SIZE
    meta = {"crop_height": h, "crop_width": w, "crop_margin": CROP_MARGIN, "seed": cfg.seed, "source": cfg.source,
            "heldout_rank1": f"{heldout['rank1']:.4f}", "heldout_mAP": f"{heldout['mAP']:.4f}"}
    sample = test_set.crops if len(test_set) else train_set.crops
    max_diff = export_onnx(net, out, sample, meta)
    if not max_diff < 1e-4:
        raise RuntimeError(f"ONNX Runtime output differs from torch by {max_diff:.2e} (> 1e-4)")
    ms20 = time_onnx(out, np.ascontiguousarray(np.resize(sample, (20, *sample.shape[1:]))), cfg.threads)
    result = {"heldout": heldout, "heldout_5s": heldout_far, "pixel_baseline_5s": baseline_far, "train": train_eval, "history": hist, "onnx_max_abs_diff": max_diff,
              "ms_20_crops": ms20, "data_seconds": data_seconds, "config": asdict(cfg), "net": net,
              "test_set": test_set}
    if cfg.card:
        write_card(out.with_suffix(".md"), cfg, hist, heldout, train_eval, max_diff, ms20, data_seconds, command,
                   heldout_far, baseline_far)
    return result


def evaluate_model(model: Union[str, Path], cfg: TrainConfig) -> dict:
    """Held-out retrieval of an exported ONNX model through ONNX Runtime (the run-time path).

    Rebuilds the held-out scenes of ``cfg`` (same seeds as training's held-out set) and returns
    ``heldout``, ``heldout_5s`` and ``pixel_baseline_5s`` as in :func:`run`.
    """
    from .appearance import AppearanceEncoder

    enc = AppearanceEncoder(model, threads=cfg.threads)
    test_set = build_data(cfg.source, cfg.test_scenes, cfg.seed, 10_000, cfg.frames, cfg.every, cfg.fps,
                          cfg.progress)
    emb = enc.embed_crops(test_set.crops)
    gap_frames = max(1, int(round(5.0 * cfg.fps))) if cfg.source == "sim" else 1
    args = (test_set.labels, test_set.groups, test_set.frames)
    return {"model": str(model), "crops": len(test_set),
            "heldout": retrieval_metrics(emb, *args),
            "heldout_5s": retrieval_metrics(emb, *args, min_frame_gap=gap_frames),
            "pixel_baseline_5s": retrieval_metrics(pixel_descriptor(test_set.crops), *args, min_frame_gap=gap_frames)}


def main(argv: Optional[list[str]] = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m harborwatch.track.appearance_train", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=TrainConfig.out, help="ONNX file to write (the card goes beside it, .md)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--source", choices=("sim", "synthetic"), default="sim")
    ap.add_argument("--scenes", type=int, default=TrainConfig.scenes, help="training scenes")
    ap.add_argument("--test-scenes", type=int, default=TrainConfig.test_scenes, help="held-out scenes")
    ap.add_argument("--frames", type=int, default=TrainConfig.frames, help="frames simulated per scene")
    ap.add_argument("--every", type=int, default=TrainConfig.every, help="use every k-th frame")
    ap.add_argument("--fps", type=float, default=TrainConfig.fps, help="frame rate of the simulated scenes")
    ap.add_argument("--epochs", type=int, default=TrainConfig.epochs)
    ap.add_argument("--batch", type=int, default=TrainConfig.batch)
    ap.add_argument("--lr", type=float, default=TrainConfig.lr)
    ap.add_argument("--max-steps", type=int, default=None, help="stop after this many steps (smoke runs)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--no-card", action="store_true", help="do not write the model card")
    ap.add_argument("--evaluate", metavar="MODEL", default=None,
                    help="only evaluate this ONNX model on the held-out scenes (no training)")
    args = ap.parse_args(argv)
    if not args.fps > 0:
        ap.error("--fps must be positive")
    for name in ("scenes", "test_scenes", "frames", "every", "epochs", "batch", "threads"):
        if getattr(args, name) < (0 if name == "test_scenes" else 1):
            ap.error(f"--{name.replace('_', '-')} must be positive")
    cfg = TrainConfig(out=args.out, seed=args.seed, source=args.source, scenes=args.scenes,
                      test_scenes=args.test_scenes, frames=args.frames, every=args.every, fps=args.fps, epochs=args.epochs,
                      batch=args.batch, lr=args.lr, max_steps=args.max_steps, threads=args.threads,
                      card=not args.no_card)
    command = "python -m harborwatch.track.appearance_train " + " ".join(sys.argv[1:] if argv is None else argv)
    if args.evaluate is not None:
        try:
            print(json.dumps(evaluate_model(args.evaluate, cfg), indent=1))
        except (RuntimeError, ValueError, ImportError, FileNotFoundError) as exc:
            print(f"appearance_train: {exc}", file=sys.stderr)
            return 1
        return 0
    try:
        res = run(cfg, command)
    except (RuntimeError, ValueError, ImportError, FileNotFoundError) as exc:
        print(f"appearance_train: {exc}", file=sys.stderr)
        return 1
    print(json.dumps({k: res[k] for k in ("heldout", "heldout_5s", "pixel_baseline_5s", "train", "history",
                                          "onnx_max_abs_diff", "ms_20_crops")},
                     indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
