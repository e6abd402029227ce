"""The crowd emitter: who enters the scene, when, where from, where to, how fast.

:class:`Emitter` predicts a scene's spatial layout (:class:`Layout`), decides how
many agents each window brings (the population rule, :class:`PopulationState`)
and samples their :class:`~crowdes.params.AgentParams` with the conditional
diffusion model, stepped by a scheduler (:class:`Sampler`; injectable).
:class:`CurrentCrowd` is the crowd in the scene when a window starts.

Modules: ``_config`` (records, constants), ``_features`` (scene input maps and
other network inputs), ``_layout`` (:class:`Layout`), ``_predict`` (a scene's layout from the
layout net and its camera's settings), ``_population`` (the
target chain and its blocks), ``_groups`` (groups walking together),
``_crowd`` (:class:`CurrentCrowd`), ``_openings`` (starts and ends at the
scene's openings), ``_density`` (a trained camera's own density of starts), ``_recency`` (its recent crowd level), ``_classes`` (the semantic classes people walk on), ``_sampling`` (sampler interface, draws,
raw vectors -> agents), ``_emitter`` (:class:`Emitter`).
"""

from __future__ import annotations

from crowdes.emitter._classes import fit_class_walk_ratio, walking_classes, walking_scene
from crowdes.emitter._config import (
    AGENT_FIELDS,
    CHECKPOINT_VERSION,
    EmitterConfig,
    EmitterStats,
    SamplingOptions,
)
from crowdes.emitter._crowd import CurrentCrowd
from crowdes.emitter._density import (
    DENSITY_CELLS,
    decode_density,
    encode_density,
    fit_start_density,
)
from crowdes.emitter._emitter import BACKBONES, Emitter
from crowdes.emitter._features import (
    blur_normalise,
    cell_areas,
    global_condition,
    positions_map,
    scene_extent_m,
    scene_input_maps,
)
from crowdes.emitter._groups import snap_beside
from crowdes.emitter._layout import Layout, same_scene, scene_fingerprint
from crowdes.emitter._openings import fit_opening_fraction
from crowdes.emitter._population import PopulationState, block_length, next_quantile
from crowdes.emitter._recency import RECENCY_FRACTIONS, count_series, fit_recent_population
from crowdes.emitter._sampling import Sampler

__all__ = [
    "AGENT_FIELDS",
    "BACKBONES",
    "CHECKPOINT_VERSION",
    "DENSITY_CELLS",
    "RECENCY_FRACTIONS",
    "CurrentCrowd",
    "Emitter",
    "EmitterConfig",
    "EmitterStats",
    "Layout",
    "PopulationState",
    "Sampler",
    "SamplingOptions",
    "block_length",
    "blur_normalise",
    "cell_areas",
    "count_series",
    "decode_density",
    "encode_density",
    "fit_class_walk_ratio",
    "fit_opening_fraction",
    "fit_recent_population",
    "fit_start_density",
    "global_condition",
    "next_quantile",
    "positions_map",
    "same_scene",
    "scene_extent_m",
    "scene_fingerprint",
    "scene_input_maps",
    "snap_beside",
    "walking_classes",
    "walking_scene",
]
