"""Crowd tracks and their statistics (layer 1, numpy only: no torch).

* :class:`CrowdScenario` -- columnar tracks (``scene, agent_id, agent_type, frame, x, y``)
  plus the agents' :class:`~crowdes.params.AgentParams`; :class:`AgentTrack` -- one agent's view.
* :func:`track_pace`, :func:`agent_params_from_tracks` -- statistics of anyone's tracks.
* :func:`smooth_tracks` -- Gaussian smoothing along time; :func:`separate_tracks` -- keep
  output tracks at least a minimum distance apart at every frame.
* :func:`annotation_interval`, :func:`emulate_annotation` -- the key spacing of hand-annotated
  tracks, and generated tracks passed through the same annotation (keys, click noise, lines).
* :func:`opening_shares` -- how many agents appear / vanish near the scene's openings
  (:func:`inner_endpoints`: where the agents that appear / vanish inside a recording do).
"""

from crowdes.scenario._annotation import (
    AnnotationEmulation,
    annotation_interval,
    emulate_annotation,
)
from crowdes.scenario._openings import OpeningShares, inner_endpoints, opening_shares
from crowdes.scenario._scenario import (
    MAX_RESAMPLE_ROWS,
    REQUIRED_COLUMNS,
    AgentTrack,
    Coords,
    CrowdScenario,
)
from crowdes.scenario._separation import separate_tracks
from crowdes.scenario._stats import agent_params_from_tracks, smooth_tracks, track_pace

__all__ = [
    "MAX_RESAMPLE_ROWS",
    "REQUIRED_COLUMNS",
    "AgentTrack",
    "AnnotationEmulation",
    "Coords",
    "CrowdScenario",
    "OpeningShares",
    "agent_params_from_tracks",
    "annotation_interval",
    "emulate_annotation",
    "inner_endpoints",
    "opening_shares",
    "separate_tracks",
    "smooth_tracks",
    "track_pace",
]
