"""The compensation-effects probe (issue 4, the flying drone's velocity): the rendering switches, the exact
fixed-tilt model without sway, the error read as a similarity, and the CLI's files and errors."""

import json

import numpy as np
import pytest

from harborwatch.eval import cmc_effects as ce
from harborwatch.sim import build_scenario
from harborwatch.track.motion import tilt_rectifier


def test_render_options_switch_what_they_name():
    o = ce.render_options(["noise", "glint"])
    assert o.noise == 0.0 and o.glint is False and o.wakes is True and o.vignette > 0
    every = ce.render_options(["all"])
    assert all(getattr(every, field) == value for field, value in ce.EFFECTS.values())
    with pytest.raises(ValueError, match="unknown effect.*sparkle"):
        ce.render_options(["sparkle"])


def test_without_sway_the_fixed_tilt_model_is_exact():
    """Moving-uav's camera without its pitch and roll sway: the true motion, rectified by the fixed tilt, is a
    similarity (what the "tilted" model fits); with the sway it is not."""
    cam = build_scenario("moving-uav", seed=3).camera
    steady = ce.without_tilt_sway(cam)
    assert np.allclose(np.asarray(steady.path.jitter).reshape(-1, 6)[:, :4], np.asarray(cam.path.jitter).reshape(-1, 6)[:, :4])
    R = tilt_rectifier(cam.width, cam.height, cam.fov_deg, *cam.path.pose0[4:6])

    def defect(c, t):
        S = R @ c.homography(t) @ np.linalg.inv(c.homography(0.0)) @ np.linalg.inv(R)
        S = S / S[2, 2]
        return abs(S[0, 0] - S[1, 1]) + abs(S[0, 1] + S[1, 0]) + np.abs(S[2, :2]).sum() * 1e3

    assert max(defect(steady, t) for t in (1.0, 5.0, 12.0)) < 1e-12
    assert max(defect(cam, t) for t in (1.0, 5.0, 12.0)) > 1e-6


def test_similarity_error_reads_shift_rotation_and_scale():
    R = tilt_rectifier(1280, 720, 70.0, np.radians(8.0), np.radians(-3.0))
    c, s = np.cos(0.002), np.sin(0.002)
    E = np.array([[1.001 * c, -1.001 * s, 0.4], [1.001 * s, 1.001 * c, -0.2], [0.0, 0.0, 1.0]])  # rectified frame
    D = np.linalg.inv(R) @ E @ R                                                                 # in image px
    shift, rotation, scale = ce.similarity_error(D, R, np.zeros(2))
    np.testing.assert_allclose(shift, [0.4, -0.2], atol=1e-9)
    assert rotation == pytest.approx(0.002, abs=1e-12) and scale == pytest.approx(0.001, abs=1e-12)


def test_clean_render_error_is_small_and_the_cli_writes_its_files(tmp_path):
    """Every effect off, no sway, the tilt given: over 2 s the compensation stays within a pixel of the exact
    motion at the vessels and drifts well under 1 px/s; the files say what ran."""
    out = tmp_path / "ce"
    assert ce.main(["--frames", "75", "--off", "all", "--no-sway", "--window", "1", "--out", str(out),
                    "--quiet"]) == 0
    series = np.genfromtxt(out / "series.csv", delimiter=",", names=True)
    assert len(series) == 75
    assert np.nanmax(np.hypot(series["vessels_x"], series["vessels_y"])) < 1.0
    got = json.loads((out / "cmc_effects.json").read_text())
    assert got["settings"]["off"] == ["all"] and got["settings"]["sway"] is False
    assert 0 <= got["rates"]["vessels_px_s"] < 0.5 and got["rates"]["failed_frames"] == 0


def test_cli_refuses_bad_input_clearly(capsys):
    for argv, msg in [(["--off", "sparkle"], "unknown effect"), (["--frames", "1"], "at least 2"),
                      (["--cmc", '{"no_such": 1}'], "unknown CMCParams"), (["--cmc", "[1, 2]"], "JSON object"),
                      (["--frames", "20", "--window", "5"], "longer than one")]:
        with pytest.raises(SystemExit):
            ce.main(argv + ["--quiet", "--out", "/nonexistent/never-written"])
        assert msg in capsys.readouterr().err
