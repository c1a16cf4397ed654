"""The paper's Table 1, reproduced: MOT accuracy of our tracker on the four tracking scenarios.

    python -m harborwatch.eval.table1 [--frames N] [--out DIR] [--seed S] [--no-cmc] [--min-score P]

For each preset (static-1, static-2, occlusion, moving-uav) the simulator renders the scene
(:func:`harborwatch.simulate`), the detector simulator (:mod:`harborwatch.track.noise`: per-class jitter,
5 % misses, clutter, and false positives on the birds/drones of the occlusion preset, like the paper's detector
that took the flying occluder for class 1) turns its truth into detections, the tracker
(:class:`harborwatch.track.Tracker`, no appearance descriptor, camera-motion compensation on the rendered
frames) follows them, and :func:`harborwatch.eval.mot.mot_metrics` scores the tracks against the truth
(rotated IoU >= 0.5; vessels less than half visible neither required nor penalised).  Detections under
``--min-score`` (0.5 by default) are dropped first, as the paper filters low-confidence detections.

Also: speed and heading errors of the tracks against the truth's water-relative velocities
(:func:`velocity_errors`, tracks at least 1 s old), and the camera-motion compensation against the
scenario's exact water-plane homography (:func:`cmc_summary`: how far the tracker's stabilised frame moves
the water, px, and the fake water velocity that implies, px/s; ``run.cmc`` in the JSON).  Writes ``DIR/table1.json`` and ``DIR/table1.md`` and, per preset, ``DIR/<preset>/scenario/`` (the simulated
scenario) and ``DIR/<preset>/tracks.csv``; prints the table beside the paper's numbers.  This is a
tracker-only figure (truth plus noise, not the real detector); the paper's includes its detector's errors.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np
import pandas as pd

PRESETS: tuple[str, ...] = ("static-1", "static-2", "occlusion", "moving-uav")

#: Tøttrup et al. 2022, Table 1 (MOTA, MOTP, TP, FN, FP, IDSW).
PAPER: dict[str, dict[str, float]] = {
    "static-1": {"mota": 98.55, "motp": 93.82, "tp": 5515, "fn": 55, "fp": 22, "idsw": 4},
    "static-2": {"mota": 97.52, "motp": 90.29, "tp": 6058, "fn": 69, "fp": 62, "idsw": 21},
    "occlusion": {"mota": 74.65, "motp": 88.22, "tp": 4388, "fn": 302, "fp": 536, "idsw": 351},
    "moving-uav": {"mota": 89.00, "motp": 86.59, "tp": 3141, "fn": 199, "fp": 111, "idsw": 65},
    "combined": {"mota": 90.89, "motp": 87.98, "tp": 19102, "fn": 625, "fp": 497, "idsw": 441},
}

COLUMNS = ("mota", "motp", "idf1", "hota", "tp", "fn", "fp", "idsw")
TRACK_CSV_COLUMNS = ("frame", "time", "id", "class", "cx", "cy", "length", "beam", "angle", "vx", "vy", "score")


def _video_frames(path: Path) -> Iterator[np.ndarray | None]:
    """BGR frames of a video, then None forever (a short or unreadable video only disables compensation)."""
    import cv2

    cap = cv2.VideoCapture(str(path))
    try:
        while cap.isOpened():
            ok, img = cap.read()
            if not ok:
                break
            yield img
    finally:
        cap.release()
    while True:
        yield None


def track_scenario(scenario_dir: Path, preset: str, seed: int, *, cmc: bool = True, min_score: float = 0.5,
                   tracker_params: dict | None = None, noise_seed: int | None = None
                   ) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    """Noisy detections of one simulated scenario through the tracker.

    Returns ``(tracks, truth, info)``: tracks with :data:`TRACK_CSV_COLUMNS`, the truth table, and run info
    (frames, seconds, tracker warnings).
    """
    from harborwatch.eval.mot import TRUTH_COLUMNS
    from harborwatch.io.sources import read_scenario_meta
    from harborwatch.io.tables import read_csv_checked
    from harborwatch.sim import build_scenario
    from harborwatch.track import Tracker
    from harborwatch.track.noise import NoiseModel, detections_from_truth
    from harborwatch.types import CLASSES

    meta = read_scenario_meta(scenario_dir)
    truth = read_csv_checked(scenario_dir / "truth" / "objects.csv", TRUTH_COLUMNS, "truth")
    fps, n_frames = float(meta["fps"]), int(meta["frames"])
    scenario = build_scenario(preset, seed=seed)
    occluders = scenario.world.occluders
    frames = [(k, k / fps) for k in range(n_frames)]
    if noise_seed is None:
        noise_seed = seed * 1000 + (PRESETS.index(preset) if preset in PRESETS else 99)
    dets = detections_from_truth(truth, seed=noise_seed, model=NoiseModel(), occluders=occluders,
                                 image_size=(int(meta["width"]), int(meta["height"])), frames=frames)
    params = {"min_score": min_score, "camera_motion": cmc, **(tracker_params or {})}
    trk = Tracker(**params)
    images = _video_frames(scenario_dir / "video.mp4") if cmc else iter(lambda: None, 0)
    rows: list[tuple] = []
    grid = cmc_grid(int(meta["width"]), int(meta["height"]))
    first_inv = np.linalg.inv(scenario.camera.homography(0.0))
    cmc_err: list[np.ndarray] = []          # per frame: (G, 2) reference px of the grid's water points
    t0 = time.perf_counter()
    for (k, t, d), img in zip(dets, images):
        o = trk.update(d, t, img)
        if cmc:
            cmc_err.append(cmc_drift(trk.ref_from_current, scenario.camera.homography(t) @ first_inv, grid))
        for i in range(len(o)):
            rows.append((k, t, int(o.ids[i]), CLASSES[int(o.classes[i])], *o.boxes[i], *o.velocities[i],
                         float(o.scores[i])))
    seconds = time.perf_counter() - t0
    tracks = pd.DataFrame(rows, columns=list(TRACK_CSV_COLUMNS))
    info = {"frames": n_frames, "fps": fps, "tracker_seconds": seconds, "warnings": dict(trk.warnings),
            "detections": int(sum(len(d) for _, _, d in dets))}
    if cmc_err:
        info["cmc"] = cmc_summary(np.stack(cmc_err), fps)
    return tracks, truth, info


def cmc_grid(width: int, height: int) -> np.ndarray:
    """(54, 2) image px: a 9 x 6 grid over the frame where camera-motion compensation is scored."""
    gx, gy = np.meshgrid(np.linspace(0, width - 1, 9), np.linspace(0, height - 1, 6))
    return np.stack([gx.ravel(), gy.ravel()], axis=1)


def cmc_drift(ref_from_current: np.ndarray, current_from_first_true: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """(G, 2) px: where the tracker's stabilised frame puts the water points seen at ``grid`` (first image px)
    now, minus ``grid`` (zero for a perfect compensation); the truth is the water-plane homography."""
    from harborwatch.track.motion import apply

    return apply(ref_from_current, apply(current_from_first_true, grid)) - grid


def cmc_summary(drift: np.ndarray, fps: float) -> dict[str, float]:
    """Camera-motion compensation against the truth from per-frame drifts ``(F, G, 2)`` px: median / p90 /
    max over frames of the grid's mean drift (px), and the median / p90 of the fake water velocity it
    implies over 1 s windows (px/s)."""
    mean = np.linalg.norm(drift, axis=2).mean(axis=1)
    k = max(int(round(fps)), 1)
    out = {"median_px": float(np.median(mean)), "p90_px": float(np.percentile(mean, 90)),
           "max_px": float(mean.max())}
    if len(drift) > k:
        v = np.linalg.norm(drift[k:] - drift[:-k], axis=2).mean(axis=1) * fps / k
        out.update(median_velocity_px_s=float(np.median(v)), p90_velocity_px_s=float(np.percentile(v, 90)))
    return out


def velocity_errors(tracks: pd.DataFrame, truth: pd.DataFrame, mapping: pd.DataFrame, preset: str, seed: int,
                    min_age_s: float = 1.0, min_speed: float = 5.0) -> dict[str, Any]:
    """Speed and heading errors of matched tracks against the truth, relative to the water.

    The truth's ``vx, vy`` is the image velocity of the box centre, the drone's motion included; the tracker
    reports velocities relative to the (stabilised) scene.  So the camera-induced image velocity at each
    truth centre, from the scenario's camera (``project(unproject(c, t), t +- 5 ms)``), is taken off the
    truth first.  Pairs from the MOT mapping (required truth, IoU >= 0.5), tracks at least ``min_age_s`` old,
    truth at least ``min_speed`` px/s relative to the water.

    Returns medians and 90th percentiles (percent, degrees) and counts over all such pairs, and the same with a
    ``cv_`` prefix over the constant-velocity vessels only (the scenario's :class:`~harborwatch.sim.world.Motion`
    has no acceleration and no turn; issue 4's target is stated for these): ``cv_n``,
    ``cv_median_speed_error_pct``, ...
    """
    from harborwatch.sim import build_scenario

    scenario = build_scenario(preset, seed=seed)
    cam = scenario.camera
    constant = {int(v.id): v.motion.accel == 0.0 and v.motion.turn_rate == 0.0 for v in scenario.world.vessels}
    empty = {"n": 0, "median_speed_error_pct": None, "median_heading_error_deg": None,
             "cv_n": 0, "cv_median_speed_error_pct": None, "cv_median_heading_error_deg": None}
    m = mapping[mapping["required"].to_numpy(bool)]
    born = tracks.groupby("id")["time"].min()
    tr = tracks.set_index(["frame", "id"])
    gt = truth.set_index(["frame", "id"])
    keys_t = list(zip(m["frame"], m["track_id"]))
    keys_g = list(zip(m["frame"], m["truth_id"]))
    if not keys_t:
        return empty
    tv = tr.loc[keys_t, ["time", "vx", "vy"]].to_numpy(float)
    g = gt.loc[keys_g, ["time", "cx", "cy", "vx", "vy"]].to_numpy(float)
    dt = 0.005
    v_cam = np.empty((len(g), 2))
    for i, (t, cx, cy) in enumerate(g[:, :3]):
        w = cam.unproject(np.array([[cx, cy]]), t)
        v_cam[i] = (cam.project(w, t + dt)[0] - cam.project(w, t - dt)[0]) / (2 * dt)
    v_true = g[:, 3:5] - v_cam
    age = tv[:, 0] - born.loc[m["track_id"].to_numpy()].to_numpy(float)
    sp_true = np.hypot(v_true[:, 0], v_true[:, 1])
    ok = (age >= min_age_s) & (sp_true >= min_speed) & np.isfinite(tv[:, 1:]).all(axis=1)
    is_cv = np.array([constant.get(int(i), False) for i in m["truth_id"]], dtype=bool)
    speed_err = np.abs(np.hypot(tv[:, 1], tv[:, 2]) / np.maximum(sp_true, 1e-12) - 1.0)
    dh = np.arctan2(tv[:, 2], tv[:, 1]) - np.arctan2(v_true[:, 1], v_true[:, 0])
    head_err = np.degrees(np.abs((dh + np.pi) % (2 * np.pi) - np.pi))
    out = dict(empty)
    for prefix, sel in (("", ok), ("cv_", ok & is_cv)):
        if not sel.any():
            continue
        out.update({f"{prefix}n": int(sel.sum()),
                    f"{prefix}median_speed_error_pct": float(100 * np.median(speed_err[sel])),
                    f"{prefix}median_heading_error_deg": float(np.median(head_err[sel])),
                    f"{prefix}p90_speed_error_pct": float(100 * np.percentile(speed_err[sel], 90)),
                    f"{prefix}p90_heading_error_deg": float(np.percentile(head_err[sel], 90))})
    return out


def run_table1(out: Path, frames: int | None = None, seed: int = 0, cmc: bool = True, min_score: float = 0.5,
               presets: Sequence[str] = PRESETS, progress: bool = True) -> dict[str, Any]:
    """Simulate, track and score every preset; writes ``table1.json`` / ``table1.md`` into ``out``."""
    import harborwatch as hw
    from harborwatch.eval.mot import mot_metrics, pool, public_summary

    out.mkdir(parents=True, exist_ok=True)
    results, per = [], {}
    for preset in presets:
        sdir = hw.simulate(preset, out / preset / "scenario", seed=seed, frames=frames, progress=progress)
        tracks, truth, info = track_scenario(Path(sdir), preset, seed, cmc=cmc, min_score=min_score)
        tracks.to_csv(out / preset / "tracks.csv", index=False, float_format="%.6f")
        res = mot_metrics(tracks, truth, name=preset, frames=range(info["frames"]))
        results.append(res)
        per[preset] = {**public_summary(res.summary), "run": info,
                       "velocity": velocity_errors(tracks, truth, res.mapping, preset, seed)}
        if progress:
            s = per[preset]
            print(f"{preset}: MOTA {s['mota']:.2f} MOTP {s['motp']:.2f} IDSW {s['idsw']}", file=sys.stderr)
    combined = public_summary(pool(results))
    report = {"presets": per, "combined": combined, "paper": PAPER,
              "settings": {"seed": seed, "frames": frames, "camera_motion": cmc, "min_score": min_score,
                           "detections": "truth + harborwatch.track.noise.NoiseModel() (defaults)",
                           "tracker": "harborwatch.track.Tracker defaults, no appearance descriptor"}}
    (out / "table1.json").write_text(json.dumps(report, indent=1) + "\n")
    (out / "table1.md").write_text(markdown(report) + "\n")
    return report


def _fmt(v, col: str) -> str:
    if v is None:
        return "n/a"
    return f"{v:.2f}" if col in ("mota", "motp", "idf1", "hota") else str(int(v))


def markdown(report: dict) -> str:
    """The table, ours beside the paper's, as GitHub markdown."""
    head = "| scenario | " + " | ".join(c.upper() for c in COLUMNS) + " | paper MOTA | paper MOTP |"
    lines = [head, "|" + "---|" * (len(COLUMNS) + 3)]
    rows = list(report["presets"].items()) + [("combined", report["combined"])]
    for name, s in rows:
        p = report["paper"].get(name, {})
        lines.append(f"| {name} | " + " | ".join(_fmt(s.get(c), c) for c in COLUMNS)
                     + f" | {p.get('mota', 'n/a')} | {p.get('motp', 'n/a')} |")
    lines.append("")
    lines.append("| scenario | velocity pairs | median speed error % | median heading error deg | p90 speed % | "
                 "p90 heading deg | constant-velocity pairs | CV median speed % | CV median heading deg |")
    lines.append("|---|---|---|---|---|---|---|---|---|")
    for name, s in report["presets"].items():
        v = s.get("velocity", {})
        f = lambda x: "n/a" if x is None else f"{x:.2f}"  # noqa: E731
        lines.append(f"| {name} | {v.get('n', 0)} | {f(v.get('median_speed_error_pct'))} | "
                     f"{f(v.get('median_heading_error_deg'))} | {f(v.get('p90_speed_error_pct'))} | "
                     f"{f(v.get('p90_heading_error_deg'))} | {v.get('cv_n', 0)} | "
                     f"{f(v.get('cv_median_speed_error_pct'))} | {f(v.get('cv_median_heading_error_deg'))} |")
    cmc_rows = [(name, s["run"]["cmc"]) for name, s in report["presets"].items() if s.get("run", {}).get("cmc")]
    if cmc_rows:
        lines.append("")
        lines.append("| scenario | CMC error median px | p90 px | max px | fake water velocity median px/s | p90 px/s |")
        lines.append("|---|---|---|---|---|---|")
        for name, c in cmc_rows:
            g = lambda x: "n/a" if x is None else f"{x:.2f}"  # noqa: E731
            lines.append(f"| {name} | {g(c.get('median_px'))} | {g(c.get('p90_px'))} | {g(c.get('max_px'))} | "
                         f"{g(c.get('median_velocity_px_s'))} | {g(c.get('p90_velocity_px_s'))} |")
    st = report["settings"]
    lines.append("")
    lines.append(f"seed {st['seed']}, frames {st['frames'] or 'preset default'}, camera-motion compensation "
                 f"{'on' if st['camera_motion'] else 'off'}, min score {st['min_score']}; detections: "
                 f"{st['detections']}.")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m harborwatch.eval.table1", description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=None, help="frames per scenario (default: the preset's)")
    ap.add_argument("--out", type=Path, default=Path("runs/table1"), help="output folder (default runs/table1)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-cmc", action="store_true", help="no camera-motion compensation")
    ap.add_argument("--min-score", type=float, default=0.5, help="detection score threshold (default 0.5)")
    ap.add_argument("--presets", nargs="+", default=list(PRESETS), choices=list(PRESETS))
    args = ap.parse_args(argv)
    if args.frames is not None and args.frames <= 0:
        print("table1: --frames must be a positive number", file=sys.stderr)
        return 2
    try:
        report = run_table1(args.out, frames=args.frames, seed=args.seed, cmc=not args.no_cmc,
                            min_score=args.min_score, presets=args.presets)
    except (OSError, ValueError) as exc:
        print(f"table1: {exc}", file=sys.stderr)
        return 1
    print(markdown(report))
    print(f"\nwritten: {args.out / 'table1.json'}, {args.out / 'table1.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
