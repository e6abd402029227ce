"""A benchmark split's CrowdES model: per-split checkpoints, trained when missing.

The checkpoints live in ``ROOT/SPLIT/emitter`` and ``ROOT/SPLIT/simulator``
(the VAE baseline's emitter in ``ROOT/SPLIT/emitter_vae``). A missing one is
trained with :func:`crowdes.training.train_emitter_checkpoint` /
:func:`crowdes.training.train_simulator_checkpoint` with the settings of the
documented commands (:func:`training_commands`, :func:`vae_training_command`);
:func:`train_component` trains one with extra settings (the ablations).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

from crowdes.errors import ValidationError

if TYPE_CHECKING:
    from crowdes.pipeline import CrowdES

__all__ = ["SIMULATOR_STEPS", "VAE_DIR", "load_split_model", "load_vae_model", "train_component",
           "training_commands", "vae_training_command"]

SIMULATOR_STEPS = 1500
"""Optimiser steps of a split simulator trained by the benchmark (``--max-steps`` of the documented command)."""

EMITTER_STEPS = 4000
"""Agent-model steps of a split emitter trained by the benchmark (``--diffusion-steps`` of the documented
command; 1000 before 0.7.0: too few for the denoiser to learn the trips of a scene, docs/benchmarks.md)."""

_COMPONENTS = ("emitter", "simulator")
VAE_DIR = "emitter_vae"
"""Folder (under ``ROOT/SPLIT``) of the VAE baseline's emitter checkpoint."""


def training_commands(split: str, root: Path, data_dir: Any, device: str = "cpu") -> list[list[str]]:
    """The ``crowdes`` command lines that train a split's checkpoints (what the benchmark runs when missing).

    :func:`load_split_model` trains with the same settings through
    :mod:`crowdes.training`'s functions.

    >>> [c[:3] for c in training_commands("zara1", Path("ck"), "data")]
    [['train', 'emitter', '--split'], ['train', 'simulator', '--split'], ['train', 'appearance', '--split'], ['train', 'smoothing', '--split']]
    """
    common = ["--split", split, "--seed", "0", "--device", device]
    if data_dir is not None:
        common += ["--data-dir", str(data_dir)]
    return [
        ["train", "emitter", *common, "--out", str(root / split / "emitter"), "--diffusion-steps", str(EMITTER_STEPS),
         "--quiet"],
        ["train", "simulator", *common, "--out", str(root / split / "simulator"),
         "--max-steps", str(SIMULATOR_STEPS), "--no-progress"],
        # the power of M_A on the training cameras (0.10.0), then the pipeline's output smoothing (0.8.0),
        # both fitted on its own crowds on the training maps
        *(["train", fit, "--split", split, "--device", device,
           *(["--data-dir", str(data_dir)] if data_dir is not None else []), "--model", str(root / split), "--quiet"]
          for fit in ("appearance", "smoothing")),
    ]


def vae_training_command(split: str, root: Path, data_dir: Any, device: str = "cpu") -> list[str]:
    """The command line that trains a split's VAE-baseline emitter (the documented emitter command
    plus ``--backbone vae``, reusing the split emitter's layout net).

    >>> vae_training_command("zara1", Path("ck"), None)[-4:]
    ['--backbone', 'vae', '--layout-from', 'ck/zara1/emitter']
    >>> training_commands("zara1", Path("ck"), None)[0][-3:]
    ['--diffusion-steps', '4000', '--quiet']
    """
    argv = training_commands(split, root, data_dir, device)[0]
    argv[argv.index("--out") + 1] = str(root / split / VAE_DIR)
    return [*argv, "--backbone", "vae", "--layout-from", str(root / split / "emitter")]


def train_component(component: str, split: str, out: Path, *, data_dir: Any, device: str,
                    log: Callable[[str], None], settings: dict[str, Any] | None = None,
                    layout_from: Path | None = None, net: dict[str, Any] | None = None,
                    steps: dict[str, int] | None = None) -> None:
    """Train one component as its documented command does (seed 0, no progress bars), plus options.

    Args:
        component: ``"emitter"`` or ``"simulator"``.
        split: Benchmark split name.
        out: Checkpoint directory to write.
        data_dir: Dataset root.
        device: Torch device.
        log: Receives progress lines.
        settings: Emitter :class:`~crowdes.training.emitter.TrainSettings` overrides.
        layout_from: Emitter checkpoint whose layout net is reused.
        net: Simulator :class:`~crowdes.models.simulator_net.SimulatorNetConfig` overrides.
        steps: Budget overrides for tests: ``{"max_steps": n}`` (simulator) or
            ``{"diffusion_steps": n, "layout_steps": n}`` (emitter; merged into ``settings``).
    """
    import torch

    from crowdes.models.simulator_net import SimulatorNetConfig
    from crowdes.training import train_emitter_checkpoint, train_simulator_checkpoint
    from crowdes.training.emitter import TrainSettings

    threads = torch.get_num_threads()
    budget = dict(steps or {})
    # the documented command: the trainer's defaults with --diffusion-steps EMITTER_STEPS
    em_kw: dict[str, Any] = {"settings": TrainSettings(**{"diffusion_steps": EMITTER_STEPS, **(settings or {}),
                                                          **(budget if component == "emitter" else {})})}
    if layout_from is not None:
        em_kw["layout_from"] = layout_from
    sim_kw: dict[str, Any] = {"net_config": SimulatorNetConfig(**net)} if net else {}
    try:
        if component == "emitter":
            train_emitter_checkpoint(split, out, data_dir=data_dir, seed=0, device=device, progress=False, **em_kw)
        else:
            train_simulator_checkpoint(split, out, data_dir=data_dir, seed=0, device=device,
                                       max_steps=budget.get("max_steps", SIMULATOR_STEPS), progress=False,
                                       log=lambda s: log(f"  smoothing fit: {s}"), **sim_kw)
    finally:
        torch.set_num_threads(threads)  # the simulator trainer sets its own thread count
    log(f"saved the {split} {component} checkpoint to {out}")


def _ensure_checkpoint(out: Path, split: str, what: str, argv: list[str], train_missing: bool,
                       say: Callable[[str], None], train: Callable[[], None]) -> None:
    """Train the checkpoint ``out`` with ``train()`` when it has no ``config.json`` (or raise, naming the
    command ``crowdes argv`` that makes it, when ``train_missing`` is False)."""
    if (out / "config.json").is_file():
        return
    if not train_missing:
        raise ValidationError(f"no {what} checkpoint at {out} (train one with crowdes {' '.join(argv)})")
    say(f"training the {split} {what}: crowdes {' '.join(argv)}")
    train()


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
    commands = training_commands(split, root, data_dir, device)
    for comp, argv in zip(_COMPONENTS, commands[:2], strict=True):
        _ensure_checkpoint(dirs[comp], split, comp, argv, train_missing, say,
                           partial(train_component, comp, split, dirs[comp], data_dir=data_dir, device=device, log=say))
    refit = _fit_appearance(root, split, data_dir, device, commands[2], train_missing, say)
    sim = Simulator.from_pretrained(dirs["simulator"])
    if refit or not sim.meta.get("crowd_smoothing"):
        # a checkpoint from before 0.8.0 (or trained by the first two commands only): fit when allowed,
        # else its rules' smoothing stays (a log line says so)
        if train_missing:
            from crowdes.training import fit_model_smoothing

            say(f"fitting the {split} crowd smoothing: crowdes {' '.join(commands[3])}")
            fit_model_smoothing(root / split, split=split, data_dir=data_dir, device=device)
            sim = Simulator.from_pretrained(dirs["simulator"])
        else:
            say(f"{dirs['simulator']}: no crowd smoothing fit (crowdes {' '.join(commands[3])}); "
                f"smoothing {sim.rules.smoothing_s:g} s")
    return CrowdES(Emitter.from_pretrained(dirs["emitter"]), sim).to(device)



def _fit_appearance(root: Path, split: str, data_dir: Any, device: str, argv: list[str], train_missing: bool,
                    say: Callable[[str], None]) -> bool:
    """Fit the split emitter's M_A power where its checkpoint has none, or one from before the start
    densities and recent levels (0.11.0), and training is allowed: True if fitted."""
    from crowdes.emitter import Emitter

    d = root / split / "emitter"
    em = Emitter.from_pretrained(d)  # one read: its fit record and, without one, its power
    fit = em.training_info.get("appearance_fit")
    if isinstance(fit, dict) and "population_scores" in fit:
        return False
    if not train_missing:
        what = "no appearance fit" if fit is None else "an appearance fit without the start densities / recent levels"
        say(f"{d}: {what} (crowdes {' '.join(argv)}); used as it is")
        return False
    from crowdes.training import fit_model_appearance

    say(f"fitting the {split} M_A power: crowdes {' '.join(argv)}")
    fit_model_appearance(root / split, split=split, data_dir=data_dir, device=device)
    return True


def load_vae_model(
    split: str,
    root: str | Path,
    *,
    data_dir: str | Path | None,
    device: str = "cpu",
    train_missing: bool = True,
    log: Callable[[str], None] | None = None,
) -> CrowdES:
    """The split's VAE baseline: the emitter of ``root/split/emitter_vae`` with the split's simulator.

    The VAE emitter (a conditional VAE in place of the diffusion model, the split
    emitter's own layout net and population model) is trained when missing by
    :func:`vae_training_command`'s settings (the split's emitter and simulator
    first, when they are missing too).

    Raises:
        ValidationError: A checkpoint is missing and ``train_missing`` is False.
    """
    from crowdes.emitter import Emitter
    from crowdes.pipeline import CrowdES

    say = log or (lambda _s: None)
    root = Path(root)
    base = load_split_model(split, root, data_dir=data_dir, device=device, train_missing=train_missing, log=log)
    out = root / split / VAE_DIR
    _ensure_checkpoint(out, split, "VAE emitter", vae_training_command(split, root, data_dir, device), train_missing,
                       say, lambda: train_component("emitter", split, out, data_dir=data_dir, device=device, log=say,
                                                    settings={"backbone": "vae"}, layout_from=root / split / "emitter"))
    return CrowdES(Emitter.from_pretrained(out), base.simulator).to(device)
