"""Small functional layer helpers shared by the torch networks (denoiser, simulator net).

They call the functional forms on a module's own parameters, skipping the module-call overhead that
dominates on the tiny tensors of a rollout.
"""

from __future__ import annotations

import functools
import math

import torch
import torch.nn.functional as F
from torch import nn

from crowdes.errors import ValidationError

__all__ = [
    "Affine", "affine", "fourier", "grid_features", "heads", "linear", "merge", "mlp", "norm", "sample_noise",
    "timestep_embedding",
]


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


def timestep_embedding(t: torch.Tensor, dim: int, *, max_period: float = 1000.0) -> torch.Tensor:
    """Sinusoidal embedding of (B,) timesteps -> (B, dim)."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, dtype=torch.float32, device=t.device) / half)
    args = t.to(torch.float32)[:, None] * freqs[None]
    emb = torch.cat([torch.cos(args), torch.sin(args)], dim=-1)
    if dim % 2:
        emb = F.pad(emb, (0, 1))
    return emb


@functools.lru_cache(maxsize=8)
def grid_features(h: int, w: int, n_freq: int, device: torch.device) -> torch.Tensor:
    """(h*w, 4*n_freq) sin/cos features of the normalised cell centres (constant: cached)."""
    # a normal tensor even if first asked for under inference_mode: training may reuse the cache
    with torch.inference_mode(False), torch.no_grad():
        ys = (torch.arange(h, dtype=torch.float32, device=device) + 0.5) / h
        xs = (torch.arange(w, dtype=torch.float32, device=device) + 0.5) / w
        gy, gx = torch.meshgrid(ys, xs, indexing="ij")
        pts = torch.stack([gx.reshape(-1), gy.reshape(-1)], dim=-1)
        f = (2.0 ** torch.arange(n_freq, dtype=torch.float32, device=device)) * math.pi
        a = pts[..., None] * f
        return torch.cat([a.sin(), a.cos()], dim=-1).reshape(h * w, -1)


def sample_noise(
    global_cond: torch.Tensor, mask: torch.Tensor, num_samples: int, dim: int, generator: torch.Generator | None,
    device: torch.device,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The samplers' common start: each condition repeated ``num_samples`` times and N(0, I) noise.

    Args:
        global_cond: (B, G) scene-level scalars.
        mask: (B, N) bool, True for real agents.
        num_samples: Samples per condition (>= 1).
        dim: Agent vector size D.
        generator: CPU generator of the noise (drawn on the CPU, then moved: same numbers on any device).
        device: Device of the result.

    Returns:
        ``(global_cond, mask, x)``: (B * k, G), (B * k, N) and (B * k, N, D) noise, zero at padded rows.
    """
    k = int(num_samples)
    if k < 1:
        raise ValidationError(f"num_samples must be >= 1, got {num_samples!r}")
    if k > 1:
        global_cond = global_cond.repeat_interleave(k, dim=0)
        mask = mask.repeat_interleave(k, dim=0)
    b, n = mask.shape
    x = torch.randn((b, n, dim), generator=generator, dtype=torch.float32, device="cpu").to(device)
    if not bool(mask.all()):
        x = x * mask.to(x.dtype).unsqueeze(-1)
    return global_cond, mask, x
