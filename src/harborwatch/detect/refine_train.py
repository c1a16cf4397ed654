"""Train the box refiner (:mod:`harborwatch.detect.refine`) on the simulator's truth boxes; export to ONNX.

    python -m harborwatch.detect.refine_train --out src/harborwatch/models/box_refiner.onnx \\
        --scenes 400 --seed 21 --steps 3000 --max-minutes 14

Data: ``--scenes`` training scenes of the detector's training mix (:func:`harborwatch.detect.data.scene_list`
with :data:`MIX`), ``--frames-per-scene`` frames each, rendered at full resolution.  Every vessel wholly in
view (visibility >= 0.95, every corner of its truth box 3 px inside the image) gives :data:`PERTURBATIONS`
samples: its truth box moved by :func:`perturb` (centre along and across, length, beam and angle, a fifth of
them 2.5 times as far), the patch around the moved box (:func:`~harborwatch.detect.refine.extract_patches`)
and, as the target, where the truth box lies in it (:func:`~harborwatch.detect.refine.encode`).  The spread
is wider than the detector's own errors (small craft: about 1.2 px along, 0.4 px across, 1.9 px in length,
1 px in beam and 1.9 deg), so that the network learns to find the hull rather than to undo one bias.

Network (:class:`RefinerNet`, plain torch): six 3x3 conv + BN + ReLU layers (16, 32, 32, 64, 64, 64 channels;
three of stride 2, 32 x 64 -> 4 x 8), then 2048 -> 128 -> 5 fully connected.  Loss: smooth L1 on the
targets divided by their spread; augmentation: the patch flipped along and across (the targets' signs
follow), brightness and contrast jitter.  The exported graph takes (N, 32, 64, 3) uint8 BGR and returns the
offsets in :func:`~harborwatch.detect.refine.encode`'s units.  A model card is written beside the file
(``.md``): the command, the data, the held-out error of each offset on freshly drawn held-out scenes.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from contextlib import nullcontext
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from harborwatch.geometry import box_axes

from .refine import PATCH_SIZE, encode, extract_patches, refinable

#: Scene mix (the detector v14b's training mix, ``models/detector.md``).
MIX = {"random": 0.2, "quay": 0.2, "static-1": 0.3, "static-2": 0.15, "occlusion": 0.07, "moving-uav": 0.07,
       "all-vs-all": 0.03, "angle": 0.03}
#: Perturbed samples per visible vessel and frame.
PERTURBATIONS = 6
#: Patch normalisation of the network's input (uint8 scale), as the detector's.
MEAN, STD = 100.0, 60.0


def perturb(truth: np.ndarray, rng: np.random.Generator, scale: float = 1.0) -> np.ndarray:
    """Boxes (N, 5) drawn around ``truth`` (N, 5): centre along by N(0, 0.6 + 0.03 L) px and across by
    N(0, 0.4 + 0.05 B) px, length and beam by log-normal factors (sigma 0.07 and 0.15), angle by N(0, 2.5 deg);
    a fifth of the rows 2.5 times as far; beam at least 2 px."""
    t = np.asarray(truth, np.float64).reshape(-1, 5)
    n = len(t)
    k = scale * np.where(rng.random(n) < 0.2, 2.5, 1.0)
    e, nrm = box_axes(t[:, 4])
    da = rng.normal(0, 1, n) * k * (0.6 + 0.03 * t[:, 2])
    dc = rng.normal(0, 1, n) * k * (0.4 + 0.05 * t[:, 3])
    c = t[:, :2] + da[:, None] * e + dc[:, None] * nrm
    length = t[:, 2] * np.exp(rng.normal(0, 1, n) * k * 0.07)
    beam = t[:, 3] * np.exp(rng.normal(0, 1, n) * k * 0.15)
    angle = t[:, 4] + rng.normal(0, 1, n) * k * np.deg2rad(2.5)
    return np.column_stack([c, length, np.maximum(beam, 2.0), angle])


def _scene_samples(job: tuple) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Patches, targets, classes and truth (length, beam) of one chunk of scenes: ``(scenes,
    frames_per_scene, seed)``."""
    from harborwatch.sim import build_scenario
    from harborwatch.sim.export import frame_truth

    from .data import render_samples

    scenes, frames, seed = job
    rng = np.random.default_rng([seed, 7])
    xs, ys, cs, ss = [], [], [], []
    built: dict = {}
    for img, labels, classes, (preset, s, opts, t) in render_samples(scenes, frames_per_scene=frames, seed=seed,
                                                                        full=True, progress=False):
        if (preset, s) not in built:
            built = {(preset, s): build_scenario(preset, seed=s, **opts)}
        tr = frame_truth(built[(preset, s)], t, labels)
        # what the refiner is used on: wholly in view, away from the border, any length
        ok = refinable(tr.boxes, labels.shape[::-1], max_length_px=np.inf) & (tr.visibility >= 0.95)
        if not ok.any():
            continue
        truth = np.repeat(tr.boxes[ok], PERTURBATIONS, 0)
        moved = perturb(truth, rng)
        xs.append(extract_patches(img, moved))
        ys.append(encode(moved, truth).astype(np.float32))
        cs.append(np.repeat([classes[int(i)] for i in tr.ids[ok]], PERTURBATIONS))
        ss.append(truth[:, 2:4].astype(np.float32))
    h, w = PATCH_SIZE
    if not xs:
        return (np.zeros((0, h, w, 3), np.uint8), np.zeros((0, 5), np.float32), np.zeros(0, np.int64),
                np.zeros((0, 2), np.float32))
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(cs).astype(np.int64), np.concatenate(ss)


def build_samples(n_scenes: int, seed: int, frames_per_scene: int = 5, heldout: bool = False, jobs: int = 2,
                  progress: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(patches (N, 32, 64, 3) uint8, targets (N, 5) float32, classes (N,), truth (length, beam) (N, 2))``
    from ``n_scenes`` scenes of
    :data:`MIX` (``heldout``: the held-out scene seeds), rendered in ``jobs`` processes."""
    from concurrent.futures import ProcessPoolExecutor

    from tqdm import tqdm

    from .data import scene_list

    scenes = scene_list(n_scenes, seed=seed, heldout=heldout, weights=MIX)
    n_chunks = max(1, min(len(scenes), 4 * jobs))
    chunks = [(scenes[i::n_chunks], frames_per_scene, seed * 1000 + i) for i in range(n_chunks)]
    bar = tqdm(total=len(chunks), desc="render refiner samples", disable=not progress, leave=False)
    parts = []
    with ProcessPoolExecutor(jobs) if jobs > 1 else nullcontext() as pool:
        for part in (pool.map if pool is not None else map)(_scene_samples, chunks):
            parts.append(part)
            bar.update()
    bar.close()
    return tuple(np.concatenate([p[i] for p in parts]) for i in range(4))   # type: ignore[return-value]


def _net():
    import torch.nn as nn

    def cbr(cin: int, cout: int, stride: int = 1) -> nn.Sequential:
        return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))

    class RefinerNet(nn.Module):
        """(B, 3, 32, 64) normalised -> (B, 5) offsets divided by their training spread."""

        def __init__(self) -> None:
            super().__init__()
            self.features = nn.Sequential(cbr(3, 16), cbr(16, 32, 2), cbr(32, 32), cbr(32, 64, 2), cbr(64, 64),
                                          cbr(64, 64, 2))
            self.head = nn.Sequential(nn.Flatten(), nn.Linear(64 * 4 * 8, 128), nn.ReLU(inplace=True), nn.Linear(128, 5))

        def forward(self, x):
            return self.head(self.features(x))

    class Exported(nn.Module):
        """(N, 32, 64, 3) uint8 BGR -> (N, 5) offsets in :func:`encode`'s units."""

        def __init__(self, net: nn.Module, spread) -> None:
            super().__init__()
            self.net = net
            self.register_buffer("spread", spread.float().view(1, 5))

        def forward(self, patches):
            x = (patches.permute(0, 3, 1, 2).float() - MEAN) / STD
            return self.net(x) * self.spread

    return RefinerNet, Exported


@dataclass
class TrainConfig:
    out: str = "box_refiner.onnx"
    scenes: int = 400
    frames_per_scene: int = 5
    test_scenes: int = 40
    seed: int = 21
    steps: int = 3000
    batch: int = 256
    lr: float = 2e-3
    max_minutes: float = 14.0
    jobs: int = 2
    threads: int = 2


def offset_errors(pred: np.ndarray, target: np.ndarray) -> dict:
    """Mean absolute error of each offset and its mean absolute size (the error if the box were left as it
    was): ``{"along": (err, before), ...}``."""
    names = ("along", "across", "log_length", "log_beam", "angle")
    err, before = np.abs(pred - target).mean(0), np.abs(target).mean(0)
    return {k: (float(a), float(b)) for k, a, b in zip(names, err, before)}


def train(cfg: TrainConfig, x: np.ndarray, y: np.ndarray, progress: bool = True):
    """Train :class:`RefinerNet`; returns ``(exported module, history)``."""
    import torch
    import torch.nn.functional as F
    from tqdm import tqdm

    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.threads)
    RefinerNet, Exported = _net()
    rng = np.random.default_rng(cfg.seed)
    X, Y = torch.from_numpy(x), torch.from_numpy(y).float()
    spread = Y.std(0)
    net = RefinerNet().to(memory_format=torch.channels_last)
    opt = torch.optim.AdamW(net.parameters(), cfg.lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, cfg.lr, total_steps=cfg.steps, pct_start=0.1)
    t0, losses = time.time(), []
    bar = tqdm(range(cfg.steps), desc="train refiner", disable=not progress)
    bs = cfg.batch
    for step in bar:
        if time.time() - t0 > cfg.max_minutes * 60:
            break
        idx = torch.from_numpy(rng.integers(0, len(X), bs))
        xb = (X[idx].permute(0, 3, 1, 2).float() - MEAN) / STD
        yb = Y[idx].clone()
        fa, fc = torch.rand(bs) < 0.5, torch.rand(bs) < 0.5            # flip along, across
        xb[fa] = xb[fa].flip(3)
        xb[fc] = xb[fc].flip(2)
        yb[fa, 0] *= -1
        yb[fc, 1] *= -1
        yb[fa ^ fc, 4] *= -1                                            # one flip mirrors the turn
        xb = xb * (1 + 0.2 * (torch.rand(bs, 1, 1, 1) - 0.5)) + 0.2 * (torch.rand(bs, 1, 1, 1) - 0.5)
        loss = F.smooth_l1_loss(net(xb.contiguous(memory_format=torch.channels_last)), yb / spread, beta=0.5)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        losses.append(float(loss.detach()))
        if step % 50 == 0:
            bar.set_postfix(loss=f"{np.mean(losses[-50:]):.4f}")
    bar.close()
    net.eval()
    hist = {"steps": len(losses), "minutes": (time.time() - t0) / 60, "final_loss": float(np.mean(losses[-100:])),
            "train_samples": int(len(X))}
    return Exported(net, spread).eval(), hist


def predict(module, patches: np.ndarray, batch: int = 1024) -> np.ndarray:
    """The exported torch module's offsets for ``patches``."""
    import torch

    with torch.no_grad():
        return np.concatenate([module(torch.from_numpy(patches[i:i + batch])).numpy()
                               for i in range(0, len(patches), batch)]) if len(patches) else np.zeros((0, 5))


def write_card(path: Path, cfg: TrainConfig, hist: dict, heldout: dict, by_class: dict, max_diff: float,
               command: str) -> None:
    from harborwatch.types import CLASSES

    lines = [
        "# Box refiner (`box_refiner.onnx`)", "",
        "Re-measures each oriented box of the learned detector from the frame around it "
        "(`harborwatch.detect.refine`; trained by `harborwatch.detect.refine_train`).", "",
        "## Command", "", f"    {command}", "",
        f"Seed {cfg.seed}; {cfg.scenes} training scenes of the detector's mix, {cfg.frames_per_scene} frames each; "
        f"{hist['train_samples']} samples ({PERTURBATIONS} perturbations per visible vessel and frame); "
        f"{hist['steps']} steps of batch {cfg.batch} in {hist['minutes']:.1f} minutes, one-cycle lr {cfg.lr}, "
        f"final loss {hist['final_loss']:.4f}. ONNX Runtime against torch: max abs difference {max_diff:.2e}.", "",
        f"## Held-out error ({cfg.test_scenes} held-out scenes, perturbed truth boxes, one pass)", "",
        "| offset | mean abs error | before (the perturbation) |", "|---|---|---|",
        *[f"| {k} | {a:.4f} | {b:.4f} |" for k, (a, b) in heldout.items()], "",
        "Units: along and across as fractions of the patch's span (1.5 x length + 12 px, 2.5 x beam + 12 px), "
        "length and beam as log ratios, the angle in rad.", "",
        "| class | samples | along px err / before | across px err / before | length px err / before | "
        "beam px err / before | angle deg err / before |", "|---|---|---|---|---|---|---|",
        *[f"| {CLASSES[c]} | {v['n']} | " + " | ".join(f"{a:.2f} / {b:.2f}" for a, b in v["px"]) + " |"
          for c, v in sorted(by_class.items())], "",
        "The detector's measured effect (tracked held-out and Table 1 scenes) is in `detector.md`.", "",
    ]
    path.write_text("\n".join(lines))


def px_errors(pred: np.ndarray, target: np.ndarray, sizes: np.ndarray) -> list[tuple[float, float]]:
    """Per offset (mean abs error, mean abs perturbation) in px (along, across, length, beam) and degrees
    (angle), for targets of boxes moved from truth boxes of ``sizes`` (N, 2) (length, beam): the moved box's
    length is ``L / exp(target)``, which sets its patch's spans."""
    from .refine import patch_spans

    moved = np.zeros((len(sizes), 5))
    moved[:, 2:4] = sizes / np.exp(target[:, 2:4])
    spans = np.column_stack(patch_spans(moved))
    out = []
    for j in range(2):
        out.append((float((np.abs(pred[:, j] - target[:, j]) * spans[:, j]).mean()),
                    float((np.abs(target[:, j]) * spans[:, j]).mean())))
    for j in (2, 3):
        # the refined size is moved * exp(pred) = truth * exp(pred - target)
        out.append((float((np.abs(np.exp(pred[:, j] - target[:, j]) - 1) * sizes[:, j - 2]).mean()),
                    float((np.abs(np.exp(-target[:, j]) - 1) * sizes[:, j - 2]).mean())))
    out.append((float(np.degrees(np.abs(pred[:, 4] - target[:, 4])).mean()),
                float(np.degrees(np.abs(target[:, 4])).mean())))
    return out


def run(cfg: TrainConfig, command: str = "", progress: bool = True, card: bool = True) -> dict:
    """Build the data, train, evaluate on held-out scenes, export ``cfg.out`` (and its card)."""
    from .onnx_export import export_checked

    x, y, _, _ = build_samples(cfg.scenes, cfg.seed, cfg.frames_per_scene, jobs=cfg.jobs, progress=progress)
    if len(x) < 100:
        raise ValueError(f"only {len(x)} training samples: too few scenes or frames")
    module, hist = train(cfg, x, y, progress=progress)
    del x, y
    tx, ty, tc, ts = build_samples(cfg.test_scenes, cfg.seed, cfg.frames_per_scene, heldout=True, jobs=cfg.jobs,
                                   progress=progress)
    pred = predict(module, tx)
    heldout = offset_errors(pred, ty)
    by_class = {int(c): {"n": int((tc == c).sum()), "px": px_errors(pred[tc == c], ty[tc == c], ts[tc == c])}
                for c in np.unique(tc)}
    out = Path(cfg.out)
    meta = {"harborwatch": json.dumps({"kind": "box_refiner", "patch_size": list(PATCH_SIZE), "seed": cfg.seed,
                                       "scenes": cfg.scenes, "steps": hist["steps"]})}
    sample = tx[:32] if len(tx) >= 2 else np.zeros((2, *PATCH_SIZE, 3), np.uint8)
    max_diff = export_checked(module, sample, out, "patches", "offsets", meta,
                              dynamic_axes={"patches": {0: "n"}, "offsets": {0: "n"}})
    if card:
        write_card(out.with_suffix(".md"), cfg, hist, heldout, by_class, max_diff, command)
    return {"hist": hist, "heldout": heldout, "by_class": by_class, "max_diff": max_diff, "out": str(out)}


def main(argv: Optional[list[str]] = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m harborwatch.detect.refine_train", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    d = TrainConfig()
    ap.add_argument("--out", default=d.out, help="ONNX file to write (the card goes beside it, .md)")
    ap.add_argument("--scenes", type=int, default=d.scenes)
    ap.add_argument("--frames-per-scene", type=int, default=d.frames_per_scene)
    ap.add_argument("--test-scenes", type=int, default=d.test_scenes)
    ap.add_argument("--seed", type=int, default=d.seed)
    ap.add_argument("--steps", type=int, default=d.steps)
    ap.add_argument("--batch", type=int, default=d.batch)
    ap.add_argument("--lr", type=float, default=d.lr)
    ap.add_argument("--max-minutes", type=float, default=d.max_minutes)
    ap.add_argument("--jobs", type=int, default=d.jobs, help="rendering processes")
    ap.add_argument("--threads", type=int, default=d.threads, help="torch threads")
    ap.add_argument("--no-card", action="store_true", help="do not write the model card")
    args = ap.parse_args(argv)
    cfg = TrainConfig(**{k: getattr(args, k) for k in asdict(d)})
    for name in ("scenes", "frames_per_scene", "test_scenes", "steps", "batch", "jobs", "threads"):
        if getattr(cfg, name) < 1:
            print(f"refine_train: --{name.replace('_', '-')} must be >= 1", file=sys.stderr)
            return 2
    try:
        import torch  # noqa: F401
    except ImportError:
        print("refine_train: training needs torch (pip install -e '.[train]')", file=sys.stderr)
        return 1
    command = "python -m harborwatch.detect.refine_train " + " ".join(argv if argv is not None else sys.argv[1:])
    res = run(cfg, command, card=not args.no_card)
    print(json.dumps({k: res[k] for k in ("hist", "heldout", "max_diff", "out")}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
