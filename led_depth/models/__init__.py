"""Model registry: ``build_model(name, max_depth=..., **kw)``; add one with ``@register("name")``.

Every model maps a (B, 3, H, W) image in [0, 1] to a (B, 1, H, W) depth in (0, max_depth), and takes
``in_channels`` for inputs with more channels (``make_model``: the image plus position channels).
"""
from __future__ import annotations

from typing import Callable

import torch.nn as nn

from ..errors import LedDepthError

_REGISTRY: dict[str, Callable[..., nn.Module]] = {}
_DOC: dict[str, str] = {}


def register(name: str, doc: str = ""):
    def deco(fn):
        _REGISTRY[name] = fn
        _DOC[name] = doc or (fn.__doc__ or "").strip().splitlines()[0]
        return fn
    return deco


def available() -> dict[str, str]:
    return dict(_DOC)


def build_model(name: str, **kwargs) -> nn.Module:
    if name not in _REGISTRY:
        raise LedDepthError(f"unknown model {name!r}; choose from {', '.join(sorted(_REGISTRY))}")
    try:
        return _REGISTRY[name](**kwargs)
    except TypeError as exc:
        raise LedDepthError(f"model {name!r}: {exc}") from None


def make_model(name: str, extra_channels=(), reference=None, **kwargs) -> nn.Module:
    """``build_model``, with the position channels of :mod:`.position` appended to its input
    (``reference``: the pattern's reference image, for the ``reference`` channel)."""
    from .position import WithExtraChannels, channel_count

    k = channel_count(extra_channels)
    if not k:
        return build_model(name, **kwargs)
    return WithExtraChannels(build_model(name, in_channels=3 + k, **kwargs), extra_channels, reference)


def n_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


from . import unet, encoders  # noqa: E402,F401  (register the built-in models)
