"""The benchmark CSV (``scene, agent_id, agent_type, frame, x, y``) with its sidecar ``PATH.meta.json``.

The CSV keeps exactly its six columns (every CSV reader, pandas included, reads it as before); the
metadata and the agents' parameters go into the sidecar JSON next to it::

    {"format": "crowdes-tracks", "version": 1, "coords": "world", "fps": 5.0, "units": "m",
     "scene": "zara1", "crowdes_version": "0.4.0", "source": "crowdes generate",
     "agents": {"0": {"agent_type": 0, "pace": 1.3, ...}, ...}}
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

from crowdes.errors import DataFormatError
from crowdes.io._metadata import TrackMetadata, read_sidecar, reconcile, sidecar_path
from crowdes.io._params import params_from_dicts, params_to_dicts
from crowdes.params import AgentParams
from crowdes.scenario import CrowdScenario

__all__ = ["read_csv", "read_csv_metadata", "write_csv"]


def write_csv(sc: CrowdScenario, path: Path, meta: TrackMetadata, **_: Any) -> None:
    """The CSV and its sidecar (written after the CSV: a sidecar exists only beside a complete CSV)."""
    sc.to_csv(path, scene=meta.scene if meta.scene is not None else sc.scene)
    head = json.dumps(meta.to_json_dict(), indent=1)
    if sc.params:  # one line per agent
        keys = list(sc.params)
        rows = (f" {json.dumps(str(k))}: {json.dumps(d)}"
                for k, d in zip(keys, params_to_dicts(sc.params[k] for k in keys), strict=True))
        head = head[:-2] + ',\n "agents": {\n' + ",\n".join(rows) + "\n }\n}"
    sidecar_path(path).write_text(head + "\n", encoding="utf-8")


def read_csv_metadata(path: Path) -> TrackMetadata | None:
    doc = read_sidecar(path)
    return None if doc is None else TrackMetadata.from_json_dict(doc, path=sidecar_path(path))


def _sidecar_params(doc: dict[str, Any], side: Path, sc: CrowdScenario) -> dict[int, AgentParams]:
    raw = doc.get("agents")
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise DataFormatError(f"'agents' must be an object agent_id -> parameters, got {type(raw).__name__}",
                              path=side, field="agents")
    keys = []
    for k in raw:
        try:
            keys.append(int(k))
        except ValueError:
            raise DataFormatError("agent ids (the keys of 'agents') must be integers", path=side,
                                  field="agents", value=k) from None
    params = dict(zip(keys, params_from_dicts(list(raw.values()), path=side, labels=list(raw)), strict=True))
    have = set(sc.agent_ids.tolist())
    stale = [k for k in params if k not in have]
    if stale:
        warnings.warn(f"{side}: parameters of {len(stale)} agent(s) with no track rows in the CSV are dropped "
                      f"(e.g. agent {stale[0]}): was the CSV edited?", UserWarning, stacklevel=4)
        params = {k: v for k, v in params.items() if k in have}
    return params


def read_csv(path: Path, *, fps: float | None, coords: str | None, **_: Any) -> CrowdScenario:
    doc = read_sidecar(path)
    side = sidecar_path(path)
    meta = None if doc is None else TrackMetadata.from_json_dict(doc, path=side)
    use_fps, use_coords = reconcile(meta, path=path if meta is None else side, fps=fps, coords=coords)
    sc = CrowdScenario.from_csv(path, fps=use_fps, coords=use_coords)
    if doc is not None:
        params = _sidecar_params(doc, side, sc)
        if params:
            sc = sc.with_params(params)
    return sc
