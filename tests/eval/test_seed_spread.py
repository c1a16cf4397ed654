"""Table 1 over several seeds (harborwatch.eval.seed_spread, table1.run_seeds / --seeds)."""

import json
import math

import pytest

from harborwatch.eval import table1
from harborwatch.eval.seed_spread import parse_seeds, seeds_markdown, summarise_seeds


def test_parse_seeds_lists_ranges_and_refuses_the_rest():
    assert parse_seeds("0-4") == [0, 1, 2, 3, 4]
    assert parse_seeds("3, 1,1-2") == [3, 1, 2]                 # distinct, in the order given
    for bad in ("", "a", "-1", "4-2", "1.5", "0-", "1,,2"):
        with pytest.raises(ValueError):
            parse_seeds(bad)


def _report(mota, speed=None, cmc=None):
    entry = {"mota": mota, "motp": 90.0, "idsw": 1}
    if speed is not None:
        entry["velocity"] = {"cv_median_speed_error_pct": speed, "cv_median_heading_error_deg": 0.5}
    if cmc is not None:
        entry["run"] = {"cmc": {"median_px": cmc, "median_velocity_px_s": None}}
    return {"presets": {"moving-uav": entry}}


def test_summary_takes_the_worst_by_the_figure_s_sense_and_skips_what_a_seed_lacks():
    s = summarise_seeds({0: _report(99.0, 1.0, 2.0), 3: _report(95.0, 5.0, 8.0), 7: _report(97.0, None, float("nan"))})
    f = s["moving-uav"]
    assert f["mota"]["seeds"] == [0, 3, 7]
    assert (f["mota"]["worst"], f["mota"]["best"], f["mota"]["median"]) == (95.0, 99.0, 97.0)
    assert f["cv_speed_pct"]["seeds"] == [0, 3]                  # seed 7 had no constant-velocity vessel
    assert (f["cv_speed_pct"]["worst"], f["cv_speed_pct"]["median"]) == (5.0, 3.0)
    assert f["cmc_px"]["values"] == [2.0, 8.0]                   # NaN is not a figure
    assert "fake_velocity_px_s" not in f                          # None in every seed
    md = seeds_markdown(s, {"seeds": [0, 3, 7], "detections": "noise", "cmc_tilt": "estimate"})
    assert "| MOTA | 99.00 | 95.00 | 97.00 | 97.00 | 97.00 | 95.00 |" in md
    assert "| CV speed error % | 1.00 | 5.00 | n/a | 3.00 | 3.00 | 5.00 |" in md


@pytest.fixture(scope="module")
def seeds_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("seeds")
    return out, table1.run_seeds(out, [0, 1], frames=45, presets=["moving-uav"], progress=False)


def test_each_seed_s_figures_are_its_own_table1_s(seeds_run):
    out, result = seeds_run
    saved = json.loads((out / "seeds.json").read_text())
    assert saved["settings"]["seeds"] == [0, 1] and saved["settings"]["complete"] is True
    figs = saved["seeds"]["moving-uav"]
    for seed in (0, 1):
        rep = json.loads((out / f"seed-{seed}" / "table1.json").read_text())
        assert rep["settings"]["seed"] == seed
        entry = rep["presets"]["moving-uav"]
        i = figs["mota"]["seeds"].index(seed)
        assert figs["mota"]["values"][i] == entry["mota"]
        assert figs["cmc_px"]["values"][figs["cmc_px"]["seeds"].index(seed)] == entry["run"]["cmc"]["median_px"]
    m = figs["mota"]
    assert m["worst"] == min(m["values"]) and math.isclose(m["mean"], sum(m["values"]) / 2)
    assert m["values"][0] != m["values"][1] or figs["cmc_px"]["values"][0] != figs["cmc_px"]["values"][1]
    assert "| MOTA |" in (out / "seeds.md").read_text()
    assert "combined" not in saved["seeds"]                   # one preset: nothing to pool


def test_combined_is_table1_s_pooled_figure():
    reps = {s: {"presets": {"a": {"mota": 99.0, "idsw": 1}, "b": {"mota": 97.0, "idsw": 2}},
                "combined": {"mota": 98.0 - s, "idsw": 3}} for s in (0, 1)}
    c = summarise_seeds(reps)["combined"]
    assert c["mota"]["values"] == [98.0, 97.0] and c["idsw"]["worst"] == 3 and "cv_speed_pct" not in c


def test_reusing_the_renders_gives_the_same_figures_and_a_failure_keeps_the_seeds_done(seeds_run, tmp_path):
    out, result = seeds_run
    again = table1.run_seeds(tmp_path / "again", [0, 1], scenarios=out, frames=45, presets=["moving-uav"],
                             progress=False, jobs=2)          # two worker processes: the same figures
    assert again["seeds"] == json.loads(json.dumps(result["seeds"]))
    assert again["settings"]["seeds_done"] == [0, 1]
    # seed 5 was never rendered into `out`: the run stops there, seeds.json keeps seed 0
    with pytest.raises(OSError):
        table1.run_seeds(tmp_path / "part", [5, 0], scenarios=out, frames=45, presets=["moving-uav"],
                         progress=False, jobs=2)
    saved = json.loads((tmp_path / "part" / "seeds.json").read_text())
    assert saved["settings"]["complete"] is False and saved["settings"]["seeds_done"] == [0]
    assert "INCOMPLETE" in (tmp_path / "part" / "seeds.md").read_text()


def test_cli_seed_options(tmp_path, capsys):
    assert table1.main(["--seed", "1", "--seeds", "0-1", "--out", str(tmp_path)]) == 2
    assert "not both" in capsys.readouterr().err
    assert table1.main(["--seeds", "2-1", "--out", str(tmp_path)]) == 2
    assert "backwards" in capsys.readouterr().err
    assert table1.main(["--jobs", "2", "--out", str(tmp_path)]) == 2          # --jobs is for --seeds
    assert "--jobs" in capsys.readouterr().err
    assert table1.main(["--seeds", "0", "1", "--jobs", "0", "--out", str(tmp_path)]) == 2
    capsys.readouterr()
    with pytest.raises(ValueError):
        table1.run_seeds(tmp_path, [1, 1])
