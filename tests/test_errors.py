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
        _Named()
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
        AgentParams(pace=1, start_time=0.0, start=("a", 0.0), end=(1.0, 0.0))  # type: ignore[arg-type]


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
