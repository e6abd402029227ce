"""The ``CrowdESError`` hierarchy.

Every error crowdes raises on bad input is a :class:`CrowdESError`. Errors about
a specific place in a file carry that place (``path``, ``line``, ``column``,
``value``) both as attributes and in the message, so a user can fix the input
without reading a traceback.
"""

from __future__ import annotations

from pathlib import Path

__all__ = [
    "CheckpointError",
    "CrowdESError",
    "DataFormatError",
    "DatasetError",
    "MetricError",
    "NavMeshError",
    "ScenarioError",
    "SceneError",
    "ValidationError",
]


class CrowdESError(Exception):
    """Base class of every error raised by crowdes on bad input or state."""


class ValidationError(CrowdESError, ValueError):
    """A value given to a public function is invalid (says which and why)."""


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
