"""The collision-angle sweep report (harborwatch.ttc.angle_sweep)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from harborwatch.ttc.angle_sweep import centre_circle_ttc, centre_tcpa, main, run_sweep, scene, summarize
from harborwatch.ttc.exact import ttc_exact

ANGLES = [0, 1, 2, 5, 10, 30, 45, 60, 89, 90, 91, 120, 150, 170, 178, 179, 180]


@pytest.fixture(scope="module")
def sweep() -> pd.DataFrame:
    return run_sweep(ANGLES, drift_deg=(10.0, 20.0))


def test_scenes_start_clear_and_collide():
    for ang in range(0, 181, 3):
        for v_large in (0.0, 1.5):
            boxes, vel = scene(ang, v_large)
            t = ttc_exact(boxes, vel)[0, 1]
            assert 5.0 < t < 70.0, (ang, v_large, t)  # a real approach, contact in the future
            heading = math.atan2(vel[1, 1], vel[1, 0])
            assert math.isclose((heading - boxes[1, 4]) % math.pi, 0, abs_tol=1e-12) or \
                math.isclose((heading - boxes[1, 4]) % math.pi, math.pi, abs_tol=1e-12)  # tug along its course


def test_corner_equals_exact_when_its_assumption_holds(sweep):
    ok = sweep[sweep["scene"].isin(["stationary", "both-moving"])]
    assert len(ok) == 2 * len(ANGLES)
    assert np.all(np.abs(ok["corner_err_s"]) < 1e-6)
    assert set(ok["corner_contact"]) >= {"side", "face", "end-to-end"}  # all kinds of first contact occur
    assert ok.loc[ok["angle_deg"].isin([0, 180]), "corner_contact"].eq("end-to-end").all()  # 1-D fallback


def test_drift_is_where_corner_breaks(sweep):
    for d in ("drift-10", "drift-20"):
        g = sweep[sweep["scene"] == d]
        err = np.abs(g["corner_err_s"].to_numpy())
        assert np.isfinite(err).all()
        assert (err > 1e-2).mean() > 0.6, d
    worst10 = np.abs(sweep.loc[sweep["scene"] == "drift-10", "corner_err_s"]).max()
    worst20 = np.abs(sweep.loc[sweep["scene"] == "drift-20", "corner_err_s"]).max()
    assert worst20 > worst10 > 0.5


def test_centre_point_methods_err_on_the_expected_side(sweep):
    fin = np.isfinite(sweep["circle_err_s"]) & np.isfinite(sweep["tcpa_err_s"])
    assert fin.all()
    assert np.all(sweep["circle_err_s"] <= 1e-9)  # bounding circles touch no later than the hulls
    assert np.all(sweep["tcpa_err_s"] >= -1e-9)  # the centres are closest no earlier than first contact
    assert sweep["tcpa_err_s"].max() > 5.0 and sweep["circle_err_s"].min() < -5.0


def test_centre_methods_by_hand():
    boxes = np.array([[0, 0, 6, 8, 0], [30, 0, 6, 8, 0]], float)  # circumscribed radius 5 each
    vel = np.array([[1.0, 0], [-1.0, 0]])
    assert centre_circle_ttc(boxes, vel) == pytest.approx(10.0)  # gap 30 - 10 at 2 m/s
    assert centre_tcpa(boxes, vel) == pytest.approx(15.0)
    assert math.isinf(centre_circle_ttc(boxes, -vel)) and math.isinf(centre_tcpa(boxes, -vel))  # receding
    assert math.isinf(centre_tcpa(boxes, np.zeros((2, 2))))
    offset = boxes + [[0, 0, 0, 0, 0], [0, 11, 0, 0, 0]]  # passes 11 apart > 10: no contact
    assert math.isinf(centre_circle_ttc(offset, vel)) and math.isinf(centre_tcpa(offset, vel))
    assert centre_circle_ttc(boxes * [0, 1, 1, 1, 1], vel) == 0.0  # within now


def test_summary(sweep):
    s = summarize(sweep)
    assert set(s["method"]) == {"corner", "circle", "tcpa"}
    row = s[(s["scene"] == "stationary") & (s["method"] == "corner")].iloc[0]
    assert row["max_abs_err_s"] < 1e-6 and row["misses"] == 0 and row["false_alarms"] == 0


def test_command_writes_table_and_plot(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert main(["--out", str(out), "--step", "15", "--drift", "10"]) == 0
    df = pd.read_csv(out / "angle_sweep.csv")
    assert len(df) == 3 * 13 and {"exact_s", "corner_err_s", "circle_err_s", "tcpa_err_s"} <= set(df.columns)
    assert (out / "angle_sweep.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    printed = capsys.readouterr().out
    assert "max_abs_err_s" in printed and "drift-10" in printed
    assert main(["--out", str(out), "--step", "0"]) == 2
