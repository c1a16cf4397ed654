"""The appearance CNN (torch; training and export only, never imported at run time).

The shape of the paper's descriptor (Tøttrup et al. 2022, after Wojke & Bewley 2018, "Deep Cosine Metric
Learning for Person Re-identification"): two 3x3 convolutions, a max pooling, six residual blocks (two per
width, the first of each later pair halving the resolution), a fully connected layer to 128-D, batch norm and
L2 normalisation.  Training uses the cosine-softmax classifier of Wojke & Bewley: class weights normalised,
logits = kappa * cos(angle between descriptor and class direction), kappa learned.

Narrow for speed: widths 16/32/64 on 24 x 72 crops (long axis horizontal), ReLU rather than the original ELU
because ONNX Runtime fuses Conv+ReLU (20 crops: ~3 ms on 2 threads with ReLU, ~2x that with ELU).  The network
takes the crops as ONNX Runtime will give them: ``(N, H, W, 3)`` uint8 BGR; scaling to [-1, 1] happens inside.

>>> import torch
>>> net = AppearanceNet().eval()
>>> net(torch.zeros(2, 24, 72, 3, dtype=torch.uint8)).shape
torch.Size([2, 128])
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class ResidualBlock(nn.Module):
    """Two 3x3 convolutions with batch norm and ReLU; a strided 1x1 projection when shape changes."""

    def __init__(self, c_in: int, c_out: int, stride: int = 1) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(c_in, c_out, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(c_out)
        self.conv2 = nn.Conv2d(c_out, c_out, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(c_out)
        self.proj = None
        if stride != 1 or c_in != c_out:
            self.proj = nn.Sequential(nn.Conv2d(c_in, c_out, 1, stride, bias=False), nn.BatchNorm2d(c_out))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = F.relu(self.bn1(self.conv1(x)))
        y = self.bn2(self.conv2(y))
        return F.relu(y + (x if self.proj is None else self.proj(x)))


class AppearanceNet(nn.Module):
    """Crops (N, H, W, 3) uint8 BGR -> descriptors (N, dim) float32 of unit length.

    ``crop_size`` (H, W) must be divisible by 8.  ``widths`` are the channels of the conv stem / residual
    pairs.
    """

    def __init__(self, crop_size: tuple[int, int] = (24, 72), widths: tuple[int, int, int] = (16, 32, 64),
                 dim: int = 128, dropout: float = 0.3) -> None:
        super().__init__()
        h, w = crop_size
        if h % 8 or w % 8:
            raise ValueError(f"crop size must be divisible by 8, got {crop_size}")
        c1, c2, c3 = widths
        self.crop_size = (h, w)
        self.dim = dim
        self.stem = nn.Sequential(
            nn.Conv2d(3, c1, 3, 1, 1, bias=False), nn.BatchNorm2d(c1), nn.ReLU(),
            nn.Conv2d(c1, c1, 3, 1, 1, bias=False), nn.BatchNorm2d(c1), nn.ReLU(),
            nn.MaxPool2d(3, 2, 1),
        )
        self.blocks = nn.Sequential(
            ResidualBlock(c1, c1), ResidualBlock(c1, c1),
            ResidualBlock(c1, c2, 2), ResidualBlock(c2, c2),
            ResidualBlock(c2, c3, 2), ResidualBlock(c3, c3),
        )
        self.dropout = nn.Dropout(dropout)
        self.fc = nn.Linear(c3 * (h // 8) * (w // 8), dim, bias=False)
        self.bn = nn.BatchNorm1d(dim)

    def forward(self, crops: torch.Tensor) -> torch.Tensor:
        x = crops.permute(0, 3, 1, 2).to(torch.float32) * (2.0 / 255.0) - 1.0
        x = self.blocks(self.stem(x))
        x = self.bn(self.fc(self.dropout(torch.flatten(x, 1))))
        return F.normalize(x, dim=1, eps=1e-12)


class CosineSoftmax(nn.Module):
    """Cosine-softmax classifier: logits (N, C) = kappa * normalize(W) @ descriptor, kappa = softplus(s)."""

    def __init__(self, dim: int, num_classes: int) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.randn(num_classes, dim) * 0.01)
        self.scale = nn.Parameter(torch.tensor(2.5))

    def forward(self, emb: torch.Tensor) -> torch.Tensor:
        return F.softplus(self.scale) * emb @ F.normalize(self.weight, dim=1).T


__all__ = ["AppearanceNet", "CosineSoftmax", "ResidualBlock"]
