"""Whole-checkpoint training entry points over the components' trainers.

* :func:`train_all` (``crowdes train all``): the default CrowdES model
  (emitter + simulator) on every ETH/UCY recording
  (``crowdes.datasets.ETH_UCY``), written as a
  :class:`~crowdes.pipeline.CrowdES` checkpoint directory (``config.json``,
  ``emitter/``, ``simulator/``) -- the layout of the model shipped in
  ``crowdes/assets/default``.
* :func:`train_emitter_checkpoint` / :func:`train_simulator_checkpoint`: one
  component on a benchmark split's training recordings, saved as a checkpoint
  directory: what ``crowdes train emitter`` / ``crowdes train simulator`` do
  with the same settings (the benchmark trains its missing split checkpoints
  with them).

All of them call the components' own trainers
(:func:`crowdes.training.emitter.train_emitter`,
:func:`crowdes.training.simulator.train_simulator`).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from crowdes.models.simulator_net import SimulatorNetConfig
    from crowdes.training.emitter import TrainSettings
    from crowdes.training.simulator import SimulatorTrainConfig

__all__ = ["register_train", "train_all", "train_emitter_checkpoint", "train_simulator_checkpoint"]


def train_all(
    data_dir: str | Path | None,
    out: str | Path,
    *,
    recordings: Sequence[str] | None = None,
    seed: int = 0,
    device: str = "cpu",
    emitter_settings: dict[str, Any] | None = None,
    simulator_steps: int | None = None,
    simulator_epochs: float | None = None,
    opening_snap: float | None = None,
    class_ratio_split: str | None = None,
    fit_smoothing: bool = True,
    fit_appearance: bool = True,
    progress: bool = True,
) -> dict[str, Any]:
    """Train and save the default model.

    Args:
        data_dir: Dataset root (``$CROWDES_DATA`` when None).
        out: Checkpoint directory to write.
        recordings: Recording names (default: all of ``crowdes.datasets.ETH_UCY``).
        seed: Seed of both trainers.
        device: Torch device.
        emitter_settings: Overrides of :class:`crowdes.training.emitter.TrainSettings`.
        simulator_steps: Cap on the simulator's optimiser steps.
        simulator_epochs: Simulator passes over the data (its default otherwise).
        opening_snap: The emitter's ``opening_snap`` (None: the config default, 0); the shipped
            model has 1 (starts and ends at the openings of users' maps, docs/emitter.md).
        class_ratio_split: Fit the emitter's ``class_walk_ratio`` on this benchmark split's
            training recordings with known semantics (``"sdd"`` for the shipped model: the
            ETH/UCY maps are binary), recorded in ``training_info["class_walk_ratio_fit"]``.
        fit_smoothing: Then fit the saved model's output smoothing on the crowds it generates
            on the training recordings (:func:`~crowdes.training.smoothing.fit_model_smoothing`,
            what ``crowdes train smoothing --model OUT`` does), stored in ``simulator/config.json``.
        fit_appearance: Before that, fit the emitter's M_A power on the training cameras
            (:func:`~crowdes.training.appearance.fit_model_appearance`, what ``crowdes train
            appearance --model OUT`` does), stored in ``emitter/config.json``.
        progress: Progress bars.

    Returns:
        The training summary written into ``config.json``'s ``info``.

    Raises:
        DatasetError: ``class_ratio_split`` has no training recording with known semantics.
    """
    from crowdes.datasets import ETH_UCY, load
    from crowdes.pipeline import CrowdES
    from crowdes.training.emitter import MAX_POPULATION, TrainSettings, train_emitter
    from crowdes.training.simulator import (
        SimulatorTrainConfig,
        train_simulator,
        training_recordings,
    )

    names = tuple(recordings) if recordings else tuple(ETH_UCY)
    recs = [load(n, data_dir=data_dir) for n in names]
    t0 = time.perf_counter()
    em, einfo = train_emitter(
        recs, seed=seed, device=device, max_population=MAX_POPULATION["eth_ucy"],
        settings=TrainSettings(**(emitter_settings or {})), progress=progress,
    )
    em = _shipped_fields(em, opening_snap, class_ratio_split, data_dir)
    t_em = time.perf_counter() - t0
    tc_kw: dict[str, Any] = {"seed": seed}
    if simulator_steps is not None:
        tc_kw["max_steps"] = simulator_steps
    if simulator_epochs is not None:
        tc_kw["epochs"] = simulator_epochs
    res = train_simulator(training_recordings(recs, fps=em.config.fps), train_config=SimulatorTrainConfig(**tc_kw),
                          device=device, progress=progress)
    t_sim = time.perf_counter() - t0 - t_em
    info = {
        "name": "default",
        "training_data": list(names),
        "seed": seed,
        "emitter": {"settings": einfo["settings"], "seconds": round(t_em, 1),
                    "diffusion_loss_first_last": einfo["diffusion_loss_first_last"]},
        "simulator": {"steps": len(res.history), "seconds": round(t_sim, 1), "n_train": res.n_train,
                      "val": {k[4:]: round(v, 5) for k, v in (next(
                          (h for h in reversed(res.history) if "val_l1" in h), {})).items() if k.startswith("val_")}},
    }
    model = CrowdES(em.to("cpu"), res.simulator.to("cpu"), info=info)
    model.save_pretrained(out)
    _post_fits(out, list(names), data_dir, device, appearance=fit_appearance, smoothing=fit_smoothing)
    return info


def _post_fits(out: str | Path, names: list[str], data_dir: Any, device: str, *, appearance: bool,
               smoothing: bool) -> None:
    """The fits on the saved model's own crowds, from the checkpoint as ``crowdes train appearance`` /
    ``crowdes train smoothing --model OUT`` do: M_A's power first (it changes the crowds), then the smoothing."""
    from crowdes.training.appearance import fit_model_appearance
    from crowdes.training.smoothing import fit_model_smoothing

    if appearance:
        fit_model_appearance(out, recordings=names, data_dir=data_dir, device=device)
    if smoothing:
        fit_model_smoothing(out, recordings=names, data_dir=data_dir, device=device)


def _shipped_fields(em: Any, opening_snap: float | None, class_ratio_split: str | None, data_dir: Any) -> Any:
    """``em`` with the shipped model's emitter options: ``opening_snap`` and a class preference
    fitted on another split's recordings with known semantics."""
    from crowdes.emitter import fit_class_walk_ratio

    upd: dict[str, Any] = {}
    if opening_snap is not None:
        upd["opening_snap"] = float(opening_snap)
    if class_ratio_split is not None:
        from crowdes.datasets import benchmark_split
        from crowdes.errors import DatasetError

        recs = [r for r in benchmark_split(class_ratio_split, data_dir=data_dir).train if r.scene.semantics_known]
        ratio = fit_class_walk_ratio(recs)
        if ratio is None:
            raise DatasetError(f"--class-ratio-split {class_ratio_split}: no training recording with known "
                               "semantics (a semantic map) to fit the class preference on")
        upd["class_walk_ratio"] = ratio
        em.training_info["class_walk_ratio_fit"] = {
            "recordings": sorted(r.name for r in recs),
            "note": f"fitted with crowdes.emitter.fit_class_walk_ratio on the {class_ratio_split} benchmark's "
                    "training recordings with known semantics",
        }
    if upd:
        em.config = em.config.model_copy(update=upd)
    return em


def train_emitter_checkpoint(
    split: str,
    out: str | Path,
    *,
    data_dir: str | Path | None = None,
    seed: int = 0,
    device: str = "cpu",
    settings: TrainSettings | None = None,
    progress: bool = True,
    layout_from: str | Path | None = None,
) -> dict[str, Any]:
    """Train a split's emitter and save it to ``out`` (what ``crowdes train emitter`` does).

    The emitter is trained on the split's training recordings with K =
    ``MAX_POPULATION`` of the recordings' dataset family (128 when unknown);
    ``training_info["split"]`` records the split.

    Args:
        split: Benchmark split name (eth, hotel, univ, zara1, zara2, sdd, gcs, edin).
        out: Checkpoint directory to write (``config.json``, ``emitter.pt``).
        data_dir: Dataset root (``$CROWDES_DATA`` when None).
        seed: Seed of the trainer (same seed and thread count -> same checkpoint).
        device: Torch device.
        settings: Hyper-parameters (the defaults of :class:`~crowdes.training.emitter.TrainSettings`
            when None).
        progress: Progress bars.
        layout_from: An emitter checkpoint whose layout net (and population
            model) is reused: only the agent model is trained
            (``training_info["layout_from"]`` records it).

    Returns:
        The trainer's info (timings in ``info["seconds"]``, loss curves).

    Raises:
        DatasetError: The split has no training recordings.
    """
    from crowdes.datasets import benchmark_split
    from crowdes.errors import DatasetError
    from crowdes.training.emitter import MAX_POPULATION, TrainSettings, train_emitter

    sp = benchmark_split(split, data_dir=data_dir)
    if not sp.train:
        raise DatasetError(f"split {split!r}: no training recordings found (missing: {sp.missing})")
    family = sp.train[0].dataset
    layout_net = None
    if layout_from is not None:
        from crowdes.emitter import Emitter

        layout_net = Emitter.from_pretrained(layout_from).layout_net
    em, info = train_emitter(
        sp.train, seed=seed, device=device, max_population=MAX_POPULATION.get(family, 128),
        settings=settings or TrainSettings(), progress=progress, layout_net=layout_net,
    )
    em.training_info["split"] = split
    if layout_from is not None:
        em.training_info["layout_from"] = str(layout_from)
    em.save_pretrained(Path(out))
    return info


def train_simulator_checkpoint(
    split: str,
    out: str | Path,
    *,
    data_dir: str | Path | None = None,
    seed: int = 0,
    device: str = "cpu",
    max_steps: int | None = None,
    train_config: SimulatorTrainConfig | None = None,
    net_config: SimulatorNetConfig | None = None,
    threads: int = 1,
    fit_smoothing: bool = True,
    progress: bool = True,
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Train a split's simulator and save it to ``out`` (what ``crowdes train simulator`` does).

    Sets torch's CPU thread count to ``threads`` (and leaves it so), trains on
    the split's training recordings at the network's rate, then (unless
    ``fit_smoothing`` is False) fits the output smoothing per annotation kind on
    the same recordings (:func:`~crowdes.training.simulator.fit_output_smoothing`)
    and saves the checkpoint with the training summary.

    Args:
        split: Benchmark split name.
        out: Checkpoint directory to write (``config.json``, ``weights.pt``).
        data_dir: Dataset root (``$CROWDES_DATA`` when None).
        seed: Trainer seed (used when ``train_config`` is None).
        device: Torch device (``cuda`` must be available when asked for).
        max_steps: Cap on optimiser steps (used when ``train_config`` is None;
            None keeps :class:`~crowdes.training.simulator.SimulatorTrainConfig`'s default).
        train_config: All optimisation settings; give ``seed`` and ``max_steps`` inside it.
        net_config: Network architecture (the defaults when None).
        threads: Torch CPU threads (1: deterministic and fast on a shared CPU).
        fit_smoothing: Fit the output smoothing per annotation kind.
        progress: Progress bars.
        log: Receives one line per recording of the smoothing fit (silent when None).

    Returns:
        The summary stored in the checkpoint's ``config.json`` (``split``,
        ``train_seconds``, ``seed``, ``val``, ``output_smoothing``).

    Raises:
        ValidationError: ``cuda`` asked for but not available, or ``train_config``
            given together with ``seed`` / ``max_steps``.
    """
    from crowdes.datasets import benchmark_split
    from crowdes.errors import ValidationError
    from crowdes.models.simulator_net import SimulatorNetConfig
    from crowdes.training._runtime import set_runtime
    from crowdes.training.simulator import (
        SimulatorTrainConfig,
        fit_output_smoothing,
        split_recordings,
        train_simulator,
    )

    if train_config is not None and (seed != 0 or max_steps is not None):
        raise ValidationError("give seed and max_steps inside train_config")
    set_runtime(threads, device)
    tc_kw: dict[str, Any] = {"seed": seed} if max_steps is None else {"seed": seed, "max_steps": max_steps}
    tc = train_config or SimulatorTrainConfig(**tc_kw)
    net_cfg = net_config or SimulatorNetConfig()
    t0 = time.perf_counter()
    recs = split_recordings(split, data_dir, fps=net_cfg.fps)
    res = train_simulator(recs, net_config=net_cfg, train_config=tc, device=device, progress=progress)
    last = next((h for h in reversed(res.history) if "val_l1" in h), None)
    extra: dict[str, Any] = {"split": split, "train_seconds": round(time.perf_counter() - t0, 1), "seed": tc.seed}
    if last is not None:
        extra["val"] = {k[4:]: round(v, 5) for k, v in last.items() if k.startswith("val_")}
    if fit_smoothing:
        table = fit_output_smoothing(res.simulator, benchmark_split(split, data_dir=data_dir).train, log=log)
        res.simulator.meta["output_smoothing"] = table
        extra["output_smoothing"] = table
    res.simulator.save_pretrained(out, extra=extra)
    return extra


def register_train(sub: Any) -> None:
    """Add ``crowdes train all``."""
    p: argparse.ArgumentParser = sub.add_parser(
        "all", help="train the default CrowdES model (emitter + simulator) on all ETH/UCY recordings",
    )
    p.add_argument("--data-dir", default=None, help="dataset root (default $CROWDES_DATA)")
    p.add_argument("--out", required=True, help="checkpoint directory (config.json, emitter/, simulator/)")
    p.add_argument("--recordings", default=None, help="comma list of recordings (default: all ETH/UCY)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="cpu", help="cpu or cuda")
    p.add_argument("--layout-steps", type=int, default=None, help="emitter layout-net steps")
    p.add_argument("--diffusion-steps", type=int, default=None, help="emitter denoiser steps")
    p.add_argument("--simulator-steps", type=int, default=None, help="cap on simulator steps")
    p.add_argument("--simulator-epochs", type=float, default=None, help="simulator passes over the data")
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    p.add_argument("--opening-snap", type=float, default=None,
                   help="the emitter's opening_snap in [0, 1] (the shipped model: 1)")
    p.add_argument("--class-ratio-split", default=None,
                   help="fit the emitter's semantic class preference on this split's training recordings "
                        "with known semantics (the shipped model: sdd)")
    p.add_argument("--no-fit-smoothing", action="store_true",
                   help="skip the output-smoothing fit on generated crowds (crowdes train smoothing)")
    p.add_argument("--no-fit-appearance", action="store_true",
                   help="skip the M_A power fit on the training cameras (crowdes train appearance)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from crowdes.errors import ValidationError
    from crowdes.training._runtime import set_runtime

    set_runtime(args.threads, args.device)
    es: dict[str, Any] = {}
    if args.layout_steps is not None:
        es["layout_steps"] = args.layout_steps
    if args.diffusion_steps is not None:
        es["diffusion_steps"] = args.diffusion_steps
    if args.opening_snap is not None and not 0.0 <= args.opening_snap <= 1.0:
        raise ValidationError(f"--opening-snap must be in [0, 1], got {args.opening_snap}")
    names = [n.strip() for n in args.recordings.split(",") if n.strip()] if args.recordings else None
    t0 = time.perf_counter()
    info = train_all(args.data_dir, args.out, recordings=names, seed=args.seed, device=args.device,
                     emitter_settings=es, simulator_steps=args.simulator_steps,
                     simulator_epochs=args.simulator_epochs, opening_snap=args.opening_snap,
                     class_ratio_split=args.class_ratio_split, fit_smoothing=not args.no_fit_smoothing,
                     fit_appearance=not args.no_fit_appearance, progress=not args.quiet)
    out = Path(args.out)
    size = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
    print(f"CrowdES model ({', '.join(info['training_data'])}) written to {out} ({size / 1e6:.2f} MB) in "
          f"{time.perf_counter() - t0:.0f} s", file=sys.stdout)
    return 0
