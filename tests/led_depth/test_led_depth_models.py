import importlib.util

import pytest
import torch

from led_depth.errors import LedDepthError
from led_depth.models import available, build_model, make_model, n_parameters


def test_paper_unet_size():
    m = build_model("unet")
    assert n_parameters(m) == 31_037_633          # ~31 M as in the paper / official code
    convs = [c.out_channels for c in m.modules() if isinstance(c, torch.nn.Conv2d) and c.kernel_size == (3, 3)]
    assert max(convs) == 1024 and convs[:2] == [64, 64]


@pytest.mark.parametrize("name", ["unet_small", "unet_tiny"])
def test_output_range_and_odd_sizes(name):
    torch.manual_seed(0)
    m = build_model(name, max_depth=80.0).eval()
    with torch.no_grad():
        y = m(torch.rand(2, 3, 30, 44))
    assert y.shape == (2, 1, 30, 44)
    assert float(y.min()) > 0.0 and float(y.max()) < 80.0


def test_registry():
    assert {"unet", "unet_small", "unet_tiny", "timm_unet", "smp_unet"} <= set(available())
    with pytest.raises(LedDepthError, match="unknown model"):
        build_model("resnet9000")
    with pytest.raises(LedDepthError):
        build_model("unet_tiny", colour=3)


@pytest.mark.parametrize("name,module", [("timm_unet", "timm"), ("smp_unet", "segmentation_models_pytorch")])
def test_optional_encoders(name, module):
    if importlib.util.find_spec(module) is None:
        with pytest.raises(LedDepthError, match="optional package"):
            build_model(name)
        pytest.skip(f"{module} not installed (checked the clear error instead)")
    m = build_model(name).eval()
    with torch.no_grad():
        y = m(torch.rand(1, 3, 64, 64))
    assert y.shape == (1, 1, 64, 64) and 0 < float(y.min()) and float(y.max()) < 100


def test_encoder_wiring_with_stand_in_packages(monkeypatch):
    """The timm / smp adapters, checked against minimal stand-ins (no weights ever requested)."""
    import sys
    import types

    import torch.nn as nn

    class Feats(nn.Module):
        chans = [8, 16, 24, 32, 40]

        def __init__(self, in_chans):
            super().__init__()
            self.convs = nn.ModuleList(nn.Conv2d(c0, c1, 3, stride=2, padding=1)
                                       for c0, c1 in zip([in_chans, *self.chans[:-1]], self.chans))
            self.feature_info = types.SimpleNamespace(channels=lambda: list(self.chans))

        def forward(self, x):
            out = []
            for c in self.convs:
                x = c(x)
                out.append(x)
            return out

    calls = {}
    timm = types.ModuleType("timm")

    def create_model(name, pretrained, features_only, in_chans):
        calls["timm"] = (name, pretrained, features_only, in_chans)
        return Feats(in_chans)
    timm.create_model = create_model
    smp = types.ModuleType("segmentation_models_pytorch")

    def Unet(encoder_name, encoder_weights, in_channels, classes):
        calls["smp"] = (encoder_name, encoder_weights, in_channels, classes)
        return nn.Conv2d(in_channels, classes, 1)
    smp.Unet = Unet
    monkeypatch.setitem(sys.modules, "timm", timm)
    monkeypatch.setitem(sys.modules, "segmentation_models_pytorch", smp)
    x = torch.rand(1, 3, 64, 96)
    with torch.no_grad():
        y = build_model("timm_unet", encoder="fake", max_depth=50.0).eval()(x)
        z = build_model("smp_unet", encoder="resnet18").eval()(x)
    assert calls["timm"] == ("fake", False, True, 3) and calls["smp"] == ("resnet18", None, 3, 1)
    assert y.shape == z.shape == (1, 1, 64, 96)
    assert 0 < float(y.min()) and float(y.max()) < 50.0
    # with position channels both builders take 5 input channels
    with torch.no_grad():
        y5 = make_model("timm_unet", ["xy"], encoder="fake").eval()(x)
        make_model("smp_unet", ["xy"], encoder="resnet18")
    assert calls["timm"][3] == 5 and calls["smp"][2] == 5 and y5.shape == (1, 1, 64, 96)


def test_xy_channels_are_pixel_coordinates_and_reach_the_network():
    """The two appended channels are x then y, -1 at the first pixel and +1 at the last; the wrapped
    U-Net's first convolution takes 5 channels; no extra channel builds the plain model."""
    from led_depth.models.position import coordinates
    c = coordinates(2, 3, 5, "cpu", torch.float32)
    assert c.shape == (2, 2, 3, 5)
    assert torch.equal(c[0, 0, 0], torch.tensor([-1.0, -0.5, 0.0, 0.5, 1.0]))
    assert torch.equal(c[1, 1, :, 4], torch.tensor([-1.0, 0.0, 1.0]))
    m = make_model("unet_tiny", ["xy"])
    assert m.net.inc[0].weight.shape[1] == 5
    seen = {}
    m.net.inc.register_forward_hook(lambda mod, inp, out: seen.update(x=inp[0]))   # None: output unchanged
    x = torch.rand(1, 3, 16, 24)
    with torch.no_grad():
        assert m(x).shape == (1, 1, 16, 24)
    assert torch.equal(seen["x"][:, :3], x) and torch.equal(seen["x"][0, 3:], coordinates(1, 16, 24, "cpu", torch.float32)[0])
    plain = make_model("unet_tiny", [])
    assert type(plain).__name__ == "UNet" and plain.inc[0].weight.shape[1] == 3
    with pytest.raises(LedDepthError, match="extra channels must be distinct names of xy"):
        make_model("unet_tiny", ["xy", "xy"])
