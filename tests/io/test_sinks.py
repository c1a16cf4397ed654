"""Run-folder writers: columns, digits, units, MOT format, flushing and the summary on failure."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

import harborwatch as hw
from harborwatch.io.sinks import COLLISION_COLUMNS, KNOT_MPS, TRACK_COLUMNS, RunWriter


def _tracks():
    return hw.Tracks(ids=[3, 5], boxes=[[100.123456789, 50.5, 40.0, 10.0, 0.0], [10.0, 20.0, 8.0, 4.0, np.pi / 4]],
                     velocities=[[2.0, 0.0], [0.0, -3.0]], classes=[2, 3], scores=[0.9, np.nan],
                     status=["confirmed", "lost"])


def _collisions():
    return hw.Collisions(pairs=[[3, 5]], ttc=[12.345678912], ttc_low=[11.0], ttc_high=[np.inf], tcpa=[13.0],
                         dcpa=[1.5], contact=[[30.0, 40.0]], method="exact", probability=[0.75])


def test_files_columns_digits_and_units(tmp_path):
    with RunWriter(tmp_path / "run", gsd=0.5, info={"detector": "test"}) as w:
        w.write(0, 0.0, _tracks(), _collisions(), {"track": 1.0})
        w.write(1, 1 / 3, hw.Tracks.empty(), hw.Collisions.empty(), {"track": 3.0})
    out = tmp_path / "run"
    tr = pd.read_csv(out / "tracks.csv")
    assert list(tr.columns[: len(TRACK_COLUMNS)]) == list(TRACK_COLUMNS)
    assert tr["cx"].iloc[0] == pytest.approx(100.123456789, abs=1e-6)
    assert tr["class"].tolist() == ["tug", "small"] and np.isnan(tr["score"].iloc[1])
    assert tr["speed_mps"].tolist() == pytest.approx([1.0, 1.5])
    assert tr["speed_kn"].iloc[0] == pytest.approx(1.0 / KNOT_MPS, abs=1e-6)
    col = pd.read_csv(out / "collisions.csv")
    assert list(col.columns[: len(COLLISION_COLUMNS)]) == list(COLLISION_COLUMNS)
    assert col["ttc"].iloc[0] == pytest.approx(12.345678912, abs=1e-8) and np.isinf(col["ttc_high"].iloc[0])
    mot = np.loadtxt(out / "tracks_mot.txt", delimiter=",", ndmin=2)
    assert mot.shape == (2, 10) and (mot[:, 0] == 1).all()  # 1-based frame
    np.testing.assert_allclose(mot[0, 2:6], [80.1235, 45.5, 40.0, 10.0], atol=1e-4)  # axis-aligned extent
    # a 45-degree 8 x 4 box spans (8 + 4) / sqrt(2) px on both axes
    assert mot[1, 4] == pytest.approx(12 / np.sqrt(2), abs=1e-3) and mot[1, 5] == pytest.approx(12 / np.sqrt(2), abs=1e-3)
    s = json.loads((out / "summary.json").read_text())
    assert s["completed"] and s["frames"] == 2 and s["gsd"] == 0.5 and s["units"]["dcpa"] == "m"
    assert s["stage_ms_median"]["track"] == pytest.approx(2.0) and s["detector"] == "test"


def test_rows_are_flushed_and_summary_says_incomplete_on_failure(tmp_path):
    out = tmp_path / "run"
    w = RunWriter(out)
    assert json.loads((out / "summary.json").read_text())["completed"] is False
    w.write(0, 0.0, _tracks(), _collisions())
    assert len(pd.read_csv(out / "tracks.csv")) == 2  # readable before close
    assert len(pd.read_csv(out / "collisions.csv")) == 1
    with pytest.raises(RuntimeError):
        with w:
            raise RuntimeError("disk on fire")
    s = json.loads((out / "summary.json").read_text())
    assert s["completed"] is False and "disk on fire" in s["error"] and s["frames"] == 1
    assert s["units"]["dcpa"] == "px" and "vx_mps" not in pd.read_csv(out / "tracks.csv").columns


def test_unwritable_folder_is_one_line_oserror(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(OSError, match="cannot write run folder"):
        RunWriter(blocker / "run")


def test_video_writer_makes_a_readable_mp4(tmp_path):
    import cv2

    with RunWriter(tmp_path / "run", video_fps=10.0) as w:
        for k in range(4):
            w.write_image(np.full((40, 60, 3), 30 * k, np.uint8))
        w.write_image(np.zeros((20, 30, 3), np.uint8))  # another size: resized, not an error
    cap = cv2.VideoCapture(str(tmp_path / "run" / "annotated.mp4"))
    n = 0
    while cap.read()[0]:
        n += 1
    assert n == 5
