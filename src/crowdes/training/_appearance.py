"""The power of M_A on the training cameras, fitted on generated crowds of the training recordings.

The denoiser is trained with start proposals at the *true* starts (jittered by a cell); at
inference they are drawn from the layout's M_A, the paper's binary "someone appears or leaves
here" map, which as a density spreads a cell with one start as much as a cell with fifty. On the
zara2 split's own training maps crowds_zara01/03, 96 % of the real starts lie within 1 m of the
image border and 35 % of M_A's mass does; a quarter of the generated trips were under 7 m (real:
15 m). ``appearance ** power`` turns the learned map into the frequency of starts where the
layout net has seen the camera; on an unseen map its peaks are guesses (ETH and HOTEL, whose
people come out of doors, get worse with any power above 1), so the fitted power applies only
to scenes of a camera with two or more training recordings (``EmitterConfig.seen_scenes``).

The fit (:func:`fit_appearance_power`) scores each candidate power on the training recordings
whose camera has another training recording (the condition of a test recording on a trained
camera: the layout net's maps depend on the scene only, so the recording's own tracks are the
only thing the net saw beyond its siblings'), with the full pipeline, against the recording's
own tracks: Kinem. and DTW, each relative to the first candidate's, summed. The same score decides,
per camera, its own opening shares and its own density of starts (``seen_starts``; a camera with one
training recording is scored on the two halves of it, each generated with the other's density).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from crowdes.emitter import encode_density
from crowdes.errors import ValidationError

if TYPE_CHECKING:
    from crowdes.pipeline import CrowdES

__all__ = ["APPEARANCE_POWER_GRID", "fit_appearance_power"]

_MIN_HALF_S = 20.0
"""Shortest half (s) of a lone camera's recording that the density step scores."""

APPEARANCE_POWER_GRID: tuple[float, ...] = (1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0)
"""Candidate powers of :func:`fit_appearance_power` (the first is the reference of the scores)."""


def fit_appearance_power(
    model: CrowdES,
    recordings: Sequence[Any],
    *,
    grid: Sequence[float] = APPEARANCE_POWER_GRID,
    seeds: Sequence[int] = (0, 1),
    eval_fps: float | None = None,
    max_duration_s: float = 300.0,
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Fit ``EmitterConfig.appearance_power_seen`` on TRAINING recordings and set it on ``model``.

    Every recording's scene is signed (:func:`crowdes.emitter.scene_fingerprint`); the cameras
    with two or more recordings (:func:`crowdes.emitter.same_scene`) go into ``seen_scenes``
    (a camera seen once keeps ``appearance_power``). Those recordings are rolled out
    (their first ``max_duration_s`` seconds, each seed, the model's own population and output
    smoothing) with every power of ``grid`` on the seen scenes; the power with the lowest mean of
    ``Kinem. / Kinem.(grid[0]) + DTW / DTW(grid[0])`` is kept. Without such recordings the
    power is ``grid[0]`` and ``seen_scenes`` is empty. ``appearance_power`` (other scenes) is not changed.
    Then, at that power, each of those recordings is generated once more aiming at its camera's share
    of starts and ends near an opening as measured on its *sibling* recordings
    (:func:`~crowdes.emitter.fit_opening_fraction`, leave one out); each camera whose recordings score
    lower that way keeps its shares over all its recordings in ``seen_openings``. Last, on top of that,
    each such recording is generated with start proposals from its siblings' density of starts and ends
    (:func:`~crowdes.emitter.fit_start_density`), and the recording of a camera seen once, cut in two
    halves in time, each half with the other half's; a camera whose rows score lower that way keeps the
    density of all its recordings in ``seen_starts`` (its power stays ``appearance_power``).

    Args:
        model: The trained pipeline; its emitter's config is replaced by the fitted one.
        recordings: :class:`crowdes.datasets.Recording` objects (the emitter's training data).
        grid: Candidate powers (0.25-16).
        seeds: Rollout seeds per recording.
        eval_fps: Rate of the comparison (None: each recording's native rate).
        max_duration_s: Seconds of each recording used (> 0).
        log: Receives one line per recording and seed.

    Returns:
        ``{"power_seen", "seen_scenes", "seen_openings", "seen_starts", "fit": {"grid", "scores", "per_recording",
        "openings_scores", "starts_scores" (each {camera's first recording: [without, with]}), "recordings",
        "seeds", "eval_fps", "max_duration_s"}}``.

    Raises:
        ValidationError: no recordings, an empty or out-of-range grid, no seeds, or a
            non-positive ``max_duration_s`` / ``eval_fps``.
    """
    from crowdes.emitter import same_scene
    from crowdes.training._crowd_smoothing import _Fitted

    powers = _checked(recordings, grid, seeds, max_duration_s, eval_fps)
    say = log or (lambda _s: None)
    em = model.emitter
    tests = [_Fitted.of(rec, eval_fps, max_duration_s) for rec in recordings]
    prints = [em.layout(em.walking_scene(t.scene)).fingerprint for t in tests]
    camera = [[j for j, f in enumerate(prints) if same_scene(p, f)] for p in prints]  # each recording's camera
    # only cameras with two or more training recordings: there the fit measures the power, and the layout
    # net learned where people come and go from more than one crowd
    shared = [i for i in range(len(tests)) if len(camera[i]) > 1]
    seen = tuple(sorted({prints[i] for i in shared}))
    base = em.config.model_copy(update={"seen_scenes": seen, "seen_openings": (), "seen_starts": (),
                                        "seen_population": ()})
    try:
        rows, first = _power_rows(model, tests, shared, base, powers, seeds, say)
        every = [r for rs in rows.values() for r in rs]
        mean = np.mean(every, axis=0) if every else np.zeros(0)  # nothing to score: the first power
        best = float(powers[int(np.argmin(mean))]) if every else float(powers[0])
        with_op, without = _opening_rows(model, recordings, tests, prints, camera, shared,
                                         base.model_copy(update={"appearance_power_seen": best}),
                                         first, {(i, int(s)): r[powers.index(best)] for i in shared
                                                 for s, r in zip(seeds, rows[tests[i].name], strict=True)},
                                         seeds, say)
        openings, now = _openings_kept(recordings, prints, camera, float(base.opening_radius_m), with_op, without)
        chosen = base.model_copy(update={"appearance_power_seen": best, "seen_openings": openings})
        seen_starts, now, with_st = _starts_step(model, recordings, tests, prints, camera, chosen, first, now,
                                                 seeds=seeds, eval_fps=eval_fps, max_duration_s=max_duration_s, say=say)
    finally:
        em.config = base
    em.config = chosen.model_copy(update={"seen_starts": seen_starts})
    return _with_population(em, recordings, prints, camera, {
        "power_seen": best, "seen_scenes": list(seen), "seen_openings": [list(o) for o in openings],
        "seen_starts": [list(o) for o in seen_starts],
        "fit": {"grid": powers, "scores": [round(float(v), 4) for v in mean],
                "per_recording": {k: [round(float(v), 4) for v in np.mean(r, axis=0)] for k, r in rows.items()},
                "openings_scores": _camera_scores(tests, camera, without, with_op),
                "starts_scores": _camera_scores(tests, camera, now, with_st),
                "recordings": [tests[i].name for i in shared], "seeds": [int(s) for s in seeds],
                "eval_fps": "native" if eval_fps is None else float(eval_fps), "max_duration_s": float(max_duration_s)},
    })


def _with_population(em: Any, recordings: Sequence[Any], prints: list[str], camera: list[list[int]],
                     out: dict[str, Any]) -> dict[str, Any]:
    """The recent-level step: each camera with ONE training recording long enough for
    :func:`~crowdes.emitter.fit_recent_population` gets its last stretch's P where that forecast its own
    held-out end better; stored in ``seen_population`` (on ``em.config`` and in ``out``), the scores in
    ``out["fit"]["population_scores"]``."""
    from crowdes.emitter import fit_recent_population

    seen: list[tuple[str, tuple[float, ...]]] = []
    scores: dict[str, Any] = {}
    for i, rec in enumerate(recordings):
        if len(camera[i]) != 1:
            continue
        k = int(em.layout(em.walking_scene(rec.scene)).population_probs.size)
        probs, record = fit_recent_population(rec.tracks, k=k)
        if record["scores"]:
            scores[str(rec.name)] = record
        if probs is not None:
            seen.append((prints[i], tuple(round(float(v), 6) for v in probs)))
    em.config = em.config.model_copy(update={"seen_population": tuple(seen)})
    out["seen_population"] = [[sig, list(p)] for sig, p in seen]
    out["fit"]["population_scores"] = scores
    return out


def _power_rows(model: CrowdES, tests: list[Any], shared: list[int], base: Any, powers: list[float],
                seeds: Sequence[int], say: Callable[[str], None],
                ) -> tuple[dict[str, list[list[float]]], dict[tuple[int, ...], tuple[float, float]]]:
    """Relative scores of every power per shared recording (one row per seed), and the (Kinem., DTW) at
    the first power per (recording, seed)."""
    rows: dict[str, list[list[float]]] = {}
    first: dict[tuple[int, ...], tuple[float, float]] = {}
    for i in shared:
        for s in seeds:
            scores = [_score(model, tests[i], int(s), base.model_copy(update={"appearance_power_seen": p}))
                      for p in powers]
            first[(i, int(s))] = scores[0]
            rows.setdefault(tests[i].name, []).append(_relative([k for k, _ in scores], [d for _, d in scores]))
            say(f"{tests[i].name} (seed {s}): " + ", ".join(
                f"power {p:g}: Kinem. {k:.3f} DTW {d:.3f}" for p, (k, d) in zip(powers, scores, strict=True)))
    return rows, first


def _opening_rows(model: CrowdES, recordings: Sequence[Any], tests: list[Any], prints: list[str],
                  camera: list[list[int]], shared: list[int], cfg: Any, first: dict[tuple[int, ...], tuple[float, float]],
                  best_rows: dict[tuple[int, ...], float], seeds: Sequence[int],
                  say: Callable[[str], None]) -> tuple[dict[tuple[int, ...], float], dict[tuple[int, ...], float]]:
    """Scores of each shared recording aiming at its camera's opening shares measured on its siblings
    (leave one out), and the same rows at the best power alone (``best_rows``), keyed by (recording, seed).
    """
    from crowdes.emitter import fit_opening_fraction

    radius = float(cfg.opening_radius_m)
    with_op: dict[tuple[int, ...], float] = {}
    for i in shared:
        target = fit_opening_fraction([recordings[j] for j in camera[i] if j != i], radius_m=radius)
        if target is None:
            continue
        for s in seeds:
            k, d = _score(model, tests[i], int(s), cfg.model_copy(update={"seen_openings": ((prints[i], *target),)}))
            k0, d0 = first[(i, int(s))]
            with_op[(i, int(s))] = _relative([k0, k], [d0, d])[1]
            say(f"{tests[i].name} (seed {s}): power {cfg.appearance_power_seen:g} + its camera's opening shares "
                f"{target[0]:.2f} / {target[1]:.2f}: Kinem. {k:.3f} DTW {d:.3f}")
    return with_op, dict(best_rows)


def _openings_kept(recordings: Sequence[Any], prints: list[str], camera: list[list[int]], radius: float,
                   with_op: dict[tuple[int, ...], float], without: dict[tuple[int, ...], float],
                   ) -> tuple[tuple[tuple[str, float, float], ...], dict[tuple[int, ...], float]]:
    """``(seen_openings, rows)``: the shares over all its recordings of each camera whose rows scored lower
    with its siblings' shares, and the rows of that choice per (recording, seed)."""
    kept = [c for c in _by_camera(with_op, camera) if _lower(with_op, without, camera, c)]
    shares = {f: _camera_shares(recordings, prints, f, radius) for f in _signatures(prints, camera, kept)}
    now = {key: (with_op[key] if camera[key[0]][0] in kept and key in with_op else v) for key, v in without.items()}
    return tuple((f, *v) for f, v in shares.items() if v is not None), now


def _starts_step(model: CrowdES, recordings: Sequence[Any], tests: list[Any], prints: list[str],
                 camera: list[list[int]], cfg: Any, first: dict[tuple[int, ...], tuple[float, float]],
                 now: dict[tuple[int, ...], float], *, seeds: Sequence[int], eval_fps: float | None,
                 max_duration_s: float, say: Callable[[str], None],
                 ) -> tuple[tuple[tuple[str, str], ...], dict[tuple[int, ...], float], dict[tuple[int, ...], float]]:
    """The density step on top of ``cfg`` (whose rows are ``now``): ``(seen_starts, rows before, rows with)``.

    Cameras with two or more recordings: leave one out (:func:`_density_rows`); cameras seen once: the two
    halves of their recording (:func:`_halves_rows`). A camera keeps the density of all its recordings
    where its rows score lower with it.
    """
    from crowdes.emitter import fit_start_density

    shared = [i for i in range(len(tests)) if len(camera[i]) > 1]
    with_st = _density_rows(model, recordings, tests, prints, camera, shared, cfg, first, seeds, say)
    lone_now, lone_st = _halves_rows(model, recordings, prints, [i for i in range(len(tests)) if len(camera[i]) == 1],
                                     cfg, seeds, eval_fps, max_duration_s, say)
    before = {**now, **lone_now}
    with_st.update(lone_st)
    dense = [c for c in _by_camera(with_st, camera) if _lower(with_st, before, camera, c)]
    starts = {f: fit_start_density(_camera_recordings(recordings, prints, f)) for f in _signatures(prints, camera, dense)}
    return tuple((f, encode_density(d)) for f, d in starts.items() if d is not None), before, with_st


def _density_rows(model: CrowdES, recordings: Sequence[Any], tests: list[Any], prints: list[str],
                  camera: list[list[int]], shared: list[int], cfg: Any, first: dict[tuple[int, ...], tuple[float, float]],
                  seeds: Sequence[int], say: Callable[[str], None]) -> dict[tuple[int, ...], float]:
    """Scores of each shared recording whose start proposals follow the start density of its camera's
    *sibling* recordings (:func:`~crowdes.emitter.fit_start_density`, leave one out), on top of ``cfg``,
    keyed by (recording, seed)."""
    from crowdes.emitter import fit_start_density

    out: dict[tuple[int, ...], float] = {}
    for i in shared:
        dens = fit_start_density([recordings[j] for j in camera[i] if j != i])
        if dens is None:
            continue
        upd = cfg.model_copy(update={"seen_starts": ((prints[i], encode_density(dens)),)})
        for s in seeds:
            k, d = _score(model, tests[i], int(s), upd)
            k0, d0 = first[(i, int(s))]
            out[(i, int(s))] = _relative([k0, k], [d0, d])[1]
            say(f"{tests[i].name} (seed {s}): + its camera's start density: Kinem. {k:.3f} DTW {d:.3f}")
    return out


def _halves_rows(model: CrowdES, recordings: Sequence[Any], prints: list[str], lone: list[int], cfg: Any,
                 seeds: Sequence[int], eval_fps: float | None, max_duration_s: float,
                 say: Callable[[str], None]) -> tuple[dict[tuple[int, ...], float], dict[tuple[int, ...], float]]:
    """The density step on cameras with one training recording: each half of the recording (in time) is
    generated under ``cfg`` and with the start density of the *other* half; rows keyed by
    (recording, half, seed), relative to ``cfg``'s (2 = as good)."""
    from crowdes.emitter import fit_start_density
    from crowdes.training._crowd_smoothing import _Fitted

    without: dict[tuple[int, ...], float] = {}
    with_st: dict[tuple[int, ...], float] = {}
    for i in lone:
        rec = recordings[i]
        span = rec.tracks.n_frames / rec.tracks.fps
        if span < 2 * _MIN_HALF_S:
            continue
        halves = [rec.slice_time(0.0, span / 2), rec.slice_time(span / 2, span)]
        for h in (0, 1):
            dens = fit_start_density([halves[1 - h]])
            if dens is None:
                continue
            t = _Fitted.of(halves[h], eval_fps, max_duration_s)
            upd = cfg.model_copy(update={"seen_starts": ((prints[i], encode_density(dens)),)})
            for s in seeds:
                k0, d0 = _score(model, t, int(s), cfg)
                k, d = _score(model, t, int(s), upd)
                without[(i, h, int(s))], with_st[(i, h, int(s))] = _relative([k0, k], [d0, d])
                say(f"{rec.name} half {h + 1} (seed {s}): Kinem. {k0:.3f} DTW {d0:.3f}; with the other half's "
                    f"start density: Kinem. {k:.3f} DTW {d:.3f}")
    return without, with_st


def _signatures(prints: list[str], camera: list[list[int]], cameras: list[int]) -> list[str]:
    """The distinct signatures of the recordings of ``cameras`` (each camera's first recording), sorted."""
    return sorted({prints[j] for c in cameras for j in camera[c]})


def _by_camera(rows: dict[tuple[int, ...], float], camera: list[list[int]]) -> list[int]:
    """The cameras (first recording of each) with a row in ``rows``."""
    return sorted({camera[k[0]][0] for k in rows})


def _means(new: dict[tuple[int, ...], float], old: dict[tuple[int, ...], float], camera: list[list[int]],
           c: int) -> tuple[float, float] | None:
    """Camera ``c``'s mean rows ``(before, with the step)`` over the rows both hold (None: none)."""
    keys = [k for k in new if camera[k[0]][0] == c and k in old]
    if not keys:
        return None
    return float(np.mean([old[k] for k in keys])), float(np.mean([new[k] for k in keys]))


def _lower(new: dict[tuple[int, ...], float], old: dict[tuple[int, ...], float], camera: list[list[int]],
           c: int) -> bool:
    """Whether camera ``c``'s recordings score lower (mean) with ``new`` than with ``old`` on the same rows."""
    m = _means(new, old, camera, c)
    return m is not None and m[1] < m[0]


def _camera_scores(tests: list[Any], camera: list[list[int]], old: dict[tuple[int, ...], float],
                   new: dict[tuple[int, ...], float]) -> dict[str, list[float]]:
    """``{camera's first recording: [mean before, mean with the step]}`` over the rows the step scored."""
    out = {}
    for c in _by_camera(new, camera):
        m = _means(new, old, camera, c)
        if m is not None:
            out[tests[c].name] = [round(m[0], 4), round(m[1], 4)]
    return out


def _score(model: CrowdES, t: Any, seed: int, config: Any) -> tuple[float, float]:
    """Kinem. and DTW of the model's crowd on a training recording under an emitter config."""
    from crowdes.metrics import dtw_distance, kinematics

    model.emitter.config = config
    sc = model.rollout(t.scene, t.duration, None, seed=seed, fps=t.fps, progress=False).to_scenario()
    return float(kinematics(sc, t.ref, scene=t.scene)), float(dtw_distance(sc, t.ref, scene=t.scene))


def _camera_recordings(recordings: Sequence[Any], prints: list[str], sig: str) -> list[Any]:
    """The training recordings whose scene is the camera with signature ``sig``."""
    from crowdes.emitter import same_scene

    return [r for r, f in zip(recordings, prints, strict=True) if same_scene(sig, f)]


def _camera_shares(recordings: Sequence[Any], prints: list[str], sig: str,
                   radius: float) -> tuple[float, float] | None:
    """The opening shares of all the training recordings of one camera (None: its scene has no opening)."""
    from crowdes.emitter import fit_opening_fraction

    return fit_opening_fraction(_camera_recordings(recordings, prints, sig), radius_m=radius)


def _relative(kin: list[float], dt: list[float]) -> list[float]:
    """Kinem. and DTW of each candidate relative to the first candidate's, summed (2 = as good as it).

    >>> _relative([0.4, 0.2], [2.0, 1.0])
    [2.0, 1.0]
    """
    k0, d0 = max(kin[0], 1e-9), max(dt[0], 1e-9)
    return [k / k0 + d / d0 for k, d in zip(kin, dt, strict=True)]


def _checked(recordings: Sequence[Any], grid: Sequence[float], seeds: Sequence[int], max_duration_s: float,
             eval_fps: float | None) -> list[float]:
    if not recordings:
        raise ValidationError("fit_appearance_power: no recordings")
    try:
        powers = [float(g) for g in grid]
    except (TypeError, ValueError):
        raise ValidationError(f"fit_appearance_power: grid must be numbers, got {list(grid)!r}") from None
    if not powers or not all(0.25 <= p <= 16.0 for p in powers):
        raise ValidationError(f"fit_appearance_power: grid must hold powers in [0.25, 16], got {powers}")
    if not list(seeds):
        raise ValidationError("fit_appearance_power: no seeds")
    for name, v in (("max_duration_s", max_duration_s), ("eval_fps", eval_fps)):
        if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValidationError(f"fit_appearance_power: {name} must be a positive number of "
                                  f"{'seconds' if name == 'max_duration_s' else 'frames per second'}, got {v!r}")
    return powers
