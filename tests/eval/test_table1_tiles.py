"""The tiled-inference options of eval.table1 / eval.table1_tune reach the detector; bad values are clear errors."""

from harborwatch.eval import table1, table1_tune


def test_table1_detector_options(tmp_path, capsys):
    assert table1.main(["--detector-scale", "1"]) == 2                   # needs --detector model
    assert "--detector model" in capsys.readouterr().err
    rc = table1.main(["--detector", "model", "--detector-scale", "0", "--presets", "static-1", "--frames", "2",
                      "--out", str(tmp_path), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 1 and "scale" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "static-1" / "scenario").exists()             # refused before rendering
    assert table1.main(["--detector-scale", "huge"]) == 1 and "--detector-scale" in capsys.readouterr().err
    assert table1.load_detector(None, None, {"scale": None}).scale is None          # --detector-scale letterbox
    det = table1.load_detector(None, None, {"scale": 1.0, "tiles": (3, 2)})
    assert det.scale == 1.0 and det.tiles == (3, 2) and det.score_threshold == det.calibration["score_threshold"]


def test_table1_tune_rejects_bad_detector_options(tmp_path, capsys):
    assert table1_tune.main(["--out", str(tmp_path), "--detector-tiles", "0", "2", "--cache-only"]) == 1
    assert "tiles" in capsys.readouterr().err
    # a calibration stores an input scale, not a tile grid or a fusion
    assert table1_tune.main(["--out", str(tmp_path), "--detector-tiles", "2", "2", "--calibrate"]) == 2
    assert "--detector-scale" in capsys.readouterr().err
    assert table1_tune.main(["--out", str(tmp_path), "--calibrate-box", "--calibrate"]) == 2
    assert "--calibrate-box" in capsys.readouterr().err
    # the box calibration of the input the operating point was chosen at comes with it
    from harborwatch.detect import Detector

    chosen = Detector().calibration.get("scale")
    argv = ["--out", str(tmp_path / "b"), "--calibrate-box"] + ([] if chosen is None else ["--detector-scale", str(chosen)])
    assert table1_tune.main(argv) == 2 and "--calibrate)" in capsys.readouterr().err
    assert not (tmp_path / "b").exists()
