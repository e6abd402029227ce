"""Small functional layer helpers shared by the torch networks (denoiser, simulator net).

They call the functional forms on a module's own parameters, skipping the module-call overhead that
dominates on the tiny tensors of a rollout.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

__all__ = ["Affine", "affine", "fourier", "heads", "linear", "merge", "mlp", "norm"]


def heads(x: torch.Tensor, n_heads: int) -> torch.Tensor:
    """(B, N, d) -> (B, heads, N, d / heads)."""
    b, n, d = x.shape
    return x.view(b, n, n_heads, d // n_heads).transpose(1, 2)


def merge(x: torch.Tensor) -> torch.Tensor:
    """(B, heads, N, d / heads) -> (B, N, d)."""
    b, h, n, e = x.shape
    return x.transpose(1, 2).reshape(b, n, h * e)


Affine = tuple[torch.Tensor, torch.Tensor]
"""(weight, bias) of a linear or layer-norm layer, bound as plain tensors."""


def affine(m: nn.Module) -> Affine:
    return m.weight, m.bias  # type: ignore[return-value]


def linear(m: nn.Module, x: torch.Tensor) -> torch.Tensor:
    """``m(x)`` for an ``nn.Linear`` without the module-call overhead (tiny tensors)."""
    return F.linear(x, m.weight, m.bias)  # type: ignore[arg-type]


def mlp(m: nn.Module, x: torch.Tensor) -> torch.Tensor:
    """``m(x)`` for an ``nn.Sequential(Linear, GELU, Linear)``."""
    return linear(m[2], F.gelu(linear(m[0], x)))  # type: ignore[index]


def norm(m: nn.LayerNorm, x: torch.Tensor) -> torch.Tensor:
    """``m(x)`` without the module-call overhead."""
    return F.layer_norm(x, m.normalized_shape, m.weight, m.bias, m.eps)


def fourier(x: torch.Tensor, freqs: torch.Tensor) -> torch.Tensor:
    """(..., D) -> (..., D (1 + 2 n)): x, then sin and cos of x times each of the n frequencies."""
    if freqs.numel() == 0:
        return x
    a = x[..., None] * freqs
    return torch.cat([x, a.sin().flatten(-2), a.cos().flatten(-2)], dim=-1)
