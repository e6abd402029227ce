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
and reused for every diffusion step, which keeps sampling cheap. A sampling loop
also hoists everything that does not depend on the noisy sample out of the step
loop: :meth:`AgentDenoiser.prepare` (masks, cross-attention keys/values, the
start-proposal term) once per window, :meth:`AgentDenoiser.time_terms` (the
timestep/scene embedding and every block's modulation) once for all the steps,
then :meth:`AgentDenoiser.denoise` per step; ``forward`` is these three in a row.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
import torch.nn.functional as F
from pydantic import ConfigDict, Field
from torch import nn

from crowdes._model import Record
from crowdes.models._layers import Affine, grid_features, timestep_embedding
from crowdes.models._layers import affine as _affine
from crowdes.models._layers import fourier as _fourier
from crowdes.models._layers import heads as _heads
from crowdes.models._layers import linear as _linear
from crowdes.models._layers import merge as _merge
from crowdes.models._layers import mlp as _mlp
from crowdes.models._layers import norm as _norm

__all__ = ["AgentDenoiser", "ConditionEncoding", "DenoiserConfig", "Prepared", "TimeTerms", "timestep_embedding"]


class DenoiserConfig(Record):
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
        out_dim: Numbers per agent of the output (0 = ``agent_dim``; a VAE
            encoder outputs a mean and a log-variance per latent number).
        layout_condition: False = the ablation without the spatial layout
            condition: the channels ``layout_channels`` (the predicted M_A and
            M_P) of the condition maps are zeroed before every use.
        layout_channels: Indices of the layout channels among the C condition maps.
        collective: False = the ablation without the collectivity transformer:
            each agent's self-attention sees only itself (agents generated
            independently, given the same condition).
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
    out_dim: int = Field(default=0, ge=0)
    layout_condition: bool = True
    layout_channels: tuple[int, ...] = (9, 10)
    collective: bool = True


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


class Prepared(NamedTuple):
    """What :meth:`AgentDenoiser.denoise` needs besides x_t and the timestep
    (from :meth:`AgentDenoiser.prepare`; constant over a sampling loop).

    Attributes:
        cond: The condition of the B / ``group`` condition items, with the
            cross-attention keys/values cached.
        group: k: consecutive samples ``i * k .. (i + 1) * k - 1`` share
            condition item ``i`` (so the condition is never repeated: the
            cross-attention and map look-ups of the k samples run as one).
        fm: (B, N, 1) float mask of the real agents; None when all are real.
        keep: (B, 1, 1, N) bool self-attention key mask; None when all are real.
        anchor: (B, N, d_model) start-proposal term of the tokens, or None.
        weights: The network's parameters bound as plain tensors (module
            attribute look-ups cost ~1 us each, a step made about 100).
    """

    cond: ConditionEncoding
    group: int
    fm: torch.Tensor | None
    keep: torch.Tensor | None
    anchor: torch.Tensor | None
    weights: _Weights


class TimeTerms(NamedTuple):
    """The terms of one diffusion timestep (from :meth:`AgentDenoiser.time_terms`).

    Attributes:
        c: (B, 1, d_model) timestep + scene embedding added to every token.
        mods: Per block, the MLP modulation ``(1 + scale, shift)``, each (B, 1, d_model).
    """

    c: torch.Tensor
    mods: tuple[tuple[torch.Tensor, torch.Tensor], ...]


class _BlockWeights(NamedTuple):
    """A block's parameters as plain tensors, bound once per sampling loop (:meth:`_Block.bind`):
    a module attribute look-up costs about 1 us, and a step made about 100 of them."""

    n1: Affine
    qkv: Affine
    sa_out: Affine
    n2: Affine
    cq: Affine
    ca_out: Affine
    ff1: Affine
    ff2: Affine
    eps: float  # of the three layer norms (all built with the default)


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

    def modulation(self, c: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(..., d) timestep/scene embedding -> the MLP's (1 + scale, shift), each (..., 1, d)."""
        scale, shift = _linear(self.mod, c).unsqueeze(-2).chunk(2, dim=-1)
        return 1.0 + scale, shift

    def bind(self) -> _BlockWeights:
        """The parameters :meth:`forward` uses, as plain tensors."""
        sa, ca = self.self_attn, self.cross_attn
        wq, bq = sa.in_proj_weight, sa.in_proj_bias
        wc, bc = ca.in_proj_weight, ca.in_proj_bias
        assert wq is not None and bq is not None and wc is not None and bc is not None
        d = wc.shape[1]
        return _BlockWeights(
            _affine(self.n1), (wq, bq), _affine(sa.out_proj), _affine(self.n2), (wc[:d], bc[:d]),
            _affine(ca.out_proj), _affine(self.ff[0]), _affine(self.ff[2]), self.n1.eps,
        )

    def forward(
        self, h: torch.Tensor, keep: torch.Tensor | None, kv: tuple[torch.Tensor, torch.Tensor],
        mod: tuple[torch.Tensor, torch.Tensor], group: int, w: _BlockWeights,
    ) -> torch.Tensor:
        """One block on (B, N, d) tokens.

        Args:
            h: (B, N, d) agent tokens.
            keep: (B, 1, 1, N) bool, True = a key that may be attended to (a
                real agent); None = every key.
            kv: Cross-attention keys/values of the B / ``group`` condition items.
            mod: From :meth:`modulation`.
            group: Consecutive samples sharing one condition item.
            w: From :meth:`bind`.
        """
        b, n, d = h.shape
        nh = self.n_heads
        qkv = F.linear(F.layer_norm(h, (d,), *w.n1, w.eps), *w.qkv)
        q, k, v = qkv.view(b, n, 3, nh, d // nh).permute(2, 0, 3, 1, 4).unbind(0)  # (B, heads, N, d / heads)
        att = F.scaled_dot_product_attention(q, k, v, attn_mask=keep)
        h = h + F.linear(_merge(att), *w.sa_out)
        # the `group` samples of one condition item attend to its tokens as one set of queries
        cq = F.linear(F.layer_norm(h, (d,), *w.n2, w.eps), *w.cq)
        ck, cv = kv
        att = F.scaled_dot_product_attention(cq.view(b // group, group * n, nh, d // nh).transpose(1, 2), ck, cv)
        h = h + F.linear(att.transpose(1, 2).reshape(b, n, d), *w.ca_out)
        scale1, shift = mod
        z = torch.addcmul(shift, F.layer_norm(h, (d,), None, None, w.eps), scale1)
        return h + F.linear(F.gelu(F.linear(z, *w.ff1)), *w.ff2)


class _Weights(NamedTuple):
    """:meth:`AgentDenoiser.denoise`'s parameters and buffers as plain tensors (see :class:`_BlockWeights`)."""

    in1: Affine
    in2: Affine
    local1: Affine | None
    local2: Affine | None
    out_norm: Affine
    out: Affine
    pos_std: torch.Tensor
    pos_mean: torch.Tensor
    freqs: torch.Tensor
    blocks: tuple[_BlockWeights, ...]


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
    fourier_freqs: torch.Tensor
    temb_table: torch.Tensor
    cond_keep: torch.Tensor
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
        # constants of the look-up, the Fourier features and the timestep embedding (not saved:
        # derived from the config)
        cols = [i for pair in cfg.position_pairs for i in pair]
        contiguous = bool(cols) and cols == list(range(cols[0], cols[0] + len(cols)))
        self._pos_cols: slice | list[int] = slice(cols[0], cols[0] + len(cols)) if contiguous else cols
        self.register_buffer("fourier_freqs", (2.0 ** torch.arange(cfg.n_fourier, dtype=torch.float32))
                             * (math.pi / 4), persistent=False)
        self.register_buffer("temb_table", timestep_embedding(
            torch.arange(cfg.num_train_timesteps), d, max_period=10.0 * cfg.num_train_timesteps), persistent=False)
        self.cond_mlp = nn.Sequential(nn.Linear(d + cfg.global_dim, d), nn.GELU(), nn.Linear(d, d))
        self.blocks = nn.ModuleList(_Block(d, cfg.n_heads, cfg.ff_mult) for _ in range(cfg.n_layers))
        self.out_norm = nn.LayerNorm(d)
        self.out = nn.Linear(d, cfg.out_dim or cfg.agent_dim)
        keep = torch.ones(cfg.cond_channels)
        if not cfg.layout_condition:
            keep[[c for c in cfg.layout_channels if c < cfg.cond_channels]] = 0.0
        self.register_buffer("cond_keep", keep[:, None, None], persistent=False)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)

    def set_position_stats(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        """Store the z-score statistics of the position numbers (``position_pairs`` order)."""
        with torch.no_grad():
            self.pos_mean.copy_(torch.as_tensor(mean, dtype=self.pos_mean.dtype))
            self.pos_std.copy_(torch.as_tensor(std, dtype=self.pos_std.dtype))

    def encode_condition(self, cond_maps: torch.Tensor) -> ConditionEncoding:
        """(B, C, R, R) condition maps -> tokens (B, (R/4)^2, d_model) + look-up grids
        (the layout channels zeroed when ``config.layout_condition`` is False)."""
        if not self.config.layout_condition:
            cond_maps = cond_maps * self.cond_keep
        f = self.map_encoder(cond_maps)
        h, w = f.shape[-2:]
        tok = f.flatten(2).transpose(1, 2)
        pos = _linear(self.token_pos, grid_features(h, w, 4, cond_maps.device))
        return ConditionEncoding(_norm(self.token_norm, tok + pos.unsqueeze(0)), f, cond_maps)

    def cache_condition(self, cond: ConditionEncoding) -> ConditionEncoding:
        """``cond`` with every block's cross-attention keys/values precomputed
        (for a sampling loop that reuses one condition over many steps)."""
        kv = tuple(blk.cross_kv(cond.tokens) for blk in self.blocks)  # type: ignore[operator]
        return cond._replace(kv=kv)

    def prepare(
        self, mask: torch.Tensor, cond: ConditionEncoding, anchor: torch.Tensor | None = None,
    ) -> Prepared:
        """The per-window inputs of :meth:`denoise` that do not depend on x_t or t.

        Args:
            mask: (B, N) bool, True = real agent.
            cond: From :meth:`encode_condition` (keys/values cached if not yet)
                for B / k condition items: samples ``i * k .. (i + 1) * k - 1``
                share item ``i``.
            anchor: (B, N, 2) z-scored start proposals (required iff
                ``config.start_anchor``).

        Raises:
            ValueError: a start proposal is missing, or B is not a multiple of
                the condition's batch.
        """
        real = mask.to(torch.bool)
        b = real.shape[0]
        bc = cond.tokens.shape[0]
        if b % bc:
            raise ValueError(f"{b} samples cannot share {bc} conditions")
        if cond.kv is None:
            cond = self.cache_condition(cond)
        fm = keep = None
        if not bool(real.all()):
            fm = real.to(torch.float32).unsqueeze(-1)
            # a window with no real agent would make every attention key masked (NaN): unmask slot 0
            keep = real.clone()
            keep[~real.any(dim=1), 0] = True
            keep = keep[:, None, None, :]
        if not self.config.collective:  # each agent (padding included) attends to itself only
            n = real.shape[1]
            keep = torch.eye(n, dtype=torch.bool, device=real.device)[None, None]
        anc = None
        if self.anchor_proj is not None:
            if anchor is None:
                raise ValueError("this denoiser needs start proposals (anchor=...)")
            anchor = anchor.to(torch.float32)
            anc = _mlp(self.anchor_proj, _fourier(anchor if fm is None else anchor * fm, self.fourier_freqs))
        loc = self.local_proj
        w = _Weights(
            _affine(self.in_proj[0]), _affine(self.in_proj[2]),
            None if loc is None else _affine(loc[0]), None if loc is None else _affine(loc[2]),  # type: ignore[index]
            _affine(self.out_norm), _affine(self.out), self.pos_std, self.pos_mean, self.fourier_freqs,
            tuple(blk.bind() for blk in self.blocks),  # type: ignore[operator]
        )
        return Prepared(cond, b // bc, fm, keep, anc, w)

    def time_terms(self, t: torch.Tensor, global_cond: torch.Tensor) -> list[TimeTerms]:
        """The timestep-dependent terms of :meth:`denoise`, for S timesteps at once.

        Args:
            t: (S, B) int timesteps (a sampling loop: row s = step s's timestep for every sample).
            global_cond: (B, G) scene-level scalars.

        Returns:
            S :class:`TimeTerms`, one per row of ``t``.
        """
        s, b = t.shape
        temb = self.temb_table[t]  # (S, B, d)
        g = global_cond.to(temb.dtype).expand(s, b, -1)
        c = _mlp(self.cond_mlp, torch.cat([temb, g], dim=-1))  # (S, B, d)
        mods = [blk.modulation(c) for blk in self.blocks]  # type: ignore[operator]
        cu = c.unsqueeze(2)
        return [TimeTerms(cu[i], tuple((m[0][i], m[1][i]) for m in mods)) for i in range(s)]

    def _local(self, x: torch.Tensor, prep: Prepared) -> torch.Tensor:
        """Features of the condition at each agent's current (noisy) start and end."""
        p = len(self.config.position_pairs)
        w = prep.weights
        uv = x[..., self._pos_cols] * w.pos_std + w.pos_mean
        b, n = x.shape[:2]
        # the `group` samples of one condition item are looked up as one set of points
        grid = (2.0 * uv - 1.0).clamp(-1.5, 1.5).reshape(b // prep.group, prep.group * n * p, 1, 2)
        parts = []
        for src in (prep.cond.features, prep.cond.maps):
            smp = F.grid_sample(src, grid, mode="bilinear", padding_mode="zeros", align_corners=False)
            parts.append(smp[..., 0].transpose(1, 2).reshape(b, n, p, -1))
        return torch.cat(parts, dim=-1).reshape(b, n, -1)

    def denoise(self, x: torch.Tensor, prep: Prepared, tt: TimeTerms) -> torch.Tensor:
        """Predict the noise of (B, N, D) x_t at the timestep of ``tt``.

        Args:
            x: (B, N, D) noisy agent vectors x_t (float32).
            prep: From :meth:`prepare`.
            tt: One element of :meth:`time_terms`.

        Returns:
            (B, N, D) predicted noise; padded rows are exactly zero.
        """
        fm, w = prep.fm, prep.weights
        if fm is not None:
            x = x * fm  # padded values are never read
        h = F.linear(F.gelu(F.linear(_fourier(x, w.freqs), *w.in1)), *w.in2) + tt.c
        if w.local1 is not None and w.local2 is not None:
            h = h + F.linear(F.gelu(F.linear(self._local(x, prep), *w.local1)), *w.local2)
        if prep.anchor is not None:
            h = h + prep.anchor
        kv = prep.cond.kv
        assert kv is not None
        for blk, blk_kv, mod, bw in zip(self.blocks, kv, tt.mods, w.blocks, strict=True):
            h = blk.forward(h, prep.keep, blk_kv, mod, prep.group, bw)
            if fm is not None:
                h = h * fm
        out = F.linear(F.layer_norm(h, h.shape[-1:], *w.out_norm), *w.out)
        return out if fm is None else out * fm

    def forward(
        self,
        x: torch.Tensor,
        t: torch.Tensor,
        mask: torch.Tensor,
        cond: ConditionEncoding,
        global_cond: torch.Tensor,
        anchor: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Predict the noise (:meth:`prepare`, :meth:`time_terms` and :meth:`denoise` in a row).

        Args:
            x: (B, N, D) noisy agent vectors x_t.
            t: (B,) int timesteps.
            mask: (B, N) bool, True = real agent.
            cond: From :meth:`encode_condition` (batch B, or B / k shared by k consecutive samples).
            global_cond: (B, G) scene-level scalars.
            anchor: (B, N, 2) z-scored start proposals (required iff
                ``config.start_anchor``).

        Returns:
            (B, N, D) predicted noise; padded rows are exactly zero.
        """
        prep = self.prepare(mask, cond, anchor)
        return self.denoise(x, prep, self.time_terms(t[None], global_cond)[0])
