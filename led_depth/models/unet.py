"""The paper's encoder-decoder: a plain U-Net with a sigmoid x max-depth head.

DoubleConv = 2 x (3x3 conv, BatchNorm, ReLU); channels 64-128-256-512-1024 with four max-pool
downs; ConvTranspose2d ups concatenated with the skips; 1x1 head. 31.04 M parameters.
"""
from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from . import register


class DoubleConv(nn.Sequential):
    def __init__(self, cin: int, cout: int):
        super().__init__(nn.Conv2d(cin, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True),
                         nn.Conv2d(cout, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class Down(nn.Sequential):
    def __init__(self, cin: int, cout: int):
        super().__init__(nn.MaxPool2d(2), DoubleConv(cin, cout))


class Up(nn.Module):
    def __init__(self, cin: int, cout: int):
        super().__init__()
        self.up = nn.ConvTranspose2d(cin, cin // 2, 2, stride=2)
        self.conv = DoubleConv(cin, cout)

    def forward(self, x, skip):
        x = self.up(x)
        dy, dx = skip.shape[-2] - x.shape[-2], skip.shape[-1] - x.shape[-1]
        if dy or dx:  # sizes not divisible by 2**depth
            x = F.pad(x, [dx // 2, dx - dx // 2, dy // 2, dy - dy // 2])
        return self.conv(torch.cat([skip, x], 1))


class UNet(nn.Module):
    def __init__(self, in_channels: int = 3, base: int = 64, levels: int = 4, max_depth: float = 100.0):
        super().__init__()
        ch = [base * 2 ** i for i in range(levels + 1)]
        self.max_depth = float(max_depth)
        self.inc = DoubleConv(in_channels, ch[0])
        self.downs = nn.ModuleList(Down(ch[i], ch[i + 1]) for i in range(levels))
        self.ups = nn.ModuleList(Up(ch[i + 1], ch[i]) for i in reversed(range(levels)))
        self.head = nn.Conv2d(ch[0], 1, 1)

    def forward(self, x):
        skips = [self.inc(x)]
        for down in self.downs:
            skips.append(down(skips[-1]))
        x = skips.pop()
        for up in self.ups:
            x = up(x, skips.pop())
        return torch.sigmoid(self.head(x)) * self.max_depth


@register("unet", "the paper's U-Net, 64-1024 channels, 31.0 M parameters")
def unet(max_depth: float = 100.0, base: int = 64, levels: int = 4, in_channels: int = 3):
    return UNet(in_channels, base=base, levels=levels, max_depth=max_depth)


@register("unet_small", "CPU preset: same U-Net, 16-256 channels, 1.9 M parameters")
def unet_small(max_depth: float = 100.0, in_channels: int = 3):
    return UNet(in_channels, base=16, levels=4, max_depth=max_depth)


@register("unet_tiny", "test preset: 8-64 channels, 3 levels, 0.12 M parameters")
def unet_tiny(max_depth: float = 100.0, in_channels: int = 3):
    return UNet(in_channels, base=8, levels=3, max_depth=max_depth)
