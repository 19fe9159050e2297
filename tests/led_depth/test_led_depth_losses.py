import math

import pytest
import torch

from led_depth.errors import LedDepthError
from led_depth.losses import DepthLoss, parse_loss_spec, sobel


def _pair(seed=0, shape=(1, 1, 5, 6)):
    g = torch.Generator().manual_seed(seed)
    gt = 5 + 90 * torch.rand(shape, generator=g, dtype=torch.float64)
    pred = 5 + 90 * torch.rand(shape, generator=g, dtype=torch.float64)
    return pred.requires_grad_(True), gt


@pytest.mark.parametrize("kw", [{}, {"depth": "l1"}, {"grad": "log_l1"}, {"grad": None, "normal": False},
                                {"depth": None, "grad": None}])
def test_gradcheck_float64(kw):
    pred, gt = _pair()
    loss = DepthLoss(**kw)
    assert torch.autograd.gradcheck(lambda p: loss(p, gt)["loss"], (pred,), eps=1e-6, atol=1e-5)


def test_gradcheck_with_mask():
    pred, gt = _pair(1)
    mask = torch.ones_like(gt, dtype=torch.bool)
    mask[..., :2, :] = False
    assert torch.autograd.gradcheck(lambda p: DepthLoss()(p, gt, mask)["loss"], (pred,), eps=1e-6, atol=1e-5)


def test_zero_when_equal_and_terms_switch_off():
    _, gt = _pair(2)
    out = DepthLoss()(gt.clone(), gt)
    assert float(out["loss"]) == pytest.approx(0.0, abs=1e-12)
    pred = gt * 1.5
    only_depth = DepthLoss(grad=None, normal=False)(pred, gt)
    assert float(only_depth["loss"]) == pytest.approx(math.log(1.5))   # mean |log d - log g|
    assert float(only_depth["grad"]) == 0.0 and float(only_depth["normal"]) == 0.0
    full = DepthLoss()(pred, gt)
    assert float(full["loss"]) == pytest.approx(float(full["depth"] + full["grad"] + full["normal"]))
    assert float(full["grad"]) > 0 and float(full["normal"]) > 0


def test_sobel_convention_and_normal_term_by_hand():
    # depth ramp along x with slope a (in depth/100 units): Sobel [[1,0,-1],[2,0,-2],[1,0,-1]] gives -8a inside
    a = 0.01
    x = torch.arange(8, dtype=torch.float64)
    ramp = (1 + a * x).expand(1, 1, 6, 8).clone()
    dx, dy = sobel(ramp)
    assert torch.allclose(dx[..., 1:-1, 1:-1], torch.full((4, 6), -8 * a, dtype=torch.float64))
    assert torch.allclose(dy, torch.zeros_like(dy))
    # normal loss vs a flat GT: n_d = (8a, 0, 1), n_g = (0, 0, 1) -> 1 - 1/sqrt(1 + 64a^2) (interior)
    flat = torch.ones_like(ramp)
    mask = torch.zeros_like(ramp, dtype=torch.bool)
    mask[..., 1:-1, 1:-1] = True    # the loss erodes it by one pixel: the border (replicate-padded) drops out
    out = DepthLoss(depth=None, grad=None, normal=True, scale=1.0)(ramp, flat, mask)
    assert float(out["normal"]) == pytest.approx(1 - 1 / math.sqrt(1 + 64 * a * a), rel=1e-9)
    out = DepthLoss(depth=None, grad="l1", normal=False, scale=1.0)(ramp, flat, mask)
    assert float(out["grad"]) == pytest.approx(8 * a)   # |dx| only; dy = 0


def test_mask_limits_depth_term():
    gt = torch.full((1, 1, 4, 4), 10.0)
    pred = gt.clone()
    pred[..., 0, :] = 1000.0
    mask = torch.ones_like(gt, dtype=torch.bool)
    mask[..., 0, :] = False
    assert float(DepthLoss(grad=None, normal=False)(pred, gt, mask)["loss"]) == 0.0
    assert float(DepthLoss(grad=None, normal=False)(pred, gt)["loss"]) > 0.0


def test_spec_parsing_and_errors():
    assert parse_loss_spec("depth=l1,grad=none,normal=0") == {"depth": "l1", "grad": None, "normal": False}
    with pytest.raises(LedDepthError):
        parse_loss_spec("depth=l2")
    with pytest.raises(LedDepthError):
        parse_loss_spec("depth=none,grad=none,normal=0")
    with pytest.raises(LedDepthError):
        parse_loss_spec("colour=1")
