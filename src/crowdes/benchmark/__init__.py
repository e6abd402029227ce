"""The paper's benchmark: CrowdES vs SE-ORCA on a held-out split (``crowdes benchmark``).

* :func:`learned_benchmark`: the published protocol (the split's learned
  emitter + simulator generate whole test videos, ``trials`` seeds each).
* :func:`ground_truth_benchmark`: the simulators alone, fed the real test agents.
* :func:`load_split_model` / :func:`training_commands`: the split's
  checkpoints, trained through :mod:`crowdes.training` when missing;
  :func:`load_vae_model` / :func:`vae_training_command`: the VAE baseline's.
* :func:`benchmark_models`: the protocol for any models (the ablations,
  :mod:`crowdes.benchmark._ablate` / ``crowdes ablate``).
* :func:`format_table`, :func:`format_metrics`, :func:`method_results`,
  :func:`write_json`: tables and JSON of the results.

It uses public functions of the library only (never the CLI).
"""

from __future__ import annotations

from crowdes.benchmark._ablate import (
    ABLATION_TABLES,
    PAPER_ABLATIONS,
    Variant,
    ablation_variants,
    format_ablation,
    run_ablation,
)
from crowdes.benchmark._checkpoints import (
    EMITTER_STEPS,
    SIMULATOR_STEPS,
    VAE_DIR,
    load_split_model,
    load_vae_model,
    train_component,
    training_commands,
    vae_training_command,
)
from crowdes.benchmark._ground_truth import ground_truth_benchmark
from crowdes.benchmark._protocol import benchmark_models, learned_benchmark
from crowdes.benchmark._tables import (
    ANNOTATION_MODES,
    BASELINES,
    EMITTERS,
    METHODS,
    format_metrics,
    format_table,
    method_results,
    write_json,
)

__all__ = [
    "ABLATION_TABLES",
    "ANNOTATION_MODES",
    "BASELINES",
    "EMITTERS",
    "EMITTER_STEPS",
    "METHODS",
    "PAPER_ABLATIONS",
    "SIMULATOR_STEPS",
    "VAE_DIR",
    "Variant",
    "ablation_variants",
    "benchmark_models",
    "format_ablation",
    "format_metrics",
    "format_table",
    "ground_truth_benchmark",
    "learned_benchmark",
    "load_split_model",
    "load_vae_model",
    "method_results",
    "run_ablation",
    "train_component",
    "training_commands",
    "vae_training_command",
    "write_json",
]
