"""Frame sources: timestamps, fps overrides, and bad input (missing, empty, corrupt, undecodable)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from harborwatch.io.sources import ImageFolderSource, SourceError, VideoSource, open_source


def _write_video(path, n=12, fps=10.0, size=(64, 48)):
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, size)
    assert w.isOpened()
    for k in range(n):
        img = np.full((size[1], size[0], 3), 10 * k % 255, np.uint8)
        cv2.circle(img, (5 + 4 * k, 20), 4, (0, 0, 255), -1)
        w.write(img)
    w.release()
    return path


def _images(folder, n=5, bad=()):
    folder.mkdir(parents=True, exist_ok=True)
    for k in range(n):
        p = folder / f"f{k:03d}.png"
        if k in bad:
            p.write_bytes(b"\x89PNG not really an image")
        else:
            img = np.full((20, 30, 3), 40 * k, np.uint8)
            assert cv2.imwrite(str(p), img)
    return folder


def test_video_timestamps_from_the_container(tmp_path):
    path = _write_video(tmp_path / "v.mp4", n=12, fps=10.0)
    src = open_source(path)
    assert isinstance(src, VideoSource) and src.kind == "video" and src.fps == pytest.approx(10.0)
    frames = list(src)
    assert [f.index for f in frames] == list(range(12))
    np.testing.assert_allclose([f.time for f in frames], np.arange(12) / 10.0, atol=1e-6)
    assert frames[0].image.shape == (48, 64, 3) and frames[0].image.dtype == np.uint8
    assert src.warnings["unreadable_frames"] == 0 and src.warnings["bad_timestamps"] == 0


def test_fps_overrides_the_clock(tmp_path):
    path = _write_video(tmp_path / "v.mp4", n=6, fps=10.0)
    times = [f.time for f in open_source(path, fps=4.0)]
    np.testing.assert_allclose(times, np.arange(6) / 4.0)


def test_scenario_folder_uses_scenario_fps(tmp_path):
    folder = tmp_path / "sc"
    folder.mkdir()
    _write_video(folder / "video.mp4", n=5, fps=30.0)  # the container says 30 ...
    (folder / "scenario.json").write_text(json.dumps({"fps": 15.0, "frames": 5}))  # ... the scenario 15
    src = open_source(folder)
    assert src.kind == "scenario" and src.scenario["frames"] == 5
    np.testing.assert_allclose([f.time for f in src], np.arange(5) / 15.0)


def test_image_folder_sorted_with_fps_and_bad_image_skipped(tmp_path):
    folder = _images(tmp_path / "imgs", n=5, bad=(2,))
    (folder / "notes.txt").write_text("ignored")
    src = open_source(folder, fps=5.0)
    assert isinstance(src, ImageFolderSource)
    frames = list(src)
    assert [f.index for f in frames] == [0, 1, 3, 4]  # the bad one keeps its slot in the clock
    np.testing.assert_allclose([f.time for f in frames], [0.0, 0.2, 0.6, 0.8])
    assert src.warnings["unreadable_frames"] == 1
    assert any("unreadable" in w for w in src.warning_lines())


def test_grey_and_alpha_images_become_bgr(tmp_path):
    folder = tmp_path / "mixed"
    folder.mkdir()
    cv2.imwrite(str(folder / "a.png"), np.full((8, 9), 100, np.uint8))
    cv2.imwrite(str(folder / "b.png"), np.full((8, 9, 4), 50, np.uint8))
    cv2.imwrite(str(folder / "c.png"), np.full((8, 9), 1000, np.uint16))
    frames = list(open_source(folder, fps=1.0))
    assert len(frames) == 3 and all(f.image.shape == (8, 9, 3) and f.image.dtype == np.uint8 for f in frames)


def _missing(p):
    return p / "missing.mp4"


def _empty(p):
    (p / "empty.mp4").write_bytes(b"")
    return p / "empty.mp4"


def _random_bytes(p):
    (p / "junk.mp4").write_bytes(np.random.default_rng(0).bytes(4096))
    return p / "junk.mp4"


def _no_images(p):
    (p / "noimg").mkdir()
    (p / "noimg" / "readme.txt").write_text("no frames here")
    return p / "noimg"


@pytest.mark.parametrize("make, exc, words", [
    (_missing, FileNotFoundError, "no such file"),
    (_empty, SourceError, "empty"),
    (_random_bytes, SourceError, "video"),
    (_no_images, SourceError, "no images"),
])
def test_bad_sources_are_one_line_errors(tmp_path, make, exc, words):
    path = make(tmp_path)
    with pytest.raises(exc) as info:
        open_source(path, fps=10.0)
    msg = str(info.value)
    assert words in msg and "\n" not in msg


def test_images_need_fps_and_fps_must_be_sane(tmp_path):
    folder = _images(tmp_path / "imgs", n=2)
    with pytest.raises(SourceError, match="--fps"):
        open_source(folder)
    for bad in (0, -1, float("nan"), float("inf")):
        with pytest.raises(SourceError, match="fps"):
            open_source(folder, fps=bad)


def test_missing_camera_and_unreachable_stream(tmp_path):
    with pytest.raises(SourceError, match="camera"):
        open_source(97)
    with pytest.raises(SourceError, match="stream"):
        open_source("http://127.0.0.1:1/none.mp4")


def test_truncated_video_keeps_the_frames_before_the_damage(tmp_path):
    path = _write_video(tmp_path / "v.mp4", n=30, fps=10.0, size=(64, 48))
    data = path.read_bytes()
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(data[: int(len(data) * 0.6)])  # moov atom at the end is lost: not openable, or short
    try:
        src = open_source(cut)
    except SourceError as exc:  # the index is gone: a clear one-line refusal
        assert "\n" not in str(exc)
        return
    frames = list(src)
    assert 0 < len(frames) <= 30
    assert all(np.isfinite(f.time) for f in frames)


def test_damaged_frames_mid_video_are_counted_and_skipped(tmp_path):
    rng = np.random.default_rng(0)
    path = tmp_path / "v.mp4"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 10.0, (64, 48))
    for _ in range(30):
        w.write(rng.integers(0, 255, (48, 64, 3), dtype=np.uint8))
    w.release()
    data = bytearray(path.read_bytes())
    mid = len(data) // 2
    data[mid: mid + 3000] = rng.bytes(3000)  # a burst of damage inside the frame data
    path.write_bytes(bytes(data))
    src = open_source(path)
    frames = list(src)
    assert 0 < src.warnings["unreadable_frames"] < 30 and len(frames) + src.warnings["unreadable_frames"] == 30
    idx = [f.index for f in frames]
    assert idx == sorted(set(idx)) and idx[-1] == 29  # the frames after the damage keep their positions
    np.testing.assert_allclose([f.time for f in frames], np.array(idx) / 10.0, atol=1e-6)


def test_insane_container_timestamps_fall_back_to_index_over_fps(tmp_path):
    path = _write_video(tmp_path / "v.mp4", n=8, fps=10.0)
    src = open_source(path)
    # frame 0's stamp (0 ms) was read on opening; frames 1-7 get: ok, backwards, NaN, negative, repeat of the
    # fallback clock, backwards again, ok
    clock = iter([100.0, 50.0, float("nan"), -5.0, 400.0, 400.0, 700.0])
    src._container_ms = lambda: next(clock)
    times = [f.time for f in src]
    np.testing.assert_allclose(times, np.arange(8) / 10.0, atol=1e-9)
    assert src.warnings["bad_timestamps"] == 5


def test_scenario_camera_tilt_reads_the_gimbal_tilt_and_refuses_a_description_without_it():
    from harborwatch.io.sources import scenario_camera_tilt
    from harborwatch.sim import build_scenario

    sc = build_scenario("moving-uav", seed=0)
    meta = {"camera": {"fov_deg": 70.0, "path": {"pose0": list(sc.camera.path.pose0)}}}
    pitch, roll, fov = scenario_camera_tilt(meta)
    assert (pitch, roll) == tuple(sc.camera.path.pose0[4:6]) and fov == 70.0 and abs(pitch) > 0.05
    for bad in ({}, {"camera": {"fov_deg": 70.0}}, {"camera": {"path": {"pose0": [0, 0, 100]}, "fov_deg": 70}},
                {"camera": {"path": {"pose0": [0, 0, 100, 0, float("nan"), 0]}, "fov_deg": 70}},
                {"camera": {"path": {"pose0": [0, 0, 100, 0, 0.1, 0]}, "fov_deg": 0}}):
        with pytest.raises(SourceError):
            scenario_camera_tilt(bad)
