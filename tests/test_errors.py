"""``crowdes.errors``: every bad-input error is a ``CrowdESError``; pydantic records raise one too."""

from __future__ import annotations

import pickle

import pydantic
import pytest

from crowdes import AgentParams, Controls
from crowdes._model import Record
from crowdes.errors import CrowdESError, DataFormatError, FieldValidationError, ValidationError


class _Box(Record):
    model_config = pydantic.ConfigDict(frozen=True, extra="forbid")

    width: float = pydantic.Field(gt=0.0)
    label: str = "box"

    @pydantic.field_validator("label")
    @classmethod
    def _short(cls, v: str) -> str:
        if len(v) > 3:
            raise ValueError(f"label too long: {len(v)} characters")
        return v


class _Named(_Box):
    _error_label = "invalid box"


def test_record_errors_name_record_field_and_value() -> None:
    with pytest.raises(FieldValidationError) as info:
        _Box(width=-2.5)
    e = info.value
    assert isinstance(e, CrowdESError) and isinstance(e, ValidationError) and isinstance(e, ValueError)
    assert isinstance(e, pydantic.ValidationError)
    assert str(e) == "_Box: field 'width': Input should be greater than 0 (got -2.5)"
    assert e.errors()[0]["loc"] == ("width",) and e.error_count() == 1
    with pytest.raises(FieldValidationError, match=r"^_Box: field 'width': .* \(got 0\) \(and 1 more\)$"):
        _Box(width=0, label="long")
    with pytest.raises(FieldValidationError, match=r"^_Box: field 'label': label too long: 4 characters "
                       r"\(got 'long'\)$"):
        _Box(width=1, label="long")
    with pytest.raises(FieldValidationError, match=r"^invalid box: field 'width': Field required$"):
        _Named()  # type: ignore[call-arg]
    with pytest.raises(FieldValidationError, match="'colour': Extra inputs are not permitted"):
        _Box.model_validate({"width": 1, "colour": "red"})
    with pytest.raises(FieldValidationError, match="width"):
        _Box.model_validate_json('{"width": "wide"}')
    with pytest.raises(FieldValidationError, match="width"):
        _Box.model_validate_strings({"width": "-1"})


def test_record_keeps_pydantic_behaviour() -> None:
    b = _Box(width=2)
    assert b.model_copy(update={"width": 3.0}).width == 3.0
    assert _Box.model_validate({"width": 2}) == b
    assert _Box.model_validate_json(b.model_dump_json()) == b
    with pytest.raises(FieldValidationError, match="frozen"):
        b.width = 4  # type: ignore[misc]


def test_errors_survive_pickling_and_one_line_in_messages() -> None:
    try:
        Controls(population=-1)
    except FieldValidationError as exc:
        back = pickle.loads(pickle.dumps(exc))
        assert isinstance(back, FieldValidationError) and str(back) == str(exc)
        assert back.errors() == exc.errors()
        assert "\n" not in str(exc)
    else:  # pragma: no cover
        raise AssertionError("Controls(population=-1) did not raise")


def test_public_records_raise_crowdes_errors() -> None:
    with pytest.raises(CrowdESError, match="population"):
        Controls(population=-1)
    with pytest.raises(CrowdESError, match="'pace'"):
        AgentParams(pace=-1, start_time=0.0, start=(0.0, 0.0), end=(1.0, 0.0))
    with pytest.raises(CrowdESError, match=r"'start\.0': Input should be a valid number"):
        AgentParams(pace=1, start_time=0.0, start=("a", 0.0), end=(1.0, 0.0))


def test_from_pydantic_keeps_custom_error_types() -> None:
    from pydantic_core import PydanticCustomError

    class _Odd(pydantic.BaseModel):
        n: int

        @pydantic.field_validator("n")
        @classmethod
        def _odd(cls, v: int) -> int:
            if v % 2 == 0:
                raise PydanticCustomError("not_odd", "{n} is even", {"n": v})
            return v

    try:
        _Odd(n=4)
    except pydantic.ValidationError as exc:
        e = FieldValidationError.from_pydantic(exc, label="Odd")
    assert str(e) == "Odd: field 'n': 4 is even (got 4)"
    assert FieldValidationError.from_pydantic(e) is e


def test_data_format_error_names_the_place() -> None:
    e = DataFormatError("bad number", path="a.csv", line=3, column="x", value="oops")
    assert str(e) == "a.csv, line 3, column 'x', value 'oops': bad number"
    assert (e.path, e.line, e.column, e.value, e.reason) == ("a.csv", 3, "x", "oops", "bad number")


def _recording_fields() -> dict[str, object]:
    from crowdes import CrowdScenario, Scene

    tracks = CrowdScenario.from_arrays([1, 1], [0, 1], [0.0, 0.5], [0.0, 0.0], fps=5.0)
    return {"name": "r", "dataset": "d", "scene": Scene(height=4, width=4), "tracks": tracks, "native_fps": 5.0}


def _stats_fields() -> dict[str, object]:
    return {"mean": (0.0,) * 7, "std": (1.0,) * 7, "type_probs": (1.0, 0.0, 0.0), "pace_quantiles": {},
            "pace_range": {}, "density_per_m2": 0.1}


# (module, class, valid fields besides the bad one, bad field, bad value); the modules import lazily (torch)
_PUBLIC_CONFIGS: list[tuple[str, str, object, str, object]] = [
    ("crowdes.emitter", "EmitterConfig", dict, "fps", 0.0),
    ("crowdes.emitter", "EmitterStats", _stats_fields, "density_per_m2", -1.0),
    ("crowdes.simulator", "RolloutRules", dict, "stickiness", 2.0),
    ("crowdes.training.simulator", "SimulatorTrainConfig", dict, "batch_size", 1),
    ("crowdes.datasets", "Recording", _recording_fields, "native_fps", 0.0),
    ("crowdes.baselines", "OrcaParams", dict, "radius_pedestrian", -0.4),
    ("crowdes.models", "DenoiserConfig", dict, "d_model", 4),
    ("crowdes.models", "LayoutNetConfig", dict, "n_levels", 7),
    ("crowdes.models.simulator_net", "SimulatorNetConfig", dict, "n_states", 0),
    ("crowdes.models", "SchedulerConfig", dict, "beta_end", 1.5),
]


@pytest.mark.parametrize(("module", "name", "fields", "field", "bad"), _PUBLIC_CONFIGS,
                         ids=[c[1] for c in _PUBLIC_CONFIGS])
def test_public_configs_raise_crowdes_errors_naming_the_field(
    module: str, name: str, fields: object, field: str, bad: object
) -> None:
    import importlib

    cls = getattr(importlib.import_module(module), name)
    good = fields()  # type: ignore[operator]
    cls(**good)  # the valid fields construct
    with pytest.raises(CrowdESError, match=rf"^{name}: field '{field}': .* \(got {bad!r}\)$") as info:
        cls(**{**good, field: bad})
    assert isinstance(info.value, FieldValidationError) and isinstance(info.value, pydantic.ValidationError)
    with pytest.raises(FieldValidationError, match=rf"'{field}'"):
        cls.model_validate({**good, field: bad})
    with pytest.raises(FieldValidationError, match="'colour': Extra inputs are not permitted"):
        cls(**good, colour="red")


def test_split_forbids_unknown_fields() -> None:
    from crowdes.datasets import Split

    assert Split(name="s", train=(), test=()).train_names == ()
    with pytest.raises(FieldValidationError, match=r"^Split: field 'colour': Extra inputs are not permitted"):
        Split(name="s", train=(), test=(), colour="red")  # type: ignore[call-arg]
    with pytest.raises(CrowdESError, match=r"^Split: field 'train': "):
        Split(name="s", train=5, test=())


def test_bad_simulator_checkpoint_config_is_a_checkpoint_error(tmp_path: object) -> None:
    import json
    from pathlib import Path

    from crowdes.errors import CheckpointError
    from crowdes.models.simulator_net import CONFIG_VERSION, SimulatorNet

    d = Path(str(tmp_path))
    meta = {"kind": "crowdes.simulator", "config": {"version": CONFIG_VERSION, "n_states": 0}}
    (d / "config.json").write_text(json.dumps(meta), encoding="utf-8")
    with pytest.raises(CheckpointError, match=r"invalid simulator config: SimulatorNetConfig: field 'n_states': "
                       r".* \(got 0\)$"):
        SimulatorNet.from_pretrained(d)
