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
    assert "ttc" in report
    saved = json.loads((run / "report.json").read_text())
    assert saved["mot"] == pytest.approx(mot)
    assert hw.evaluate is evaluate


def test_evaluate_bad_inputs(tmp_path):
    run, scen = _write(tmp_path)
    with pytest.raises(FileNotFoundError, match="truth file not found"):
        evaluate(run, tmp_path / "missing")
    (run / "tracks.csv").write_text("frame,id\n0,1\n")
    with pytest.raises(ValueError, match="lacks column"):
        evaluate(run, scen)
