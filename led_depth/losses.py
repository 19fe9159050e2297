"""The paper's training objective, on depth / 100 (supplementary, Learning Objectives):

  L = L_depth + w_grad * L_grad + w_normal * L_normal          (w_grad = w_normal = 1)
  L_depth  = mean |log d - log g|                     ("log_l1"; or "l1": mean |d - g|)
  L_grad   = mean |Sx d - Sx g| + mean |Sy d - Sy g|  ("l1"; or "log_l1": log(1 + |.|))
  L_normal = mean |1 - cos(n_d, n_g)|,  n = (-Sx, -Sy, 1)

Sx, Sy are 3x3 Sobel filters. Each term can be switched off (the loss ablation). Pure torch,
so it runs on CPU and GPU alike (the official one was CUDA-only). With a validity ``mask``,
the means run over valid pixels (Sobel terms over pixels whose 3x3 window is valid).
"""
from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from .errors import LedDepthError

_SOBEL_X = torch.tensor([[1.0, 0.0, -1.0], [2.0, 0.0, -2.0], [1.0, 0.0, -1.0]])


def sobel(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(dx, dy) of a (B, 1, H, W) map, same size (replicate padding)."""
    k = torch.stack([_SOBEL_X, _SOBEL_X.t()])[:, None].to(x)
    g = F.conv2d(F.pad(x, (1, 1, 1, 1), mode="replicate"), k)
    return g[:, :1], g[:, 1:]


def _mean(x: torch.Tensor, m: torch.Tensor | None) -> torch.Tensor:
    if m is None:
        return x.mean()
    m = m.to(x.dtype).expand_as(x)
    return (x * m).sum() / m.sum().clamp(min=1.0)


class DepthLoss(nn.Module):
    def __init__(self, depth: str | None = "log_l1", grad: str | None = "l1", normal: bool = True,
                 w_grad: float = 1.0, w_normal: float = 1.0, scale: float = 100.0, eps: float = 1e-6):
        super().__init__()
        if depth not in ("log_l1", "l1", None) or grad not in ("l1", "log_l1", None):
            raise LedDepthError(f"loss terms: depth in log_l1/l1/none, grad in l1/log_l1/none (got {depth}, {grad})")
        if depth is None and grad is None and not normal:
            raise LedDepthError("the loss needs at least one term")
        self.depth, self.grad, self.normal = depth, grad, normal
        self.w_grad, self.w_normal, self.scale, self.eps = w_grad, w_normal, scale, eps

    def forward(self, pred: torch.Tensor, gt: torch.Tensor, mask: torch.Tensor | None = None) -> dict:
        """Returns {'loss', 'depth', 'grad', 'normal'} (unused terms are 0)."""
        d, g = pred / self.scale, gt / self.scale
        zero = d.new_zeros(())
        out = {"depth": zero, "grad": zero, "normal": zero}
        if self.depth == "log_l1":
            out["depth"] = _mean((torch.log(d.clamp(min=self.eps)) - torch.log(g.clamp(min=self.eps))).abs(), mask)
        elif self.depth == "l1":
            out["depth"] = _mean((d - g).abs(), mask)
        if self.grad or self.normal:
            m3 = None if mask is None else -F.max_pool2d(-mask.to(d.dtype), 3, 1, 1)  # eroded mask
            dx, dy = sobel(d)
            gx, gy = sobel(g)
            if self.grad == "l1":
                out["grad"] = _mean((dx - gx).abs(), m3) + _mean((dy - gy).abs(), m3)
            elif self.grad == "log_l1":
                out["grad"] = _mean(torch.log1p((dx - gx).abs()), m3) + _mean(torch.log1p((dy - gy).abs()), m3)
            if self.normal:
                one = torch.ones_like(dx)
                nd, ng = torch.cat([-dx, -dy, one], 1), torch.cat([-gx, -gy, one], 1)
                cos = F.cosine_similarity(nd, ng, dim=1, eps=1e-8)[:, None]
                out["normal"] = _mean((1.0 - cos).abs(), m3)
        out["loss"] = out["depth"] + self.w_grad * out["grad"] + self.w_normal * out["normal"]
        return out


def parse_loss_spec(text: str) -> dict:
    """'depth=log_l1,grad=l1,normal=1' -> DepthLoss kwargs ('none' switches a term off)."""
    kw = {}
    for part in filter(None, (p.strip() for p in text.split(","))):
        key, _, val = part.partition("=")
        key, val = key.strip(), val.strip().lower()
        if key in ("depth", "grad"):
            kw[key] = None if val in ("none", "off", "0", "") else val
        elif key == "normal":
            kw[key] = val not in ("none", "off", "0", "false", "")
        elif key in ("w_grad", "w_normal"):
            try:
                kw[key] = float(val)
            except ValueError:
                raise LedDepthError(f"loss weight {key} must be a number, not {val!r}") from None
        else:
            raise LedDepthError(f"unknown loss option {key!r} (depth, grad, normal, w_grad, w_normal)")
    DepthLoss(**kw)  # validate
    return kw
