"""Stacked-hourglass baseline (Newell et al. 2016), same input and output as ReNet.

Two stacks at N/2 resolution with intermediate supervision; each stack's maps are upsampled to
N x N. Features = ``cfg.channels(384)`` so that the lite and paper sizes have about as many
parameters as the ReNet network of the same config.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from oovpipe.nn.configs import NetConfig

FEATURES = 384
DEPTH = 4
STACKS = 2


class Residual(nn.Module):
    def __init__(self, cin: int, cout: int):
        super().__init__()
        mid = max(cout // 2, 1)
        self.body = nn.Sequential(
            nn.BatchNorm2d(cin), nn.ReLU(inplace=True), nn.Conv2d(cin, mid, 1),
            nn.BatchNorm2d(mid), nn.ReLU(inplace=True), nn.Conv2d(mid, mid, 3, padding=1),
            nn.BatchNorm2d(mid), nn.ReLU(inplace=True), nn.Conv2d(mid, cout, 1))
        self.skip = nn.Identity() if cin == cout else nn.Conv2d(cin, cout, 1)

    def forward(self, x):
        return self.body(x) + self.skip(x)


class Hourglass(nn.Module):
    def __init__(self, depth: int, c: int):
        super().__init__()
        self.up1 = Residual(c, c)
        self.low1 = Residual(c, c)
        self.low2 = Hourglass(depth - 1, c) if depth > 1 else Residual(c, c)
        self.low3 = Residual(c, c)

    def forward(self, x):
        low = self.low3(self.low2(self.low1(F.max_pool2d(x, 2))))
        return self.up1(x) + F.interpolate(low, scale_factor=2, mode="nearest")


class StackedHourglass(nn.Module):
    """Training mode returns the list of every stack's maps (intermediate supervision);
    eval mode the last stack's maps [B x n x N x N]."""

    def __init__(self, num_points: int, cfg: NetConfig):
        super().__init__()
        c = cfg.channels(FEATURES)
        self.stem = nn.Sequential(nn.Conv2d(3, c // 2, 7, stride=2, padding=3), nn.BatchNorm2d(c // 2),
                                  nn.ReLU(inplace=True), Residual(c // 2, c))
        self.hgs = nn.ModuleList(Hourglass(DEPTH, c) for _ in range(STACKS))
        self.features = nn.ModuleList(nn.Sequential(Residual(c, c), nn.Conv2d(c, c, 1), nn.BatchNorm2d(c),
                                                    nn.ReLU(inplace=True)) for _ in range(STACKS))
        self.heads = nn.ModuleList(nn.Conv2d(c, num_points, 1) for _ in range(STACKS))
        self.merge_f = nn.ModuleList(nn.Conv2d(c, c, 1) for _ in range(STACKS - 1))
        self.merge_h = nn.ModuleList(nn.Conv2d(num_points, c, 1) for _ in range(STACKS - 1))

    def forward(self, x):
        x = self.stem(x)
        outs = []
        for i in range(STACKS):
            f = self.features[i](self.hgs[i](x))
            h = self.heads[i](f)
            outs.append(torch.sigmoid(F.interpolate(h, scale_factor=2, mode="bilinear", align_corners=False)))
            if i < STACKS - 1:
                x = x + self.merge_f[i](f) + self.merge_h[i](h)
        return outs if self.training else outs[-1]
