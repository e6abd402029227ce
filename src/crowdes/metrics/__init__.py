"""``crowdes.metrics``: the CrowdES benchmark's eight crowd-realism metrics.

Plain functions on :class:`~crowdes.CrowdScenario` pairs, plus
:func:`evaluate` returning a frozen :class:`MetricReport`. The values follow
the published evaluation that produced the paper's Table 1 (reproduced to
1e-9 on the golden files); see docs/metrics.md for every convention.

This module does not import torch.

Example:
    >>> import numpy as np
    >>> from crowdes import CrowdScenario
    >>> from crowdes.metrics import evaluate
    >>> rng = np.random.default_rng(0)
    >>> def walk(n, shift):
    ...     ids = np.repeat(np.arange(n), 20); f = np.tile(np.arange(20), n)
    ...     x = f * 0.25 + shift + rng.normal(0, 0.05, f.size); y = ids * 2.0
    ...     return CrowdScenario.from_arrays(ids, f, x, y, fps=5)
    >>> report = evaluate(walk(4, 0.0), walk(5, 0.5), extent=(0.0, 10.0, 0.0, 10.0))
    >>> sorted(report.to_dict())[:3]
    ['collision', 'coverage', 'density']
"""

from crowdes.metrics._api import (
    collision_rate,
    coverage,
    density,
    diversity,
    dtw_distance,
    frequency,
    kinematics,
    population,
    travel_acceleration,
    travel_distance,
    travel_time,
    travel_velocity,
)
from crowdes.metrics._collision import colliding_rows
from crowdes.metrics._dtw import MinDTW, dtw, min_pairwise_dtw
from crowdes.metrics._emd import emd_1d
from crowdes.metrics._kinematics import AgentKinematics, agent_kinematics
from crowdes.metrics._report import METRIC_KEYS, METRIC_TITLES, MetricReport, evaluate
from crowdes.metrics._scene_level import QuadratSeries, quadrat_series

__all__ = [
    "METRIC_KEYS",
    "METRIC_TITLES",
    "AgentKinematics",
    "MetricReport",
    "MinDTW",
    "QuadratSeries",
    "agent_kinematics",
    "colliding_rows",
    "collision_rate",
    "coverage",
    "density",
    "diversity",
    "dtw",
    "dtw_distance",
    "emd_1d",
    "evaluate",
    "frequency",
    "kinematics",
    "min_pairwise_dtw",
    "population",
    "quadrat_series",
    "travel_acceleration",
    "travel_distance",
    "travel_time",
    "travel_velocity",
]
