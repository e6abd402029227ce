"""The torch runtime of a training command: CPU threads and the device check, in one place."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from crowdes.errors import ValidationError

if TYPE_CHECKING:
    import argparse

    from crowdes.pipeline import CrowdES

__all__ = ["fit_cli_kwargs", "fit_inputs", "fit_parser", "set_runtime"]


def set_runtime(threads: int | None, device: str) -> None:
    """Set torch's CPU thread count (None: leave it) and check that ``device`` can be used.

    Raises:
        ValidationError: ``device`` is a CUDA device and CUDA is not available.
    """
    import torch

    if threads is not None:
        torch.set_num_threads(threads)
    if str(device).startswith("cuda") and not torch.cuda.is_available():
        raise ValidationError("--device cuda requested but CUDA is not available")


def fit_inputs(model_dir: str | Path, *, split: str | None, recordings: list[str] | None,
               data_dir: str | Path | None, eval_fps: float | None,
               device: str) -> tuple[CrowdES, list[Any], float | None]:
    """The pipeline in ``model_dir`` and the recordings a post-training fit compares it with.

    Args:
        model_dir: Pipeline checkpoint directory (``emitter/`` + ``simulator/``).
        split: A benchmark split's training recordings, compared at the benchmark's rate
            (native for ETH/UCY, 5 fps otherwise) unless ``eval_fps``.
        recordings: Else these recordings by name (default: every ETH/UCY recording, the
            default model's training data), at their native rate unless ``eval_fps``.
        data_dir: Dataset root (``$CROWDES_DATA`` when None).
        eval_fps: Rate of the comparison.
        device: Torch device of the model.

    Returns:
        (model, recordings, comparison fps or None for native).

    Raises:
        CheckpointError: ``model_dir`` is not a pipeline checkpoint.
        ValidationError: both ``split`` and ``recordings`` given.
    """
    from crowdes.datasets import ETH_UCY, ETH_UCY_TEST, benchmark_split, load
    from crowdes.emitter import Emitter
    from crowdes.errors import CheckpointError
    from crowdes.pipeline import CrowdES
    from crowdes.simulator import Simulator

    d = Path(model_dir)
    if not (d / "emitter").is_dir() or not (d / "simulator").is_dir():
        raise CheckpointError(f"{d}: not a CrowdES checkpoint (need emitter/ and simulator/ subdirectories)")
    if split is not None and recordings:
        raise ValidationError("give a split or recordings, not both")
    if split is not None:
        recs = list(benchmark_split(split, data_dir=data_dir).train)
        fps = eval_fps if eval_fps is not None else (None if split.lower() in ETH_UCY_TEST else 5.0)
    else:
        recs = [load(n, data_dir=data_dir) for n in (recordings or ETH_UCY)]
        fps = eval_fps
    model = CrowdES(Emitter.from_pretrained(d / "emitter"), Simulator.from_pretrained(d / "simulator")).to(device)
    return model, recs, fps


def fit_parser(sub: Any, name: str, help_text: str) -> argparse.ArgumentParser:
    """``crowdes train NAME``, a post-training fit command (``smoothing`` / ``appearance``), with its options."""
    p: argparse.ArgumentParser = sub.add_parser(name, help=help_text)
    p.add_argument("--model", required=True, help="pipeline checkpoint directory (emitter/ + simulator/)")
    p.add_argument("--split", default=None, help="benchmark split whose training recordings to use")
    p.add_argument("--recordings", default=None, help="comma list of recordings (default: all ETH/UCY)")
    p.add_argument("--data-dir", default=None, help="dataset root (default $CROWDES_DATA)")
    p.add_argument("--seeds", type=int, default=2, help="rollouts per recording (seeds 0..N-1)")
    p.add_argument("--fps", type=float, default=None,
                   help="comparison rate (default: native for ETH/UCY, 5 fps for other splits)")
    p.add_argument("--device", default="cpu", help="cpu or cuda")
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    p.add_argument("--quiet", action="store_true", help="no line per recording")
    return p


def fit_cli_kwargs(args: argparse.Namespace, what: str) -> dict[str, Any]:
    """Set the runtime from the parsed options of :func:`fit_parser` and return the fit's keywords.

    Raises:
        ValidationError: ``--seeds`` below 1, or CUDA asked for and not available.
    """
    import sys

    set_runtime(args.threads, args.device)
    if args.seeds < 1:
        raise ValidationError(f"--seeds must be >= 1, got {args.seeds}")
    names = [n.strip() for n in args.recordings.split(",") if n.strip()] if args.recordings else None
    return {"split": args.split, "recordings": names, "data_dir": args.data_dir, "seeds": tuple(range(args.seeds)),
            "eval_fps": args.fps, "device": args.device,
            "log": None if args.quiet else (lambda s: print(f"  {what} fit: {s}", file=sys.stderr))}
