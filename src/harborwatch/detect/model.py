"""The vessel segmentation network (torch; training and export only, never imported at run time).

A Fast-SCNN-like net (Poudel et al. 2019) with extra fusion steps at 1/4 and 1/2 resolution, because the
smallest craft are only a few pixels wide at the model's input scale:

* learning to downsample: conv s2 (32) -> depthwise-separable s2 (48, kept as the 1/4 skip) -> s2 (64, 1/8);
* global feature extractor: inverted-residual bottlenecks at 1/16 and 1/32, then pyramid pooling;
* feature fusion at 1/8 (global features upsampled + the 1/8 skip), then at 1/4 (+ the 1/4 skip);
* classifier: 7 channels at 1/4;
* with ``fine=True`` (the default) a residual refinement at 1/2: the 1/4 features (projected to 24 channels,
  upsampled) + the 1/2 skip, one 3x3 conv, and a second 7-channel head (zero-initialised)
  whose logits are added to the 1/4 head's upsampled ones.  At the model's halved input a small craft is
  3-5 px wide, one cell of the 1/4 grid: its interior / boundary split needs the finer grid.  In ONNX
  Runtime it costs ~3 % of the network (59.4 against 57.4 ms at 640 x 384, 2 threads, models/detector.md);
* the logits upsampled bilinearly to the input size.

Outputs per pixel: 3 logits ``background / vessel interior / vessel boundary`` (:data:`SEM_CHANNELS`) and
4 class logits in the order of :data:`harborwatch.CLASSES`.  :class:`ExportWrapper` takes a
``(1, H, W, 3)`` uint8 BGR image (H, W multiples of 32) and returns ``(1, 7, H, W)`` probabilities (softmax
of each head), the form shipped in ONNX.

>>> import torch
>>> net = VesselNet().eval()
>>> tuple(net(torch.zeros(1, 3, 64, 96)).shape)
(1, 7, 64, 96)
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

#: Semantic channels of the first head.
SEM_CHANNELS: tuple[str, ...] = ("background", "interior", "boundary")
#: Number of vessel classes of the second head (len(harborwatch.CLASSES)).
N_CLASSES = 4
#: Per-channel BGR mean and std of the input normalisation (uint8 scale).
MEAN = (100.0, 100.0, 100.0)
STD = (60.0, 60.0, 60.0)

__all__ = ["VesselNet", "ExportWrapper", "SEM_CHANNELS", "N_CLASSES"]


def _cbr(cin: int, cout: int, k: int = 3, s: int = 1, groups: int = 1, relu: bool = True) -> nn.Sequential:
    layers: list[nn.Module] = [nn.Conv2d(cin, cout, k, s, k // 2, groups=groups, bias=False), nn.BatchNorm2d(cout)]
    if relu:
        layers.append(nn.ReLU(inplace=True))
    return nn.Sequential(*layers)


class DSConv(nn.Sequential):
    """Depthwise 3x3 (stride s) then pointwise 1x1, each with BN + ReLU."""

    def __init__(self, cin: int, cout: int, s: int = 1) -> None:
        super().__init__(_cbr(cin, cin, 3, s, groups=cin), _cbr(cin, cout, 1))


class Bottleneck(nn.Module):
    """MobileNetV2 inverted residual: 1x1 expand (t), depthwise 3x3 (stride s), 1x1 linear project."""

    def __init__(self, cin: int, cout: int, t: int = 6, s: int = 1) -> None:
        super().__init__()
        mid = cin * t
        self.block = nn.Sequential(_cbr(cin, mid, 1), _cbr(mid, mid, 3, s, groups=mid), _cbr(mid, cout, 1, relu=False))
        self.residual = s == 1 and cin == cout

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.block(x)
        return x + y if self.residual else y


class PyramidPooling(nn.Module):
    """Average pooling to 1, 2, 4 bins, 1x1 conv each, upsampled and concatenated, then 1x1 conv."""

    def __init__(self, c: int, bins: tuple[int, ...] = (1, 2, 4)) -> None:
        super().__init__()
        self.bins = bins
        self.convs = nn.ModuleList([_cbr(c, c // 4, 1) for _ in bins])
        self.out = _cbr(c + len(bins) * (c // 4), c, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h, w = x.shape[2:]
        feats = [x]
        for b, conv in zip(self.bins, self.convs):
            # bins divide the 1/32 grid of the shipped 640 x 384 input (20 x 12) and of 256 px training crops,
            # so the ONNX export is a plain average pool
            y = F.adaptive_avg_pool2d(x, b)
            feats.append(F.interpolate(conv(y), size=(h, w), mode="bilinear", align_corners=False))
        return self.out(torch.cat(feats, dim=1))


class VesselNet(nn.Module):
    """Fast-SCNN-like segmentation net; ``forward`` (B, 3, H, W) normalised -> (B, 7, H, W) logits."""

    def __init__(self, width: float = 1.0, fine: bool = True) -> None:
        super().__init__()
        self.fine = fine
        c = lambda n: max(8, int(round(n * width)))  # noqa: E731
        self.ltd1 = _cbr(3, c(32), 3, 2)
        self.ltd2 = DSConv(c(32), c(48), 2)
        self.ltd3 = DSConv(c(48), c(64), 2)
        self.gfe = nn.Sequential(
            Bottleneck(c(64), c(64), 6, 2), Bottleneck(c(64), c(64), 6, 1),
            Bottleneck(c(64), c(96), 6, 2), Bottleneck(c(96), c(96), 6, 1),
            Bottleneck(c(96), c(128), 6, 1), Bottleneck(c(128), c(128), 6, 1),
        )
        self.ppm = PyramidPooling(c(128))
        self.fuse8_low = _cbr(c(64), c(96), 1, relu=False)
        self.fuse8_high = nn.Sequential(_cbr(c(128), c(128), 3, groups=c(128)), _cbr(c(128), c(96), 1, relu=False))
        self.fuse4_low = _cbr(c(48), c(64), 1, relu=False)
        self.fuse4_high = _cbr(c(96), c(64), 1, relu=False)
        self.refine = nn.Sequential(DSConv(c(64), c(64)), DSConv(c(64), c(64)))
        self.head = nn.Conv2d(c(64), len(SEM_CHANNELS) + N_CLASSES, 1)
        if fine:
            self.fine2_low = _cbr(c(32), c(24), 1, relu=False)
            self.fine2_high = _cbr(c(64), c(24), 1, relu=False)     # projected at 1/4, then upsampled
            self.fine2_refine = _cbr(c(24), c(24), 3)     # dense 3x3: cheaper to train here than DSConv
            self.fine2_head = nn.Conv2d(c(24), len(SEM_CHANNELS) + N_CLASSES, 1)
            # zero at the start: a net warm-started from a 1/4-only one begins with that one's outputs
            nn.init.zeros_(self.fine2_head.weight)
            nn.init.zeros_(self.fine2_head.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h, w = x.shape[2:]
        x2 = self.ltd1(x)
        x4 = self.ltd2(x2)
        x8 = self.ltd3(x4)
        g = self.ppm(self.gfe(x8))
        g = F.interpolate(g, size=x8.shape[2:], mode="bilinear", align_corners=False)
        f8 = F.relu(self.fuse8_low(x8) + self.fuse8_high(g))
        f8 = F.interpolate(f8, size=x4.shape[2:], mode="bilinear", align_corners=False)
        f4 = F.relu(self.fuse4_low(x4) + self.fuse4_high(f8))
        r4 = self.refine(f4)
        out = self.head(r4)
        if self.fine:
            size2 = x2.shape[2:]
            f2 = F.relu(self.fine2_low(x2) + F.interpolate(self.fine2_high(r4), size=size2, mode="bilinear",
                                                            align_corners=False))
            out = (F.interpolate(out, size=size2, mode="bilinear", align_corners=False)
                   + self.fine2_head(self.fine2_refine(f2)))
        return F.interpolate(out, size=(h, w), mode="bilinear", align_corners=False)


def normalise(images_bhwc_uint8: torch.Tensor) -> torch.Tensor:
    """(B, H, W, 3) uint8 BGR -> (B, 3, H, W) float32, (x - MEAN) / STD."""
    x = images_bhwc_uint8.permute(0, 3, 1, 2).float()
    mean = torch.as_tensor(MEAN, dtype=torch.float32).view(1, 3, 1, 1)
    std = torch.as_tensor(STD, dtype=torch.float32).view(1, 3, 1, 1)
    return (x - mean) / std


class ExportWrapper(nn.Module):
    """(1, H, W, 3) uint8 BGR -> (1, 7, H, W) float32: softmax of the 3 semantic and of the 4 class logits."""

    def __init__(self, net: VesselNet) -> None:
        super().__init__()
        self.net = net
        self.register_buffer("mean", torch.as_tensor(MEAN, dtype=torch.float32).view(1, 3, 1, 1))
        self.register_buffer("std", torch.as_tensor(STD, dtype=torch.float32).view(1, 3, 1, 1))

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        x = (image.permute(0, 3, 1, 2).float() - self.mean) / self.std
        out = self.net(x)
        sem = torch.softmax(out[:, : len(SEM_CHANNELS)], dim=1)
        cls = torch.softmax(out[:, len(SEM_CHANNELS):], dim=1)
        return torch.cat([sem, cls], dim=1)
