"""The eight benchmark metrics as functions of two scenarios.

Conventions (those of the published evaluation that produced the paper's
Table 1; see docs/metrics.md):

* Compared frames are ``0 .. length-1``; ``length`` defaults to
  ``scene.length`` and else to the reference's last frame + 1. Both scenarios
  are cut to that range first.
* Scene-level metrics (Dens., Freq., Cov., Pop.) sample one frame per second
  (``range(0, length, round(fps))``) on a Q x Q grid over the image in pixels
  (with a ``scene``) or over a world rectangle (``extent``).
* Agent-level metrics (Kinem., DTW, Div., Col.) use world metres.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from crowdes._limits import FPS_RANGE, MAX_COORDINATE_M, as_int, check_range
from crowdes._types import FloatArray, IntArray
from crowdes.errors import MetricError, ValidationError
from crowdes.metrics._collision import colliding_rows
from crowdes.metrics._costs import check_length, check_resample, sample_step
from crowdes.metrics._dtw import MinDTW, min_pairwise_dtw
from crowdes.metrics._emd import emd_1d
from crowdes.metrics._kinematics import AgentKinematics, agent_kinematics
from crowdes.metrics._scene_level import OutsideRule, QuadratSeries, population_emd, quadrat_series
from crowdes.scenario import CrowdScenario
from crowdes.scene import Scene

__all__ = [
    "collision_rate",
    "coverage",
    "density",
    "diversity",
    "dtw_distance",
    "frequency",
    "kinematics",
    "population",
    "travel_acceleration",
    "travel_distance",
    "travel_time",
    "travel_velocity",
]

Extent = tuple[float, float, float, float]

MAX_GRID = 1000
"""Largest quadrat grid (Q per side) of the scene-level metrics."""


@dataclass(frozen=True)
class _Pair:
    gen: CrowdScenario
    ref: CrowdScenario
    length: int
    fps: float


def _pair(
    generated: CrowdScenario,
    reference: CrowdScenario,
    *,
    scene: Scene | None,
    length: int | None,
    resample_fps: float | None,
) -> _Pair:
    for name, s in (("generated", generated), ("reference", reference)):
        if not isinstance(s, CrowdScenario):
            raise MetricError(f"{name} must be a CrowdScenario, got {type(s).__name__}")
    gen, ref = generated, reference
    if length is not None:
        length = _as_metric(as_int, length, "length")
    if resample_fps is not None:
        resample_fps = _as_metric(lambda v, n: check_range(v, n, *FPS_RANGE), resample_fps, "resample_fps")
        old = ref.fps
        check_resample(gen, resample_fps, "generated")
        check_resample(ref, resample_fps, "reference")
        gen, ref = gen.resample(resample_fps), ref.resample(resample_fps)
        if length is None and scene is not None and scene.length is not None:
            length = int(np.ceil(scene.length * resample_fps / old - 1e-9))
    if gen.fps != ref.fps:
        raise MetricError(
            f"generated ({gen.fps:g} fps) and reference ({ref.fps:g} fps) must share a frame rate; "
            "resample one (CrowdScenario.resample) or pass resample_fps"
        )
    if length is None:
        length = scene.length if (scene is not None and resample_fps is None) else None
    if length is None:
        length = ref.n_frames
    if length <= 0:
        raise MetricError(f"nothing to compare: length is {length} frames")
    check_length(length, gen.fps)
    gen = _frames_below(gen, length)
    ref = _frames_below(ref, length)
    if ref.n_rows == 0:
        raise MetricError("the reference scenario is empty in frames 0..length-1")
    if gen.n_rows == 0:
        raise MetricError("the generated scenario is empty in frames 0..length-1")
    return _Pair(gen, ref, length, gen.fps)


def _as_metric(parse: Callable[[Any, str], Any], value: Any, name: str) -> Any:
    try:
        return parse(value, name)
    except ValidationError as exc:
        raise MetricError(str(exc)) from None


def _frames_below(s: CrowdScenario, length: int) -> CrowdScenario:
    # frames are >= 0 by construction; skip the copy when nothing is cut
    if s.n_rows and int(s.frame.max()) < length:
        return s
    return s.slice_frames(0, length)


def _in_world(p: _Pair, scene: Scene | None) -> _Pair:
    return _Pair(_world(p.gen, scene, "generated"), _world(p.ref, scene, "reference"), p.length, p.fps)


def _world(s: CrowdScenario, scene: Scene | None, what: str) -> CrowdScenario:
    if s.coords == "world":
        w = s
    elif scene is None:
        raise MetricError(f"{what} is in pixel coordinates: pass scene= to convert it to metres")
    else:
        w = s.to_world(scene)
    _check_coordinates(w, what)
    return w


def _check_coordinates(s: CrowdScenario, what: str) -> None:
    """World coordinates finite and within MAX_COORDINATE_M, else a MetricError naming the row."""
    if s.n_rows == 0:
        return
    mag = np.maximum(np.abs(s.x), np.abs(s.y))
    bad = ~(mag <= MAX_COORDINATE_M)
    if bad.any():
        i = int(np.argmax(bad))
        raise MetricError(
            f"{what}: agent {int(s.agent_id[i])} at frame {int(s.frame[i])} is at ({s.x[i]:.6g}, {s.y[i]:.6g}) m, "
            f"beyond the {MAX_COORDINATE_M:g} m the metrics accept ({int(bad.sum())} such rows)"
        )


def _warn_outside(s: CrowdScenario, bounds: tuple[float, float, float, float], what: str, unit: str) -> None:
    """Warn with the count of points outside ``bounds`` by more than 10 % of its size."""
    xmin, xmax, ymin, ymax = bounds
    mx, my = 0.1 * (xmax - xmin), 0.1 * (ymax - ymin)
    out = (s.x < xmin - mx) | (s.x > xmax + mx) | (s.y < ymin - my) | (s.y > ymax + my)
    n = int(out.sum())
    if n:
        warnings.warn(
            f"{what}: {n} of {s.n_rows} points ({n / s.n_rows:.1%}) lie outside the scene extent "
            f"x {xmin:g}..{xmax:g}, y {ymin:g}..{ymax:g} {unit} (by more than 10 %); "
            "they count in the border quadrats", UserWarning, stacklevel=4,
        )


def _series(
    p: _Pair, scene: Scene | None, extent: Extent | None, grid: int, outside: OutsideRule
) -> tuple[QuadratSeries, QuadratSeries]:
    if scene is not None and extent is None:
        bounds = (0.0, float(scene.width), 0.0, float(scene.height))
        gen, ref = p.gen.to_pixels(scene), p.ref.to_pixels(scene)
    elif extent is not None:
        xmin, xmax, ymin, ymax = (float(v) for v in extent)
        if not (xmax > xmin and ymax > ymin):
            raise MetricError(f"extent must be (xmin, xmax, ymin, ymax) with max > min, got {extent}")
        bounds = (xmin, xmax, ymin, ymax)
        gen, ref = _world(p.gen, scene, "generated"), _world(p.ref, scene, "reference")
    else:
        raise MetricError("scene-level metrics need a scene (image quadrats) or an extent (world rectangle)")
    if isinstance(grid, (bool, np.bool_)) or not isinstance(grid, (int, np.integer)) or not 1 <= grid <= MAX_GRID:
        raise MetricError(f"grid must be a whole number of quadrats per side in 1..{MAX_GRID}, got {grid!r}")
    step = sample_step(p.fps)
    out = []
    unit = "px" if extent is None else "m"
    for s, what in ((gen, "generated"), (ref, "reference")):
        _warn_outside(s, bounds, what, unit)
        out.append(
            quadrat_series(
                s.frame, s.x, s.y, s.agent_type, length=p.length, step=step, bounds=bounds,
                grid=grid, outside=outside,
            )
        )
    return out[0], out[1]


def _finite(name: str, value: float) -> float:
    """``value`` if finite, else a MetricError naming the metric (never inf/NaN out of a metric)."""
    if not np.isfinite(value):
        raise MetricError(
            f"{name} is {value!r}: the input coordinates overflow the arithmetic "
            f"(check the tracks' units and scale)"
        )
    return float(value)


def _scene_metric(
    field: str,
    generated: CrowdScenario,
    reference: CrowdScenario,
    scene: Scene | None,
    extent: Extent | None,
    grid: int,
    length: int | None,
    resample_fps: float | None,
    outside: OutsideRule,
) -> float:
    p = _pair(generated, reference, scene=scene, length=length, resample_fps=resample_fps)
    g, r = _series(p, scene, extent, grid, outside)
    if field == "population":
        return _finite(field, population_emd(g.counts, r.counts))
    a: FloatArray = getattr(g, field)
    b: FloatArray = getattr(r, field)
    return _finite(field, emd_1d(a, b))


def density(
    generated: CrowdScenario,
    reference: CrowdScenario,
    *,
    scene: Scene | None = None,
    extent: Extent | None = None,
    grid: int = 10,
    length: int | None = None,
    resample_fps: float | None = None,
    outside: OutsideRule = "published",
) -> float:
    """Dens.: EMD between the per-second mean agents per quadrat.

    Args:
        generated: generated tracks.
        reference: ground-truth tracks (same fps).
        scene: image frame (quadrats over the image in pixels).
        extent: ``(xmin, xmax, ymin, ymax)`` world rectangle for the quadrats instead.
        grid: Q, quadrats per side.
        length: frames compared (default ``scene.length`` or the reference's).
        resample_fps: resample both scenarios to this rate first (the paper's 5 fps protocol).
        outside: binning of points outside the grid (see ``quadrat_series``).

    Returns:
        Agents per quadrat (EMD; lower is better).
    """
    return _scene_metric("density", generated, reference, scene, extent, grid, length, resample_fps, outside)


def frequency(
    generated: CrowdScenario,
    reference: CrowdScenario,
    *,
    scene: Scene | None = None,
    extent: Extent | None = None,
    grid: int = 10,
    length: int | None = None,
    resample_fps: float | None = None,
    outside: OutsideRule = "published",
) -> float:
    """Freq.: EMD between the per-second mean number of distinct agent types per
    quadrat (arguments as :func:`density`)."""
    return _scene_metric("frequency", generated, reference, scene, extent, grid, length, resample_fps, outside)


def coverage(
    generated: CrowdScenario,
    reference: CrowdScenario,
    *,
    scene: Scene | None = None,
    extent: Extent | None = None,
    grid: int = 10,
    length: int | None = None,
    resample_fps: float | None = None,
    outside: OutsideRule = "published",
) -> float:
    """Cov.: EMD between the per-second fractions of occupied quadrats
    (arguments as :func:`density`)."""
    return _scene_metric("coverage", generated, reference, scene, extent, grid, length, resample_fps, outside)


def population(
    generated: CrowdScenario,
    reference: CrowdScenario,
    *,
    scene: Scene | None = None,
    extent: Extent | None = None,
    grid: int = 10,
    length: int | None = None,
    resample_fps: float | None = None,
    outside: OutsideRule = "published",
) -> float:
    """Pop.: EMD between per-second agent counts, seconds without agents skipped,
    both divided by the reference's mean count (arguments as :func:`density`;
    ``grid`` and ``outside`` do not matter here)."""
    return _scene_metric("population", generated, reference, scene, extent, grid, length, resample_fps, outside)


# ----------------------------------------------------------------- agent level
def _kin(s: CrowdScenario) -> AgentKinematics:
    starts, ends = s.agent_bounds
    return agent_kinematics(s.x, s.y, s.frame, starts, ends, s.fps)


def _normalised_emd(g: FloatArray, r: FloatArray, what: str) -> float:
    if r.size == 0 or g.size == 0:
        raise MetricError(
            f"{what}: no agent with enough samples (generated {g.size}, reference {r.size} agents)"
        )
    mu = float(r.mean())
    if mu == 0.0:
        raise MetricError(f"{what}: the reference mean is 0, cannot normalise")
    return emd_1d(g / mu, r / mu)


_KIN_FIELDS = {
    "travel_velocity": "velocity",
    "travel_acceleration": "acceleration",
    "travel_distance": "distance",
    "travel_time": "time",
}


def _kin_components(p: _Pair, scene: Scene | None) -> dict[str, float]:
    kg = _kin(_world(p.gen, scene, "generated"))
    kr = _kin(_world(p.ref, scene, "reference"))
    return {
        k: _normalised_emd(getattr(kg, f), getattr(kr, f), k.replace("_", " "))
        for k, f in _KIN_FIELDS.items()
    }


def _kin_metric(key: str) -> Callable[..., float]:
    field = _KIN_FIELDS[key]

    def metric(
        generated: CrowdScenario,
        reference: CrowdScenario,
        *,
        scene: Scene | None = None,
        length: int | None = None,
        resample_fps: float | None = None,
    ) -> float:
        p = _pair(generated, reference, scene=scene, length=length, resample_fps=resample_fps)
        kg = _kin(_world(p.gen, scene, "generated"))
        kr = _kin(_world(p.ref, scene, "reference"))
        return _finite(key, _normalised_emd(getattr(kg, field), getattr(kr, field), key.replace("_", " ")))

    metric.__name__ = key
    metric.__qualname__ = key
    return metric


travel_velocity = _kin_metric("travel_velocity")
travel_velocity.__doc__ = """EMD of per-agent mean speed (m/s), both divided by the reference mean.
Agents with fewer than 2 samples have no speed and are left out."""
travel_acceleration = _kin_metric("travel_acceleration")
travel_acceleration.__doc__ = """EMD of per-agent mean |second difference| x fps^2 (m/s^2), both
divided by the reference mean. Agents with fewer than 3 samples are left out."""
travel_distance = _kin_metric("travel_distance")
travel_distance.__doc__ = """EMD of per-agent path length (m), both divided by the reference mean."""
travel_time = _kin_metric("travel_time")
travel_time.__doc__ = """EMD of per-agent duration (last - first frame) / fps (s), both divided by
the reference mean."""


def kinematics(
    generated: CrowdScenario,
    reference: CrowdScenario,
    *,
    scene: Scene | None = None,
    length: int | None = None,
    resample_fps: float | None = None,
) -> float:
    """Kinem.: mean of the four normalised travel EMDs (velocity, acceleration,
    distance, time); unitless."""
    p = _pair(generated, reference, scene=scene, length=length, resample_fps=resample_fps)
    return _finite("kinematics", float(np.mean(list(_kin_components(p, scene).values()))))


def _tracks(s: CrowdScenario) -> tuple[FloatArray, IntArray]:
    starts, ends = s.agent_bounds
    offs = np.concatenate([starts, ends[-1:]]).astype(np.int64)
    return np.ascontiguousarray(s.xy), offs


def _min_dtw(p: _Pair, scene: Scene | None, progress: Callable[[int], object] | None = None) -> MinDTW:
    g = _world(p.gen, scene, "generated")
    r = _world(p.ref, scene, "reference")
    return min_pairwise_dtw(_tracks(g), _tracks(r), progress=progress)


def _dtw_value(m: MinDTW, fps: float) -> float:
    return 0.5 * (float(m.a_to_b.mean()) / fps + float(m.b_to_a.mean()) / fps)


def _div_value(m: MinDTW) -> float:
    n_gen, n_ref = m.a_to_b.size, m.b_to_a.size
    return 0.5 * (np.unique(m.a_to_b_arg).size / n_ref + np.unique(m.b_to_a_arg).size / n_gen)


def dtw_distance(
    generated: CrowdScenario,
    reference: CrowdScenario,
    *,
    scene: Scene | None = None,
    length: int | None = None,
    resample_fps: float | None = None,
) -> float:
    """DTW: mean nearest-neighbour DTW distance, averaged over both directions,
    divided by fps.

    DTW of two tracks is ``sqrt(min over warping paths of the summed squared
    point distances)`` in metres, on the full-rate tracks.
    """
    p = _pair(generated, reference, scene=scene, length=length, resample_fps=resample_fps)
    return _finite("dtw", _dtw_value(_min_dtw(p, scene), p.fps))


def diversity(
    generated: CrowdScenario,
    reference: CrowdScenario,
    *,
    scene: Scene | None = None,
    length: int | None = None,
    resample_fps: float | None = None,
) -> float:
    """Div.: in each direction, the number of distinct target tracks that are some
    source track's DTW nearest neighbour, over the number of target tracks;
    averaged over both directions (1 = every track matched; higher is better).

    >>> import numpy as np
    >>> s = CrowdScenario.from_arrays([0, 0, 1, 1], [0, 1, 0, 1], [0.0, 1.0, 5.0, 6.0],
    ...                               [0.0, 0.0, 5.0, 5.0], fps=1)
    >>> diversity(s, s)
    1.0
    """
    p = _pair(generated, reference, scene=scene, length=length, resample_fps=resample_fps)
    return _div_value(_min_dtw(p, scene))


def collision_rate(
    scenario: CrowdScenario,
    *,
    scene: Scene | None = None,
    threshold: float = 0.2,
    length: int | None = None,
) -> float:
    """Col.: percentage of agent-frames with another agent closer than
    ``threshold`` metres (strict), over all agent-frames present.

    >>> s = CrowdScenario.from_arrays([0, 1, 0, 1], [0, 0, 1, 1], [0.0, 0.1, 0.0, 5.0],
    ...                               [0.0, 0.0, 0.0, 0.0], fps=1)
    >>> collision_rate(s)
    50.0
    """
    s = scenario if length is None else scenario.slice_frames(0, length)
    return _collision_pct(s, scene, threshold)


def _collision_pct(s: CrowdScenario, scene: Scene | None, threshold: float) -> float:
    if s.n_rows == 0:
        raise MetricError("collision rate of an empty scenario")
    if not threshold > 0:
        raise MetricError(f"collision threshold must be positive metres, got {threshold!r}")
    w = _world(s, scene, "scenario")
    hit = colliding_rows(w.frame, w.x, w.y, threshold=threshold)
    return _finite("collision", 100.0 * float(hit.mean()))
