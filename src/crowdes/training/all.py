"""``crowdes train all``: the default CrowdES model (emitter + simulator) on all ETH/UCY recordings.

It calls the components' own trainers
(:func:`crowdes.training.emitter.train_emitter`,
:func:`crowdes.training.simulator.train_simulator`) on every ETH/UCY
recording (``crowdes.datasets.ETH_UCY``) and writes a
:class:`~crowdes.pipeline.CrowdES` checkpoint directory (``config.json``,
``emitter/``, ``simulator/``) -- the layout of the model shipped in
``crowdes/assets/default``.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["register_train", "train_all"]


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
        progress: Progress bars.

    Returns:
        The training summary written into ``config.json``'s ``info``.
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
    return info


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
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    import torch

    from crowdes.errors import ValidationError

    if args.threads is not None:
        torch.set_num_threads(args.threads)
    if str(args.device).startswith("cuda") and not torch.cuda.is_available():
        raise ValidationError("--device cuda requested but CUDA is not available")
    es: dict[str, Any] = {}
    if args.layout_steps is not None:
        es["layout_steps"] = args.layout_steps
    if args.diffusion_steps is not None:
        es["diffusion_steps"] = args.diffusion_steps
    names = [n.strip() for n in args.recordings.split(",") if n.strip()] if args.recordings else None
    t0 = time.perf_counter()
    info = train_all(args.data_dir, args.out, recordings=names, seed=args.seed, device=args.device,
                     emitter_settings=es, simulator_steps=args.simulator_steps,
                     simulator_epochs=args.simulator_epochs, progress=not args.quiet)
    out = Path(args.out)
    size = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
    print(f"CrowdES model ({', '.join(info['training_data'])}) written to {out} ({size / 1e6:.2f} MB) in "
          f"{time.perf_counter() - t0:.0f} s", file=sys.stdout)
    return 0
