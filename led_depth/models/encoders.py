"""U-Nets on third-party encoders (no pretrained weights; optional dependencies).

``smp_unet``: segmentation-models-pytorch ``Unet(encoder_name, encoder_weights=None)``.
``timm_unet``: a timm ``features_only`` backbone with a light U-Net decoder.
Both end in sigmoid x max_depth like the paper's model.
"""
from __future__ import annotations

import importlib

import torch
import torch.nn as nn
import torch.nn.functional as F

from ..errors import LedDepthError
from . import register
from .unet import DoubleConv


def _require(module: str, pip_name: str):
    try:
        return importlib.import_module(module)
    except ImportError:
        raise LedDepthError(f"this model needs the optional package {pip_name!r} "
                            f"(pip install {pip_name})") from None


class _SigmoidDepth(nn.Module):
    def __init__(self, net: nn.Module, max_depth: float):
        super().__init__()
        self.net, self.max_depth = net, float(max_depth)

    def forward(self, x):
        return torch.sigmoid(self.net(x)) * self.max_depth


@register("smp_unet", "segmentation-models-pytorch Unet on any of its encoders (encoder=resnet34)")
def smp_unet(max_depth: float = 100.0, encoder: str = "resnet34", in_channels: int = 3):
    smp = _require("segmentation_models_pytorch", "segmentation-models-pytorch")
    net = smp.Unet(encoder_name=encoder, encoder_weights=None, in_channels=in_channels, classes=1)
    return _SigmoidDepth(net, max_depth)


class TimmUNet(nn.Module):
    def __init__(self, encoder: str, max_depth: float, decoder_base: int = 32, in_channels: int = 3):
        super().__init__()
        timm = _require("timm", "timm")
        self.encoder = timm.create_model(encoder, pretrained=False, features_only=True, in_chans=in_channels)
        chs = self.encoder.feature_info.channels()
        self.max_depth = float(max_depth)
        self.blocks = nn.ModuleList()
        cin = chs[-1]
        for skip in reversed(chs[:-1]):
            cout = max(decoder_base, skip)
            self.blocks.append(DoubleConv(cin + skip, cout))
            cin = cout
        self.head = nn.Conv2d(cin, 1, 1)

    def forward(self, x):
        feats = self.encoder(x)
        y = feats[-1]
        for block, skip in zip(self.blocks, reversed(feats[:-1])):
            y = F.interpolate(y, size=skip.shape[-2:], mode="bilinear", align_corners=False)
            y = block(torch.cat([y, skip], 1))
        y = F.interpolate(self.head(y), size=x.shape[-2:], mode="bilinear", align_corners=False)
        return torch.sigmoid(y) * self.max_depth


@register("timm_unet", "U-Net decoder on a timm encoder, random init (encoder=resnet18)")
def timm_unet(max_depth: float = 100.0, encoder: str = "resnet18", in_channels: int = 3):
    return TimmUNet(encoder, max_depth, in_channels=in_channels)
