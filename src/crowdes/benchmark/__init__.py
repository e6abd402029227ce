"""The paper's benchmark: CrowdES vs SE-ORCA on a held-out split (``crowdes benchmark``).

* :func:`learned_benchmark`: the published protocol (the split's learned
  emitter + simulator generate whole test videos, ``trials`` seeds each).
* :func:`ground_truth_benchmark`: the simulators alone, fed the real test agents.
* :func:`load_split_model` / :func:`training_commands`: the split's
  checkpoints, trained through :mod:`crowdes.training` when missing.
* :func:`format_table`, :func:`format_metrics`, :func:`method_results`,
  :func:`write_json`: tables and JSON of the results.

It uses public functions of the library only (never the CLI).
"""

from __future__ import annotations

from crowdes.benchmark._checkpoints import SIMULATOR_STEPS, load_split_model, training_commands
from crowdes.benchmark._ground_truth import ground_truth_benchmark
from crowdes.benchmark._protocol import learned_benchmark
from crowdes.benchmark._tables import (
    ANNOTATION_MODES,
    EMITTERS,
    METHODS,
    format_metrics,
    format_table,
    method_results,
    write_json,
)

__all__ = [
    "ANNOTATION_MODES",
    "EMITTERS",
    "METHODS",
    "SIMULATOR_STEPS",
    "format_metrics",
    "format_table",
    "ground_truth_benchmark",
    "learned_benchmark",
    "load_split_model",
    "method_results",
    "training_commands",
    "write_json",
]
