"""DDPM/DDIM noise schedule and the sampling loop, as two separate objects.

The split follows the usual diffusion-library layout: the *network*
(:class:`crowdes.models.denoiser.AgentDenoiser`) only predicts noise, the
*scheduler* (:class:`DDIMScheduler`) owns the noise schedule (forward process
``add_noise`` for training, one reverse ``step`` for sampling) and the
*pipeline* (:class:`AgentDiffusionPipeline`) runs the loop: draw Gaussian noise,
encode the condition once, call the network and the scheduler per step.

Timesteps follow the 0-based convention: ``t = 0 .. M-1`` with
``alpha_bar[t] = prod_{s <= t} (1 - beta[s])``; ``t = M-1`` is (almost) pure
noise. Training is DDPM (``M = 50`` by default); sampling is DDIM with any number
of steps ``1 <= S <= M`` (``eta = 1`` with ``S = M`` is ancestral DDPM sampling).
"""

from __future__ import annotations

import math
from typing import Any, Literal

import torch
from pydantic import BaseModel, ConfigDict, Field

from crowdes.errors import ValidationError

__all__ = ["AgentDiffusionPipeline", "DDIMScheduler", "SchedulerConfig"]


class SchedulerConfig(BaseModel):
    """Noise-schedule settings (stored in a checkpoint's ``config.json``).

    Attributes:
        num_train_timesteps: M, diffusion steps of the forward process.
        beta_schedule: ``"cosine"`` (Nichol & Dhariwal, good for small M) or ``"linear"``.
        beta_start: First beta of the linear schedule.
        beta_end: Last beta of the linear schedule.
        clip_sample: If set, the predicted clean sample is clipped to +-this value
            (z-score units) at every step; a generous bound that only stops
            divergence, not the +-1 clamp of the published code.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    num_train_timesteps: int = Field(default=50, ge=2, le=10000)
    beta_schedule: Literal["cosine", "linear"] = "cosine"
    beta_start: float = Field(default=1e-4, gt=0.0, lt=1.0)
    beta_end: float = Field(default=0.2, gt=0.0, lt=1.0)
    clip_sample: float | None = Field(default=5.0, gt=0.0)


def _betas(cfg: SchedulerConfig) -> torch.Tensor:
    m = cfg.num_train_timesteps
    if cfg.beta_schedule == "linear":
        return torch.linspace(cfg.beta_start, cfg.beta_end, m, dtype=torch.float64)

    def abar(t: float) -> float:
        return math.cos((t + 0.008) / 1.008 * math.pi / 2) ** 2

    b = [min(1.0 - abar((i + 1) / m) / abar(i / m), 0.999) for i in range(m)]
    return torch.tensor(b, dtype=torch.float64)


class DDIMScheduler:
    """DDPM forward process and DDIM reverse steps over a fixed beta schedule.

    Args:
        config: The schedule; defaults to ``SchedulerConfig()`` (M = 50, cosine).

    Example:
        >>> s = DDIMScheduler()
        >>> s.set_timesteps(5).tolist()
        [49, 39, 29, 19, 9]
        >>> bool(s.alphas_cumprod[0] > 0.99 and s.alphas_cumprod[-1] < 1e-3)
        True
    """

    def __init__(self, config: SchedulerConfig | None = None) -> None:
        self.config = config or SchedulerConfig()
        betas = _betas(self.config)
        self.betas = betas
        self.alphas_cumprod = torch.cumprod(1.0 - betas, dim=0)
        self.timesteps = torch.arange(self.num_train_timesteps - 1, -1, -1)

    @property
    def num_train_timesteps(self) -> int:
        """M."""
        return self.config.num_train_timesteps

    def set_timesteps(self, num_inference_steps: int) -> torch.Tensor:
        """Choose ``S`` sampling timesteps ("trailing" spacing: always starts at M-1).

        Returns:
            (S,) int64 timesteps, decreasing.

        Raises:
            ValidationError: ``S`` not in ``1..M``.
        """
        m = self.num_train_timesteps
        ok = isinstance(num_inference_steps, (int, float)) and not isinstance(num_inference_steps, bool)
        if not ok or int(num_inference_steps) != num_inference_steps or not 1 <= int(num_inference_steps) <= m:
            raise ValidationError(
                f"num_inference_steps must be an integer in 1..{m} (the training steps), "
                f"got {num_inference_steps!r}"
            )
        s = int(num_inference_steps)
        # trailing spacing: t_i = round(M - i*M/S) - 1, so the first step sees pure noise
        ts = [round(m - i * m / s) - 1 for i in range(s)]
        self.timesteps = torch.tensor(ts, dtype=torch.int64)
        return self.timesteps

    def add_noise(self, x0: torch.Tensor, noise: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """Forward process ``x_t = sqrt(abar_t) x0 + sqrt(1 - abar_t) noise``.

        Args:
            x0: (B, ...) clean samples.
            noise: Same shape, standard normal.
            t: (B,) int timesteps in ``0..M-1``.
        """
        ab = self.alphas_cumprod.to(device=x0.device)[t.to(x0.device)].to(x0.dtype)
        ab = ab.reshape(-1, *([1] * (x0.dim() - 1)))
        return ab.sqrt() * x0 + (1.0 - ab).sqrt() * noise

    def _prev_timestep(self, t: int) -> int:
        ts = self.timesteps.tolist()
        if t in ts:
            i = ts.index(t)
            return ts[i + 1] if i + 1 < len(ts) else -1
        return t - 1

    def step(
        self,
        model_output: torch.Tensor,
        t: int,
        sample: torch.Tensor,
        *,
        eta: float = 0.0,
        generator: torch.Generator | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """One DDIM step from ``t`` to the previous scheduled timestep.

        Args:
            model_output: Predicted noise, same shape as ``sample``.
            t: Current timestep (an element of :attr:`timesteps`).
            sample: x_t.
            eta: 0 = deterministic DDIM, 1 = DDPM-like ancestral noise.
            generator: Source of the ancestral noise (``eta > 0`` only).

        Returns:
            (x_prev, x0_pred).
        """
        ac = self.alphas_cumprod.to(device=sample.device)
        t_prev = self._prev_timestep(int(t))
        ab_t = ac[int(t)].to(sample.dtype)
        ab_prev = ac[t_prev].to(sample.dtype) if t_prev >= 0 else torch.ones((), dtype=sample.dtype, device=sample.device)
        x0 = (sample - (1.0 - ab_t).sqrt() * model_output) / ab_t.sqrt()
        clip = self.config.clip_sample
        if clip is not None:
            x0 = x0.clamp(-clip, clip)
            # keep eps consistent with the clipped x0 (as in the DDIM paper's implementation)
            model_output = (sample - ab_t.sqrt() * x0) / (1.0 - ab_t).sqrt()
        var = (1.0 - ab_prev) / (1.0 - ab_t) * (1.0 - ab_t / ab_prev)
        sigma = eta * var.clamp(min=0.0).sqrt()
        dir_coef = (1.0 - ab_prev - sigma**2).clamp(min=0.0).sqrt()
        x_prev = ab_prev.sqrt() * x0 + dir_coef * model_output
        if eta > 0 and t_prev >= 0:
            z = torch.randn(sample.shape, generator=generator, dtype=sample.dtype, device="cpu")
            x_prev = x_prev + sigma * z.to(sample.device)
        return x_prev, x0


class AgentDiffusionPipeline:
    """The reverse-diffusion loop for sets of agents (network + scheduler).

    Args:
        denoiser: An :class:`~crowdes.models.denoiser.AgentDenoiser`.
        scheduler: A :class:`DDIMScheduler`.
    """

    def __init__(self, denoiser: torch.nn.Module, scheduler: DDIMScheduler) -> None:
        self.denoiser: Any = denoiser
        self.scheduler = scheduler

    @torch.inference_mode()
    def __call__(
        self,
        cond_maps: torch.Tensor,
        global_cond: torch.Tensor,
        mask: torch.Tensor,
        *,
        num_inference_steps: int = 10,
        eta: float = 0.0,
        generator: torch.Generator | None = None,
        num_samples: int = 1,
        anchor: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Sample clean (z-scored) agent vectors.

        Args:
            cond_maps: (B, C, R, R) condition maps C_e.
            global_cond: (B, G) scene-level scalars (see the denoiser).
            mask: (B, N) bool, True for real agents (False = padding).
            num_inference_steps: DDIM steps S (1..M).
            eta: DDIM stochasticity.
            generator: CPU ``torch.Generator`` for the initial noise (and ``eta > 0``).
            num_samples: Independent samples per condition (the condition is
                encoded once and shared).
            anchor: Optional (B * num_samples, N, 2) per-agent start proposals
                for a denoiser built with ``start_anchor``.

        Returns:
            (B * num_samples, N, D) samples in the z-scored space (rows
            ``i * num_samples .. (i + 1) * num_samples - 1`` belong to batch
            item ``i``); padded rows are zero.
        """
        net = self.denoiser
        dev = cond_maps.device
        k = int(num_samples)
        if k < 1:
            raise ValidationError(f"num_samples must be >= 1, got {num_samples!r}")
        cond = net.encode_condition(cond_maps)
        if k > 1:
            cond = type(cond)(*(f.repeat_interleave(k, dim=0) if isinstance(f, torch.Tensor) else f for f in cond))
            global_cond = global_cond.repeat_interleave(k, dim=0)
            mask = mask.repeat_interleave(k, dim=0)
        if hasattr(net, "cache_condition"):
            cond = net.cache_condition(cond)
        b, n = mask.shape
        d = int(net.config.agent_dim)
        x = torch.randn((b, n, d), generator=generator, dtype=torch.float32, device="cpu").to(dev)
        fmask = mask.to(x.dtype).unsqueeze(-1)
        x = x * fmask
        for t in self.scheduler.set_timesteps(num_inference_steps).tolist():
            tt = torch.full((b,), t, dtype=torch.int64, device=dev)
            eps = net(x, tt, mask, cond, global_cond) if anchor is None else net(
                x, tt, mask, cond, global_cond, anchor=anchor)
            x, _ = self.scheduler.step(eps, t, x, eta=eta, generator=generator)
            x = x * fmask
        return x
