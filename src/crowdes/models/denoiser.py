"""The emitter's denoising network: a transformer over the agents of one window.

Each agent is a D = 7 vector (type, appearance time in the window, pace, start
x, y, end x, y; z-scored). Per block the agents

1. attend to each other (self-attention with a key-padding mask, so groups can
   be generated jointly and padded slots can never influence real agents),
2. attend to tokens of the encoded condition maps C_e = {M_S, M_A, M_P, M_D}
   (a small CNN turns the (C, R, R) maps into (R/4)^2 tokens with 2-D position
   features), and
3. go through an MLP modulated (scale/shift) by the timestep embedding and the
   scene-level scalars (scene size in metres, set size, current population).

The condition tokens are computed once per window (:meth:`AgentDenoiser.encode_condition`)
and reused for every diffusion step, which keeps sampling cheap.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
import torch.nn.functional as F
from pydantic import BaseModel, ConfigDict, Field
from torch import nn

__all__ = ["AgentDenoiser", "ConditionEncoding", "DenoiserConfig", "timestep_embedding"]


class DenoiserConfig(BaseModel):
    """Architecture of :class:`AgentDenoiser` (stored in ``config.json``).

    Attributes:
        agent_dim: D, numbers per agent.
        cond_channels: C, channels of the condition maps.
        global_dim: G, scene-level scalars.
        d_model: Token width.
        n_heads: Attention heads.
        n_layers: Transformer blocks.
        ff_mult: MLP width multiplier.
        n_fourier: Fourier frequencies per input number (spatial precision).
        num_train_timesteps: M (for the timestep embedding's scale).
        position_pairs: Indices of the (u, v) pairs (start, end) in the agent
            vector; the network looks up the condition maps and features at
            these (de-normalised, noisy) positions.
        local_features: Whether to use that local look-up.
        start_anchor: Whether each agent also gets a start *proposal* (2
            z-scored numbers, e.g. a point drawn from the appearance map
            M_A) as input. The network still generates the start (trained
            with the true start jittered by the label blur as the proposal,
            it learns to refine it and to generate the rest -- end, pace,
            time -- given it); it lets the start marginal follow the M_A of
            an unseen scene instead of the training layouts.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    agent_dim: int = Field(default=7, ge=1)
    cond_channels: int = Field(default=12, ge=1)
    global_dim: int = Field(default=4, ge=0)
    d_model: int = Field(default=64, ge=8)
    n_heads: int = Field(default=4, ge=1)
    n_layers: int = Field(default=3, ge=1)
    ff_mult: int = Field(default=2, ge=1)
    n_fourier: int = Field(default=4, ge=0)
    num_train_timesteps: int = Field(default=50, ge=2)
    position_pairs: tuple[tuple[int, int], ...] = ((3, 4), (5, 6))
    local_features: bool = True
    start_anchor: bool = False


class ConditionEncoding(NamedTuple):
    """The encoded condition C_e of a batch (computed once per window).

    Attributes:
        tokens: (B, T, d_model) map tokens for cross-attention.
        features: (B, d_model, R/4, R/4) the CNN feature map (local look-up).
        maps: (B, C, R, R) the raw condition maps (local look-up).
        kv: Optional per-block cross-attention keys and values, each
            (B, heads, T, d_model / heads), precomputed by
            :meth:`AgentDenoiser.cache_condition` so that the sampling loop
            does not project the same tokens again at every diffusion step.
    """

    tokens: torch.Tensor
    features: torch.Tensor
    maps: torch.Tensor
    kv: tuple[tuple[torch.Tensor, torch.Tensor], ...] | None = None


def timestep_embedding(t: torch.Tensor, dim: int, *, max_period: float = 1000.0) -> torch.Tensor:
    """Sinusoidal embedding of (B,) timesteps -> (B, dim)."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, dtype=torch.float32, device=t.device) / half)
    args = t.to(torch.float32)[:, None] * freqs[None]
    emb = torch.cat([torch.cos(args), torch.sin(args)], dim=-1)
    if dim % 2:
        emb = F.pad(emb, (0, 1))
    return emb


def _grid_features(h: int, w: int, n_freq: int, device: torch.device) -> torch.Tensor:
    """(h*w, 4*n_freq) sin/cos features of the normalised cell centres."""
    ys = (torch.arange(h, dtype=torch.float32, device=device) + 0.5) / h
    xs = (torch.arange(w, dtype=torch.float32, device=device) + 0.5) / w
    gy, gx = torch.meshgrid(ys, xs, indexing="ij")
    pts = torch.stack([gx.reshape(-1), gy.reshape(-1)], dim=-1)
    f = (2.0 ** torch.arange(n_freq, dtype=torch.float32, device=device)) * math.pi
    a = pts[..., None] * f
    return torch.cat([a.sin(), a.cos()], dim=-1).reshape(h * w, -1)


def _heads(x: torch.Tensor, n_heads: int) -> torch.Tensor:
    """(B, N, d) -> (B, heads, N, d / heads)."""
    b, n, d = x.shape
    return x.view(b, n, n_heads, d // n_heads).transpose(1, 2)


def _merge(x: torch.Tensor) -> torch.Tensor:
    """(B, heads, N, d / heads) -> (B, N, d)."""
    b, h, n, e = x.shape
    return x.transpose(1, 2).reshape(b, n, h * e)


class _Block(nn.Module):
    """One transformer block. The attention layers keep ``nn.MultiheadAttention``'s
    parameters (and state-dict names) but are evaluated with
    ``F.scaled_dot_product_attention`` directly (same maths, batch-first, no
    dropout), which lets the cross-attention keys/values be cached per window."""

    def __init__(self, d: int, heads: int, ff_mult: int) -> None:
        super().__init__()
        self.n_heads = heads
        self.n1 = nn.LayerNorm(d)
        self.self_attn = nn.MultiheadAttention(d, heads, batch_first=True)
        self.n2 = nn.LayerNorm(d)
        self.cross_attn = nn.MultiheadAttention(d, heads, batch_first=True)
        self.n3 = nn.LayerNorm(d, elementwise_affine=False)
        self.mod = nn.Linear(d, 2 * d)
        self.ff = nn.Sequential(nn.Linear(d, ff_mult * d), nn.GELU(), nn.Linear(ff_mult * d, d))

    def cross_kv(self, tokens: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Keys and values (B, heads, T, d / heads) of the condition tokens."""
        d = tokens.shape[-1]
        a = self.cross_attn
        w, b = a.in_proj_weight, a.in_proj_bias
        assert w is not None and b is not None
        k, v = F.linear(tokens, w[d:], b[d:]).chunk(2, dim=-1)
        return _heads(k, self.n_heads), _heads(v, self.n_heads)

    def forward(
        self, h: torch.Tensor, keep: torch.Tensor, tokens: torch.Tensor, c: torch.Tensor,
        kv: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """``keep``: (B, 1, 1, N) bool, True = a key that may be attended to (a real agent)."""
        d = h.shape[-1]
        sa = self.self_attn
        assert sa.in_proj_weight is not None and sa.in_proj_bias is not None
        q, k, v = F.linear(self.n1(h), sa.in_proj_weight, sa.in_proj_bias).chunk(3, dim=-1)
        nh = self.n_heads
        att = F.scaled_dot_product_attention(_heads(q, nh), _heads(k, nh), _heads(v, nh), attn_mask=keep)
        h = h + sa.out_proj(_merge(att))
        ca = self.cross_attn
        assert ca.in_proj_weight is not None and ca.in_proj_bias is not None
        ck, cv = kv if kv is not None else self.cross_kv(tokens)
        cq = F.linear(self.n2(h), ca.in_proj_weight[:d], ca.in_proj_bias[:d])
        h = h + ca.out_proj(_merge(F.scaled_dot_product_attention(_heads(cq, nh), ck, cv)))
        scale, shift = self.mod(c).unsqueeze(1).chunk(2, dim=-1)
        return h + self.ff(self.n3(h) * (1.0 + scale) + shift)


class AgentDenoiser(nn.Module):
    """Noise-prediction network eps(x_t, t, mask, C_e, g).

    Args:
        config: Architecture.

    Example:
        >>> net = AgentDenoiser(DenoiserConfig(d_model=16, n_layers=1))
        >>> cond = net.encode_condition(torch.zeros(2, 12, 32, 32))
        >>> eps = net(torch.zeros(2, 5, 7), torch.tensor([3, 7]), torch.ones(2, 5, dtype=torch.bool),
        ...           cond, torch.zeros(2, 4))
        >>> tuple(eps.shape)
        (2, 5, 7)
    """

    pos_mean: torch.Tensor
    pos_std: torch.Tensor
    local_proj: nn.Module | None
    anchor_proj: nn.Module | None

    def __init__(self, config: DenoiserConfig | None = None) -> None:
        super().__init__()
        cfg = config or DenoiserConfig()
        self.config = cfg
        d = cfg.d_model
        self.map_encoder = nn.Sequential(
            nn.Conv2d(cfg.cond_channels, 32, 3, stride=2, padding=1), nn.GELU(),
            nn.Conv2d(32, d, 3, stride=2, padding=1), nn.GELU(),
            nn.Conv2d(d, d, 3, padding=1),
        )
        self.token_pos = nn.Linear(16, d)  # 4 frequencies x (sin, cos) x (x, y)
        self.token_norm = nn.LayerNorm(d)
        in_feats = cfg.agent_dim * (1 + 2 * cfg.n_fourier)
        self.in_proj = nn.Sequential(nn.Linear(in_feats, d), nn.GELU(), nn.Linear(d, d))
        n_pairs = len(cfg.position_pairs)
        if cfg.local_features and n_pairs:
            self.local_proj = nn.Sequential(
                nn.Linear(n_pairs * (d + cfg.cond_channels), d), nn.GELU(), nn.Linear(d, d)
            )
        else:
            self.local_proj = None
        self.anchor_proj = None
        if cfg.start_anchor:
            self.anchor_proj = nn.Sequential(nn.Linear(2 * (1 + 2 * cfg.n_fourier), d), nn.GELU(), nn.Linear(d, d))
        # z-score statistics of the position numbers (set by the trainer, saved with the weights)
        self.register_buffer("pos_mean", torch.full((max(2 * n_pairs, 1),), 0.5))
        self.register_buffer("pos_std", torch.full((max(2 * n_pairs, 1),), 0.35))
        self.cond_mlp = nn.Sequential(nn.Linear(d + cfg.global_dim, d), nn.GELU(), nn.Linear(d, d))
        self.blocks = nn.ModuleList(_Block(d, cfg.n_heads, cfg.ff_mult) for _ in range(cfg.n_layers))
        self.out_norm = nn.LayerNorm(d)
        self.out = nn.Linear(d, cfg.agent_dim)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)

    def set_position_stats(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        """Store the z-score statistics of the position numbers (``position_pairs`` order)."""
        with torch.no_grad():
            self.pos_mean.copy_(torch.as_tensor(mean, dtype=self.pos_mean.dtype))
            self.pos_std.copy_(torch.as_tensor(std, dtype=self.pos_std.dtype))

    def encode_condition(self, cond_maps: torch.Tensor) -> ConditionEncoding:
        """(B, C, R, R) condition maps -> tokens (B, (R/4)^2, d_model) + look-up grids."""
        f = self.map_encoder(cond_maps)
        h, w = f.shape[-2:]
        tok = f.flatten(2).transpose(1, 2)
        pos = self.token_pos(_grid_features(h, w, 4, cond_maps.device))
        return ConditionEncoding(self.token_norm(tok + pos.unsqueeze(0)), f, cond_maps)

    def cache_condition(self, cond: ConditionEncoding) -> ConditionEncoding:
        """``cond`` with every block's cross-attention keys/values precomputed
        (for a sampling loop that reuses one condition over many steps)."""
        kv = tuple(blk.cross_kv(cond.tokens) for blk in self.blocks)  # type: ignore[operator]
        return cond._replace(kv=kv)

    def _local(self, x: torch.Tensor, cond: ConditionEncoding) -> torch.Tensor:
        """Features of the condition at each agent's current (noisy) start and end."""
        idx = [i for pair in self.config.position_pairs for i in pair]
        uv = x[..., idx] * self.pos_std.to(x.dtype) + self.pos_mean.to(x.dtype)
        b, n = x.shape[:2]
        grid = (2.0 * uv - 1.0).clamp(-1.5, 1.5).reshape(b, n * len(self.config.position_pairs), 1, 2)
        parts = []
        for src in (cond.features, cond.maps):
            smp = F.grid_sample(src.to(x.dtype), grid, mode="bilinear", padding_mode="zeros", align_corners=False)
            parts.append(smp[..., 0].transpose(1, 2).reshape(b, n, len(self.config.position_pairs), -1))
        return torch.cat(parts, dim=-1).reshape(b, n, -1)

    def _fourier(self, x: torch.Tensor) -> torch.Tensor:
        n = self.config.n_fourier
        if n == 0:
            return x
        f = (2.0 ** torch.arange(n, dtype=x.dtype, device=x.device)) * (math.pi / 4)
        a = x[..., None] * f
        return torch.cat([x, a.sin().flatten(-2), a.cos().flatten(-2)], dim=-1)

    def forward(
        self,
        x: torch.Tensor,
        t: torch.Tensor,
        mask: torch.Tensor,
        cond: ConditionEncoding,
        global_cond: torch.Tensor,
        anchor: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Predict the noise.

        Args:
            x: (B, N, D) noisy agent vectors x_t.
            t: (B,) int timesteps.
            mask: (B, N) bool, True = real agent.
            cond: From :meth:`encode_condition`.
            global_cond: (B, G) scene-level scalars.
            anchor: (B, N, 2) z-scored start proposals (required iff
                ``config.start_anchor``).

        Returns:
            (B, N, D) predicted noise; padded rows are exactly zero.
        """
        real = mask.to(torch.bool)
        fm = real.to(x.dtype).unsqueeze(-1)
        # a window with no real agent would make every attention key masked (NaN): unmask slot 0
        none = ~real.any(dim=1)
        pad = ~real
        if bool(none.any()):
            pad = pad.clone()
            pad[none, 0] = False
        x = x * fm  # padded values are never read
        temb = timestep_embedding(t, self.config.d_model, max_period=10.0 * self.config.num_train_timesteps)
        c = self.cond_mlp(torch.cat([temb, global_cond.to(x.dtype)], dim=-1))
        h = self.in_proj(self._fourier(x)) + c.unsqueeze(1)
        if self.local_proj is not None:
            h = h + self.local_proj(self._local(x, cond))
        if self.anchor_proj is not None:
            if anchor is None:
                raise ValueError("this denoiser needs start proposals (anchor=...)")
            h = h + self.anchor_proj(self._fourier(anchor.to(x.dtype) * fm))
        keep = (~pad)[:, None, None, :]
        for i, blk in enumerate(self.blocks):
            h = blk(h, keep, cond.tokens, c, None if cond.kv is None else cond.kv[i]) * fm
        return self.out(self.out_norm(h)) * fm
