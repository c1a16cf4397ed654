"""The harborwatch command: listing, simulate/demo output, and one-line errors on bad input."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from harborwatch.cli import build_parser
from harborwatch.sim import list_presets


def _no_scenario_left(folder):
    if not folder.exists():
        return True
    hidden = [p for p in folder.iterdir() if p.name.startswith(".")]
    return not hidden and not any(p.name == "scenario.json" for p in folder.rglob("scenario.json"))


def test_scenarios_lists_every_preset_one_line_each(cli):
    rc, out, _ = cli(["scenarios"])
    lines = out.strip().splitlines()
    assert rc == 0 and len(lines) == len(list_presets())
    assert [ln.split()[0] for ln in lines] == list(list_presets())
    assert any("all-vs-all" in ln and "pass through" in ln for ln in lines)


def test_every_command_has_help(cli):
    for cmd in ("demo", "simulate", "scenarios", "bench"):
        rc, out, _ = cli([cmd, "--help"])
        assert rc == 0 and "usage" in out.lower()
    assert {"demo", "simulate", "scenarios", "bench"} <= set(build_parser()._subparsers._group_actions[0].choices)


def test_simulate_writes_the_folder(tmp_path, cli):
    out = tmp_path / "s"
    rc, text, _ = cli(["simulate", "angle-30", "--frames", "3", "--out", str(out), "--preview",
                        "-o", "width=320", "-o", "height=180"])
    assert rc == 0 and str(out) in text
    for name in ("scenario.json", "video.mp4", "truth/objects.csv", "truth/ttc.csv", "truth/gt.txt", "preview.png"):
        assert (out / name).is_file(), name
    assert not (out / "truth/instances.json").exists()


@pytest.mark.parametrize("argv", [
    ["simulate", "no-such-preset"],
    ["simulate", "angle-0"],
    ["simulate", "angle-180"],
    ["simulate", "all-vs-all", "--frames", "0"],
    ["simulate", "all-vs-all", "--frames", "-3"],
    ["simulate", "all-vs-all", "--seed", "x"],
    ["simulate", "random", "-o", "speed=-2"],
    ["simulate", "angle-40", "-o", "speed=-1"],
    ["simulate", "random", "-o", "max_length=5000"],
    ["simulate", "angle-40", "-o", "length=900"],
    ["simulate", "random", "-o", "camera=spinning"],
    ["simulate", "all-vs-all", "-o", "colour=blue"],
    ["simulate", "all-vs-all", "-o", "width=nan"],
    ["simulate", "random", "-o", "moored_kinds=barge=1"],
    ["simulate", "moving-uav", "-o", "frames=200"],          # simulate's own flag, not a preset option
    ["simulate", "all-vs-all", "-o", "seed=3"],
])
def test_bad_input_is_one_line_nonzero_and_writes_nothing(argv, tmp_path, cli):
    out = tmp_path / "out"
    rc, _, err = cli([*argv, "--out", str(out)])
    assert rc not in (0, None)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "error" in lines[0] and "Traceback" not in err
    assert not out.exists() and _no_scenario_left(tmp_path)


def test_unwritable_output_is_one_line_error(tmp_path, cli):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    rc, _, err = cli(["simulate", "all-vs-all", "--frames", "2", "--out", str(blocker / "sub")])
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "cannot write" in err
    if os.geteuid() != 0:  # root ignores permission bits
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        try:
            rc, _, err = cli(["simulate", "all-vs-all", "--frames", "2", "--out", str(ro / "x")])
            assert rc == 2 and len(err.strip().splitlines()) == 1
            assert not (ro / "x").exists()
        finally:
            ro.chmod(0o700)


def test_refuses_to_replace_a_foreign_folder(tmp_path, cli):
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "keep.txt").write_text("precious")
    rc, _, err = cli(["simulate", "all-vs-all", "--frames", "2", "--out", str(foreign)])
    assert rc == 2 and "refusing" in err and (foreign / "keep.txt").read_text() == "precious"


def test_console_script_exit_status(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "harborwatch.cli", "simulate", "nope", "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stderr.strip().count("\n") == 0 and "unknown scenario" in proc.stderr


def test_internal_failure_is_one_line_and_leaves_nothing(tmp_path, cli, monkeypatch):
    from harborwatch.sim.render import Renderer

    def broken(self, t, index=0):
        raise RuntimeError("renderer exploded")

    monkeypatch.setattr(Renderer, "render", broken)
    monkeypatch.delenv("HARBORWATCH_DEBUG", raising=False)
    out = tmp_path / "o"
    rc, _, err = cli(["simulate", "all-vs-all", "--frames", "2", "--out", str(out)])
    # the cleared progress bar leaves only carriage returns before the message: one terminal line
    assert rc == 1 and len(err.strip().split("\n")) == 1 and "renderer exploded" in err.split("\r")[-1]
    assert not out.exists() and _no_scenario_left(tmp_path)
