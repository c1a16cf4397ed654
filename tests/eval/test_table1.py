"""The Table 1 report: simulate the four presets briefly, track noisy truth, score, write JSON + markdown."""

import json

import numpy as np
import pandas as pd
import pytest

from harborwatch.eval import table1


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("table1")
    return out, table1.run_table1(out, frames=30, seed=0, progress=False)


def test_report_files_and_structure(report):
    out, rep = report
    saved = json.loads((out / "table1.json").read_text())
    assert saved["presets"].keys() == set(table1.PRESETS)
    assert saved["paper"]["combined"]["mota"] == 90.89
    md = (out / "table1.md").read_text()
    for name in (*table1.PRESETS, "combined"):
        assert f"| {name} |" in md
    assert "98.55" in md and "86.59" in md                       # the paper's numbers beside ours
    for p in table1.PRESETS:
        tracks = pd.read_csv(out / p / "tracks.csv")
        assert list(tracks.columns) == list(table1.TRACK_CSV_COLUMNS)
        assert (out / p / "scenario" / "truth" / "objects.csv").is_file()


def test_pooled_counts_add_up_and_tracking_is_sane(report):
    _, rep = report
    per = rep["presets"].values()
    for key in ("tp", "fn", "fp", "idsw", "gt"):
        assert rep["combined"][key] == sum(s[key] for s in per)
    assert rep["combined"]["mota"] == pytest.approx(
        100 * (1 - (rep["combined"]["fn"] + rep["combined"]["fp"] + rep["combined"]["idsw"]) / rep["combined"]["gt"]))
    for name, s in rep["presets"].items():
        # one second of video: the first n_init frames of every vessel are misses, nothing else should be
        assert s["mota"] > 80, (name, s)
        assert s["idsw"] == 0 and np.isfinite(s["motp"]) and s["motp"] > 80


def test_cli_rejects_bad_frames(capsys):
    assert table1.main(["--frames", "0"]) == 2
    assert "frames" in capsys.readouterr().err
