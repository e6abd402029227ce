"""``evaluate``: all eight metrics at once, as a frozen ``MetricReport``."""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from types import MappingProxyType
from typing import Any

import numpy as np

from crowdes.metrics._api import (
    Extent,
    _collision_pct,
    _div_value,
    _dtw_value,
    _finite,
    _in_world,
    _kin_components,
    _min_dtw,
    _pair,
    _series,
)
from crowdes.metrics._emd import emd_1d
from crowdes.metrics._scene_level import OutsideRule, population_emd
from crowdes.scenario import CrowdScenario
from crowdes.scene import Scene

__all__ = ["METRIC_KEYS", "METRIC_TITLES", "MetricReport", "evaluate"]

METRIC_KEYS = (
    "density", "frequency", "coverage", "population", "kinematics", "dtw", "diversity",
    "collision", "travel_velocity", "travel_acceleration", "travel_distance", "travel_time",
)

METRIC_TITLES: Mapping[str, str] = MappingProxyType({
    "density": "Dens.", "frequency": "Freq.", "coverage": "Cov.", "population": "Pop.",
    "kinematics": "Kinem.", "dtw": "DTW", "diversity": "Div.", "collision": "Col.",
})
"""The benchmark's eight metrics in the paper's table order: key -> short column title.

>>> ", ".join(METRIC_TITLES.values())
'Dens., Freq., Cov., Pop., Kinem., DTW, Div., Col.'
"""

# the report's rows: (title, which way is better); Col. is in percent, the components indented
_TITLES = {
    **{k: (t + (" (%)" if k == "collision" else ""), "higher" if k == "diversity" else "lower")
       for k, t in METRIC_TITLES.items()},
    "travel_velocity": ("  velocity", "lower"), "travel_acceleration": ("  acceleration", "lower"),
    "travel_distance": ("  distance", "lower"), "travel_time": ("  time", "lower"),
}


@dataclass(frozen=True)
class MetricReport:
    """The benchmark's eight metrics (and the four kinematics components).

    Attributes:
        density: Dens., EMD of agents per quadrat.
        frequency: Freq., EMD of distinct types per quadrat.
        coverage: Cov., EMD of the occupied-quadrat fraction.
        population: Pop., EMD of normalised per-second agent counts.
        kinematics: Kinem., mean of the four travel EMDs.
        dtw: DTW, metres per frame-rate unit (see :func:`dtw_distance`).
        diversity: Div., in [0, 1], higher is better.
        collision: Col., percent of generated agent-frames in collision.
        travel_velocity: EMD of normalised mean speeds.
        travel_acceleration: EMD of normalised mean accelerations.
        travel_distance: EMD of normalised path lengths.
        travel_time: EMD of normalised durations.
    """

    density: float
    frequency: float
    coverage: float
    population: float
    kinematics: float
    dtw: float
    diversity: float
    collision: float
    travel_velocity: float
    travel_acceleration: float
    travel_distance: float
    travel_time: float

    def to_dict(self) -> dict[str, float]:
        """Flat mapping with the keys of :data:`METRIC_KEYS`."""
        return {k: float(v) for k, v in asdict(self).items()}

    def to_json(self, **kwargs: Any) -> str:
        """Strict JSON text of :meth:`to_dict` (no ``NaN``/``Infinity``: a non-finite value is a
        :class:`~crowdes.errors.MetricError` naming its key). ``kwargs`` go to ``json.dumps``."""
        d = self.to_dict()
        for k, v in d.items():
            _finite(k, v)
        return json.dumps(d, allow_nan=False, **kwargs)

    def __str__(self) -> str:
        d = self.to_dict()
        lines = [f"{'metric':<16}{'value':>14}  better", "-" * 38]
        for k in METRIC_KEYS:
            title, better = _TITLES[k]
            lines.append(f"{title:<16}{d[k]:>14.6f}  {better}")
        return "\n".join(lines)

    @classmethod
    def mean(cls, reports: list[MetricReport]) -> MetricReport:
        """Flat mean over several reports (e.g. seeds)."""
        if not reports:
            raise ValueError("mean of no reports")
        return cls(**{k: float(np.mean([r.to_dict()[k] for r in reports])) for k in METRIC_KEYS})


def evaluate(
    generated: CrowdScenario,
    reference: CrowdScenario,
    *,
    scene: Scene | None = None,
    extent: Extent | None = None,
    grid: int = 10,
    length: int | None = None,
    resample_fps: float | None = None,
    collision_threshold: float = 0.2,
    outside: OutsideRule = "published",
    progress: Callable[[int, int], object] | None = None,
) -> MetricReport:
    """All eight metrics of ``generated`` against ``reference``.

    Args:
        generated: generated tracks (pixel or world coordinates).
        reference: ground-truth tracks at the same fps.
        scene: image frame: scene-level metrics over its Q x Q pixel quadrats,
            pixel inputs converted to metres for the agent-level metrics, and
            ``scene.length`` as the compared length.
        extent: ``(xmin, xmax, ymin, ymax)`` world rectangle for the quadrats
            (for users without an image; inputs must then be in metres).
        grid: Q, quadrats per side.
        length: frames compared, ``0 .. length-1`` (default: ``scene.length``,
            else the reference's last frame + 1).
        resample_fps: linearly resample both to this rate first (the paper's
            "both at 5 fps" protocol; the published tables compare at the
            native rate).
        collision_threshold: metres.
        outside: quadrat binning of out-of-image points (see ``quadrat_series``).
        progress: called as ``progress(done, total)`` while DTW runs.

    Returns:
        A frozen :class:`MetricReport`.

    Raises:
        MetricError: empty scenarios, fps mismatch, pixel input without a scene,
            a coordinate beyond 1e7 m, a metric that is not finite (names it)...
        LimitError: ``length`` (or a resampling) over the memory limit
            (``CROWDES_MAX_MEMORY``; docs/metrics.md, "Limits").

    Warns:
        UserWarning: with the count of points outside the scene extent (or
            ``extent``) by more than 10 % of its size.
    """
    p = _pair(generated, reference, scene=scene, length=length, resample_fps=resample_fps)
    g, r = _series(p, scene, extent, grid, outside)
    p = _in_world(p, scene)  # the agent-level metrics below share one conversion
    kin = _kin_components(p, scene)
    total = p.gen.n_agents + p.ref.n_agents
    m = _min_dtw(p, scene, None if progress is None else (lambda done: progress(done, total)))
    report = MetricReport(
        density=emd_1d(g.density, r.density),
        frequency=emd_1d(g.frequency, r.frequency),
        coverage=emd_1d(g.coverage, r.coverage),
        population=population_emd(g.counts, r.counts),
        kinematics=float(np.mean(list(kin.values()))),
        dtw=_dtw_value(m, p.fps),
        diversity=_div_value(m),
        collision=_collision_pct(p.gen, scene, collision_threshold),
        **kin,
    )
    for k, v in report.to_dict().items():
        _finite(k, v)
    return report
