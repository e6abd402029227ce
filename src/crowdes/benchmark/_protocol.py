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
``ROOT/SPLIT/simulator`` and trained there first when missing
(:func:`~crowdes.benchmark.load_split_model`).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from crowdes.benchmark._checkpoints import load_split_model, load_vae_model
from crowdes.benchmark._tables import ANNOTATION_MODES, format_metrics
from crowdes.datasets import ETH_UCY_TEST
from crowdes.errors import ValidationError

__all__ = ["benchmark_models", "learned_benchmark"]

_ETH_UCY = tuple(ETH_UCY_TEST)  # the splits compared at the native rate

_Reports = dict[str, list[dict[str, float]]]


@dataclass(frozen=True)
class _Test:
    """One test recording prepared for the trials: the reference at the comparison rate and the scene."""

    name: str
    ref: Any  # CrowdScenario at eval_fps
    eval_fps: float
    duration: float  # s
    scene: Any
    nav: Any
    probs: np.ndarray[Any, Any]  # the emitter's population distribution P of the test scene
    sig_plain: float  # s, the rollout's default smoothing
    sig_kind: float  # s, the smoothing fitted for the recording's annotation kind
    emulation: Any  # AnnotationEmulation | None, the annotation process fitted for that kind


def _prepare(rec: Any, split: str, fps: float | None, model: Any, annotation: str,
             say: Callable[[str], None]) -> _Test:
    eval_fps = fps if fps is not None else (rec.native_fps if split in _ETH_UCY else 5.0)
    ref = rec.at_fps(eval_fps).tracks if eval_fps != rec.native_fps else rec.tracks
    duration = ref.n_frames / eval_fps
    scene = rec.scene
    nav = model.navmesh(scene)
    probs = model.emitter.layout(scene, navmesh=nav).population_probs
    sig_plain = model.simulator.smoothing_for(None)
    sig_kind = sig_plain
    emulation = None
    if annotation != "none":
        from crowdes.simulator import annotation_kind

        kind = annotation_kind(rec)
        sig_kind = model.simulator.smoothing_for(kind)
        emulation = model.simulator.annotation_for(kind)
        keys = "" if emulation is None else (f", then annotated: keys every {emulation.interval_s:g} s, "
                                             f"click noise {emulation.noise_m:g} m + {emulation.noise_px:g} px")
        say(f"{rec.name}: annotation {kind}: smoothing {sig_kind:g} s{keys} (default {sig_plain:g} s)")
    say(f"{rec.name}: {ref.n_agents} agents, {duration:.0f} s, compared at {eval_fps:g} fps")
    return _Test(rec.name, ref, eval_fps, duration, scene, nav, probs, sig_plain, sig_kind, emulation)


def _kind_output(run: Any, t: _Test, seed: int) -> Any:
    """The rollout as compared with ground truth of the test's annotation kind: smoothed with the
    kind's sigma, then passed through the kind's annotation process where the fit found one."""
    return run.to_scenario(smoothing_s=t.sig_kind, annotation=t.emulation, annotation_seed=seed)


def _crowdes_trial(model: Any, t: _Test, k: int, s: int, annotation: str, reps: _Reports,
                   say: Callable[[str], None]) -> None:
    """One CrowdES rollout of seed ``s``, smoothed one or two ways and scored."""
    from crowdes.metrics import evaluate

    t0 = time.perf_counter()
    run = model.rollout(t.scene, t.duration, None, seed=s, fps=t.eval_fps, progress=False)
    gen = _kind_output(run, t, s) if annotation == "auto" else run.to_scenario(smoothing_s=t.sig_plain)
    r = evaluate(gen, t.ref, scene=t.scene).to_dict()
    reps["crowdes"].append(r)
    say(f"  crowdes trial {k}: {format_metrics(r)} ({time.perf_counter() - t0:.0f} s)")
    if annotation == "both":
        t0 = time.perf_counter()
        if t.sig_kind != t.sig_plain or t.emulation is not None:
            r = evaluate(_kind_output(run, t, s), t.ref, scene=t.scene).to_dict()
        reps["crowdes_annotation"].append(r)
        say(f"  crowdes_annotation trial {k}: {format_metrics(r)} ({time.perf_counter() - t0:.0f} s)")


def _model_trial(model: Any, t: _Test, k: int, s: int, key: str, reps: _Reports,
                 say: Callable[[str], None]) -> None:
    """One rollout of another learned model (the VAE baseline, an ablation variant) with its own
    simulator's default output smoothing, scored as ``key``."""
    from crowdes.metrics import evaluate

    t0 = time.perf_counter()
    run = model.rollout(t.scene, t.duration, None, seed=s, fps=t.eval_fps, progress=False)
    r = evaluate(run.to_scenario(smoothing_s=model.simulator.smoothing_for(None)), t.ref, scene=t.scene).to_dict()
    reps[key].append(r)
    say(f"  {key} trial {k}: {format_metrics(r)} ({time.perf_counter() - t0:.0f} s)")


def _se_orca_trial(se: Any, t: _Test, k: int, s: int, reps: _Reports, say: Callable[[str], None]) -> None:
    """One SE-ORCA run of seed ``s`` at 5 fps, resampled to the comparison rate and scored."""
    from crowdes.metrics import evaluate

    t0 = time.perf_counter()
    n5 = math.ceil(t.duration * 5.0)
    gen_o = se.generate(t.scene, t.nav, n_frames=n5, seed=s,
                        population_sampler=lambda rng, p=t.probs: int(rng.choice(p.size, p=p)))
    gen_o = gen_o.resample(t.eval_fps).slice_frames(0, t.ref.n_frames)
    r = evaluate(gen_o, t.ref, scene=t.scene).to_dict()
    reps["se_orca"].append(r)
    say(f"  se_orca trial {k}: {format_metrics(r)} ({time.perf_counter() - t0:.0f} s)")


def _summarise(reps: _Reports, trials: int) -> dict[str, Any]:
    """Flat means per method, plus ``"std"``: the std over seeds of each seed's mean over the recordings."""
    out: dict[str, Any] = {}
    std: dict[str, dict[str, float]] = {}
    for m, rs in reps.items():
        out[m] = {key: float(np.mean([r[key] for r in rs])) for key in rs[0]}
        # std over seeds of the per-seed mean over the test recordings (rows are recording-major)
        std[m] = {key: float(np.std(np.array([r[key] for r in rs]).reshape(-1, trials).mean(axis=0)))
                  for key in rs[0]}
    out["std"] = std
    return out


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
        split: Benchmark split name (eth, hotel, univ, zara1, zara2, sdd, gcs, edin).
        data_dir: Dataset root (``$CROWDES_DATA`` when None).
        checkpoints: Checkpoint root (``ROOT/SPLIT/emitter``, ``ROOT/SPLIT/simulator``).
        trials: Seeded trials per test recording (seeds ``seed .. seed + trials - 1``).
        seed: First trial seed.
        device: Torch device.
        fps: Comparison rate (None: native for ETH/UCY, 5 fps otherwise).
        methods: Subset of ``("crowdes", "se_orca", "vae")``; ``"vae"`` is the
            paper's VAE baseline: the emitter of ``ROOT/SPLIT/emitter_vae``
            (trained there when missing, see :func:`~crowdes.benchmark.load_vae_model`)
            with the split's simulator.
        train_missing: Train missing checkpoints (else raise).
        annotation: Output smoothing of CrowdES: ``"none"`` (the rollout
            rules' default, the user-facing setting), ``"auto"`` (the sigma
            the split's simulator fitted on its training recordings for the
            annotation kind of each test recording, obsmat or spline, read
            from the test recording's metadata: it imitates annotation noise),
            or ``"both"``: one rollout per trial smoothed both ways, reported
            as ``"crowdes"`` (none) and ``"crowdes_annotation"`` (auto).
        log: Receives progress lines (stderr when None).

    Returns:
        ``{method: {metric: mean}}`` for each method (``MetricReport`` keys),
        plus ``"std"``: ``{method: {metric: std over the seeds}}`` (of each
        seed's mean over the test recordings) and ``"protocol"``.
    """
    from crowdes.datasets import benchmark_split

    say = log or (lambda s: print(s, file=sys.stderr, flush=True))
    if annotation not in ANNOTATION_MODES:
        raise ValidationError(f"--annotation must be one of {', '.join(ANNOTATION_MODES)}, got {annotation!r}")
    if trials < 1:
        raise ValidationError(f"--trials must be >= 1, got {trials}")
    sp = benchmark_split(split, data_dir=data_dir)
    if not sp.test:
        raise ValidationError(f"split {split!r} has no test recordings (missing: {', '.join(sp.missing)})")
    model = load_split_model(split, checkpoints, data_dir=data_dir, device=device, train_missing=train_missing,
                             log=say)
    se = None
    if "se_orca" in methods:
        from crowdes.baselines import SEOrca, SurfaceEmitter

        se = SEOrca(SurfaceEmitter.fit([r.tracks for r in sp.train], window=model.window_frames))
    vae = None
    if "vae" in methods:
        vae = load_vae_model(split, checkpoints, data_dir=data_dir, device=device, train_missing=train_missing,
                             log=say)
    keys = list(methods)
    if "crowdes" in methods and annotation == "both":
        keys.insert(keys.index("crowdes") + 1, "crowdes_annotation")
    reps: _Reports = {m: [] for m in keys}
    smoothing: dict[str, float] = {}  # per test recording: its kind's sigma (s) and annotation process
    emulations: dict[str, dict[str, float]] = {}
    for rec in sp.test:
        t = _prepare(rec, split, fps, model, annotation, say)
        smoothing[t.name] = t.sig_kind
        if t.emulation is not None:
            emulations[t.name] = dict(zip(("interval_s", "noise_m", "noise_px"), t.emulation, strict=True))
        for k in range(trials):
            if "crowdes" in methods:
                _crowdes_trial(model, t, k, seed + k, annotation, reps, say)
            if se is not None:
                _se_orca_trial(se, t, k, seed + k, reps, say)
            if vae is not None:
                _model_trial(vae, t, k, seed + k, "vae", reps, say)
    out = _summarise(reps, trials)
    out["protocol"] = {"split": split, "trials": trials, "seed": seed,
                       "test": [r.name for r in sp.test], "fps": fps or ("native" if split in _ETH_UCY else 5.0),
                       "annotation": annotation,
                       "smoothing_s": {"default": model.simulator.smoothing_for(None), **smoothing},
                       **({"annotation_emulation": emulations} if emulations else {})}
    return out


def benchmark_models(
    split: str,
    models: dict[str, Any],
    *,
    data_dir: str | Path | None,
    trials: int = 20,
    seed: int = 0,
    fps: float | None = None,
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """The learned benchmark's protocol for given models (the ablation variants).

    Each model (a :class:`~crowdes.pipeline.CrowdES`) generates every test video
    of ``split`` for seeds ``seed .. seed + trials - 1``, smoothed with its
    simulator's default output smoothing (the ``crowdes`` row's setting), and is
    scored as :func:`learned_benchmark` scores CrowdES.

    Args:
        split: Benchmark split name.
        models: Row key -> model.
        data_dir: Dataset root (``$CROWDES_DATA`` when None).
        trials: Seeded trials per test recording.
        seed: First trial seed.
        fps: Comparison rate (None: native for ETH/UCY, 5 fps otherwise).
        log: Receives progress lines (stderr when None).

    Returns:
        ``{key: {metric: mean}}``, ``"std"`` and ``"protocol"`` as :func:`learned_benchmark`.
    """
    from crowdes.datasets import benchmark_split

    say = log or (lambda s: print(s, file=sys.stderr, flush=True))
    if trials < 1:
        raise ValidationError(f"--trials must be >= 1, got {trials}")
    if not models:
        raise ValidationError("benchmark_models: no model given")
    sp = benchmark_split(split, data_dir=data_dir)
    if not sp.test:
        raise ValidationError(f"split {split!r} has no test recordings (missing: {', '.join(sp.missing)})")
    first = next(iter(models.values()))
    reps: _Reports = {m: [] for m in models}
    for rec in sp.test:
        t = _prepare(rec, split, fps, first, "none", say)
        for k in range(trials):
            for key, model in models.items():
                _model_trial(model, t, k, seed + k, key, reps, say)
    out = _summarise(reps, trials)
    out["protocol"] = {"split": split, "trials": trials, "seed": seed, "test": [r.name for r in sp.test],
                       "fps": fps or ("native" if split in _ETH_UCY else 5.0), "annotation": "none"}
    return out
