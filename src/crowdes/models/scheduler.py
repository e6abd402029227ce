"""DDPM noise schedule, the reverse-step samplers and the sampling loop, as separate objects.

The split follows the usual diffusion-library layout: the *network*
(:class:`crowdes.models.denoiser.AgentDenoiser`) only predicts noise, a
*scheduler* owns the noise schedule (forward process ``add_noise`` for
training) and the reverse ``step`` of one sampler -- :class:`DDIMScheduler`
or :class:`DPMSolverMultistepScheduler` (DPM-Solver++(2M)), interchangeable --
and the *pipeline* (:class:`AgentDiffusionPipeline`) runs the loop: draw
Gaussian noise, encode the condition once, call the network and the scheduler
per step.

Timesteps follow the 0-based convention: ``t = 0 .. M-1`` with
``alpha_bar[t] = prod_{s <= t} (1 - beta[s])``; ``t = M-1`` is (almost) pure
noise. Training is DDPM (``M = 50`` by default); DDIM samples with any number of
steps ``1 <= S <= M`` from ``t = M-1`` (``eta = 1`` with ``S = M`` is ancestral
DDPM sampling), DPM-Solver++ from the first timestep with SNR >= 0.02.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import torch
from pydantic import ConfigDict, Field

from crowdes._model import Record
from crowdes.errors import ValidationError
from crowdes.models._layers import sample_noise

__all__ = ["AgentDiffusionPipeline", "DDIMScheduler", "DPMSolverMultistepScheduler", "SchedulerConfig"]


class SchedulerConfig(Record):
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


class _NoiseSchedule:
    """The DDPM forward process over a fixed beta schedule, shared by the samplers.

    Args:
        config: The schedule; defaults to ``SchedulerConfig()`` (M = 50, cosine).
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

    @staticmethod
    def _check_steps(num_inference_steps: int, m: int) -> int:
        """``num_inference_steps`` as an int in ``1..m``."""
        ok = isinstance(num_inference_steps, (int, float)) and not isinstance(num_inference_steps, bool)
        if not ok or int(num_inference_steps) != num_inference_steps or not 1 <= int(num_inference_steps) <= m:
            raise ValidationError(
                f"num_inference_steps must be an integer in 1..{m}, got {num_inference_steps!r}"
            )
        return int(num_inference_steps)

    def set_timesteps(self, num_inference_steps: int) -> torch.Tensor:
        """Choose ``S`` sampling timesteps ("trailing" spacing: always starts at M-1).

        Returns:
            (S,) int64 timesteps, decreasing.

        Raises:
            ValidationError: ``S`` not in ``1..M``.
        """
        m = self.num_train_timesteps
        s = self._check_steps(num_inference_steps, m)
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


class DDIMScheduler(_NoiseSchedule):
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


class DPMSolverMultistepScheduler(_NoiseSchedule):
    """DPM-Solver++(2M) (Lu et al. 2022): a second-order multistep ODE solver.

    Each step turns the predicted noise into the predicted clean sample x0
    (clipped like DDIM's) and integrates the probability-flow ODE in log-SNR
    time ``lambda = log(alpha / sigma)``; from the second step on it also uses
    the previous step's x0 (a linear extrapolation in lambda), so it costs one
    network evaluation per step like DDIM but is second-order accurate. Its
    first step is exactly a DDIM step; the last one (to sigma = 0) returns x0
    (first order, "lower order final"). Deterministic (no ``eta``).

    Timesteps: "trailing" spacing over ``0 .. t_start`` where ``t_start`` is
    the largest timestep whose signal-to-noise ratio ``abar / (1 - abar)`` is
    at least ``start_snr``, and the sampling loop's standard-normal start
    sample stands for x at ``t_start``. Why not ``t = M - 1`` as DDIM: there
    the SNR is ~1e-6 (the cosine schedule's last beta is 0.999), so the
    x0 = (x - sigma eps) / alpha of an epsilon-predicting network is its
    error amplified 1000x (97 % of the components hit the clip) and the first
    step injects +-clip x alpha_next of garbage; at t_start (SNR 0.025,
    alpha = 0.16, t = 44 of M = 50) x is still almost pure noise, so the
    standard normal is a close stand-in. Measured on the held-out ETH/UCY
    scenes (``benchmarks/bench_emitter.py``), 5 steps from t = 44 match or
    beat DDIM's 10 from t = 49 (docs/emitter.md).

    The solver keeps the previous x0 between calls of :meth:`step`;
    :meth:`set_timesteps` starts a new trajectory.

    Args:
        config: The schedule the network was trained with.
        start_snr: SNR of the first timestep (see above).

    Example:
        >>> s = DPMSolverMultistepScheduler()
        >>> s.set_timesteps(5).tolist()
        [44, 35, 26, 17, 8]
    """

    def __init__(self, config: SchedulerConfig | None = None, *, start_snr: float = 0.02) -> None:
        super().__init__(config)
        ab = self.alphas_cumprod
        ok = torch.nonzero(ab / (1.0 - ab) >= start_snr).flatten()
        if ok.numel() == 0:
            raise ValidationError(f"no timestep has an SNR >= start_snr={start_snr!r}")
        self.start_timestep = int(ok.max())
        # per step: 1 / alpha_t, sigma_t, the coefficients of x_t and x0 of the first-order
        # update, and the step ratio r = h_prev / h of the multistep correction (0 = first order)
        self._coef: list[tuple[float, float, float, float, float]] = []
        self._prev_x0: torch.Tensor | None = None
        self._index = 0

    def set_timesteps(self, num_inference_steps: int) -> torch.Tensor:
        """Choose ``S`` timesteps (trailing spacing from ``start_timestep``) and reset the solver.

        Returns:
            (S,) int64 timesteps, decreasing.

        Raises:
            ValidationError: ``S`` not in ``1..start_timestep + 1``.
        """
        m = self.start_timestep + 1
        s = self._check_steps(num_inference_steps, m)
        ts = [round(m - i * m / s) - 1 for i in range(s)]
        self.timesteps = torch.tensor(ts, dtype=torch.int64)
        ab = self.alphas_cumprod.tolist()
        alpha = [math.sqrt(ab[t]) for t in ts] + [1.0]
        sigma = [math.sqrt(1.0 - ab[t]) for t in ts] + [0.0]
        lam = [math.log(a / sg) for a, sg in zip(alpha[:-1], sigma[:-1], strict=True)]
        self._coef = []
        for i in range(s):
            if i + 1 == s:  # to sigma = 0: x0 itself
                self._coef.append((1.0 / alpha[i], sigma[i], 0.0, 1.0, 0.0))
                continue
            h = lam[i + 1] - lam[i]
            r = (lam[i] - lam[i - 1]) / h if i > 0 else 0.0
            self._coef.append((1.0 / alpha[i], sigma[i], sigma[i + 1] / sigma[i], -alpha[i + 1] * math.expm1(-h), r))
        self._prev_x0 = None
        self._index = 0
        return self.timesteps

    def step(
        self,
        model_output: torch.Tensor,
        t: int,
        sample: torch.Tensor,
        *,
        eta: float = 0.0,
        generator: torch.Generator | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """One solver step from ``t`` to the next scheduled timestep.

        Args:
            model_output: Predicted noise, same shape as ``sample``.
            t: Current timestep: the next element of :attr:`timesteps` (the
                steps are taken in order after :meth:`set_timesteps`).
            sample: x_t.
            eta: Must be 0 (the solver is deterministic).
            generator: Unused (the signature is the DDIM scheduler's).

        Returns:
            (x_prev, x0_pred).

        Raises:
            ValidationError: ``eta != 0``, or ``t`` is not the expected timestep.
        """
        if eta != 0:
            raise ValidationError(f"DPMSolverMultistepScheduler is deterministic: eta must be 0, got {eta!r}")
        i = self._index
        if i >= len(self._coef) or int(t) != int(self.timesteps[i]):
            raise ValidationError(f"timestep {t} out of order (call set_timesteps first)")
        inv_alpha, sigma, c_x, c_0, r = self._coef[i]
        x0 = torch.add(sample, model_output, alpha=-sigma).mul_(inv_alpha)
        clip = self.config.clip_sample
        if clip is not None:
            x0 = x0.clamp_(-clip, clip)
        d = x0
        if r > 0 and self._prev_x0 is not None:
            d = torch.lerp(x0, self._prev_x0, -0.5 / r)  # D = x0 + (x0 - x0_prev) / (2 r)
        x_prev = torch.mul(sample, c_x).add_(d, alpha=c_0)
        self._prev_x0 = x0
        self._index = i + 1
        return x_prev, x0


class AgentDiffusionPipeline:
    """The reverse-diffusion loop for sets of agents (network + scheduler).

    The network must offer ``encode_condition``, ``prepare``, ``time_terms``
    and ``denoise`` (see :class:`~crowdes.models.denoiser.AgentDenoiser`): the
    loop computes everything that does not depend on the noisy sample once,
    before the first step.

    Args:
        denoiser: An :class:`~crowdes.models.denoiser.AgentDenoiser`.
        scheduler: A :class:`DDIMScheduler` or :class:`DPMSolverMultistepScheduler`.
    """

    def __init__(self, denoiser: torch.nn.Module, scheduler: DDIMScheduler | DPMSolverMultistepScheduler) -> None:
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
            num_inference_steps: Sampler steps S (1..M).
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
        global_cond, mask, x = sample_noise(global_cond, mask, num_samples, int(net.config.agent_dim), generator, dev)
        prep = net.prepare(mask, net.encode_condition(cond_maps), anchor)
        b = mask.shape[0]
        fmask = None if bool(mask.all()) else mask.to(x.dtype).unsqueeze(-1)
        ts = self.scheduler.set_timesteps(num_inference_steps)
        terms = net.time_terms(ts.to(dev)[:, None].expand(-1, b), global_cond)
        for t, tt in zip(ts.tolist(), terms, strict=True):
            x, _ = self.scheduler.step(net.denoise(x, prep, tt), t, x, eta=eta, generator=generator)
            if fmask is not None:
                x = x * fmask
        return x
