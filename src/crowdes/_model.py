"""``Record``: the pydantic base model of crowdes' public records and configs.

A :class:`Record` validates like any ``pydantic.BaseModel``, but every
validation failure of its constructor, ``model_validate``,
``model_validate_json``, ``model_validate_strings`` and attribute assignment
raises a
:class:`~crowdes.errors.FieldValidationError` (a
:class:`~crowdes.errors.CrowdESError` that is also a
``pydantic.ValidationError``) whose one-line message names the record, the
field and the value. Configs elsewhere in the package adopt it by inheriting
``Record`` instead of ``BaseModel``.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, ClassVar

import numpy as np
import pydantic
from typing_extensions import Self

from crowdes.errors import FieldValidationError

__all__ = ["Integer", "Number", "Record", "finite", "number"]


def number(v: Any) -> Any:
    """A field's number before pydantic reads it: numpy scalars become Python numbers; bool and str refused.

    >>> number(np.int64(3)), number(np.float32(0.5))
    (3, 0.5)
    """
    if isinstance(v, (bool, np.bool_)):
        raise ValueError("Input should be a valid number, not a boolean")
    if isinstance(v, (str, bytes)):
        raise ValueError("Input should be a valid number, not a string")
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.floating):
        return float(v)
    return v


def finite(v: float) -> float:
    """``v`` if finite, else ``ValueError`` (a validator's check)."""
    if not math.isfinite(v):
        raise ValueError(f"must be finite, got {v!r}")
    return v


Number = Annotated[float, pydantic.BeforeValidator(number)]
"""A float field: ints and numpy scalars accepted, bool and strings refused."""
Integer = Annotated[int, pydantic.BeforeValidator(number)]
"""An int field: numpy integers (and integral floats) accepted, bool and strings refused."""


class Record(pydantic.BaseModel):
    """``pydantic.BaseModel`` raising :class:`~crowdes.errors.FieldValidationError`.

    ``_error_label`` (class attribute) is how error messages name the record
    (default: the class name).

    Example:
        >>> class Size(Record):
        ...     n: int = pydantic.Field(ge=0)
        >>> Size(n=-1)
        Traceback (most recent call last):
        ...
        crowdes.errors.FieldValidationError: Size: field 'n': Input should be greater than or equal to 0 (got -1)
    """

    _error_label: ClassVar[str | None] = None

    def __init__(self, /, **data: Any) -> None:
        try:
            super().__init__(**data)
        except pydantic.ValidationError as exc:
            raise FieldValidationError.from_pydantic(exc, label=type(self)._error_label) from None

    def __setattr__(self, name: str, value: Any) -> None:
        try:
            super().__setattr__(name, value)
        except pydantic.ValidationError as exc:  # frozen record, or validate_assignment
            raise FieldValidationError.from_pydantic(exc, label=type(self)._error_label) from None

    @classmethod
    def model_validate(cls, obj: Any, *args: Any, **kwargs: Any) -> Self:
        """``pydantic.BaseModel.model_validate`` raising ``FieldValidationError``."""
        try:
            return super().model_validate(obj, *args, **kwargs)
        except pydantic.ValidationError as exc:
            raise FieldValidationError.from_pydantic(exc, label=cls._error_label) from None

    @classmethod
    def model_validate_json(cls, json_data: Any, *args: Any, **kwargs: Any) -> Self:
        """``pydantic.BaseModel.model_validate_json`` raising ``FieldValidationError``."""
        try:
            return super().model_validate_json(json_data, *args, **kwargs)
        except pydantic.ValidationError as exc:
            raise FieldValidationError.from_pydantic(exc, label=cls._error_label) from None

    @classmethod
    def model_validate_strings(cls, obj: Any, *args: Any, **kwargs: Any) -> Self:
        """``pydantic.BaseModel.model_validate_strings`` raising ``FieldValidationError``."""
        try:
            return super().model_validate_strings(obj, *args, **kwargs)
        except pydantic.ValidationError as exc:
            raise FieldValidationError.from_pydantic(exc, label=cls._error_label) from None
