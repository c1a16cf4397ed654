"""evaluate(run_dir, truth_dir): the report.json dict from a run directory and a scenario directory."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

import harborwatch as hw
from harborwatch.eval import evaluate

MOT_KEYS = {"mota", "motp", "idf1", "hota", "tp", "fp", "fn", "idsw", "gt"}


def _write(tmp_path, n_frames=6):
    scen, run = tmp_path / "scen", tmp_path / "run"
    (scen / "truth").mkdir(parents=True)
    run.mkdir()
    fps = 10.0
    truth, tracks = [], []
    for f in range(n_frames):
        t = f / fps
        truth.append((f, t, 1, "tug", 20 + 5 * f, 30, 20, 6, 0.0, 50, 0, 1.0))
        truth.append((f, t, 2, "ferry", 80, 30 + 2 * f, 30, 8, -np.pi / 2, 0, 20, 0.2 if f >= 4 else 1.0))
        tracks.append((f, t, 11, "tug", 20 + 5 * f + 0.5, 30, 20, 6, 0.0, 50, 0, 0.9))
        if f < 3:
            tracks.append((f, t, 12, "ferry", 80, 30 + 2 * f, 30, 8, -np.pi / 2, 0, 20, 0.8))
    cols = ["frame", "time", "id", "class", "cx", "cy", "length", "beam", "angle", "vx", "vy"]
    pd.DataFrame(truth, columns=cols + ["visibility"]).to_csv(scen / "truth" / "objects.csv", index=False)
    pd.DataFrame(tracks, columns=cols + ["score"]).to_csv(run / "tracks.csv", index=False)
    (scen / "scenario.json").write_text(json.dumps({"name": "t", "frames": n_frames, "fps": fps}))
    # truth pair (1, 2) touches at t = 1 s; the run warns in frames 0-2 with tracks (12, 11), 0.1 s late
    pd.DataFrame({"frame": range(n_frames), "time": np.arange(n_frames) / fps, "a": 1, "b": 2,
                  "ttc": 1.0 - np.arange(n_frames) / fps, "ttc_box": 0.9 - np.arange(n_frames) / fps}
                 ).to_csv(scen / "truth" / "ttc.csv", index=False)
    pd.DataFrame({"frame": range(3), "time": np.arange(3) / fps, "a": 11, "b": 12,
                  "ttc": 1.1 - np.arange(3) / fps, "ttc_low": np.nan, "ttc_high": np.nan, "tcpa": 1.0, "dcpa": 0.0,
                  "method": "exact"}).to_csv(run / "collisions.csv", index=False)
    return run, scen


def test_evaluate_report_mot_section(tmp_path):
    run, scen = _write(tmp_path)
    report = evaluate(run, scen, write=True)
    mot = report["mot"]
    assert MOT_KEYS <= set(mot)
    # truth 2 is required in frames 0-3 (4 boxes), tracked in 0-2: one miss; truth 1 always tracked
    assert (mot["gt"], mot["tp"], mot["fn"], mot["fp"], mot["idsw"]) == (10, 9, 1, 0, 0)
    assert mot["mota"] == pytest.approx(90.0)
    assert 80.0 < mot["motp"] < 100.0
    pair = report["ttc"]["pairs"][0]
    assert (pair["truth_a"], pair["truth_b"], pair["frames"], pair["estimated"], pair["missed"]) == (1, 2, 6, 3, 3)
    assert pair["mean_abs_error"] == pytest.approx(0.1)
    assert "warnings" not in report
    saved = json.loads((run / "report.json").read_text())
    assert saved["mot"] == pytest.approx(mot)
    assert hw.evaluate is evaluate


def test_evaluate_without_collisions_file(tmp_path):
    run, scen = _write(tmp_path)
    (run / "collisions.csv").unlink()
    report = evaluate(run, scen / "truth")
    assert report["ttc"] is None and "collisions.csv" in report["warnings"][0]
    assert report["mot"]["tp"] == 9


def test_evaluate_bad_inputs(tmp_path):
    run, scen = _write(tmp_path)
    with pytest.raises(FileNotFoundError, match="truth file not found"):
        evaluate(run, tmp_path / "missing")
    (run / "tracks.csv").write_text("frame,id\n0,1\n")
    with pytest.raises(ValueError, match="lacks column"):
        evaluate(run, scen)


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    return hw.simulate("all-vs-all", tmp_path_factory.mktemp("ava") / "scene", seed=0, frames=50, fps=5.0)


def test_evaluate_a_perfect_run_on_simulator_files(simulated, tmp_path):
    """A run that reports the truth itself (ids renamed) scores 100 everywhere and 0 s TTC error."""
    truth = pd.read_csv(simulated / "truth" / "objects.csv")
    ttc = pd.read_csv(simulated / "truth" / "ttc.csv")
    run = tmp_path / "run"
    run.mkdir()
    tracks = truth.drop(columns="visibility").assign(id=truth["id"] + 100, score=1.0)
    tracks = tracks[truth["visibility"] > 0.05]          # a tracker would not see a vessel 5 % visible
    tracks.to_csv(run / "tracks.csv", index=False)
    coll = ttc[np.isfinite(ttc["ttc"])].assign(a=lambda d: d["a"] + 100, b=lambda d: d["b"] + 100)
    coll = coll.drop(columns="ttc_box").assign(ttc_low=np.nan, ttc_high=np.nan, tcpa=np.nan, dcpa=np.nan,
                                               method="truth")
    coll.to_csv(run / "collisions.csv", index=False)
    report = evaluate(run, simulated)
    mot = report["mot"]
    required = int((truth["visibility"] >= 0.5).sum())
    assert (mot["gt"], mot["tp"], mot["fp"], mot["fn"], mot["idsw"]) == (required, required, 0, 0, 0)
    for key in ("mota", "motp", "idf1", "hota"):
        assert mot[key] == pytest.approx(100.0)
    pairs = {(p["truth_a"], p["truth_b"]): p for p in report["ttc"]["pairs"]}
    assert set(pairs) == {(1, 3), (2, 7), (4, 7), (5, 6)}        # the preset's designed collisions
    for p in pairs.values():
        assert p["missed"] == 0 and p["estimated"] == p["frames"] > 0
        assert p["mean_abs_error"] == pytest.approx(0.0, abs=1e-9)
    # a late track: vessel 3's track appears from frame 5 only -> 5 misses of vessel 3 (if visible), TTC missed
    late = tracks[(tracks["id"] != 103) | (tracks["frame"] >= 5)]
    late.to_csv(run / "tracks.csv", index=False)
    rep2 = evaluate(run, simulated)
    n_missing = int(((truth["id"] == 3) & (truth["frame"] < 5) & (truth["visibility"] >= 0.5)).sum())
    assert rep2["mot"]["fn"] == n_missing > 0
    p13 = next(p for p in rep2["ttc"]["pairs"] if (p["truth_a"], p["truth_b"]) == (1, 3))
    assert p13["missed"] == min(5, p13["frames"])
