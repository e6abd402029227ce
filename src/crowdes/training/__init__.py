"""Training loops, datasets of windows and losses (``crowdes train``).

Whole-checkpoint entry points (torch is imported when one runs):
:func:`train_all` (the default model), :func:`train_emitter_checkpoint` and
:func:`train_simulator_checkpoint` (one component on a benchmark split, as
``crowdes train emitter`` / ``crowdes train simulator``), :func:`fit_crowd_smoothing` (the
output smoothing of a trained pipeline, fitted on the crowds it generates on its training maps:
``crowdes train smoothing``), :func:`fit_appearance_power` (the power of M_A on the training
cameras: ``crowdes train appearance``).
"""

from crowdes.training._appearance import fit_appearance_power
from crowdes.training._crowd_smoothing import fit_crowd_smoothing
from crowdes.training.all import train_all, train_emitter_checkpoint, train_simulator_checkpoint
from crowdes.training.appearance import fit_model_appearance
from crowdes.training.smoothing import fit_model_smoothing

__all__ = ["fit_appearance_power", "fit_crowd_smoothing", "fit_model_appearance", "fit_model_smoothing", "train_all",
           "train_emitter_checkpoint",
           "train_simulator_checkpoint"]
