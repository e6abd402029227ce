"""Training loops, datasets of windows and losses (``crowdes train``).

Whole-checkpoint entry points (torch is imported when one runs):
:func:`train_all` (the default model), :func:`train_emitter_checkpoint` and
:func:`train_simulator_checkpoint` (one component on a benchmark split, as
``crowdes train emitter`` / ``crowdes train simulator``).
"""

from crowdes.training.all import train_all, train_emitter_checkpoint, train_simulator_checkpoint

__all__ = ["train_all", "train_emitter_checkpoint", "train_simulator_checkpoint"]
