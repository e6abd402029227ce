"""Parquet (pyarrow): tracks, the agents' parameters and the metadata in one file.

One row per (agent, frame) with the CSV's columns (``scene, agent_id, agent_type, frame, x, y``)
plus the agent's parameters on the agent's first row only, as the nullable columns
``param_agent_type, param_pace, param_start_time, param_start_x, param_start_y, param_end_x,
param_end_y, param_agent_id, param_group_id`` (null elsewhere, and for agents without parameters).
The :class:`TrackMetadata` is the JSON of the schema metadata key ``crowdes``. A parameters file
(:func:`crowdes.io.save_params`) is one row per agent with the same columns without ``param_``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from crowdes.errors import CrowdESError, DataFormatError, FieldValidationError
from crowdes.io._deps import require
from crowdes.io._metadata import TrackMetadata, reconcile
from crowdes.params import AgentParams
from crowdes.scenario import CrowdScenario

__all__ = ["read_params_parquet", "read_parquet", "read_parquet_metadata", "write_params_parquet",
           "write_parquet"]

_KEY = b"crowdes"
_PARAM_COLS = ("agent_type", "pace", "start_time", "start_x", "start_y", "end_x", "end_y", "agent_id", "group_id")
_INT_PARAMS = ("agent_type", "agent_id", "group_id")


def _pa() -> tuple[Any, Any]:
    pa = require("pyarrow", "the Parquet format")
    pq = require("pyarrow.parquet", "the Parquet format", "pyarrow")
    return pa, pq


def _param_columns(params: list[AgentParams | None]) -> dict[str, list[Any]]:
    cols: dict[str, list[Any]] = {c: [] for c in _PARAM_COLS}
    for p in params:
        if p is None:
            for c in _PARAM_COLS:
                cols[c].append(None)
            continue
        vals = (int(p.agent_type), p.pace, p.start_time, p.start[0], p.start[1], p.end[0], p.end[1],
                p.agent_id, p.group_id)
        for c, v in zip(_PARAM_COLS, vals, strict=True):
            cols[c].append(v)
    return cols


def _param_arrays(pa: Any, cols: dict[str, list[Any]], prefix: str) -> dict[str, Any]:
    return {prefix + c: pa.array(v, type=pa.int64() if c in _INT_PARAMS else pa.float64()) for c, v in cols.items()}


def write_parquet(sc: CrowdScenario, path: Path, meta: TrackMetadata, **_: Any) -> None:
    pa, pq = _pa()
    n = sc.n_rows
    scene = meta.scene if meta.scene is not None else (sc.scene or "")
    table: dict[str, Any] = {
        "scene": pa.DictionaryArray.from_arrays(pa.array(np.zeros(n, dtype=np.int32)), pa.array([scene])),
        "agent_id": pa.array(sc.agent_id), "agent_type": pa.array(sc.agent_type), "frame": pa.array(sc.frame),
        "x": pa.array(sc.x), "y": pa.array(sc.y),
    }
    if sc.params:
        starts, _ends = sc.agent_bounds
        per_row: list[AgentParams | None] = [None] * n
        for aid, r0 in zip(sc.agent_ids.tolist(), starts.tolist(), strict=True):
            per_row[r0] = sc.params.get(aid)
        table.update(_param_arrays(pa, _param_columns(per_row), "param_"))
    t = pa.table(table).replace_schema_metadata({_KEY: json.dumps(meta.to_json_dict()).encode()})
    pq.write_table(t, str(path), compression="zstd")


def _read_table(path: Path) -> Any:
    pa, pq = _pa()
    try:
        return pq.read_table(str(path))
    except (pa.ArrowException, OSError, ValueError) as exc:
        raise DataFormatError(f"not a readable Parquet file (truncated or corrupt?): {exc}", path=path) from None


def _metadata(schema: Any, path: Path) -> TrackMetadata | None:
    raw = (schema.metadata or {}).get(_KEY)
    if raw is None:
        return None
    try:
        obj = json.loads(raw)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DataFormatError(f"the schema metadata 'crowdes' is not JSON: {exc}", path=path) from None
    return TrackMetadata.from_json_dict(obj, path=path)


def read_parquet_metadata(path: Path) -> TrackMetadata | None:
    pa, pq = _pa()
    try:
        schema = pq.read_schema(str(path))
    except (pa.ArrowException, OSError, ValueError) as exc:
        raise DataFormatError(f"not a readable Parquet file (truncated or corrupt?): {exc}", path=path) from None
    return _metadata(schema, path)


def _params_from(table: Any, rows: np.ndarray[Any, Any], prefix: str, path: Path) -> list[AgentParams]:
    cols = {c: table.column(prefix + c).take(rows).to_pylist() for c in _PARAM_COLS}
    out = []
    for i in range(len(rows)):
        d = {c: cols[c][i] for c in _PARAM_COLS}
        kw = {"pace": d["pace"], "start_time": d["start_time"], "start": (d["start_x"], d["start_y"]),
              "end": (d["end_x"], d["end_y"]), "agent_id": d["agent_id"], "group_id": d["group_id"]}
        if d["agent_type"] is not None:
            kw["agent_type"] = d["agent_type"]
        try:
            out.append(AgentParams(**kw))
        except FieldValidationError as exc:
            loc = ".".join(str(x) for x in exc.errors(include_url=False)[0]["loc"])
            raise DataFormatError(f"row {int(rows[i])}: {exc}", path=path, column=prefix + loc) from None
    return out


def read_parquet(path: Path, *, fps: float | None, coords: str | None, **_: Any) -> CrowdScenario:
    table = _read_table(path)
    meta = _metadata(table.schema, path)
    use_fps, use_coords = reconcile(meta, path=path, fps=fps, coords=coords)
    names = table.column_names
    for name in ("agent_id", "frame", "x", "y"):
        if name not in names:
            raise DataFormatError(f"missing required column (columns: {', '.join(names)})", path=path, column=name)
    cols: dict[str, Any] = {n: table.column(n).to_numpy() for n in ("agent_id", "frame", "x", "y", "agent_type")
                            if n in names}
    if "scene" in names:
        cols["scene"] = np.asarray(table.column("scene").cast("string").to_numpy(zero_copy_only=False), dtype=str)
    try:
        sc = CrowdScenario.from_columns(cols, fps=use_fps, coords=use_coords)
    except CrowdESError as exc:
        raise DataFormatError(str(exc), path=path) from None
    if "param_pace" in names:
        pace = table.column("param_pace").to_numpy(zero_copy_only=False)
        rows = np.flatnonzero(~np.isnan(pace.astype(np.float64)))
        params = _params_from(table, rows, "param_", path)
        ids = table.column("agent_id").take(rows).to_pylist()
        sc = sc.with_params(dict(zip(ids, params, strict=True)))
    return sc


def write_params_parquet(params: list[AgentParams], path: Path) -> None:
    pa, pq = _pa()
    t = pa.table(_param_arrays(pa, _param_columns(list(params)), ""))
    t = t.replace_schema_metadata({_KEY: json.dumps({"format": "crowdes-agents", "version": 1}).encode()})
    pq.write_table(t, str(path))


def read_params_parquet(path: Path) -> list[AgentParams]:
    table = _read_table(path)
    missing = [c for c in ("pace", "start_time", "start_x", "start_y", "end_x", "end_y") if c not in table.column_names]
    if missing:
        raise DataFormatError(f"not an agents table: missing columns {missing}", path=path, column=missing[0])
    for c in ("agent_type", "agent_id", "group_id"):
        if c not in table.column_names:
            table = table.append_column(c, require("pyarrow", "Parquet").nulls(table.num_rows, "int64"))
    return _params_from(table, np.arange(table.num_rows), "", path)
