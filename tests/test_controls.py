"""``Controls`` validation (the behavioural tests are in tests/test_pipeline_controls.py)."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError as PydanticError

from crowdes import AgentParams, AgentType, Controls, Region
from crowdes.errors import CrowdESError, FieldValidationError, ValidationError
from crowdes.navmesh import NavMesh


def _two_rooms() -> NavMesh:
    m = np.zeros((20, 40), dtype=bool)
    m[2:18, 2:18] = True
    m[2:18, 22:38] = True
    return NavMesh.from_mask(m, meters_per_pixel=0.5)


def test_all_fields_optional_and_frozen() -> None:
    c = Controls()
    assert all(getattr(c, k) in (None, ()) for k in Controls.model_fields)
    with pytest.raises(PydanticError):
        c.population = 3  # type: ignore[misc]
    with pytest.raises(PydanticError, match="'populaton': Extra inputs are not permitted"):
        Controls(populaton=3)  # type: ignore[call-arg]


@pytest.mark.parametrize("build, text", [
    (lambda: Controls(population=-1),
     "invalid controls (Controls): field 'population': Input should be greater than or equal to 0 (got -1)"),
    (lambda: AgentParams(pace=-1, start_time=0, start=(0, 0), end=(1, 0)),
     "AgentParams: field 'pace': Input should be greater than 0 (got -1)"),
    (lambda: Region(polygons=[[(0, 0), (1, 1)]]),
     "Region: field 'polygons': polygon 0 has 2 vertices; a polygon needs at least 3 (got [[(0, 0), (1, 1)]])"),
    (lambda: Controls(agents=[{"pace": 0, "start_time": 0, "start": (0, 0), "end": (1, 0)}]),
     "invalid controls (Controls): field 'agents.0.pace': Input should be greater than 0 (got 0)"),
    (lambda: Controls.model_validate_json('{"seed": -2}'),
     "invalid controls (Controls): field 'seed': Input should be greater than or equal to 0 (got -2)"),
    (lambda: AgentParams.model_validate({"start_time": 0, "start": (0, 0), "end": (1, 0)}),
     "AgentParams: field 'pace': Field required"),
    (lambda: Controls(population=1, population_schedule=[(0, 1)]),
     "invalid controls (Controls): give population or population_schedule, not both"),
])
def test_invalid_records_raise_one_line_crowdes_errors(build: object, text: str) -> None:
    with pytest.raises(FieldValidationError) as info:
        build()  # type: ignore[operator]
    err = info.value
    assert isinstance(err, CrowdESError) and isinstance(err, ValidationError)
    assert isinstance(err, PydanticError) and err.errors()  # pydantic's view is kept
    assert str(err) == text


def test_assignment_and_copy_keep_pydantic_semantics() -> None:
    c = Controls(population=3)
    with pytest.raises(FieldValidationError, match="frozen"):
        c.population = 4  # type: ignore[misc]
    assert c.model_copy(update={"population": 5}).population == 5
    assert Controls.model_validate({"population": 2}) == Controls(population=2)


def test_bad_region_mask_file_is_named(tmp_path: object) -> None:
    with pytest.raises(FieldValidationError, match=r"cannot read region mask image .*nope.png.*not found"):
        Controls(spawn_region=str(tmp_path) + "/nope.png")


def test_every_field_documents_units() -> None:
    for name, f in Controls.model_fields.items():
        assert f.description, name


def test_json_round_trip() -> None:
    c = Controls(population_schedule=[(0, 5), (60, 20)], spawn_region=[(0, 0), (5, 0), (5, 5)],
                 type_mix={"pedestrian": 3, "rider": 1}, pace_by_type={"rider": 4.0}, pace_scale=0.8,
                 agents=[AgentParams(pace=1.0, start_time=0, start=(1, 1), end=(5, 5))], seed=3)
    back = Controls.model_validate_json(c.model_dump_json())
    assert back == c
    assert back.type_mix == (0.75, 0.25, 0.0)
    assert back.pace_by_type == {AgentType.RIDER: 4.0}


@pytest.mark.parametrize("kw, msg", [
    ({"population": -1}, "greater than or equal"),
    ({"population": 3, "population_schedule": [(0, 1)]}, "not both"),
    ({"population_schedule": [(5, 1), (5, 2)]}, "strictly increasing"),
    ({"population_schedule": [(0, -2)]}, ">= 0"),
    ({"type_mix": (0, 0, 0)}, "not all 0"),
    ({"type_mix": {"robot": 1}}, "unknown agent type 'robot'"),
    ({"pace_by_type": {"rider": 0.0}}, "positive speed"),
    ({"pace_scale": float("inf")}, "finite"),
    ({"spawn_region": [(0, 0), (1, 1)]}, "at least 3"),
    ({"spawn_region": np.zeros((4, 4), bool)}, "no pixel inside"),
    ({"homography": [[1, 0, 0], [0, 1, 0]]}, "3x3"),
    ({"meters_per_pixel": 0.1, "homography": np.eye(3).tolist()}, "not both"),
])
def test_bad_values_are_named(kw: dict, msg: str) -> None:
    with pytest.raises(PydanticError, match=msg):
        Controls(**kw)


def test_schedule_interpolates_and_clamps() -> None:
    c = Controls(population_schedule=[(10, 4), (20, 24)])
    assert [c.target_population(t) for t in (0, 10, 15, 20, 99)] == [4, 4, 14, 24, 24]
    assert Controls(population=7).target_population(123.0) == 7
    assert Controls().target_population(0.0) is None


def test_region_forms() -> None:
    one = Region.of([(0, 0), (2, 0), (2, 2), (0, 2)])
    assert one.contains([[1, 1], [3, 1]]).tolist() == [True, False]
    many = Region.of([[(0, 0), (1, 0), (1, 1)], [(5, 5), (6, 5), (6, 6), (5, 6)]])
    assert len(many.polygons) == 2
    mask = np.zeros((10, 10), bool)
    mask[0:5, 0:5] = True
    r = Region.of(mask)
    inside = r.contains([[1.0, 1.0], [8.0, 8.0]], world_to_pixel=lambda p: np.asarray(p) / 0.5)
    assert inside.tolist() == [True, False]


def test_explicit_agents_validated_on_navmesh() -> None:
    nav = _two_rooms()
    ok = AgentParams(pace=1.2, start_time=0.0, start=(2.0, 2.0), end=(7.0, 7.0), agent_id=9)
    Controls(agents=[ok]).validate_agents(nav)
    wall = ok.model_copy(update={"end": (10.0, 5.0)})  # the wall between the rooms
    with pytest.raises(ValidationError, match=r"agents\[1\] \(agent_id 9\): end \(10.0, 5.0\)"):
        Controls(agents=[ok, wall]).validate_agents(nav)
    other = ok.model_copy(update={"start": (15.0, 5.0), "agent_id": None})
    with pytest.raises(ValidationError, match=r"agents\[0\]: start .* different walkable areas"):
        Controls(agents=[other]).validate_agents(nav)
    off = ok.model_copy(update={"start": (-5.0, 2.0)})
    with pytest.raises(ValidationError, match=r"start .* not on the walkable area"):
        Controls(agents=[off]).validate_agents(nav)
