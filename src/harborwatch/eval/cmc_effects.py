"""Which rendering effects the camera-motion compensation feels: the compensation alone, on a scenario's frames
rendered in memory (no video codec), against the exact camera motion.

    python -m harborwatch.eval.cmc_effects [--preset moving-uav] [--seed 3] [--frames 450] [--off glint,wakes]
                                           [--no-sway] [--tilt telemetry|estimate] [--cmc JSON] [--out DIR]

Each frame is rendered by the scenario's own renderer with the effects named in ``--off`` switched off
(:data:`EFFECTS`), and :class:`harborwatch.track.motion.CameraMotion` is stepped on it with the moving vessels'
true boxes masked out, as the tracker masks its detections.  ``--no-sway`` takes the drone's pitch and roll sway
out of the camera path, so that a fixed tilt is the exact model of the scene's motion (the true motion is then a
similarity in the tilt-rectified frame) and what is left is the estimate's own error.  The camera's tilt for the
compensation is the scenario's (``telemetry``, as a gimbal log gives it) or fitted on the way (``estimate``);
``--cmc`` overrides fields of :class:`harborwatch.track.motion.CMCParams` (a JSON object, e.g.
``'{"min_texture": 0.6}'``).

The error of each frame is ``D = inv(estimate) @ truth`` (first image -> current -> first image as estimated),
taken into the rectified frame of the true tilt and read there as a similarity: the shift of the image centre,
the rotation and the scale (:func:`error_series`); and at the moving vessels, the mean displacement ``D`` gives
their true positions (first-image px).  A velocity measured in the stabilised frame errs by these errors' rates:
:func:`drift_rates` gives the median, over windows of ``window_s`` seconds, of each one's rate (rotation and
scale times ``lever_px``, a typical distance from the image centre).  Writes ``DIR/series.csv`` (per frame) and
``DIR/cmc_effects.json`` (settings and rates), and prints the rates.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

#: ``--off`` names: the :class:`harborwatch.sim.render.renderer.RenderOptions` field each switches and its off value.
EFFECTS: dict[str, tuple[str, object]] = {
    "glint": ("glint", False), "wakes": ("wakes", False), "shadows": ("shadows", False), "haze": ("haze", False),
    "noise": ("noise", 0.0), "blur": ("motion_blur", 0.0), "vignette": ("vignette", 0.0),
    "exposure": ("exposure_drift", 0.0),
}


def render_options(off: Sequence[str] = ()):
    """The default :class:`~harborwatch.sim.render.renderer.RenderOptions` with the effects ``off`` switched
    off (names of :data:`EFFECTS`; ``"all"`` for every one); ``ValueError`` naming an unknown one."""
    from harborwatch.sim.render.renderer import RenderOptions

    names = list(EFFECTS) if "all" in off else list(off)
    unknown = sorted(set(names) - set(EFFECTS))
    if unknown:
        raise ValueError(f"unknown effect(s) {', '.join(unknown)}; expected among {', '.join(EFFECTS)} or all")
    return dataclasses.replace(RenderOptions(), **{EFFECTS[n][0]: EFFECTS[n][1] for n in names})


def without_tilt_sway(camera):
    """``camera`` with the pitch and roll terms of its path's sinusoidal sway set to zero (the rest kept)."""
    path = camera.path
    jitter = np.asarray(path.jitter, dtype=np.float64).reshape(-1, 6).copy()
    jitter[:, 4:6] = 0.0
    return dataclasses.replace(camera, path=dataclasses.replace(path, jitter=tuple(map(tuple, jitter))))


def similarity_error(D: np.ndarray, rectifier: np.ndarray, centre: np.ndarray) -> tuple[np.ndarray, float, float]:
    """The error homography ``D`` (first-image px) in the rectified frame ``rectifier @ D @ inv(rectifier)``,
    read as a similarity: the shift ``(2,)`` px of the point ``centre`` (rectified px), the rotation (rad) and
    the scale - 1."""
    from harborwatch.track.motion import apply

    E = rectifier @ D @ np.linalg.inv(rectifier)
    E = E / E[2, 2]
    rotation = float(np.arctan2(E[1, 0] - E[0, 1], E[0, 0] + E[1, 1]))
    scale = float(np.sqrt(abs(np.linalg.det(E[:2, :2]))) - 1.0)
    return apply(E, centre[None])[0] - centre, rotation, scale


def error_series(preset: str = "moving-uav", seed: int = 3, frames: int = 450, off: Sequence[str] = (),
                 sway: bool = True, tilt: str = "telemetry", cmc: dict | None = None,
                 progress: bool = False) -> pd.DataFrame:
    """Per frame: ``time`` s, the rectified-frame error of the compensation (``shift_x``, ``shift_y`` px at
    the image centre, ``rotation`` rad, ``scale``), the mean error at the moving vessels (``vessels_x``,
    ``vessels_y`` px; NaN with none in view), whether the estimate succeeded (``ok``) and the keyframes taken
    so far (``keyframes``).  ``cmc``: :class:`~harborwatch.track.motion.CMCParams` fields to override (a
    ``tilt`` among them wins over ``tilt``'s).  See the module doc."""
    from tqdm import tqdm

    from harborwatch.sim import build_scenario
    from harborwatch.sim.render.renderer import Renderer
    from harborwatch.sim.truth import projected_boxes
    from harborwatch.track.motion import CameraMotion, CMCParams, apply, tilt_rectifier

    if tilt not in ("telemetry", "estimate"):
        raise ValueError(f"tilt must be 'telemetry' or 'estimate', got {tilt!r}")
    if int(frames) < 2:
        raise ValueError(f"frames must be at least 2, got {frames!r}")
    sc = build_scenario(preset, seed=seed)
    cam = sc.camera if sway else without_tilt_sway(sc.camera)
    pitch, roll = (float(a) for a in cam.path.pose0[4:6])
    renderer = Renderer(sc.world, cam, seed=sc.seed, options=render_options(off))
    fields = {f.name for f in dataclasses.fields(CMCParams)}
    unknown = sorted(set(cmc or {}) - fields)
    if unknown:
        raise ValueError(f"unknown CMCParams field(s) {', '.join(unknown)}")
    given = {k: tuple(v) if isinstance(v, list) else v for k, v in (cmc or {}).items()}   # JSON lists: tuples
    params = CMCParams(**{**({"tilt": (pitch, roll)} if tilt == "telemetry" else {}), **given})
    motion = CameraMotion(params)
    rectifier = tilt_rectifier(cam.width, cam.height, cam.fov_deg, pitch, roll)
    centre = apply(rectifier, np.array([[cam.width / 2.0, cam.height / 2.0]]))[0]   # the image centre, rectified
    first_inv = np.linalg.inv(cam.homography(0.0))
    moving = np.array([v.motion.speed0 > 0 for v in sc.world.vessels], bool)
    n = min(int(frames), int(sc.frames))
    rows = []
    for k in tqdm(range(n), desc=f"cmc {preset} seed {seed}", unit="frame", disable=not progress, leave=False):
        t = k / sc.fps
        boxes = projected_boxes(sc.world, cam, t)
        in_view = moving[: len(boxes)] & np.isfinite(boxes).all(axis=1)
        A, ok = motion.step(renderer.render(t, k).image, boxes[in_view])
        truth = cam.homography(t) @ first_inv                         # current <- first image, exact
        D = np.linalg.inv(A) @ truth
        shift, rotation, scale = similarity_error(D, rectifier, centre)
        vessels = np.full(2, np.nan)
        if in_view.any():
            first = apply(np.linalg.inv(truth), boxes[in_view, :2])
            vessels = (apply(D, first) - first).mean(axis=0)
        rows.append((t, *shift, rotation, scale, *vessels, bool(ok), motion.keyframes))
    return pd.DataFrame(rows, columns=["time", "shift_x", "shift_y", "rotation", "scale", "vessels_x", "vessels_y",
                                       "ok", "keyframes"])


def drift_rates(series: pd.DataFrame, window_s: float = 2.0, lever_px: float = 400.0) -> dict[str, float]:
    """Medians over ``window_s`` windows (one per frame) of each error's rate: ``shift_px_s`` (image centre),
    ``rotation_px_s`` and ``scale_px_s`` (times ``lever_px``), ``vessels_px_s``; and ``keyframes``,
    ``failed_frames``.  ``ValueError`` when the series is not longer than one window."""
    t = series["time"].to_numpy()
    dt = float(np.median(np.diff(t))) if len(t) > 1 else np.nan
    k = int(round(window_s / dt)) if dt > 0 else 0
    if k < 1 or len(t) <= k:
        raise ValueError(f"the series ({len(t)} frames) must be longer than one {window_s} s window")

    def rate(*cols: str) -> np.ndarray:
        x = series[list(cols)].to_numpy()
        return np.linalg.norm(x[k:] - x[:-k], axis=1) / (t[k:] - t[:-k])

    return {"shift_px_s": float(np.median(rate("shift_x", "shift_y"))),
            "rotation_px_s": float(np.median(rate("rotation")) * lever_px),
            "scale_px_s": float(np.median(rate("scale")) * lever_px),
            "vessels_px_s": float(np.nanmedian(rate("vessels_x", "vessels_y"))),
            "keyframes": int(series["keyframes"].iloc[-1]), "failed_frames": int((~series["ok"]).sum())}


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m harborwatch.eval.cmc_effects", description=__doc__.split("\n\n")[0])
    ap.add_argument("--preset", default="moving-uav")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--frames", type=int, default=450)
    ap.add_argument("--off", default="", help=f"effects rendered off, comma-separated: {', '.join(EFFECTS)} or all")
    ap.add_argument("--no-sway", action="store_true", help="no pitch and roll sway (the fixed-tilt model is exact)")
    ap.add_argument("--tilt", choices=("telemetry", "estimate"), default="telemetry")
    ap.add_argument("--cmc", type=json.loads, default={}, help="CMCParams overrides, a JSON object")
    ap.add_argument("--window", type=float, default=2.0, help="window of the rates, s (default 2)")
    ap.add_argument("--out", type=Path, default=Path("runs/cmc_effects"))
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args(argv)
    off = [s.strip() for s in a.off.split(",") if s.strip()]
    try:
        render_options(off)
        if not isinstance(a.cmc, dict):
            raise ValueError(f"--cmc must be a JSON object, got {a.cmc!r}")
        series = error_series(a.preset, a.seed, a.frames, off, sway=not a.no_sway, tilt=a.tilt, cmc=a.cmc,
                              progress=not a.quiet)
        rates = drift_rates(series, a.window)
    except ValueError as exc:
        ap.error(str(exc))
    a.out.mkdir(parents=True, exist_ok=True)
    series.to_csv(a.out / "series.csv", index=False)
    settings = {"preset": a.preset, "seed": a.seed, "frames": len(series), "off": off, "sway": not a.no_sway,
                "tilt": a.tilt, "cmc": a.cmc, "window_s": a.window}
    (a.out / "cmc_effects.json").write_text(json.dumps({"settings": settings, "rates": rates}, indent=2))
    print(f"{a.preset} seed {a.seed}, {len(series)} frames, off: {','.join(off) or 'none'}, "
          f"sway {'on' if not a.no_sway else 'off'}, tilt {a.tilt}: error rates over {a.window:g} s windows "
          f"(median) at the vessels {rates['vessels_px_s']:.3f} px/s; shift {rates['shift_px_s']:.3f}, rotation "
          f"{rates['rotation_px_s']:.3f}, scale {rates['scale_px_s']:.3f} px/s (at 400 px); "
          f"{rates['keyframes']} keyframes, {rates['failed_frames']} failed frames")
    print(f"written: {a.out / 'series.csv'}, {a.out / 'cmc_effects.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
