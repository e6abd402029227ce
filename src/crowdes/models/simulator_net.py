"""The simulator's networks: shared encoder, transition head and decoder (torch).

All inputs are in the agent frame of the simulator's geometry (:mod:`crowdes.simulator`)
(origin at the agent, x towards its navigation control point, metres):

* ``hist``   (N, T_h, 2)   the agent's last T_h positions (the last is the origin),
* ``hist_mask`` (N, T_h)   1 where that frame exists (new agents have one),
* ``nbr``    (N, K, T_h, 2) the K nearest neighbours' past positions,
* ``nbr_mask`` (N, K, T_h),
* ``agent``  (N, AGENT_DIM) type one-hot, pace, control distance, goal direction
  and log-distance (see :func:`agent_features`),
* ``maps``   (N, MAP_CHANNELS, G, G) local map crop,
* ``prev_state`` (N,) previous behaviour state, ``B`` = unknown (a new agent).

The transition head gives logits of ``p(b_f | b_h, C_s)`` over the B states;
the decoder maps (context, state) to the T_f future positions as the state's
anchor (its K-means centre, de-normalised by the control distance) plus a
learned residual.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
import torch.nn.functional as F
from pydantic import ConfigDict, Field
from torch import nn

from crowdes._model import Record
from crowdes.errors import CheckpointError, FieldValidationError
from crowdes.models._layers import linear as _linear
from crowdes.models._layers import mlp as _mlp

__all__ = [
    "AGENT_DIM",
    "CONFIG_VERSION",
    "MAP_CHANNELS",
    "SimBatch",
    "SimulatorNet",
    "SimulatorNetConfig",
    "agent_features",
]

CONFIG_VERSION = 1
MAP_CHANNELS = 11
"""Channels of a map crop: walkable, 7 semantic one-hot, semantics-known flag, population, population-known flag."""
AGENT_DIM = 8
_POS_SCALE = 2.0  # metres -> network units (keeps inputs O(1))


class SimulatorNetConfig(Record):
    """Hyper-parameters of the simulator network and its geometry (saved in ``config.json``).

    Example:
        >>> SimulatorNetConfig(future=10).future
        10
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    version: int = Field(default=CONFIG_VERSION, description="Checkpoint format version.")
    fps: float = Field(default=5.0, gt=0, description="Simulation rate, frames per second.")
    history: int = Field(default=10, ge=1, description="T_h, history frames.")
    future: int = Field(default=20, ge=1, description="T_f, frames per behaviour segment.")
    n_states: int = Field(default=8, ge=1, description="B, behaviour states.")
    state_mode: Literal["segment", "endpoint"] = Field(
        default="segment", description="K-means on whole normalised segments or end points only."
    )
    nav_horizon_s: float = Field(
        default=2.0, gt=0, description="Control point distance = pace x this (seconds)."
    )
    n_neighbours: int = Field(default=4, ge=0, description="k nearest neighbours used.")
    neighbour_radius: float = Field(default=4.0, gt=0, description="Neighbour radius r (metres).")
    map_grid: int = Field(default=16, ge=4, description="Map crop cells per side.")
    map_extent: float = Field(default=16.0, gt=0, description="Map crop side (metres).")
    hidden: int = Field(default=128, ge=8, description="Width of the encoder.")
    state_embed: int = Field(default=32, ge=2, description="Width of the state embeddings.")
    layout_condition: bool = Field(
        default=True, description="Read the local map crop (False: the ablation without the spatial layout: zeroed).")
    navmesh_guidance: bool = Field(
        default=True,
        description="Agent frame towards the navmesh control point (False: the ablation without the navigation "
                    "mesh: the straight-line point towards the goal, in training and rollout).")
    social: bool = Field(
        default=True, description="Read the neighbours' tracks (False: the ablation without social interaction).")
    state_switching: bool = Field(
        default=True,
        description="Re-sample the behaviour state every segment (False: the ablation without state-switching: "
                    "each agent keeps the state drawn for its first segment).")


@dataclass
class SimBatch:
    """Network inputs (torch tensors on one device; shapes in the module docstring)."""

    hist: torch.Tensor
    hist_mask: torch.Tensor
    nbr: torch.Tensor
    nbr_mask: torch.Tensor
    agent: torch.Tensor
    maps: torch.Tensor
    prev_state: torch.Tensor
    scale: torch.Tensor

    def to(self, device: torch.device | str) -> SimBatch:
        return SimBatch(**{k: v.to(device) for k, v in self.__dict__.items()})

    @classmethod
    def from_numpy(cls, arrays: dict[str, np.ndarray[Any, Any]], device: torch.device | str = "cpu") -> SimBatch:
        out: dict[str, torch.Tensor] = {}
        for k in ("hist", "hist_mask", "nbr", "nbr_mask", "agent", "maps", "scale"):
            out[k] = torch.as_tensor(np.ascontiguousarray(arrays[k]), dtype=torch.float32, device=device)
        out["prev_state"] = torch.as_tensor(arrays["prev_state"], dtype=torch.long, device=device)
        return cls(**out)


def agent_features(
    agent_type: np.ndarray[Any, Any],
    pace: np.ndarray[Any, Any],
    scale: np.ndarray[Any, Any],
    goal_local: np.ndarray[Any, Any],
) -> np.ndarray[Any, np.dtype[np.float32]]:
    """(N, AGENT_DIM) agent-parameter features.

    Args:
        agent_type: (N,) ints 0..2.
        pace: (N,) m/s.
        scale: (N,) control-point distance (metres).
        goal_local: (N, 2) goal in the agent frame (metres).
    """
    n = pace.shape[0]
    out = np.zeros((n, AGENT_DIM), np.float32)
    out[np.arange(n), np.clip(agent_type, 0, 2)] = 1.0
    out[:, 3] = pace
    out[:, 4] = scale / _POS_SCALE
    dist = np.linalg.norm(goal_local, axis=-1)
    out[:, 5:7] = goal_local / np.maximum(dist, 1e-6)[:, None]
    out[:, 7] = np.log1p(dist)
    return out


def _mlp_module(i: int, h: int, o: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(i, h), nn.GELU(), nn.Linear(h, o))


def _conv(m: nn.Module, x: torch.Tensor) -> torch.Tensor:
    """``m(x)`` for an ``nn.Conv2d`` (no dilation or groups) without the module-call overhead."""
    return F.conv2d(x, m.weight, m.bias, m.stride, m.padding)  # type: ignore[call-overload, no-any-return]


class SimulatorNet(nn.Module):
    """Encoder + transition head + decoder (one module, one checkpoint).

    Args:
        config: The :class:`SimulatorNetConfig`.
        anchors: (B, T_f, 2) behaviour-state anchors (normalised agent-frame
            segments: K-means centres, or member means for end-point states).
        state_centres: (B, D) the K-means centres in the clustering space.
    """

    def __init__(
        self,
        config: SimulatorNetConfig,
        anchors: Any = None,
        state_centres: Any = None,
    ) -> None:
        super().__init__()
        c = config
        self.config = c
        th, hd, b = c.history, c.hidden, c.n_states
        d_state = 2 * c.future if c.state_mode == "segment" else 2
        a = torch.zeros(b, c.future, 2) if anchors is None else torch.as_tensor(anchors, dtype=torch.float32)
        s = torch.zeros(b, d_state) if state_centres is None else torch.as_tensor(state_centres, dtype=torch.float32)
        if a.shape != (b, c.future, 2) or s.shape != (b, d_state):
            raise CheckpointError(
                f"state anchors/centres have shapes {tuple(a.shape)}/{tuple(s.shape)}, expected "
                f"({b}, {c.future}, 2)/({b}, {d_state})"
            )
        self.register_buffer("anchors", a.clone())
        self.register_buffer("state_centres", s.clone())
        self.hist_enc = _mlp_module(th * 5, hd, hd)
        self.nbr_enc = _mlp_module(th * 5, hd, hd)
        self.nbr_null = nn.Parameter(torch.zeros(1, 1, hd))
        self.nbr_attn = nn.MultiheadAttention(hd, 4, batch_first=True)
        g = c.map_grid
        self.map_enc = nn.Sequential(
            # stride-2 from the first layer: the crop is coarse (1 m cells) and CPU time is scarce
            nn.Conv2d(MAP_CHANNELS, 16, 3, stride=2, padding=1), nn.GELU(),
            nn.Conv2d(16, 32, 3, stride=2, padding=1), nn.GELU(),
            nn.Flatten(),
            nn.Linear(32 * ((g + 3) // 4) ** 2, hd),
        )
        self.agent_enc = _mlp_module(AGENT_DIM, hd, hd)
        self.fuse = nn.Sequential(nn.Linear(4 * hd, hd), nn.GELU(), nn.Linear(hd, hd), nn.GELU())
        self.prev_embed = nn.Embedding(b + 1, c.state_embed)
        self.trans = _mlp_module(hd + c.state_embed, hd, b)
        self.state_embed = nn.Embedding(b, c.state_embed)
        self.dec = nn.Sequential(
            nn.Linear(hd + c.state_embed, 2 * hd), nn.GELU(),
            nn.Linear(2 * hd, 2 * hd), nn.GELU(),
            nn.Linear(2 * hd, c.future * 2),
        )

    @staticmethod
    def _track_feats(xy: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """(..., T, 2) + (..., T) -> (..., T*5): positions, velocities, mask."""
        p = xy / _POS_SCALE
        v = torch.diff(p, dim=-2, prepend=p[..., :1, :])
        m = mask.unsqueeze(-1)
        v = v * m * torch.cat([m[..., :1, :] * 0, m[..., :-1, :]], dim=-2)
        return torch.cat([p * m, v, mask.unsqueeze(-1)], dim=-1).flatten(-2)

    def encode(self, x: SimBatch) -> torch.Tensor:
        """(N, hidden) context C_s."""
        # the layers are applied functionally (same ops as the modules' forward): at rollout
        # batch sizes a module call costs about as much as the arithmetic of its layer
        h = _mlp(self.hist_enc, self._track_feats(x.hist, x.hist_mask))
        n, k = x.nbr.shape[0], x.nbr.shape[1]
        if k > 0 and self.config.social:
            nb = _mlp(self.nbr_enc, self._track_feats(x.nbr, x.nbr_mask))  # (N, K, H)
            valid = x.nbr_mask.amax(dim=-1) > 0
        else:
            nb = x.hist.new_zeros(n, 0, h.shape[-1])
            valid = torch.zeros(n, 0, dtype=torch.bool, device=h.device)
        keys = torch.cat([self.nbr_null.expand(n, 1, -1), nb], dim=1)
        pad = torch.cat([torch.zeros(n, 1, dtype=torch.bool, device=h.device), ~valid], dim=1)
        if self.training:
            soc, _ = self.nbr_attn(h.unsqueeze(1), keys, keys, key_padding_mask=pad, need_weights=False)
            soc = soc.squeeze(1)
        else:
            soc = self._attend(h, keys, pad)
        me = self.map_enc
        maps = x.maps if self.config.layout_condition else torch.zeros_like(x.maps)
        m = _linear(me[5], F.gelu(_conv(me[2], F.gelu(_conv(me[0], maps)))).flatten(1))
        a = _mlp(self.agent_enc, x.agent)
        fu = self.fuse
        return F.gelu(_linear(fu[2], F.gelu(_linear(fu[0], torch.cat([h, soc, m, a], dim=-1)))))

    def _attend(self, q: torch.Tensor, keys: torch.Tensor, pad: torch.Tensor) -> torch.Tensor:
        """``nbr_attn`` for one query token, written out (same weights and maths as
        :class:`torch.nn.MultiheadAttention`; the module's Python-side checks cost more than
        the arithmetic at rollout batch sizes). (N, H), (N, K+1, H), (N, K+1) -> (N, H)."""
        att = self.nbr_attn
        hd = q.shape[-1]
        nh = att.num_heads
        w, b = att.in_proj_weight, att.in_proj_bias
        qq = torch.nn.functional.linear(q, w[:hd], b[:hd])  # (N, H)
        kv = torch.nn.functional.linear(keys, w[hd:], b[hd:])  # (N, K+1, 2H)
        n, k1 = keys.shape[0], keys.shape[1]
        qh = qq.view(n, nh, 1, hd // nh)
        kh = kv[..., :hd].reshape(n, k1, nh, hd // nh).transpose(1, 2)
        vh = kv[..., hd:].reshape(n, k1, nh, hd // nh).transpose(1, 2)
        score = (qh @ kh.transpose(-1, -2)) / math.sqrt(hd // nh)  # (N, nh, 1, K+1)
        score = score.masked_fill(pad[:, None, None, :], float("-inf"))
        out = (torch.softmax(score, dim=-1) @ vh).reshape(n, hd)
        return torch.nn.functional.linear(out, att.out_proj.weight, att.out_proj.bias)

    def transition_logits(self, ctx: torch.Tensor, prev_state: torch.Tensor) -> torch.Tensor:
        """(N, B) logits of the next state given the previous one (B = unknown)."""
        return _mlp(self.trans, torch.cat([ctx, F.embedding(prev_state, self.prev_embed.weight)], dim=-1))

    def decode(self, ctx: torch.Tensor, state: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
        """(N, T_f, 2) future positions in the agent frame (metres) for states (N,)."""
        d = self.dec
        z = torch.cat([ctx, F.embedding(state, self.state_embed.weight)], dim=-1)
        r = _linear(d[4], F.gelu(_linear(d[2], F.gelu(_linear(d[0], z))))).view(-1, self.config.future, 2)
        anchors: torch.Tensor = self.anchors  # type: ignore[assignment]
        anchor = anchors[state] * scale.view(-1, 1, 1)
        return anchor + r * _POS_SCALE

    def forward(self, x: SimBatch, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Teacher-forced pass: (logits (N, B), future (N, T_f, 2)) for given states."""
        ctx = self.encode(x)
        return self.transition_logits(ctx, x.prev_state), self.decode(ctx, state, x.scale)

    # ------------------------------------------------------------ checkpoints
    def save_pretrained(self, directory: str | Path, *, extra: dict[str, Any] | None = None) -> None:
        """Write ``config.json`` (versioned) and ``weights.pt`` (state dict incl. anchors)."""
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        meta = {"kind": "crowdes.simulator", "config": self.config.model_dump(), **(extra or {})}
        (d / "config.json").write_text(json.dumps(meta, indent=1), encoding="utf-8")
        sd = {k: v.detach().cpu().clone() for k, v in self.state_dict().items()}
        torch.save(sd, d / "weights.pt")

    @classmethod
    def from_pretrained(cls, directory: str | Path, *, map_location: str | torch.device = "cpu") -> tuple[SimulatorNet, dict[str, Any]]:
        """Load a checkpoint written by :meth:`save_pretrained`; returns (net, config.json dict)."""
        d = Path(directory)
        cfg_path = d / "config.json"
        try:
            meta = json.loads(cfg_path.read_text(encoding="utf-8"))
        except OSError as exc:
            raise CheckpointError(f"{cfg_path}: cannot read simulator checkpoint config ({exc.strerror})") from None
        except json.JSONDecodeError as exc:
            raise CheckpointError(f"{cfg_path}: invalid JSON ({exc.msg}, line {exc.lineno})") from None
        if not isinstance(meta, dict) or meta.get("kind") != "crowdes.simulator":
            raise CheckpointError(f"{cfg_path}: not a crowdes simulator checkpoint (kind={meta.get('kind') if isinstance(meta, dict) else None!r})")
        version = meta.get("config", {}).get("version")
        if version != CONFIG_VERSION:
            raise CheckpointError(f"{cfg_path}: unsupported simulator checkpoint version {version!r} (this crowdes reads {CONFIG_VERSION})")
        try:
            config = SimulatorNetConfig(**meta["config"])
        except FieldValidationError as exc:  # one line naming the field
            raise CheckpointError(f"{cfg_path}: invalid simulator config: {exc}") from None
        w = d / "weights.pt"
        try:
            sd = torch.load(w, map_location=map_location, weights_only=True)
        except (OSError, RuntimeError) as exc:
            raise CheckpointError(f"{w}: cannot load simulator weights ({exc})".splitlines()[0]) from None
        net = cls(config)
        try:
            net.load_state_dict(sd)
        except RuntimeError as exc:
            raise CheckpointError(f"{w}: weights do not match config.json ({exc})".splitlines()[0]) from None
        return net.to(map_location), meta
