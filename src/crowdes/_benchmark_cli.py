"""``crowdes benchmark``: the paper's benchmark on a held-out split.

``--emitter ground-truth`` isolates the simulator: every ground-truth test
agent enters at its real time, start point, pace and goal (pace = mean speed
over steps faster than 0.1 m/s, goal = last position), and the learned
simulator and SE-ORCA's ORCA each produce the trajectories. Both are compared
with the ground truth at the dataset's native frame rate with
:func:`crowdes.metrics.evaluate`, and the metrics are averaged flat over
(test recording, trial), as the published evaluation does. ORCA has no
randomness, so it is run once per recording and counted for every trial.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from crowdes.errors import ValidationError

__all__ = ["EMITTERS", "ground_truth_benchmark", "register"]

EMITTERS = ("learned", "ground-truth")
"""Emitter modes of ``crowdes benchmark`` (the facade adds ``learned``)."""

_ORDER = ("density", "frequency", "coverage", "population", "kinematics", "dtw", "diversity", "collision",
          "travel_velocity", "travel_acceleration", "travel_distance", "travel_time")
_SHORT = {"density": "Dens.", "frequency": "Freq.", "coverage": "Cov.", "population": "Pop.",
          "kinematics": "Kinem.", "dtw": "DTW", "diversity": "Div.", "collision": "Col."}


def ground_truth_benchmark(
    split: str,
    *,
    data_dir: str | Path | None,
    simulator_dir: str | Path | None,
    trials: int = 20,
    seed: int = 0,
    device: str = "cpu",
    methods: tuple[str, ...] = ("crowdes", "se_orca"),
    rules: dict[str, Any] | None = None,
    annotation: str = "none",
    log: Any = None,
) -> dict[str, dict[str, float]]:
    """Ground-truth-emitter benchmark of the learned simulator and ORCA on ``split``.

    Args:
        split: Benchmark split name (eth, hotel, univ, zara1, zara2, ...).
        data_dir: Dataset root.
        simulator_dir: Simulator checkpoint (needed for ``"crowdes"``).
        trials: Seeded trials per test recording (seeds ``seed .. seed + trials - 1``).
        methods: Subset of ``("crowdes", "se_orca")``.
        rules: Overrides of the learned simulator's :class:`~crowdes.simulator.RolloutRules`.
        annotation: Output smoothing of the learned simulator: ``"none"`` (the
            rules' default), ``"auto"`` (the checkpoint's sigma fitted on its
            training recordings for the test recording's annotation kind,
            obsmat or spline, from the recording's metadata; it imitates the
            annotation noise) or ``"both"`` (``"crowdes"`` = none and
            ``"crowdes_annotation"`` = auto; the rollout is run once per trial).

    Returns:
        ``{method: {metric: mean value}}`` with the keys of ``MetricReport.to_dict()``.
    """
    from crowdes.datasets import benchmark_split
    from crowdes.metrics import evaluate
    from crowdes.navmesh import NavMesh

    say = log or (lambda s: print(s, file=sys.stderr, flush=True))
    if trials < 1:
        raise ValidationError(f"--trials must be >= 1, got {trials}")
    sp = benchmark_split(split, data_dir=data_dir)
    if not sp.test:
        raise ValidationError(f"split {split!r} has no test recordings (missing: {', '.join(sp.missing)})")
    sim = None
    if "crowdes" in methods:
        import torch

        from crowdes.simulator import Simulator

        if simulator_dir is None:
            raise ValidationError("the crowdes method needs --simulator DIR (a trained checkpoint)")
        from crowdes.simulator import RolloutRules

        sim = Simulator.from_pretrained(simulator_dir, device=device)
        if rules:
            try:
                sim.rules = RolloutRules(**{**sim.rules.model_dump(), **rules})
            except Exception as exc:  # pydantic -> one line
                raise ValidationError(f"invalid rollout rule: {exc}".splitlines()[0]) from None
    orca = None
    if "se_orca" in methods:
        from crowdes.baselines import OrcaSimulator

        orca = OrcaSimulator()
    from crowdes.simulator import agent_params_from_tracks

    if annotation not in ("none", "auto", "both"):
        raise ValidationError(f"--annotation must be none, auto or both, got {annotation!r}")
    keys = list(methods)
    if sim is not None and annotation == "both":
        keys.insert(keys.index("crowdes") + 1, "crowdes_annotation")
    results: dict[str, list[dict[str, float]]] = {m: [] for m in keys}
    for rec in sp.test:
        native = rec.tracks
        fps5 = 5.0 if sim is None else sim.config.fps
        r5 = rec.at_fps(fps5)
        scene = rec.scene
        nav = NavMesh.from_scene(scene, what=f"test recording {rec.name!r}")
        agents = list(agent_params_from_tracks(r5.tracks).values())
        n5 = math.ceil(native.n_frames / rec.native_fps * fps5) + 1
        say(f"{rec.name}: {len(agents)} agents, {native.n_frames} frames at {rec.native_fps:g} fps")
        if orca is not None:
            t0 = time.perf_counter()
            gen_o = orca.simulate(agents, scene, nav, n_frames=n5).resample(rec.native_fps)
            rep = evaluate(gen_o, native, scene=scene).to_dict()
            results["se_orca"].extend([rep] * trials)
            say(f"  se_orca: {_fmt(rep)} ({time.perf_counter() - t0:.1f} s)")
        if sim is not None:
            plain = float(sim.rules.smoothing_s)
            fitted = plain
            if annotation != "none":
                from crowdes.simulator import annotation_kind

                kind = annotation_kind(rec)
                fitted = float(sim.smoothing_for(kind))
                say(f"  annotation {kind}: smoothing {fitted:g} s (default {plain:g} s)")
            for k in range(trials):
                t0 = time.perf_counter()
                g = torch.Generator().manual_seed(seed + k)
                # the rollout once; the smoothing is output post-processing (as in Simulator.simulate)
                st = sim.init_state(scene)
                sim.add_agents(st, agents, nav)
                sim.step(st, nav, generator=g, n_frames=n5)
                sigmas = {"crowdes": fitted if annotation == "auto" else plain}
                if annotation == "both":
                    sigmas["crowdes_annotation"] = fitted
                done: dict[float, dict[str, float]] = {}
                for key, sig in sigmas.items():
                    if sig not in done:
                        gen = st.to_scenario(rate=sim.config.fps, smoothing_s=sig, navmesh=nav)
                        done[sig] = evaluate(gen.resample(rec.native_fps), native, scene=scene).to_dict()
                    results[key].append(done[sig])
                    say(f"  {key} trial {k}: {_fmt(done[sig])} ({time.perf_counter() - t0:.1f} s)")
    return {m: {key: float(np.mean([r[key] for r in reps])) for key in reps[0]} for m, reps in results.items()}


def _fmt(rep: dict[str, float]) -> str:
    return ", ".join(f"{_SHORT[k]} {rep[k]:.3f}" for k in _SHORT if k in rep)


def format_table(split: str, res: dict[str, dict[str, float]]) -> str:
    """A Markdown table of the eight benchmark metrics (Col. in percent)."""
    keys = [k for k in _SHORT if all(k in r for r in res.values())]
    lines = ["| split | method | " + " | ".join(_SHORT[k] for k in keys) + " |",
             "|---|---|" + "---|" * len(keys)]
    for m, r in res.items():
        lines.append(f"| {split} | {m} | " + " | ".join(f"{r[k]:.3f}" for k in keys) + " |")
    return "\n".join(lines)


def register(sub: Any) -> None:
    """Add ``crowdes benchmark``."""
    p: argparse.ArgumentParser = sub.add_parser("benchmark", help="run the paper's benchmark on a split")
    p.add_argument("--split", required=True, help="eth, hotel, univ, zara1, zara2, sdd, gcs, edin")
    p.add_argument("--emitter", choices=EMITTERS, default="learned",
                   help="who decides when/where agents enter: learned (the full CrowdES pipeline, the "
                        "paper's protocol; default) or ground-truth (the real test agents)")
    p.add_argument("--fps", type=float, default=None,
                   help="comparison frame rate for --emitter learned (default: native for ETH/UCY, 5 for "
                        "SDD/GCS/EDIN)")
    p.add_argument("--trials", type=int, default=20, help="seeded trials per test recording")
    p.add_argument("--seed", type=int, default=0, help="first trial seed")
    p.add_argument("--data-dir", default=None, help="dataset root (default $CROWDES_DATA)")
    p.add_argument("--checkpoints", default="checkpoints",
                   help="checkpoint root; the simulator is read from ROOT/SPLIT/simulator")
    p.add_argument("--simulator", default=None, help="simulator checkpoint directory (overrides --checkpoints)")
    p.add_argument("--methods", default="crowdes,se_orca", help="comma list of crowdes, se_orca")
    p.add_argument("--device", default="cpu")
    p.add_argument("--threads", type=int, default=0,
                   help="torch CPU threads (default 0 = torch's default, what the documented tables used; "
                   "give 1 when several jobs share the cores)")
    p.add_argument("--json", default=None, help="write {method: {metric: value}} here")
    p.add_argument("--temperature", type=float, default=None, help="override the state-sampling temperature")
    p.add_argument("--smoothing", type=float, default=None, help="override the output smoothing (s)")
    p.add_argument("--goal-radius", type=float, default=None, help="override the arrival radius (m)")
    p.add_argument("--annotation", choices=("none", "auto", "both"), default="none",
                   help="CrowdES output smoothing: none = the rollout default (user setting); auto = the sigma "
                        "the simulator fitted on its training recordings for the test recording's annotation "
                        "kind (obsmat / spline, from the recording's metadata; imitates annotation noise); "
                        "both = report both rows (crowdes, crowdes_annotation)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from crowdes._cli_io import check_output_paths

    check_output_paths(json=args.json)
    if args.threads < 0:
        raise ValidationError(f"--threads must be >= 0, got {args.threads}")
    if args.threads > 0:
        import torch

        torch.set_num_threads(int(args.threads))
    methods = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    bad = [m for m in methods if m not in ("crowdes", "se_orca")]
    if bad or not methods:
        raise ValidationError(f"--methods must be a comma list of crowdes, se_orca; got {args.methods!r}")
    if args.trials < 1:
        raise ValidationError(f"--trials must be >= 1, got {args.trials}")
    t0 = time.perf_counter()
    if args.emitter == "learned":
        from crowdes._benchmark_learned import learned_benchmark

        learned = learned_benchmark(
            args.split, data_dir=args.data_dir, checkpoints=args.checkpoints, trials=args.trials,
            seed=args.seed, device=args.device, fps=args.fps, methods=methods, annotation=args.annotation,
        )
        print(format_table(args.split, {m: learned[m] for m in learned if m not in ("std", "protocol")}))
        print(f"({args.trials} trials, emitter learned, {time.perf_counter() - t0:.0f} s)")
        if args.json:
            Path(args.json).write_text(json.dumps(learned, indent=1), encoding="utf-8")
        return 0
    sim_dir = args.simulator or str(Path(args.checkpoints) / args.split / "simulator")
    res = ground_truth_benchmark(
        args.split, data_dir=args.data_dir, simulator_dir=sim_dir if "crowdes" in methods else None,
        trials=args.trials, seed=args.seed, device=args.device, methods=methods, annotation=args.annotation,
        rules={k: v for k, v in (("temperature", args.temperature), ("smoothing_s", args.smoothing),
                                          ("goal_radius", args.goal_radius)) if v is not None},
    )
    print(format_table(args.split, res))
    print(f"({args.trials} trials, emitter {args.emitter}, {time.perf_counter() - t0:.0f} s)")
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=1, sort_keys=False), encoding="utf-8")
    return 0
