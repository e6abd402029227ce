"""``crowdes benchmark --emitter ground-truth``: the simulators alone, fed the real test agents.

Every ground-truth test agent enters at its real time, start point, pace and
goal (pace = mean speed over steps faster than 0.1 m/s, goal = last
position), and the learned simulator and SE-ORCA's ORCA each produce the
trajectories. Both are compared with the ground truth at the dataset's native
frame rate with :func:`crowdes.metrics.evaluate`, and the metrics are
averaged flat over (test recording, trial), as the published evaluation does.
ORCA has no randomness, so it is run once per recording and counted for every
trial.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from crowdes.benchmark._tables import ANNOTATION_MODES, format_metrics
from crowdes.errors import ValidationError

__all__ = ["ground_truth_benchmark"]

_Reports = dict[str, list[dict[str, float]]]


def _load_simulator(simulator_dir: str | Path | None, device: str, rules: dict[str, Any] | None) -> Any:
    """The learned simulator with ``rules`` overriding its rollout rules."""
    from crowdes.simulator import RolloutRules, Simulator

    if simulator_dir is None:
        raise ValidationError("the crowdes method needs --simulator DIR (a trained checkpoint)")
    sim = Simulator.from_pretrained(simulator_dir, device=device)
    if rules:
        try:
            sim.rules = RolloutRules(**{**sim.rules.model_dump(), **rules})
        except Exception as exc:  # pydantic -> one line
            raise ValidationError(f"invalid rollout rule: {exc}".splitlines()[0]) from None
    return sim


def _orca_recording(orca: Any, rec: Any, agents: list[Any], nav: Any, n5: int, trials: int,
                    results: _Reports, say: Callable[[str], None]) -> None:
    """ORCA once on the recording's agents, counted for every trial."""
    from crowdes.metrics import evaluate

    t0 = time.perf_counter()
    scene = rec.scene
    gen_o = orca.simulate(agents, scene, nav, n_frames=n5).resample(rec.native_fps)
    rep = evaluate(gen_o, rec.tracks, scene=scene).to_dict()
    results["se_orca"].extend([rep] * trials)
    say(f"  se_orca: {format_metrics(rep)} ({time.perf_counter() - t0:.1f} s)")


def _crowdes_recording(sim: Any, rec: Any, agents: list[Any], nav: Any, n5: int, *, trials: int, seed: int,
                       annotation: str, results: _Reports, say: Callable[[str], None]) -> None:
    """The learned simulator's rollouts of the recording's agents, one per trial seed."""
    import torch

    from crowdes.metrics import evaluate

    native = rec.tracks
    scene = rec.scene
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
            say(f"  {key} trial {k}: {format_metrics(done[sig])} ({time.perf_counter() - t0:.1f} s)")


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
    log: Callable[[str], None] | None = None,
) -> dict[str, dict[str, float]]:
    """Ground-truth-emitter benchmark of the learned simulator and ORCA on ``split``.

    Args:
        split: Benchmark split name (eth, hotel, univ, zara1, zara2, ...).
        data_dir: Dataset root.
        simulator_dir: Simulator checkpoint (needed for ``"crowdes"``).
        trials: Seeded trials per test recording (seeds ``seed .. seed + trials - 1``).
        seed: First trial seed.
        device: Torch device.
        methods: Subset of ``("crowdes", "se_orca")``.
        rules: Overrides of the learned simulator's :class:`~crowdes.simulator.RolloutRules`.
        annotation: Output smoothing of the learned simulator: ``"none"`` (the
            rules' default), ``"auto"`` (the checkpoint's sigma fitted on its
            training recordings for the test recording's annotation kind,
            obsmat or spline, from the recording's metadata; it imitates the
            annotation noise) or ``"both"`` (``"crowdes"`` = none and
            ``"crowdes_annotation"`` = auto; the rollout is run once per trial).
        log: Receives progress lines (stderr when None).

    Returns:
        ``{method: {metric: mean value}}`` with the keys of ``MetricReport.to_dict()``.
    """
    from crowdes.datasets import benchmark_split
    from crowdes.navmesh import NavMesh
    from crowdes.simulator import agent_params_from_tracks

    say = log or (lambda s: print(s, file=sys.stderr, flush=True))
    if trials < 1:
        raise ValidationError(f"--trials must be >= 1, got {trials}")
    sp = benchmark_split(split, data_dir=data_dir)
    if not sp.test:
        raise ValidationError(f"split {split!r} has no test recordings (missing: {', '.join(sp.missing)})")
    sim = _load_simulator(simulator_dir, device, rules) if "crowdes" in methods else None
    orca = None
    if "se_orca" in methods:
        from crowdes.baselines import OrcaSimulator

        orca = OrcaSimulator()
    if annotation not in ANNOTATION_MODES:
        raise ValidationError(f"--annotation must be none, auto or both, got {annotation!r}")
    keys = list(methods)
    if sim is not None and annotation == "both":
        keys.insert(keys.index("crowdes") + 1, "crowdes_annotation")
    results: _Reports = {m: [] for m in keys}
    for rec in sp.test:
        native = rec.tracks
        fps5 = 5.0 if sim is None else sim.config.fps
        r5 = rec.at_fps(fps5)
        nav = NavMesh.from_scene(rec.scene, what=f"test recording {rec.name!r}")
        agents = list(agent_params_from_tracks(r5.tracks).values())
        n5 = math.ceil(native.n_frames / rec.native_fps * fps5) + 1
        say(f"{rec.name}: {len(agents)} agents, {native.n_frames} frames at {rec.native_fps:g} fps")
        if orca is not None:
            _orca_recording(orca, rec, agents, nav, n5, trials, results, say)
        if sim is not None:
            _crowdes_recording(sim, rec, agents, nav, n5, trials=trials, seed=seed, annotation=annotation,
                               results=results, say=say)
    return {m: {key: float(np.mean([r[key] for r in reps])) for key in reps[0]} for m, reps in results.items()}
