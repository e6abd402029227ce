"""The full benchmark (``crowdes benchmark --emitter learned``): CrowdES vs SE-ORCA on a split.

Published protocol: for every test recording, generate a crowd as long as the
test video with the split's own model (emitter + simulator trained on the
split's training recordings), ``trials`` seeds, compare with the ground truth
by :func:`crowdes.metrics.evaluate`, flat mean (and std) over (recording,
trial). Comparison rate: the native frame rate for ETH/UCY (as the published
evaluation), 5 fps for SDD/GCS/EDIN (the paper's stated protocol), or ``fps``.

SE-ORCA (surface emitter + ORCA) gets the same learned population
distribution P (the split emitter's layout of the test scene) and the
training paces; ORCA is deterministic given its seed, so it is run once per
(recording, trial seed) like CrowdES.

Per-split checkpoints are read from ``ROOT/SPLIT/emitter`` and
``ROOT/SPLIT/simulator`` and trained there first when missing (small
settings, a few minutes each on 2 CPU cores).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from crowdes.errors import ValidationError

__all__ = ["learned_benchmark"]

_ETH_UCY = ("eth", "hotel", "univ", "zara1", "zara2")
_ANNOTATION_MODES = ("none", "auto", "both")


SIMULATOR_STEPS = 1500
"""Optimiser steps of a split simulator trained by the benchmark (``--max-steps`` of the documented command)."""


def training_commands(split: str, root: Path, data_dir: Any, device: str = "cpu") -> list[list[str]]:
    """The ``crowdes`` command lines that train a split's checkpoints (what the benchmark runs when missing).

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


def _split_model(split: str, root: Path, *, data_dir: Any, device: str, say: Callable[[str], None],
                 train_missing: bool) -> Any:
    """The split's CrowdES model; missing checkpoints are trained by exactly the documented commands."""
    import torch

    from crowdes.cli import main as cli_main
    from crowdes.emitter import Emitter
    from crowdes.pipeline import CrowdES
    from crowdes.simulator import Simulator

    ed, sd = root / split / "emitter", root / split / "simulator"
    for d, argv in zip((ed, sd), training_commands(split, root, data_dir, device), strict=True):
        if (d / "config.json").is_file():
            continue
        if not train_missing:
            raise ValidationError(f"no {argv[1]} checkpoint at {d} (train one with crowdes {' '.join(argv)})")
        say(f"training the {split} {argv[1]}: crowdes {' '.join(argv)}")
        threads = torch.get_num_threads()
        rc = cli_main(argv)
        torch.set_num_threads(threads)  # the simulator trainer sets its own thread count
        if rc != 0:
            raise ValidationError(f"training the {split} {argv[1]} failed (exit code {rc})")
    return CrowdES(Emitter.from_pretrained(ed), Simulator.from_pretrained(sd)).to(device)


def learned_benchmark(
    split: str,
    *,
    data_dir: str | Path | None,
    checkpoints: str | Path = "checkpoints",
    trials: int = 20,
    seed: int = 0,
    device: str = "cpu",
    fps: float | None = None,
    methods: tuple[str, ...] = ("crowdes", "se_orca"),
    train_missing: bool = True,
    annotation: str = "none",
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run the benchmark with the learned emitter on ``split``.

    Args:
        annotation: Output smoothing of CrowdES: ``"none"`` (the rollout
            rules' default, the user-facing setting), ``"auto"`` (the sigma
            the split's simulator fitted on its training recordings for the
            annotation kind of each test recording, obsmat or spline, read
            from the test recording's metadata: it imitates annotation noise),
            or ``"both"``: one rollout per trial smoothed both ways, reported
            as ``"crowdes"`` (none) and ``"crowdes_annotation"`` (auto).

    Returns:
        ``{method: {metric: mean}}`` for each method (``MetricReport`` keys),
        plus ``"std"``: ``{method: {metric: std over the seeds}}`` (of each
        seed's mean over the test recordings) and ``"protocol"``.
    """
    from crowdes.datasets import benchmark_split
    from crowdes.metrics import evaluate

    say = log or (lambda s: print(s, file=sys.stderr, flush=True))
    if annotation not in _ANNOTATION_MODES:
        raise ValidationError(f"--annotation must be one of {', '.join(_ANNOTATION_MODES)}, got {annotation!r}")
    if trials < 1:
        raise ValidationError(f"--trials must be >= 1, got {trials}")
    sp = benchmark_split(split, data_dir=data_dir)
    if not sp.test:
        raise ValidationError(f"split {split!r} has no test recordings (missing: {', '.join(sp.missing)})")
    model = _split_model(split, Path(checkpoints), data_dir=data_dir, device=device, say=say,
                         train_missing=train_missing)
    se = None
    if "se_orca" in methods:
        from crowdes.baselines import SEOrca, SurfaceEmitter

        se = SEOrca(SurfaceEmitter.fit([r.tracks for r in sp.train], window=model.window_frames))
    keys = list(methods)
    if "crowdes" in methods and annotation == "both":
        keys.insert(keys.index("crowdes") + 1, "crowdes_annotation")
    reps: dict[str, list[dict[str, float]]] = {m: [] for m in keys}
    smoothing: dict[str, float] = {}
    for rec in sp.test:
        eval_fps = fps if fps is not None else (rec.native_fps if split in _ETH_UCY else 5.0)
        ref = rec.at_fps(eval_fps).tracks if eval_fps != rec.native_fps else rec.tracks
        duration = ref.n_frames / eval_fps
        scene = rec.scene
        nav = model.navmesh(scene)
        probs = model.emitter.layout(scene, navmesh=nav).population_probs
        sig_plain = model.simulator.smoothing_for(None)
        sig_kind = sig_plain
        if annotation != "none":
            from crowdes.simulator import annotation_kind

            kind = annotation_kind(rec)
            sig_kind = model.simulator.smoothing_for(kind)
            say(f"{rec.name}: annotation {kind}: smoothing {sig_kind:g} s (default {sig_plain:g} s)")
        smoothing[rec.name] = sig_kind
        say(f"{rec.name}: {ref.n_agents} agents, {duration:.0f} s, compared at {eval_fps:g} fps")
        for k in range(trials):
            s = seed + k
            if "crowdes" in methods:
                t0 = time.perf_counter()
                run = model.rollout(scene, duration, None, seed=s, fps=eval_fps, progress=False)
                sig = sig_kind if annotation == "auto" else sig_plain
                gen = run.to_scenario(smoothing_s=sig)
                r = evaluate(gen, ref, scene=scene).to_dict()
                reps["crowdes"].append(r)
                say(f"  crowdes trial {k}: {_fmt(r)} ({time.perf_counter() - t0:.0f} s)")
                if annotation == "both":
                    t0 = time.perf_counter()
                    if sig_kind != sig_plain:
                        gen = run.to_scenario(smoothing_s=sig_kind)
                        r = evaluate(gen, ref, scene=scene).to_dict()
                    reps["crowdes_annotation"].append(r)
                    say(f"  crowdes_annotation trial {k}: {_fmt(r)} ({time.perf_counter() - t0:.0f} s)")
            if se is not None:
                t0 = time.perf_counter()
                n5 = math.ceil(duration * 5.0)
                gen_o = se.generate(scene, nav, n_frames=n5, seed=s,
                                    population_sampler=lambda rng, p=probs: int(rng.choice(p.size, p=p)))
                gen_o = gen_o.resample(eval_fps).slice_frames(0, ref.n_frames)
                r = evaluate(gen_o, ref, scene=scene).to_dict()
                reps["se_orca"].append(r)
                say(f"  se_orca trial {k}: {_fmt(r)} ({time.perf_counter() - t0:.0f} s)")
    out: dict[str, Any] = {}
    std: dict[str, dict[str, float]] = {}
    for m, rs in reps.items():
        out[m] = {key: float(np.mean([r[key] for r in rs])) for key in rs[0]}
        # std over seeds of the per-seed mean over the test recordings (rows are recording-major)
        std[m] = {key: float(np.std(np.array([r[key] for r in rs]).reshape(-1, trials).mean(axis=0)))
                  for key in rs[0]}
    out["std"] = std
    out["protocol"] = {"split": split, "trials": trials, "seed": seed,
                       "test": [r.name for r in sp.test], "fps": fps or ("native" if split in _ETH_UCY else 5.0),
                       "annotation": annotation, "smoothing_s": {"default": model.simulator.smoothing_for(None), **smoothing}}
    return out


_SHORT = {"density": "Dens.", "frequency": "Freq.", "coverage": "Cov.", "population": "Pop.",
          "kinematics": "Kinem.", "dtw": "DTW", "diversity": "Div.", "collision": "Col."}


def _fmt(rep: dict[str, float]) -> str:
    return ", ".join(f"{_SHORT[k]} {rep[k]:.3f}" for k in _SHORT if k in rep)
