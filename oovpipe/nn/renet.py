"""The paper's network (Table 1): conv encoder, ReNet (bidirectional GRU sweeps), the encoder
output concatenated onto the ReNet output, conv decoder, 1x1 conv, sigmoid.

Tensors: input [B x 3 x N x N] float in [0, 1]; output [B x n x N x N] in (0, 1).
"""

from __future__ import annotations

import torch
from torch import nn

from oovpipe.nn.configs import NetConfig

ENCODER = (64, 128, 256, 512)
DECODER = (512, 256, 128, 64)
GRU_HIDDEN = 256


def conv_bn_relu(cin: int, cout: int) -> list[nn.Module]:
    return [nn.Conv2d(cin, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True)]


class ReNetLayer(nn.Module):
    """A bidirectional GRU swept along rows (``horizontal``) or columns: [B x C x H x W] ->
    [B x 2h x H x W]."""

    def __init__(self, cin: int, hidden: int, horizontal: bool):
        super().__init__()
        self.horizontal = horizontal
        self.gru = nn.GRU(cin, hidden, batch_first=True, bidirectional=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, c, h, w = x.shape
        if self.horizontal:
            seq = x.permute(0, 2, 3, 1).reshape(b * h, w, c)
            out, _ = self.gru(seq)
            return out.reshape(b, h, w, -1).permute(0, 3, 1, 2)
        seq = x.permute(0, 3, 2, 1).reshape(b * w, h, c)
        out, _ = self.gru(seq)
        return out.reshape(b, w, h, -1).permute(0, 3, 2, 1)


class ReNetHeatmaps(nn.Module):
    def __init__(self, num_points: int, cfg: NetConfig):
        super().__init__()
        ch = [cfg.channels(c) for c in ENCODER]
        enc, cin = [], 3
        for i, c in enumerate(ch):
            block = conv_bn_relu(cin, c) + [nn.MaxPool2d(2)]
            if i >= 2:  # dropout in the last two encoder blocks
                block.append(nn.Dropout2d(cfg.dropout))
            enc.append(nn.Sequential(*block))
            cin = c
        self.encoder = nn.Sequential(*enc)
        hidden = cfg.channels(GRU_HIDDEN)
        layers, c = [], cin
        for _ in range(2):
            layers += [ReNetLayer(c, hidden, horizontal=True), ReNetLayer(2 * hidden, hidden, horizontal=False)]
            c = 2 * hidden
        self.renet = nn.Sequential(*layers)
        dec, cin = [], c + cin  # concatenation of the encoder output
        for i, c in enumerate(cfg.channels(c) for c in DECODER):
            block = [nn.Upsample(scale_factor=2, mode="nearest")] + conv_bn_relu(cin, c)
            if i < 2:  # dropout in the first two decoder blocks
                block.append(nn.Dropout2d(cfg.dropout))
            dec.append(nn.Sequential(*block))
            cin = c
        self.decoder = nn.Sequential(*dec)
        self.head = nn.Conv2d(cin, num_points, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        e = self.encoder(x)
        r = self.renet(e)
        return torch.sigmoid(self.head(self.decoder(torch.cat([r, e], dim=1))))
