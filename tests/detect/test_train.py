"""A tiny training run end to end: simulated data, 2 steps, ONNX export matching torch, evaluation, card."""

import numpy as np
import pytest

pytest.importorskip("torch")

from harborwatch.detect import Detector  # noqa: E402
from harborwatch.detect.train import TrainConfig, main, run  # noqa: E402


def test_two_step_training_exports_an_onnx_that_matches_torch(tmp_path):
    out = tmp_path / "m" / "tiny.onnx"
    cfg = TrainConfig(out=str(out), seed=3, scenes=2, frames_per_scene=1, steps=2, batch=2, crop=64,
                      heldout_scenes=1, heldout_frames=1)
    info = run(cfg, "test", progress=False)
    assert out.is_file() and out.with_suffix(".md").is_file()
    assert info["steps"] == 2 and info["train_frames"] == 2
    assert info["ort_max_abs_diff"] < 1e-4
    ev = info["heldout"]
    assert ev["frames"] == 1 and ev["truths"] == ev["tp"] + ev["fn"] and ev["truths"] > 0
    card = out.with_suffix(".md").read_text()
    assert "seed 3" in card and "2 Adam steps" in card and "| recall |" in card
    det = Detector(out)
    assert (det.height, det.width) == (384, 640)
    res = det(np.random.default_rng(0).integers(0, 255, (100, 150, 3), dtype=np.uint8))
    assert res.boxes.shape[1] == 5


def test_zoomed_training_keeps_full_resolution_frames_and_its_cache_says_so(tmp_path):
    """--zoom: frames rendered at full resolution (their cache holds the label maps), crops at drawn zooms,
    an export of the usual input size, the zoom in the card; the cache is refused by a run without zoom."""
    out, cache = tmp_path / "z.onnx", tmp_path / "c.npz"
    cfg = TrainConfig(out=str(out), seed=3, scenes=2, frames_per_scene=1, steps=2, batch=2, crop=64,
                      heldout_scenes=1, heldout_frames=1, zoom=(0.5, 1.0), cache=str(cache))
    assert cfg.image_scale == 1.0 and TrainConfig().image_scale == 0.5
    assert TrainConfig(zoom=(0.4, 0.5)).image_scale == 1.0 and TrainConfig(zoom=(0.5, 0.5)).image_scale == 0.5
    info = run(cfg, "test", progress=False)
    assert info["steps"] == 2 and info["ort_max_abs_diff"] < 1e-4
    z = np.load(cache)
    assert z["images"].shape[1:] == (768, 1280, 3) and z["labels"].shape == z["sem"].shape
    assert "at zooms 0.5-1.0 network px per frame px" in out.with_suffix(".md").read_text()
    again = run(TrainConfig(**{**cfg.__dict__, "steps": 1, "card": False}), "test", progress=False)
    assert again["steps"] == 1                                                     # the cache is read back
    with pytest.raises(ValueError, match="another resolution"):
        run(TrainConfig(**{**cfg.__dict__, "zoom": None, "card": False}), "test", progress=False)


@pytest.mark.parametrize("args, msg", [(["--crop", "50"], "--crop"), (["--steps", "0"], "--steps"),
                                       (["--seed", "-1"], "--seed"), (["--zoom", "0.8", "0.5"], "--zoom"),
                                       (["--zoom", "0.5", "2"], "--zoom"), (["--zoom", "0.3", "1"], "--crop / 720"),
                                       (["--mix", "random=0.5,harbour=1"], "unknown scene kind harbour"),
                                       (["--mix", "random=-1"], "number >= 0"), (["--mix", "random"], "KIND=W"),
                                       (["--mix", "random=nan"], "number >= 0"),
                                       (["--mix", "random=0,static-1=0"], "all zero"),
                                       (["--mix", "random=1,random=2"], "twice"),
                                       (["--unfold-bn"], "--unfold-bn needs --init"),
                                       (["--init", "v.pt", "--unfold-bn"], "--unfold-bn needs --init")])
def test_bad_arguments_are_one_line_errors(args, msg, capsys):
    with pytest.raises(SystemExit) as e:
        main(args)
    assert e.value.code == 2 and msg in capsys.readouterr().err


def test_a_scene_mix_reaches_the_scenes_and_the_card(tmp_path):
    """--mix draws only the named kinds in their shares, and the card records it."""
    from harborwatch.detect.train import config_from_args, parse_mix

    assert parse_mix("static-1=1, static-2=3") == {"static-1": 1.0, "static-2": 3.0}
    out = tmp_path / "mix.onnx"
    cfg = TrainConfig(out=str(out), seed=4, scenes=2, frames_per_scene=1, steps=1, batch=2, crop=64,
                      heldout_scenes=1, heldout_frames=1, mix={"static-2": 1.0})
    run(cfg, "test", progress=False)
    assert "scene kinds drawn in the shares static-2 100 %" in out.with_suffix(".md").read_text()
    import argparse

    from harborwatch.detect.train import add_arguments
    ap = argparse.ArgumentParser()
    add_arguments(ap)
    assert config_from_args(ap.parse_args([])).mix is None
    assert config_from_args(ap.parse_args(["--mix", "random=2,angle=1"])).mix == {"random": 2.0, "angle": 1.0}
    assert config_from_args(ap.parse_args(["--init", "x.onnx", "--unfold-bn"])).unfold_bn is True
    assert config_from_args(ap.parse_args([])).unfold_bn is False


def test_shipped_detector_weights_load_back_into_the_network():
    import onnx
    import onnxruntime as ort
    import torch

    from harborwatch.detect.infer import DEFAULT_MODEL
    from harborwatch.detect.model import ExportWrapper, VesselNet
    from harborwatch.detect.train import load_exported_weights

    x = np.random.default_rng(1).integers(0, 255, (1, 384, 640, 3), dtype=np.uint8)
    sess = ort.InferenceSession(str(DEFAULT_MODEL), providers=["CPUExecutionProvider"])
    ref = sess.run(None, {"image": x})[0]
    n_file = sum(n.op_type == "Conv" for n in onnx.load(str(DEFAULT_MODEL)).graph.node)
    for fine in (False, True):
        net = VesselNet(fine=fine)
        n_net = sum(isinstance(m, torch.nn.Conv2d) for m in net.modules())
        if n_net < n_file:
            # a 1/4-only net cannot take a file with the 1/2 refinement: refused, not half-loaded
            with pytest.raises(ValueError, match="convolutions"):
                load_exported_weights(net, DEFAULT_MODEL)
            continue
        n = load_exported_weights(net, DEFAULT_MODEL)
        assert n == n_file
        with torch.no_grad():
            got = ExportWrapper(net.eval())(torch.from_numpy(x)).numpy()
        if n == n_net:
            # the architecture the file was exported from reproduces it
            assert np.abs(got - ref).max() < 1e-4
        else:
            # a fine net from a 1/4-only file: the fine head starts at zero, so the outputs differ only by
            # the 1/4 logits being upsampled in two steps instead of one
            n_fine = sum(isinstance(m, torch.nn.Conv2d) for k, m in net.named_modules() if k.startswith("fine2_"))
            assert fine and n_net - n == n_fine > 0 and np.abs(got - ref).mean() < 0.05


def test_load_exported_weights_refuses_another_architecture_and_damaged_files(tmp_path):
    from harborwatch.detect.infer import DEFAULT_MODEL
    from harborwatch.detect.model import VesselNet
    from harborwatch.detect.train import load_exported_weights

    with pytest.raises(ValueError, match="shape|convolutions"):
        load_exported_weights(VesselNet(width=0.5), DEFAULT_MODEL)
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(DEFAULT_MODEL.read_bytes()[:5000])
    with pytest.raises(ValueError, match="cannot read"):
        load_exported_weights(VesselNet(), bad)


def test_unfolded_batch_norms_compute_the_same_and_carry_statistics():
    """A net loaded from the folded ONNX file, its batch norms unfolded, computes what the file computes, and
    its batch norms hold the measured statistics of their inputs (so training with batch statistics starts
    from the same function)."""
    import onnxruntime as ort
    import torch

    from harborwatch.detect.infer import DEFAULT_MODEL
    from harborwatch.detect.model import ExportWrapper, VesselNet, normalise
    from harborwatch.detect.train import load_exported_weights, unfold_batch_norms

    rng = np.random.default_rng(3)
    x = rng.integers(0, 255, (1, 384, 640, 3), dtype=np.uint8)
    ref = ort.InferenceSession(str(DEFAULT_MODEL), providers=["CPUExecutionProvider"]).run(None, {"image": x})[0]
    net = VesselNet()
    load_exported_weights(net, DEFAULT_MODEL)
    batches = [normalise(torch.from_numpy(rng.integers(0, 255, (2, 128, 128, 3), dtype=np.uint8)))
               for _ in range(2)]
    bn = next(m for m in net.modules() if isinstance(m, torch.nn.BatchNorm2d))
    seen = []
    h = bn.register_forward_hook(lambda _m, i, _o: seen.append(i[0].detach()))
    n = unfold_batch_norms(net, batches)
    h.remove()
    assert n == sum(isinstance(m, torch.nn.BatchNorm2d) for m in net.modules())
    inputs = torch.cat([t.transpose(0, 1).reshape(t.shape[1], -1) for t in seen], dim=1)
    np.testing.assert_allclose(bn.running_mean.numpy(), inputs.mean(dim=1).numpy(), rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(bn.running_var.numpy(), inputs.var(dim=1, unbiased=False).numpy(), rtol=1e-3, atol=1e-5)
    assert not np.allclose(bn.running_var.numpy(), 1.0 - bn.eps)          # no longer the folded identity
    with torch.no_grad():
        got = ExportWrapper(net.eval())(torch.from_numpy(x)).numpy()
    assert np.abs(got - ref).max() < 1e-4
    assert net.training is False


def test_frozen_batch_norms_keep_their_statistics():
    import torch

    from harborwatch.detect.model import VesselNet
    from harborwatch.detect.train import _freeze_batch_norms

    net = VesselNet().train()
    _freeze_batch_norms(net)
    before = net.ltd1[1].running_mean.clone()
    x = torch.randn(2, 3, 64, 64) * 5 + 3
    y = net(x)
    assert torch.equal(net.ltd1[1].running_mean, before)
    # normalised by the running statistics, as at inference, not by the batch's (which would undo folding)
    bn = net.ltd1[1]
    z = net.ltd1[0](x)
    want = (z - bn.running_mean[None, :, None, None]) / torch.sqrt(bn.running_var[None, :, None, None] + bn.eps)
    torch.testing.assert_close(bn(z), want * bn.weight[None, :, None, None] + bn.bias[None, :, None, None])
    assert torch.isfinite(y).all()


def test_a_sample_cache_of_other_scenes_is_refused(tmp_path):
    cache = tmp_path / "c.npz"
    z = np.zeros((1, 384, 640), np.uint8)
    np.savez(cache, images=np.zeros((1, 384, 640, 3), np.uint8), sem=z, cls=z)      # no recipe: an old cache
    cfg = TrainConfig(out=str(tmp_path / "m.onnx"), scenes=2, frames_per_scene=1, steps=1, batch=1, crop=64,
                      cache=str(cache))
    with pytest.raises(ValueError, match="other scenes"):
        run(cfg, "test", progress=False)
    assert not (tmp_path / "m.onnx").exists()


def _two_frames_of_vessels():
    labels = np.zeros((2, 40, 60), np.uint16)
    labels[0, 2:12, 2:30] = 1          # 280 px
    labels[0, 20:30, 10:40] = 2        # 300 px
    labels[0, 35:38, 50:52] = 3        # 6 px: too small to count
    labels[1, 5:15, 5:45] = 1          # 400 px (another vessel: its own sample)
    return labels


def test_instance_hardness_counts_vessels_and_draws_their_pixels():
    from harborwatch.detect.train import InstanceHardness

    labels = _two_frames_of_vessels()
    h = InstanceHardness(labels, prior=1.0, min_px=40)
    assert len(h) == 3 and sorted(zip(h.sample.tolist(), h.vessel.tolist())) == [(0, 1), (0, 2), (1, 1)]
    rng = np.random.default_rng(0)
    for _ in range(30):
        i, y, x = h.draw(rng)
        assert labels[i, y, x] > 0 and labels[i, y, x] != 3
    assert h.summary()["seen"] == 0
    with pytest.raises(KeyError):
        h.index(0, 3)                                                  # too small to count
    with pytest.raises(ValueError, match="label maps"):
        InstanceHardness(None)
    with pytest.raises(ValueError, match="no vessel"):
        InstanceHardness(np.zeros((1, 10, 10), np.uint16))
    with pytest.raises(ValueError, match="decay"):
        InstanceHardness(labels, decay=1.0)


def test_instance_hardness_follows_the_loss_and_draws_the_hard_vessels_more():
    """The running loss is the crop's mean per-pixel loss the first time, then moves by 1 - decay; a vessel
    with too few px in the crop, or an unknown one, is not updated; draws follow the losses."""
    from harborwatch.detect.train import InstanceHardness

    labels = _two_frames_of_vessels()
    h = InstanceHardness(labels, prior=1.0, decay=0.5, min_px=40, min_crop_px=20)
    crop = labels[:1, :, :].copy()
    loss = np.where(crop == 1, 4.0, np.where(crop == 2, 0.1, 9.0))      # background's loss is not a vessel's
    assert h.update(np.array([0]), crop, loss) == 2
    k01 = h.index(0, 1)
    k02 = h.index(0, 2)
    k11 = h.index(1, 1)
    assert h.loss[k01] == pytest.approx(4.0) and h.loss[k02] == pytest.approx(0.1) and h.loss[k11] == 1.0
    assert h.update(np.array([0]), crop, np.where(crop > 0, 2.0, 0.0)) == 2
    assert h.loss[k01] == pytest.approx(3.0) and h.loss[k02] == pytest.approx(1.05)
    few = np.zeros((1, 40, 60), np.uint16)
    few[0, 0, :10] = 1                                                  # 10 px of sample 1's vessel: too few
    assert h.update(np.array([1]), few, np.ones((1, 40, 60))) == 0 and h.loss[k11] == 1.0
    s = h.summary()
    assert s["vessels"] == 3 and s["seen"] == pytest.approx(2 / 3, abs=1e-3)
    rng = np.random.default_rng(0)
    draws = [h.draw(rng) for _ in range(3000)]
    share01 = np.mean([(i, labels[i, y, x]) == (0, 1) for i, y, x in draws])
    assert share01 == pytest.approx(3.0 / (3.0 + 1.05 + 1.0), abs=0.03)


def test_hard_crops_reach_the_training_and_the_card(tmp_path, capsys):
    import argparse

    from harborwatch.detect.train import add_arguments, config_from_args

    ap = argparse.ArgumentParser()
    add_arguments(ap)
    assert config_from_args(ap.parse_args([])).hard_crops == 0
    assert config_from_args(ap.parse_args(["--hard-crops", "0.5", "--zoom", "0.5", "1"])).hard_crops == 0.5
    for bad, msg in ((["--hard-crops", "1.5"], "in [0, 1]"), (["--hard-crops", "nan"], "in [0, 1]"),
                     (["--hard-crops", "0.5"], "needs --zoom")):
        with pytest.raises(SystemExit):
            main(bad)
        assert msg in capsys.readouterr().err
    out = tmp_path / "hard.onnx"
    cfg = TrainConfig(out=str(out), seed=3, scenes=2, frames_per_scene=1, steps=3, batch=2, crop=64,
                      heldout_scenes=1, heldout_frames=1, zoom=(0.5, 1.0), hard_crops=0.5)
    info = run(cfg, "test", progress=False)
    assert info["steps"] == 3 and np.isfinite(info["final_loss"])
    assert info["hardness"]["vessels"] > 0 and 0 < info["hardness"]["seen"] <= 1
    assert "50% of the crops centred on a vessel drawn in proportion to its running loss" in \
        out.with_suffix(".md").read_text()
