"""Compatibility re-exports: the learned benchmark lives in :mod:`crowdes.benchmark`."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from crowdes.benchmark import (
    SIMULATOR_STEPS,
    learned_benchmark,
    load_split_model,
    training_commands,
)

__all__ = ["SIMULATOR_STEPS", "learned_benchmark", "training_commands"]


def _split_model(split: str, root: Path, *, data_dir: Any, device: str, say: Callable[[str], None],
                 train_missing: bool) -> Any:
    """Old name of :func:`crowdes.benchmark.load_split_model` (``say`` is its ``log``)."""
    return load_split_model(split, root, data_dir=data_dir, device=device, train_missing=train_missing, log=say)
