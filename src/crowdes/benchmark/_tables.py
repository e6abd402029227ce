"""Names, formatting and JSON of the benchmark's results.

A result is ``{method: {metric: value}}`` with the keys of
:meth:`crowdes.metrics.MetricReport.to_dict`; the learned benchmark adds
``"std"`` (the same shape) and ``"protocol"``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from crowdes.metrics import METRIC_TITLES

__all__ = [
    "ANNOTATION_MODES",
    "BASELINES",
    "EMITTERS",
    "METHODS",
    "format_metrics",
    "format_table",
    "method_results",
    "write_json",
]

EMITTERS = ("learned", "ground-truth")
"""Emitter modes of ``crowdes benchmark``: the learned emitter (the paper's protocol) or the real test agents."""

METHODS = ("crowdes", "se_orca", "vae")
"""The compared methods: the learned CrowdES model, SE-ORCA (surface emitter + ORCA) and the paper's
VAE baseline (a conditional VAE in place of the emitter's diffusion model)."""

BASELINES = ("se_orca", "vae")
"""The baselines ``crowdes benchmark --baselines`` can run next to CrowdES."""

ANNOTATION_MODES = ("none", "auto", "both")
"""Output smoothing of CrowdES: the rollout default, the sigma fitted for the annotation kind, or both rows."""

_SHORT = METRIC_TITLES  # key -> the paper's short title, in the paper's order


def format_metrics(rep: dict[str, float]) -> str:
    """One log line of the eight benchmark metrics of a report.

    >>> format_metrics({"density": 0.01, "collision": 0.5, "travel_time": 3.0})
    'Dens. 0.010, Col. 0.500'
    """
    return ", ".join(f"{_SHORT[k]} {rep[k]:.3f}" for k in _SHORT if k in rep)


def format_table(split: str, res: dict[str, dict[str, float]]) -> str:
    """A Markdown table of the eight benchmark metrics (Col. in percent), one row per method.

    >>> print(format_table("zara1", {"crowdes": {"density": 0.0123, "dtw": 1.0}}))
    | split | method | Dens. | DTW |
    |---|---|---|---|
    | zara1 | crowdes | 0.012 | 1.000 |
    """
    keys = [k for k in _SHORT if all(k in r for r in res.values())]
    lines = ["| split | method | " + " | ".join(_SHORT[k] for k in keys) + " |",
             "|---|---|" + "---|" * len(keys)]
    for m, r in res.items():
        lines.append(f"| {split} | {m} | " + " | ".join(f"{r[k]:.3f}" for k in keys) + " |")
    return "\n".join(lines)


def method_results(result: dict[str, Any]) -> dict[str, dict[str, float]]:
    """The ``{method: {metric: mean}}`` rows of a benchmark result (without ``std`` and ``protocol``).

    >>> method_results({"crowdes": {"dtw": 1.0}, "std": {}, "protocol": {}})
    {'crowdes': {'dtw': 1.0}}
    """
    return {m: result[m] for m in result if m not in ("std", "protocol")}


def write_json(path: str | Path, result: dict[str, Any]) -> None:
    """Write a benchmark result as JSON (one-space indent, keys in their order)."""
    Path(path).write_text(json.dumps(result, indent=1), encoding="utf-8")
