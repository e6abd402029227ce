"""A benchmark split's CrowdES model: per-split checkpoints, trained when missing.

The checkpoints live in ``ROOT/SPLIT/emitter`` and ``ROOT/SPLIT/simulator``.
A missing one is trained with :func:`crowdes.training.train_emitter_checkpoint`
/ :func:`crowdes.training.train_simulator_checkpoint` with the settings of
the documented commands (:func:`training_commands`).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from crowdes.errors import ValidationError

if TYPE_CHECKING:
    from crowdes.pipeline import CrowdES

__all__ = ["SIMULATOR_STEPS", "load_split_model", "training_commands"]

SIMULATOR_STEPS = 1500
"""Optimiser steps of a split simulator trained by the benchmark (``--max-steps`` of the documented command)."""

_COMPONENTS = ("emitter", "simulator")


def training_commands(split: str, root: Path, data_dir: Any, device: str = "cpu") -> list[list[str]]:
    """The ``crowdes`` command lines that train a split's checkpoints (what the benchmark runs when missing).

    :func:`load_split_model` trains with the same settings through
    :mod:`crowdes.training`'s functions.

    >>> [c[:3] for c in training_commands("zara1", Path("ck"), "data")]
    [['train', 'emitter', '--split'], ['train', 'simulator', '--split']]
    """
    common = ["--split", split, "--seed", "0", "--device", device]
    if data_dir is not None:
        common += ["--data-dir", str(data_dir)]
    return [
        ["train", "emitter", *common, "--out", str(root / split / "emitter"), "--quiet"],
        ["train", "simulator", *common, "--out", str(root / split / "simulator"),
         "--max-steps", str(SIMULATOR_STEPS), "--no-progress"],
    ]


def _train(component: str, split: str, out: Path, *, data_dir: Any, device: str,
           log: Callable[[str], None]) -> None:
    """Train one missing component as its documented command does (seed 0, no progress bars)."""
    import torch

    from crowdes.training import train_emitter_checkpoint, train_simulator_checkpoint

    threads = torch.get_num_threads()
    try:
        if component == "emitter":
            train_emitter_checkpoint(split, out, data_dir=data_dir, seed=0, device=device, progress=False)
        else:
            train_simulator_checkpoint(split, out, data_dir=data_dir, seed=0, device=device,
                                       max_steps=SIMULATOR_STEPS, progress=False,
                                       log=lambda s: log(f"  smoothing fit: {s}"))
    finally:
        torch.set_num_threads(threads)  # the simulator trainer sets its own thread count
    log(f"saved the {split} {component} checkpoint to {out}")


def load_split_model(
    split: str,
    root: str | Path,
    *,
    data_dir: str | Path | None,
    device: str = "cpu",
    train_missing: bool = True,
    log: Callable[[str], None] | None = None,
) -> CrowdES:
    """The split's CrowdES model from ``root/split/{emitter,simulator}``.

    Args:
        split: Benchmark split name (eth, hotel, univ, zara1, zara2, sdd, gcs, edin).
        root: Checkpoint root.
        data_dir: Dataset root (``$CROWDES_DATA`` when None), for training.
        device: Torch device of the model (and of the training).
        train_missing: Train a missing checkpoint (else raise).
        log: Receives progress lines (silent when None).

    Returns:
        The model, on ``device``.

    Raises:
        ValidationError: A checkpoint is missing and ``train_missing`` is False.
    """
    from crowdes.emitter import Emitter
    from crowdes.pipeline import CrowdES
    from crowdes.simulator import Simulator

    say = log or (lambda _s: None)
    root = Path(root)
    dirs = {c: root / split / c for c in _COMPONENTS}
    for comp, argv in zip(_COMPONENTS, training_commands(split, root, data_dir, device), strict=True):
        if (dirs[comp] / "config.json").is_file():
            continue
        if not train_missing:
            raise ValidationError(f"no {comp} checkpoint at {dirs[comp]} (train one with crowdes {' '.join(argv)})")
        say(f"training the {split} {comp}: crowdes {' '.join(argv)}")
        _train(comp, split, dirs[comp], data_dir=data_dir, device=device, log=say)
    return CrowdES(Emitter.from_pretrained(dirs["emitter"]), Simulator.from_pretrained(dirs["simulator"])).to(device)
