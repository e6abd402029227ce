"""Torch networks of crowdes (layer 2): no orchestration, no geometry.

* :mod:`crowdes.models.layout` -- :class:`LayoutNet` (M_A, M_P, P from the scene maps).
* :mod:`crowdes.models.denoiser` -- :class:`AgentDenoiser` (the emitter's diffusion network).
* :mod:`crowdes.models.cvae` -- :class:`AgentCVAE` (the VAE baseline's backbone) and its
  :class:`CVAEPipeline`.
* :mod:`crowdes.models.scheduler` -- :class:`DDIMScheduler` (noise schedule, DDIM steps),
  :class:`DPMSolverMultistepScheduler` (DPM-Solver++(2M) steps) and
  :class:`AgentDiffusionPipeline` (the sampling loop).
* ``crowdes.models.simulator_net`` -- the simulator's networks (import it directly).
"""

from crowdes.models.cvae import AgentCVAE, CVAEPipeline
from crowdes.models.denoiser import AgentDenoiser, DenoiserConfig
from crowdes.models.layout import LayoutNet, LayoutNetConfig, population_logits
from crowdes.models.scheduler import (
    AgentDiffusionPipeline,
    DDIMScheduler,
    DPMSolverMultistepScheduler,
    SchedulerConfig,
)

__all__ = [
    "AgentCVAE",
    "AgentDenoiser",
    "AgentDiffusionPipeline",
    "CVAEPipeline",
    "DDIMScheduler",
    "DPMSolverMultistepScheduler",
    "DenoiserConfig",
    "LayoutNet",
    "LayoutNetConfig",
    "SchedulerConfig",
    "population_logits",
]
