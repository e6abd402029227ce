"""The emitter's records: settings (:class:`EmitterConfig`), training statistics
(:class:`EmitterStats`), the per-call sampler knobs (:class:`SamplingOptions`) and constants."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydantic import ConfigDict, Field, field_validator

from crowdes._model import Record
from crowdes.errors import ValidationError
from crowdes.params import normalised_shares

__all__ = ["AGENT_FIELDS", "CHECKPOINT_VERSION", "EmitterConfig", "EmitterStats", "SamplingOptions"]

CHECKPOINT_VERSION = 1
"""Version of the emitter checkpoint format (``config.json`` + ``emitter.pt``)."""

AGENT_FIELDS = ("agent_type", "time", "pace", "start_u", "start_v", "end_u", "end_v")
"""The 7 numbers per agent the diffusion model generates (before z-scoring):
type id, appearance time in the window (0..1), pace (m/s), start and end in
image-normalised coordinates (0..1)."""

DEFAULT_PACE_RANGE = {0: (0.05, 3.5), 1: (0.5, 10.0), 2: (0.5, 20.0)}
"""Pace clip range (m/s) per type id where the training statistics have none."""
MAX_LEAVE = 0.5
"""Cap of the within-window departure correction (at most 2x the agents)."""
LEAVE_RATE = 0.2
"""Update rate of the running leave fraction of :class:`~crowdes.emitter.PopulationState`."""
FEEDBACK_CAP = 2.0
"""Bound of the ``"feedback"`` rule's integral, in multiples of P's 99th percentile (agents x windows)."""
FEEDBACK_GAIN = 0.5
"""Share of the realised excess the ``"feedback"`` population rule takes off each window's count."""


class EmitterConfig(Record):
    """Emission settings (stored in ``config.json``).

    The fitted values and the measurements behind the defaults are in docs/emitter.md.

    Attributes:
        fps: Frame rate of the emitter's windows (frames per second).
        window_frames: Default T_w, frames per window.
        max_agents: Padding size: most agents emitted in one window.
        sampler: The reverse-diffusion solver: ``"dpmpp_2m"``
            (:class:`~crowdes.models.scheduler.DPMSolverMultistepScheduler`,
            DPM-Solver++(2M) from SNR 0.02, deterministic) or ``"ddim"``
            (:class:`~crowdes.models.scheduler.DDIMScheduler`, from t = M-1).
            A checkpoint whose config lacks the field loads as ``"ddim"``.
        num_inference_steps: Default sampler steps (network evaluations per window).
        eta: Default DDIM stochasticity (0 = deterministic; ``"ddim"`` only).
        map_blur_cells: Gaussian sigma (cells) of the M_A / M_P labels.
        population_correlation: Per-window correlation ``rho`` (in [0, 1)) of
            the latent Gaussian behind the stream's target population ``N_P``
            (its law is P for any value); 0 = an independent draw every window
            (the paper). ``crowdes train emitter`` fits it on the training
            recordings (the window-to-window persistence of their population).
        population_block: Windows per stratified block of the target's quantile
            path (longer where ``population_correlation`` needs it, see
            :func:`~crowdes.emitter.block_length`): within each block the
            quantiles of ``N_P`` cover P's strata once each, in the order of the
            AR(1) latent. 1 = the plain AR(1) quantile chain. Must be 1 or >= 3.
        population_rule: How a window's count follows the target ``N_P``.
            ``"feedback"`` (default): ``N_P - N_staying`` minus the integral of
            the realised error (agents present at each window start minus the
            previous target), so that the realised mean follows P's mean;
            ``"chain"``: the rule of 0.5.0, ``max(N_P - N_staying, 0)`` with the
            departure correction, which ratchets above P where agents outlive
            the target's changes; ``"paper"``: the paper's
            ``max(N_P - N_current, 0)``, ``N_P`` redrawn every window and every
            current agent counted. Measurements in docs/emitter.md.
        guidance_candidates: Candidate sets per window for the appearance-map
            guidance (one batch, the condition encoded once): for each agent
            slot one candidate is kept with probability proportional to
            M_A(start) x M_A(end). Every start and end is still the diffusion
            model's. 1 = off.
        group_size_probs: Probability of a group of 1, 2, 3, ... people walking
            together (per group, not per agent). The diffusion model generates
            one agent per group; the other members walk beside it (same type and
            pace, start and end offset sideways by ``group_spacing_m``,
            alternating sides, appearance a few ``group_time_s`` later).
            ``(1.0,)`` = no groups. ``crowdes train emitter`` fits it on the
            training recordings.
        group_spacing_m: Side-by-side distance between group members in metres.
        group_time_s: Mean delay in seconds between the appearance of a group's
            first member and each other one (half-normal).
        opening_snap: Probability that a generated start (end) farther than
            ``opening_radius_m`` from every opening of the scene (where its walkable
            area meets the image border, :meth:`~crowdes.scene.Scene.openings`) is
            moved onto the nearest opening of its walkable island (an end onto the
            nearest other opening than its start's); points near an opening are kept.
            1 = always; 0 (default, the paper) = the model's points as they are. The
            shipped default model (for users' maps) has 1; the per-split benchmark
            checkpoints keep 0 (on ETH and HOTEL, whose agents appear at doors and
            where the annotation begins, 1 made Kinem. and DTW much worse).
            Scenes without openings are unaffected; a ``Controls`` spawn /
            destination region still has the last word.
        opening_radius_m: Distance (m) within which a point counts as at an opening.
        opening_fraction: ``(starts, ends)`` in [0, 1]: the shares of starts and ends within
            ``opening_radius_m`` of an opening to aim at, in place of ``opening_snap``: in each
            emitted batch whose own share is below the target the far points are moved with the
            probability that brings its expected share to the target; a batch above it keeps its
            share (so over a run the share is at least the target). Fitted on
            recordings by :func:`~crowdes.emitter.fit_opening_fraction`. None (default) =
            ``opening_snap`` decides. Not used by the shipped or the benchmark checkpoints: on
            ETH and HOTEL it made Kinem. and DTW worse (docs/emitter.md, "Openings").
        class_walk_ratio: Per :class:`~crowdes.scene.SemanticClass`, the share of real
            walking on the class divided by its share of the walkable area, measured on
            training recordings with known semantics
            (:func:`~crowdes.emitter.fit_class_walk_ratio`); None = not learned (every
            walkable class alike, the paper).
        appearance_power: The start proposals (and the guidance weights) follow
            M_A ** this power on scenes the training did not see. M_A is the paper's
            *binary* "someone appears or leaves here" map, so as a density it spreads a
            cell with one start as much as a cell with fifty: 1 (default) = M_A as it is.
        appearance_power_seen: The power on scenes of a camera the training saw
            (``seen_scenes``, matched by :func:`crowdes.emitter.same_scene`): there the layout
            net has learned where people come and go, and a higher power turns its map into their frequency. Fitted on
            the training recordings by :func:`crowdes.training.fit_appearance_power`
            (``crowdes train appearance``); None = ``appearance_power`` everywhere.
        seen_scenes: Camera signatures (:func:`crowdes.emitter.scene_fingerprint`: extent and
            coarse walkable map) of the cameras with two or more training recordings, stored by
            that fit (a camera seen once is not: its one crowd is where the fit cannot measure the power).
        seen_openings: ``(signature, starts, ends)`` per camera with two or more training
            recordings: the shares of their real starts and ends within ``opening_radius_m`` of an
            opening (:func:`~crowdes.emitter.fit_opening_fraction`), which the emitter aims at
            on that camera's scenes (as ``opening_fraction`` does everywhere); stored by
            :func:`crowdes.training.fit_appearance_power` where it scored better; () = none.
        seen_starts: ``(signature, density)`` per camera with two or more training recordings: where
            their real people appear and leave (:func:`~crowdes.emitter.fit_start_density`, stored as
            :data:`~crowdes.emitter.DENSITY_CELLS` squared cells of two hex digits), which that camera's
            start proposals and guidance weights follow instead of M_A; stored by
            :func:`crowdes.training.fit_appearance_power` where it scored better; () = none.
        seen_population: ``(signature, P)`` per camera whose one long training recording forecast its
            own last stretch better from the stretch before it than from all of it
            (:func:`~crowdes.emitter.fit_recent_population`): the count histogram (agents 0..K-1) of
            that recording's last stretch, which replaces the layout net's P on that camera's scenes
            (a user's population still overrides it); () = none.
        class_min_ratio: On a scene with known semantics, walkable classes whose
            ``class_walk_ratio`` is below this are not walked on (paths, starts and ends
            keep to the preferred ground, unless that would leave less than a quarter of
            the walkable area); 0 = off.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    fps: float = Field(default=5.0, gt=0.0)
    window_frames: int = Field(default=50, ge=1)
    max_agents: int = Field(default=64, ge=1)
    sampler: Literal["ddim", "dpmpp_2m"] = "dpmpp_2m"
    num_inference_steps: int = Field(default=5, ge=1)
    eta: float = Field(default=0.0, ge=0.0, le=1.0)
    map_blur_cells: float = Field(default=1.0, ge=0.0)
    population_correlation: float = Field(default=0.3, ge=0.0, lt=1.0)
    population_block: int = Field(default=20, ge=1, le=1000)
    population_rule: Literal["feedback", "chain", "paper"] = "feedback"
    guidance_candidates: int = Field(default=4, ge=1, le=32)
    group_size_probs: tuple[float, ...] = Field(default=(1.0,), min_length=1, max_length=8)
    group_spacing_m: float = Field(default=0.75, gt=0.0, le=5.0)
    group_time_s: float = Field(default=0.15, ge=0.0, le=10.0)
    opening_snap: float = Field(default=0.0, ge=0.0, le=1.0)
    opening_radius_m: float = Field(default=1.0, gt=0.0, le=20.0)
    opening_fraction: tuple[float, float] | None = None
    class_walk_ratio: tuple[float, ...] | None = Field(default=None, min_length=7, max_length=7)
    class_min_ratio: float = Field(default=0.5, ge=0.0)
    appearance_power: float = Field(default=1.0, ge=0.25, le=16.0)
    appearance_power_seen: float | None = Field(default=None, ge=0.25, le=16.0)
    seen_scenes: tuple[str, ...] = Field(default=(), max_length=4096)
    seen_openings: tuple[tuple[str, float, float], ...] = Field(default=(), max_length=4096)
    seen_starts: tuple[tuple[str, str], ...] = Field(default=(), max_length=4096)
    seen_population: tuple[tuple[str, tuple[float, ...]], ...] = Field(default=(), max_length=4096)

    @field_validator("opening_fraction")
    @classmethod
    def _check_fraction(cls, v: tuple[float, float] | None) -> tuple[float, float] | None:
        if v is not None and not all(0.0 <= f <= 1.0 for f in v):
            raise ValueError(f"opening_fraction must be two shares in [0, 1] (starts, ends), got {v}")
        return v

    @field_validator("seen_openings")
    @classmethod
    def _check_seen_openings(cls, v: tuple[tuple[str, float, float], ...]) -> tuple[tuple[str, float, float], ...]:
        for sig, fs, fe in v:
            if not (0.0 <= fs <= 1.0 and 0.0 <= fe <= 1.0):
                raise ValueError(f"seen_openings: shares must be in [0, 1], got {fs}, {fe} for {sig[:20]!r}")
        return v

    @field_validator("seen_starts")
    @classmethod
    def _check_seen_starts(cls, v: tuple[tuple[str, str], ...]) -> tuple[tuple[str, str], ...]:
        from crowdes.emitter._density import decode_density

        for sig, text in v:
            try:
                decode_density(text)
            except ValidationError as e:
                raise ValueError(f"seen_starts: {e} (camera {sig[:20]!r})") from None
        return v

    @field_validator("seen_population")
    @classmethod
    def _check_seen_population(cls, v: tuple[tuple[str, tuple[float, ...]], ...]
                               ) -> tuple[tuple[str, tuple[float, ...]], ...]:
        for sig, probs in v:
            p = np.asarray(probs, dtype=np.float64)
            if p.size < 2 or not np.all(np.isfinite(p)) or (p < 0).any() or p.sum() <= 0:
                raise ValueError(f"seen_population: P must be 2+ finite values >= 0, not all 0, got "
                                 f"{list(p[:8])} for camera {sig[:20]!r}")
        return v

    @field_validator("population_block")
    @classmethod
    def _check_block(cls, v: int) -> int:
        if v == 2:
            raise ValueError("population_block must be 1 (no blocks) or at least 3 windows, got 2")
        return v

    @field_validator("group_size_probs")
    @classmethod
    def _check_group_sizes(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        return normalised_shares(v, "group_size_probs")


class EmitterStats(Record):
    """Training statistics the emitter needs at run time (stored in ``config.json``).

    Attributes:
        mean: (7,) mean of the agent vector (:data:`AGENT_FIELDS`).
        std: (7,) standard deviation (floored, so constant fields stay finite).
        type_probs: (3,) share of each :class:`~crowdes.params.AgentType` among training agents.
        pace_quantiles: Per type id (as text): 101 pace quantiles (m/s), empty if unseen.
        pace_range: Per type id: (low, high) pace clip range in m/s.
        density_per_m2: Mean agents per walkable square metre in training (prior).
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    mean: tuple[float, ...]
    std: tuple[float, ...]
    type_probs: tuple[float, float, float]
    pace_quantiles: dict[str, tuple[float, ...]]
    pace_range: dict[str, tuple[float, float]]
    density_per_m2: float = Field(gt=0.0)


@dataclass(frozen=True)
class SamplingOptions:
    """How one :meth:`~crowdes.emitter.Emitter.emit` call samples the new agents.

    The values are checked where they are used (the scheduler checks the step
    count and ``eta``), with the errors of the scheduler.

    Attributes:
        diffusion: True = the diffusion model; False = the ablation (starts and
            ends drawn from M_A, types and paces from the training statistics,
            uniform appearance times).
        num_inference_steps: Sampler steps (network evaluations); None (or 0) =
            ``EmitterConfig.num_inference_steps``.
        eta: DDIM stochasticity in [0, 1] (``"ddim"`` sampler only); None =
            ``EmitterConfig.eta``.
    """

    diffusion: bool = True
    num_inference_steps: int | None = None
    eta: float | None = None
