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
