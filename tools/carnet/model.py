"""CarNet: a small fully-convolutional network for car masks, with features for linear probes."""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

#: Input channels: RGB (0-1) and height above the ground (m / 3, clipped to [0, 1]; 0 for sky).
IN_CHANNELS = 4

#: How the car mask is decoded: "full" by a decoder back to full resolution (dec1, dec0); "light" by a small
#: head on the 1/2-resolution feature map, upsampled bilinearly and refined at full resolution with the first
#: encoder block's output (`LightMaskHead`; the network has half the multiply-adds).
MASK_HEADS = ("full", "light")


def _block(cin: int, cout: int, stride: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True),
                         nn.Conv2d(cout, cout, 3, 1, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


#: The conv-BN-ReLU blocks of every CarNet (the encoder and the feature decoder), and those only the full mask
#: decoder adds (`CarNet.blocks`: what the run-time form folds).
FEATURE_BLOCKS = ("enc0", "enc1", "enc2", "enc3", "dec2")
FULL_MASK_BLOCKS = ("dec1", "dec0")
#: The modules a "light" network shares with a "full" one of the same widths (the feature blocks and the
#: auxiliary heads): what `neusis train perception --backbone` copies and freezes.
SHARED = (*FEATURE_BLOCKS, "aux")


class LightMaskHead(nn.Module):
    """Car logits from the 1/2-resolution features (a 1x1 and two 3x3 convolutions), upsampled bilinearly,
    joined with the full-resolution features of the first encoder block and mixed by a 1x1 and a 3x3 convolution."""

    def __init__(self, features: int, w0: int) -> None:
        super().__init__()
        self.low = nn.Sequential(nn.Conv2d(features, 32, 1), nn.ReLU(inplace=True),
                                 nn.Conv2d(32, 24, 3, 1, 1), nn.ReLU(inplace=True),
                                 nn.Conv2d(24, w0, 3, 1, 1), nn.ReLU(inplace=True))
        self.high = nn.Sequential(nn.Conv2d(2 * w0, 16, 1), nn.ReLU(inplace=True), nn.Conv2d(16, 1, 3, 1, 1))

    def forward(self, feats: torch.Tensor, e0: torch.Tensor) -> torch.Tensor:
        low = F.interpolate(self.low(feats), size=e0.shape[-2:], mode="bilinear", align_corners=False)
        return self.high(torch.cat([low, e0], 1))


class CarNet(nn.Module):
    """Encoder-decoder: per-pixel car logits at full resolution and a feature map at 1/2 resolution.

    `aux` (colour and type logits per pixel of the feature map) is trained with the mask so that the
    features carry what the linear probes need; the probes, not `aux`, classify at run time. The features
    (`e1`, `d2`, `e3`) do not depend on the mask head, so both heads give the same features."""

    def __init__(self, widths: tuple[int, int, int, int] = (16, 24, 32, 48), mask_head: str = "full") -> None:
        super().__init__()
        if mask_head not in MASK_HEADS:
            raise ValueError(f"mask_head must be one of {', '.join(MASK_HEADS)}, got {mask_head!r}")
        w0, w1, w2, w3 = widths
        self.widths = widths
        self.mask_head = mask_head
        self.enc0 = _block(IN_CHANNELS, w0, 1)
        self.enc1 = _block(w0, w1, 2)
        self.enc2 = _block(w1, w2, 2)
        self.enc3 = _block(w2, w3, 2)
        self.dec2 = _block(w3 + w2, w2, 1)
        if mask_head == "full":
            self.dec1 = _block(w2 + w1, w1, 1)
            self.dec0 = _block(w1 + w0, w0, 1)
            self.head = nn.Conv2d(w0, 1, 1)
        else:
            self.head = LightMaskHead(w1 + w2 + w3, w0)
        # auxiliary per-pixel heads used only in training, so that the features carry colour and type
        self.aux = nn.Conv2d(w1 + w2 + w3, 8 + 2, 1)

    @property
    def blocks(self) -> tuple[str, ...]:
        """Names of this network's conv-BN-ReLU blocks."""
        return FEATURE_BLOCKS + (FULL_MASK_BLOCKS if self.mask_head == "full" else ())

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
        size = e1.shape[-2:]
        feats = torch.cat([e1, F.interpolate(d2, size=size, mode="bilinear", align_corners=False),
                           F.interpolate(e3, size=size, mode="bilinear", align_corners=False)], 1)
        if self.mask_head == "light":
            return self.head(feats, e0), feats
        d1 = self.dec1(torch.cat([F.interpolate(d2, size=e1.shape[-2:], mode="nearest"), e1], 1))
        d0 = self.dec0(torch.cat([F.interpolate(d1, size=e0.shape[-2:], mode="nearest"), e0], 1))
        return self.head(d0), feats
