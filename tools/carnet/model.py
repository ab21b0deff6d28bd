"""CarNet: a small fully-convolutional network for car masks, with features for linear probes."""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

#: Input channels: RGB (0-1) and height above the ground (m / 3, clipped to [0, 1]; 0 for sky).
IN_CHANNELS = 4


def _block(cin: int, cout: int, stride: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True),
                         nn.Conv2d(cout, cout, 3, 1, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class CarNet(nn.Module):
    """Encoder-decoder: per-pixel car logits at full resolution and a feature map at 1/2 resolution.

    `aux` (colour and type logits per pixel of the feature map) is trained with the mask so that the
    features carry what the linear probes need; the probes, not `aux`, classify at run time."""

    def __init__(self, widths: tuple[int, int, int, int] = (16, 24, 32, 48)) -> None:
        super().__init__()
        w0, w1, w2, w3 = widths
        self.widths = widths
        self.enc0 = _block(IN_CHANNELS, w0, 1)
        self.enc1 = _block(w0, w1, 2)
        self.enc2 = _block(w1, w2, 2)
        self.enc3 = _block(w2, w3, 2)
        self.dec2 = _block(w3 + w2, w2, 1)
        self.dec1 = _block(w2 + w1, w1, 1)
        self.dec0 = _block(w1 + w0, w0, 1)
        self.head = nn.Conv2d(w0, 1, 1)
        # auxiliary per-pixel heads used only in training, so that the features carry colour and type
        self.aux = nn.Conv2d(w1 + w2 + w3, 8 + 2, 1)

    @property
    def feature_dim(self) -> int:
        return self.widths[1] + self.widths[2] + self.widths[3]

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """x: N x 4 x H x W (H, W divisible by 8) -> (logits N x 1 x H x W, features N x C x H/2 x W/2)."""
        e0 = self.enc0(x)
        e1 = self.enc1(e0)
        e2 = self.enc2(e1)
        e3 = self.enc3(e2)
        d2 = self.dec2(torch.cat([F.interpolate(e3, size=e2.shape[-2:], mode="nearest"), e2], 1))
        d1 = self.dec1(torch.cat([F.interpolate(d2, size=e1.shape[-2:], mode="nearest"), e1], 1))
        d0 = self.dec0(torch.cat([F.interpolate(d1, size=e0.shape[-2:], mode="nearest"), e0], 1))
        size = e1.shape[-2:]
        feats = torch.cat([e1, F.interpolate(d2, size=size, mode="bilinear", align_corners=False),
                           F.interpolate(e3, size=size, mode="bilinear", align_corners=False)], 1)
        return self.head(d0), feats
