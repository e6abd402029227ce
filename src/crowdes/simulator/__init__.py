"""The learned crowd simulator (layer 3): rollout, state, rules, map features, kernels.

* :class:`Simulator` -- the behaviour-state-switching rollout on a navmesh
  (:meth:`~Simulator.init_state`, :meth:`~Simulator.step` -> :class:`StepResult`,
  :meth:`~Simulator.simulate`); :class:`RolloutRules` -- its sampling and life-cycle rules.
* :class:`SimulationState` -- one scene's rollout behind methods (``add_agents``,
  ``remove_agents``, ``set_external``, ``active`` -> :class:`ActiveAgents`, ``slot_ids``,
  ``drain_rows``, ``compact``, ``to_scenario``); status codes :data:`PENDING`,
  :data:`ACTIVE`, :data:`DONE`.
* The geometry the network sees (shared with its training): agent frames, behaviour
  states (K-means), neighbours, map crops (:class:`SceneMaps`, :func:`scene_maps`).
"""

from crowdes.scenario import agent_params_from_tracks
from crowdes.simulator._features import (
    AgentFrames,
    SceneMaps,
    agent_frames,
    assign_states,
    fit_states,
    gather_neighbours,
    normalise_segments,
    population_map,
    scene_maps,
    straight_control_points,
    to_local,
    to_world,
)
from crowdes.simulator._kernels import ACTIVE, DONE, PENDING
from crowdes.simulator._rules import ANNOTATION_KINDS, NavMeshLike, RolloutRules, annotation_kind
from crowdes.simulator._simulator import Simulator
from crowdes.simulator._state import ActiveAgents, Rows, SimulationState, StepResult

__all__ = [
    "ACTIVE",
    "ANNOTATION_KINDS",
    "DONE",
    "PENDING",
    "ActiveAgents",
    "AgentFrames",
    "NavMeshLike",
    "RolloutRules",
    "Rows",
    "SceneMaps",
    "SimulationState",
    "Simulator",
    "StepResult",
    "agent_frames",
    "agent_params_from_tracks",
    "annotation_kind",
    "assign_states",
    "fit_states",
    "gather_neighbours",
    "normalise_segments",
    "population_map",
    "scene_maps",
    "straight_control_points",
    "to_local",
    "to_world",
]
