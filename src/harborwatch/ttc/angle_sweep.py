"""Collision-angle sweep: where the corner method, the exact method and a centre-point method err.

Like the paper's angle tests (section 4.3, Figure 6: a stationary large vessel and a tug on a collision
course at collision angle α), for α = 0..180° in steps, in three scenes:

* ``stationary`` — the large vessel at rest, the tug at 3 m/s (the paper's test);
* ``both-moving`` — the same with the large vessel under way at 1.5 m/s along its axis;
* ``drift-D`` — the stationary scene with the tug's heading D degrees off its course (crabbing in a cross
  current or wind): the case the corner method's assumption (long axis along the velocity) excludes.

Geometry (units m and m/s, as with a ground sample distance; any consistent unit works): large vessel
145 x 24, tug 27 x 8.5, α = θ_large - θ_tug (the convention of ``harborwatch.sim``'s ``angle-DEG`` presets),
the tug's bow aimed at a point of the large vessel's side (midbody at shallow angles, as in the presets),
from far enough out that it starts clear of the large vessel; contact after 7 s or more.  The TTC is
evaluated once at t = 0 (constant velocities: a method's error does not change along the approach).

Methods: ``exact`` (separating axes on the true boxes; the reference), ``corner`` (the paper's),
``circle`` — the centre-point method: the first time the centres come within the sum of the two bounding
(circumscribed) circle radii, i.e. each vessel reduced to its centre point with a safety radius (early,
never late); ``tcpa`` — the centres' time of closest approach when their distance then is within that sum
(inf otherwise), the usual radar/AIS figure (late: the hulls touch before the centres are closest).

    python -m harborwatch.ttc.angle_sweep --out DIR        # DIR/angle_sweep.csv and DIR/angle_sweep.png

>>> df = run_sweep(angles=[30, 90], drift_deg=())
>>> bool((df["corner_err_s"].abs() < 1e-6).all()), bool((df["circle_err_s"] < 0).all())
(True, True)
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Iterable, Optional, Sequence

import numpy as np
import pandas as pd

from harborwatch.ttc.corner import ttc_matrix_corner
from harborwatch.ttc.exact import ttc_exact

__all__ = ["METHODS", "scene", "centre_circle_ttc", "centre_tcpa", "run_sweep", "summarize", "plot_sweep", "main"]

METHODS: tuple[str, ...] = ("corner", "circle", "tcpa")
LARGE = (145.0, 24.0)  # length, beam (m)
TUG = (27.0, 8.5)
TUG_SPEED, LARGE_SPEED = 3.0, 1.5  # m/s


def _wrap(theta: float) -> float:
    return (theta + math.pi / 2) % math.pi - math.pi / 2


def scene(angle_deg: float, large_speed: float = 0.0, drift_deg: float = 0.0, tug_speed: float = TUG_SPEED,
          large: Sequence[float] = LARGE, tug: Sequence[float] = TUG) -> tuple[np.ndarray, np.ndarray]:
    """Boxes (2, 5) and velocities (2, 2) of the large vessel (row 0, heading +x) and the tug (row 1).

    The tug's course is -α (α = θ_large - θ_tug); its heading is course + ``drift_deg``.  Its bow centre is
    aimed at the large vessel's +y side at x = clip(-0.5 * 21 cos α, ±L/4) (as in the sim presets) and it
    starts T0 in [7, 60] s out along the relative motion, far enough for its hull to clear the side line
    (60 s at α = 0° and 180°, where it runs along the side line into the stern or the bow).
    """
    alpha = math.radians(angle_deg)
    course = -alpha
    e_t = np.array([math.cos(course), math.sin(course)])
    v_t = tug_speed * e_t
    v_l = np.array([large_speed, 0.0])
    w = v_t - v_l
    ll, lw = large
    tl, tw = tug
    aim = np.array([float(np.clip(-0.5 * tug_speed * 7.0 * math.cos(alpha), -0.25 * ll, 0.25 * ll)), lw / 2])
    # start clear of the side line y = lw/2: the tug's half extent across it plus a 1 m margin
    d = math.radians(drift_deg)
    half_y = 0.5 * tl * abs(math.sin(course + d)) + 0.5 * tw * abs(math.cos(course + d))
    wy = abs(w[1])
    t0 = float(np.clip((half_y + 1.0) / max(wy, 1e-12), 7.0, 60.0))  # parallel: 60 s out, along the lane
    centre = aim - t0 * w - 0.5 * tl * e_t
    boxes = np.array([[0.0, 0.0, ll, lw, 0.0], [centre[0], centre[1], tl, tw, _wrap(course + d)]])
    return boxes, np.stack([v_l, v_t])


def centre_circle_ttc(boxes: np.ndarray, velocities: np.ndarray) -> float:
    """First time (s) the centres of two vessels come within the sum of their circumscribed radii (0 if
    within now, inf if never): the centre-point method with a bounding circle."""
    r = boxes[1, :2] - boxes[0, :2]
    w = velocities[1] - velocities[0]
    big_r = 0.5 * (math.hypot(boxes[0, 2], boxes[0, 3]) + math.hypot(boxes[1, 2], boxes[1, 3]))
    c = float(r @ r) - big_r ** 2
    if c <= 0:
        return 0.0
    a, b = float(w @ w), float(r @ w)
    disc = b * b - a * c
    if a == 0 or b >= 0 or disc < 0:
        return math.inf
    return (-b - math.sqrt(disc)) / a


def centre_tcpa(boxes: np.ndarray, velocities: np.ndarray) -> float:
    """Time (s) of the centres' closest approach, when their distance then is within the sum of the
    circumscribed radii (a possible contact); inf when they pass wider, are receding or do not move."""
    r = boxes[1, :2] - boxes[0, :2]
    w = velocities[1] - velocities[0]
    a = float(w @ w)
    if a == 0:
        return math.inf
    t = -float(r @ w) / a
    dcpa = float(np.hypot(*(r + t * w)))
    big_r = 0.5 * (math.hypot(boxes[0, 2], boxes[0, 3]) + math.hypot(boxes[1, 2], boxes[1, 3]))
    return t if (t >= 0 and dcpa <= big_r) else math.inf


def _corner_kind(res, t: float) -> str:
    if not math.isfinite(t):
        return "none"
    if t == 0:
        return "overlap"
    if res.corner[0, 1] < 0:
        return "end-to-end"
    return "face" if res.side[0, 1] in (0, 2) else "side"


def run_sweep(angles: Optional[Iterable[float]] = None, drift_deg: Sequence[float] = (10.0,),
              large_speed: float = LARGE_SPEED, tug_speed: float = TUG_SPEED) -> pd.DataFrame:
    """The sweep as a DataFrame, one row per scene and angle.

    Columns: ``scene``, ``angle_deg``, ``exact_s``, ``corner_s``, ``circle_s``, ``tcpa_s``, the errors
    ``<method>_err_s`` = method - exact (inf - inf -> 0, a miss -> inf, a false alarm -> -inf), and
    ``corner_contact`` ("side", "face", "end-to-end", "overlap", "none").  ``angles`` default 0..180 step 1.
    """
    angles = list(range(0, 181)) if angles is None else [float(a) for a in angles]
    scenes = [("stationary", 0.0, 0.0), ("both-moving", large_speed, 0.0)]
    scenes += [(f"drift-{d:g}", 0.0, float(d)) for d in drift_deg]
    rows = []
    for name, v_large, drift in scenes:
        for ang in angles:
            boxes, vel = scene(ang, v_large, drift, tug_speed)
            ex = float(ttc_exact(boxes, vel)[0, 1])
            res = ttc_matrix_corner(boxes, vel, return_details=True)
            got = {"corner": float(res.ttc[0, 1]), "circle": centre_circle_ttc(boxes, vel),
                   "tcpa": centre_tcpa(boxes, vel)}
            row = {"scene": name, "angle_deg": ang, "exact_s": ex, **{f"{m}_s": got[m] for m in METHODS}}
            for m in METHODS:
                row[f"{m}_err_s"] = 0.0 if (math.isinf(got[m]) and math.isinf(ex)) else got[m] - ex
            row["corner_contact"] = _corner_kind(res, got["corner"])
            rows.append(row)
    return pd.DataFrame(rows)


def summarize(df: pd.DataFrame) -> pd.DataFrame:
    """Per scene and method: max |error| (s) over the angles with finite answers, the angle where it is
    largest, and the counts of misses (method inf, exact finite) and false alarms (the reverse)."""
    out = []
    for name, g in df.groupby("scene", sort=False):
        for m in METHODS:
            err = g[f"{m}_err_s"].to_numpy(np.float64)
            fin = np.isfinite(err)
            k = int(np.argmax(np.where(fin, np.abs(err), -1.0))) if fin.any() else 0
            out.append({"scene": name, "method": m,
                        "max_abs_err_s": float(np.abs(err[fin]).max()) if fin.any() else math.nan,
                        "at_angle_deg": float(g["angle_deg"].to_numpy()[k]),
                        "mean_abs_err_s": float(np.abs(err[fin]).mean()) if fin.any() else math.nan,
                        "misses": int((err == np.inf).sum()), "false_alarms": int((err == -np.inf).sum())})
    return pd.DataFrame(out)


def plot_sweep(df: pd.DataFrame, path) -> Path:
    """Error (method - exact, s) against collision angle, one panel per scene; misses marked at the top."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenes = list(dict.fromkeys(df["scene"]))
    fig, axes = plt.subplots(len(scenes), 1, figsize=(9, 2.8 * len(scenes)), sharex=True, squeeze=False)
    colours = {"corner": "tab:red", "circle": "tab:blue", "tcpa": "tab:green"}
    labels = {"corner": "corner (paper)", "circle": "centre + bounding circle", "tcpa": "centre TCPA"}
    for ax, name in zip(axes[:, 0], scenes):
        g = df[df["scene"] == name]
        ang = g["angle_deg"].to_numpy()
        top = 1.0
        for m in METHODS:
            err = g[f"{m}_err_s"].to_numpy(np.float64)
            fin = np.isfinite(err)
            if fin.any():
                top = max(top, float(np.abs(err[fin]).max()))
            ax.plot(ang, np.where(fin, err, np.nan), color=colours[m], lw=1.4, label=labels[m])
        for m in METHODS:
            err = g[f"{m}_err_s"].to_numpy(np.float64)
            miss = np.isinf(err)
            if miss.any():
                ax.plot(ang[miss], np.sign(err[miss]) * top * 1.15, "x", color=colours[m], ms=5,
                        label=f"{labels[m]}: miss / false alarm")
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_yscale("symlog", linthresh=1e-3)
        ax.set_ylabel("TTC error (s)")
        ax.set_title(f"{name}: method - exact", fontsize=10)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, ncol=2, loc="lower right")
    axes[-1, 0].set_xlabel("collision angle α (deg)")
    axes[-1, 0].set_xticks(range(0, 181, 15))
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m harborwatch.ttc.angle_sweep",
                                 description="Collision-angle sweep of the corner, exact and centre-point TTC methods.")
    ap.add_argument("--out", required=True, help="output directory (angle_sweep.csv, angle_sweep.png)")
    ap.add_argument("--step", type=float, default=1.0, help="angle step in degrees (default 1)")
    ap.add_argument("--drift", type=float, nargs="*", default=[10.0], help="drift angles (deg) for drift scenes")
    args = ap.parse_args(argv)
    if not (0 < args.step <= 90) or not all(math.isfinite(d) and abs(d) < 90 for d in args.drift):
        print("error: --step must be in (0, 90] and --drift values in (-90, 90)", file=sys.stderr)
        return 2
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"error: cannot create {out}: {exc.strerror}", file=sys.stderr)
        return 2
    angles = np.arange(0.0, 180.0 + 1e-9, args.step)
    df = run_sweep(angles, drift_deg=args.drift)
    df.to_csv(out / "angle_sweep.csv", index=False, float_format="%.9g")
    plot_sweep(df, out / "angle_sweep.png")
    show = df[np.isclose(df["angle_deg"] % 15, 0) | np.isclose(df["angle_deg"] % 15, 15) | (df["angle_deg"] == 1)
              | (df["angle_deg"] == 179)]
    with pd.option_context("display.width", 160, "display.max_rows", 500, "display.float_format", "{:.4f}".format):
        print(show[["scene", "angle_deg", "exact_s", "corner_err_s", "circle_err_s", "tcpa_err_s",
                    "corner_contact"]].to_string(index=False))
        print()
        print(summarize(df).to_string(index=False))
    print(f"\nwrote {out / 'angle_sweep.csv'} and {out / 'angle_sweep.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
