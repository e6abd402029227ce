"""The VAE baseline's network: a conditional VAE over the agents of one window (PECNet-style).

The paper's VAE baseline (Table 1, and "w/o diffusion model" of Table 2)
replaces the emitter's conditional diffusion model by a conditional
variational auto-encoder (PECNet, Mangalam et al. 2020) and keeps everything
else: the layout net, the population sampling and the simulator. Here both
halves are the emitter's own agent transformer
(:class:`~crowdes.models.denoiser.AgentDenoiser`, same condition maps C_e,
same scene scalars, same start proposals):

* the encoder q(z | x, C_e) reads the true (z-scored) agent vectors and gives
  a mean and a log-variance per latent number (D = 7 per agent);
* the decoder p(x | z, C_e) maps latent vectors z ~ N(0, I) to agent vectors in
  one network evaluation (no iterative denoising). Its input is a latent, not a
  position, so it has no local map look-up.

Trained by the ELBO (squared reconstruction error + ``beta`` x KL to N(0, I));
:class:`CVAEPipeline` samples with the call signature of
:class:`~crowdes.models.scheduler.AgentDiffusionPipeline`, so the emitter uses
either backbone through one interface.
"""

from __future__ import annotations

import torch
from torch import nn

from crowdes.models._layers import sample_noise
from crowdes.models.denoiser import AgentDenoiser, DenoiserConfig

__all__ = ["AgentCVAE", "CVAEPipeline"]

_LOGVAR_RANGE = (-8.0, 4.0)


class AgentCVAE(nn.Module):
    """Conditional VAE: encoder q(z | x, C_e, g) and decoder p(x | z, C_e, g), both agent transformers.

    Args:
        config: The architecture both halves are built from (the decoder
            without the local look-up; the encoder with ``2 x agent_dim``
            outputs and without start proposals). Its ablation flags
            (``layout_condition``, ``collective``) apply to both.

    Example:
        >>> vae = AgentCVAE(DenoiserConfig(d_model=16, n_layers=1))
        >>> x = torch.zeros(2, 5, 7)
        >>> recon, mu, logvar = vae(x, torch.ones(2, 5, dtype=torch.bool), torch.zeros(2, 12, 32, 32),
        ...                         torch.zeros(2, 4))
        >>> tuple(recon.shape), tuple(mu.shape)
        ((2, 5, 7), (2, 5, 7))
    """

    def __init__(self, config: DenoiserConfig | None = None) -> None:
        super().__init__()
        cfg = config or DenoiserConfig()
        self.config = cfg
        self.decoder = AgentDenoiser(cfg.model_copy(update={"local_features": False, "out_dim": 0}))
        self.encoder = AgentDenoiser(cfg.model_copy(update={"out_dim": 2 * cfg.agent_dim, "start_anchor": False}))

    def set_position_stats(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        """Z-score statistics of the position numbers (the encoder looks the maps up at the true positions)."""
        self.encoder.set_position_stats(mean, std)
        self.decoder.set_position_stats(mean, std)

    def encode(self, x: torch.Tensor, mask: torch.Tensor, cond_maps: torch.Tensor,
               global_cond: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, N, D) agent vectors -> posterior mean and log-variance, each (B, N, D)."""
        t0 = torch.zeros(x.shape[0], dtype=torch.long, device=x.device)
        out = self.encoder(x, t0, mask, self.encoder.encode_condition(cond_maps), global_cond)
        mu, logvar = out.chunk(2, dim=-1)
        return mu, logvar.clamp(*_LOGVAR_RANGE)

    def decode(self, z: torch.Tensor, mask: torch.Tensor, cond_maps: torch.Tensor, global_cond: torch.Tensor,
               anchor: torch.Tensor | None = None) -> torch.Tensor:
        """(B, N, D) latents -> (B, N, D) z-scored agent vectors (``cond_maps`` batch B or B / k)."""
        t0 = torch.zeros(z.shape[0], dtype=torch.long, device=z.device)
        out: torch.Tensor = self.decoder(z, t0, mask, self.decoder.encode_condition(cond_maps), global_cond, anchor)
        return out

    def forward(self, x: torch.Tensor, mask: torch.Tensor, cond_maps: torch.Tensor, global_cond: torch.Tensor,
                anchor: torch.Tensor | None = None, *,
                generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Training pass: ``(reconstruction, mu, logvar)``, each (B, N, D).

        Args:
            x: (B, N, D) true z-scored agent vectors.
            mask: (B, N) bool, True = real agent.
            cond_maps: (B, C, R, R) condition maps C_e.
            global_cond: (B, G) scene-level scalars.
            anchor: (B, N, 2) z-scored start proposals (iff ``config.start_anchor``).
            generator: CPU generator of the reparameterisation noise.
        """
        mu, logvar = self.encode(x, mask, cond_maps, global_cond)
        eps = torch.randn(mu.shape, generator=generator, dtype=mu.dtype).to(mu.device)
        z = (mu + torch.exp(0.5 * logvar) * eps) * mask.unsqueeze(-1).to(mu.dtype)
        return self.decode(z, mask, cond_maps, global_cond, anchor), mu, logvar


class CVAEPipeline:
    """Sampling from an :class:`AgentCVAE`'s prior, with :class:`AgentDiffusionPipeline`'s call signature.

    Args:
        vae: The trained network.
    """

    def __init__(self, vae: AgentCVAE) -> None:
        self.vae = vae

    @torch.inference_mode()
    def __call__(
        self,
        cond_maps: torch.Tensor,
        global_cond: torch.Tensor,
        mask: torch.Tensor,
        *,
        num_inference_steps: int = 1,
        eta: float = 0.0,
        generator: torch.Generator | None = None,
        num_samples: int = 1,
        anchor: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Sample z-scored agent vectors: z ~ N(0, I), one decoder evaluation.

        ``num_inference_steps`` and ``eta`` are accepted for the common interface
        and unused (a VAE decodes in one step).

        Returns:
            (B * num_samples, N, D) samples (rows ``i * num_samples ..`` belong to
            batch item ``i``); padded rows are zero.
        """
        del num_inference_steps, eta
        global_cond, mask, z = sample_noise(global_cond, mask, num_samples, int(self.vae.config.agent_dim), generator,
                                            cond_maps.device)
        return self.vae.decode(z, mask, cond_maps, global_cond, anchor)
