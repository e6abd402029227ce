"""The ``CrowdESError`` hierarchy.

Every error crowdes raises on bad input is a :class:`CrowdESError`. Errors about
a specific place in a file carry that place (``path``, ``line``, ``column``,
``value``) both as attributes and in the message, so a user can fix the input
without reading a traceback.

Invalid fields of crowdes' pydantic records (:class:`~crowdes.AgentParams`,
:class:`~crowdes.Controls`, ...) raise :class:`FieldValidationError`: a
:class:`ValidationError` that is also a ``pydantic.ValidationError`` (so
``errors()`` still lists every field), with a one-line message naming the
record, the field and the value.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pydantic_core

__all__ = [
    "CheckpointError",
    "CrowdESError",
    "DataFormatError",
    "DatasetError",
    "FieldValidationError",
    "MetricError",
    "NavMeshError",
    "ScenarioError",
    "SceneError",
    "SeparationWarning",
    "ValidationError",
]


class CrowdESError(Exception):
    """Base class of every error raised by crowdes on bad input or state."""


class ValidationError(CrowdESError, ValueError):
    """A value given to a public function is invalid (says which and why)."""


class FieldValidationError(ValidationError, pydantic_core.ValidationError):
    """Invalid fields of a pydantic record (also a ``pydantic.ValidationError``).

    Build one with :meth:`from_pydantic`; ``str()`` is one line naming the
    record, the first invalid field (a dotted path for nested records), why,
    and the value given; ``errors()`` keeps pydantic's full list.

    Example:
        >>> from crowdes import AgentParams
        >>> try:
        ...     AgentParams(pace=-1, start_time=0, start=(0, 0), end=(1, 0))
        ... except FieldValidationError as exc:
        ...     print(exc)
        AgentParams: field 'pace': Input should be greater than 0 (got -1)
    """

    _label: str = ""

    @classmethod
    def from_pydantic(
        cls, exc: pydantic_core.ValidationError, *, label: str | None = None
    ) -> FieldValidationError:
        """The same errors as ``exc``, with the one-line message.

        Args:
            exc: A ``pydantic.ValidationError``.
            label: How the message names the record (default: ``exc.title``,
                the record's class name).
        """
        if isinstance(exc, FieldValidationError) and label is None:
            return exc
        return _build_field_error(cls, exc.title, exc.errors(include_url=False),
                                  exc.title if label is None else label)

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:  # pickling keeps the class and the label
        return _build_field_error, (type(self), self.title, self.errors(include_url=False), self._label)

    def __str__(self) -> str:
        details = self.errors(include_url=False)
        if not details:  # pragma: no cover - pydantic always reports one
            return f"{self._label or self.title}: invalid"
        d = details[0]
        loc = ".".join(str(x) for x in d["loc"])
        msg = str(d["msg"])
        for lead in ("Value error, ", "Assertion failed, "):
            if msg.startswith(lead):
                msg = msg[len(lead):]
        where = f"field {loc!r}: " if loc else ""
        got = "" if d["type"] == "missing" or not loc else f" (got {_short_repr(d['input'])})"
        more = f" (and {len(details) - 1} more)" if len(details) > 1 else ""
        return f"{self._label or self.title}: {where}{msg}{got}{more}"


def _build_field_error(
    cls: type[FieldValidationError], title: str, details: Any, label: str
) -> FieldValidationError:
    try:
        out = cls.from_exception_data(title, details)
    except (KeyError, TypeError, ValueError):  # a custom error type: keep its message
        out = cls.from_exception_data(title, [
            {"type": pydantic_core.PydanticCustomError(str(d["type"]), "{msg}", {"msg": d["msg"]}),
             "loc": d["loc"], "input": d["input"]}
            for d in details
        ])
    out._label = label
    return out


def _short_repr(value: Any, limit: int = 80) -> str:
    text = repr(value).replace("\n", " ")
    return text if len(text) <= limit else text[: limit - 3] + "..."


class DataFormatError(CrowdESError, ValueError):
    """A file is malformed: names the file, line, column and offending value.

    Attributes:
        path: File that was being read (``None`` for in-memory input).
        line: 1-based line number in the file (``None`` if not line-specific).
        column: Column name of a table, or key path of a JSON field (``None`` if
            not column-specific).
        value: The offending raw value, as text (``None`` if not applicable).
        reason: Why it is wrong.
    """

    def __init__(
        self,
        reason: str,
        *,
        path: str | Path | None = None,
        line: int | None = None,
        column: str | None = None,
        value: object = None,
        field: str | None = None,
    ) -> None:
        """``field`` names a JSON key path instead of a table column (stored as ``column``,
        printed as ``field 'a.b'``)."""
        self.path = None if path is None else str(path)
        self.line = line
        self.column = column if field is None else field
        self.value = None if value is None else str(value)
        self.reason = reason
        where = []
        if self.path is not None:
            where.append(self.path)
        if line is not None:
            where.append(f"line {line}")
        if field is not None:
            where.append(f"field {field!r}")
        elif column is not None:
            where.append(f"column {column!r}")
        if self.value is not None:
            where.append(f"value {self.value!r}")
        prefix = ", ".join(where)
        super().__init__(f"{prefix}: {reason}" if prefix else reason)


class ScenarioError(CrowdESError, ValueError):
    """A track table is inconsistent (duplicate keys, empty, bad frames...)."""


class SceneError(CrowdESError, ValueError):
    """A scene description (size, homography, maps) is invalid."""


class NavMeshError(CrowdESError, ValueError):
    """A navigation mesh cannot be built or queried as asked."""


class DatasetError(CrowdESError, OSError):
    """A dataset is missing or cannot be read (says the expected path)."""


class MetricError(CrowdESError, ValueError):
    """Metrics cannot be computed on the given input (e.g. an empty scenario)."""


class CheckpointError(CrowdESError, OSError):
    """A checkpoint is missing, of an unknown version, or inconsistent."""


class SeparationWarning(UserWarning):
    """Output tracks could not be kept ``min_distance`` apart everywhere (too many agents for the
    walkable area at some frames); the message says how many rows, at how many frames, and the
    closest distance left."""
