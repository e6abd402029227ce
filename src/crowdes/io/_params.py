"""Agent parameters as files: ``{"format": "crowdes-agents", "version": 1, "agents": [...]}`` JSON."""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from crowdes.errors import DataFormatError, FieldValidationError, ValidationError
from crowdes.params import AgentParams

__all__ = ["AGENTS_FORMAT", "as_param_list", "params_from_dicts", "params_to_dicts", "read_params_json",
           "write_params_json"]

AGENTS_FORMAT = "crowdes-agents"
MAX_PARAMS_FILE_BYTES = 1 << 30
"""Largest agents JSON file :func:`crowdes.io.load_params` reads (1 GiB, about 5 million agents)."""


def as_param_list(params: Mapping[int, AgentParams] | Sequence[AgentParams] | Iterable[AgentParams]) -> list[AgentParams]:
    """A list of AgentParams from a mapping agent_id -> params (agent_id filled from the key) or a sequence.

    Raises:
        ValidationError: an item is not an AgentParams, or a params' agent_id contradicts its key.
    """
    out: list[AgentParams] = []
    if isinstance(params, Mapping):
        for key, p in params.items():
            if not isinstance(p, AgentParams):
                raise ValidationError(f"params[{key!r}] must be an AgentParams, got {type(p).__name__}")
            if p.agent_id is None:
                p = p.model_copy(update={"agent_id": int(key)})
            elif p.agent_id != key:
                raise ValidationError(f"params[{key!r}] has agent_id {p.agent_id}, which contradicts its key")
            out.append(p)
        return out
    if isinstance(params, (str, bytes)) or not isinstance(params, Iterable):
        raise ValidationError("params must be a mapping agent_id -> AgentParams or a sequence of AgentParams, "
                              f"got {type(params).__name__}")
    for i, p in enumerate(params):
        if not isinstance(p, AgentParams):
            raise ValidationError(f"params[{i}] must be an AgentParams, got {type(p).__name__}")
        out.append(p)
    return out


def params_to_dicts(params: Iterable[AgentParams]) -> list[dict[str, Any]]:
    """JSON-ready dicts (floats kept exactly: JSON writes ``repr``)."""
    return [p.model_dump(mode="json") for p in params]


def params_from_dicts(items: Any, *, path: str | Path, where: str = "agents",
                      labels: Sequence[str] | None = None) -> list[AgentParams]:
    """AgentParams from JSON dicts; DataFormatError naming the file and ``agents[i].field``
    (``agents.LABEL.field`` with ``labels``)."""
    if not isinstance(items, list):
        raise DataFormatError(f"expected a list of agents, got {type(items).__name__}", path=path, field=where)
    out = []
    for i, d in enumerate(items):
        at = f"{where}[{i}]" if labels is None else f"{where}.{labels[i]}"
        if not isinstance(d, dict):
            raise DataFormatError(f"an agent must be a JSON object, got {type(d).__name__}", path=path, field=at)
        try:
            out.append(AgentParams.model_validate(d))
        except FieldValidationError as exc:
            e = exc.errors(include_url=False)[0]
            loc = ".".join(str(x) for x in e["loc"])
            raise DataFormatError(str(exc), path=path, field=at + (f".{loc}" if loc else "")) from None
    return out


def write_params_json(params: list[AgentParams], path: Path) -> None:
    rows = ",\n".join("  " + json.dumps(d) for d in params_to_dicts(params))  # one line per agent: editable
    body = f"[\n{rows}\n ]" if rows else "[]"
    path.write_text(f'{{\n "format": "{AGENTS_FORMAT}",\n "version": 1,\n "agents": {body}\n}}\n', encoding="utf-8")


def read_params_json(path: Path) -> list[AgentParams]:
    try:
        size = path.stat().st_size
        if size > MAX_PARAMS_FILE_BYTES:
            raise DataFormatError(f"{size} bytes is above the limit of {MAX_PARAMS_FILE_BYTES} "
                                  "(crowdes.io._params.MAX_PARAMS_FILE_BYTES)", path=path)
        doc = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise DataFormatError(f"cannot read file: {exc.strerror}", path=path) from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DataFormatError(f"not valid JSON: {exc}", path=path) from None
    if isinstance(doc, list):  # a bare list of agents is accepted too
        return params_from_dicts(doc, path=path, where="")
    if not isinstance(doc, dict):
        raise DataFormatError(f"expected a JSON object, got {type(doc).__name__}", path=path)
    if doc.get("format") != AGENTS_FORMAT:
        raise DataFormatError(f"not a crowdes agents file (format {doc.get('format')!r}, expected "
                              f"{AGENTS_FORMAT!r})", path=path, field="format")
    if doc.get("version") != 1:
        raise DataFormatError(f"unsupported version {doc.get('version')!r} (this crowdes reads version 1)",
                              path=path, field="version")
    return params_from_dicts(doc.get("agents"), path=path)
