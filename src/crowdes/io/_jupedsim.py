"""JuPedSim SQLite trajectory files, database version 2 (what JuPedSim writes and PedPy reads).

Tables: ``trajectory_data(frame, id, pos_x, pos_y, ori_x, ori_y)`` (metres; the orientation is the
unit direction of motion, (1, 0) for a standing agent), ``metadata(key, value)`` with ``version`` 2,
``fps`` and the bounding box ``xmin, xmax, ymin, ymax``, ``geometry(hash, wkt)`` with the walkable
area as WKT, ``frame_data(frame, geometry_hash)``. crowdes adds the metadata key ``crowdes`` (the
TrackMetadata JSON) and, with agent parameters, a table ``crowdes_agents(id, params)`` (JSON).

The walkable area is ``walkable=`` (a NavMesh or Scene with a navmesh, a shapely geometry or WKT
text); without one it is the tracks' bounding box grown by 1 m (``WALKABLE_MARGIN``).
"""

from __future__ import annotations

import hashlib
import json
import sqlite3
from pathlib import Path
from typing import Any

import numpy as np

from crowdes.errors import CrowdESError, DataFormatError, ValidationError
from crowdes.io._metadata import TrackMetadata, reconcile
from crowdes.io._params import params_from_dicts, params_to_dicts
from crowdes.navmesh import NavMesh
from crowdes.scenario import CrowdScenario
from crowdes.scene import Scene

__all__ = ["WALKABLE_MARGIN", "read_jupedsim", "read_jupedsim_metadata", "write_jupedsim"]

WALKABLE_MARGIN = 1.0
"""Metres the tracks' bounding box grows by when no walkable area is given."""
_TABLES = ("trajectory_data", "metadata")


def _walkable_wkt(sc: CrowdScenario, walkable: Any) -> str:
    if walkable is None:
        if sc.n_rows:
            x0, x1, y0, y1 = float(sc.x.min()), float(sc.x.max()), float(sc.y.min()), float(sc.y.max())
        else:
            x0 = x1 = y0 = y1 = 0.0
        m = WALKABLE_MARGIN
        x0, x1, y0, y1 = x0 - m, x1 + m, y0 - m, y1 + m
        return f"POLYGON (({x0!r} {y0!r}, {x1!r} {y0!r}, {x1!r} {y1!r}, {x0!r} {y1!r}, {x0!r} {y0!r}))"
    if isinstance(walkable, str):
        return walkable
    if isinstance(walkable, Scene):
        walkable = NavMesh.from_scene(walkable)
    if isinstance(walkable, NavMesh):
        walkable = walkable.geometry
    wkt = getattr(walkable, "wkt", None)
    if isinstance(wkt, str):
        return wkt
    raise ValidationError("walkable must be a NavMesh, a Scene, a shapely geometry or WKT text, "
                          f"got {type(walkable).__name__}")


def _orientation(sc: CrowdScenario) -> tuple[np.ndarray[Any, Any], np.ndarray[Any, Any]]:
    """Unit direction of motion per row: towards the next row, an agent's last row from the previous one."""
    n = sc.n_rows
    nxt, prv = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    if n > 1:
        same = sc.agent_id[1:] == sc.agent_id[:-1]
        nxt[:-1], prv[1:] = same, same
    dx, dy = np.zeros(n), np.zeros(n)
    i = np.flatnonzero(nxt)
    dx[i], dy[i] = sc.x[i + 1] - sc.x[i], sc.y[i + 1] - sc.y[i]
    j = np.flatnonzero(~nxt & prv)
    dx[j], dy[j] = sc.x[j] - sc.x[j - 1], sc.y[j] - sc.y[j - 1]
    norm = np.hypot(dx, dy)
    moving = norm > 1e-12
    safe = np.where(moving, norm, 1.0)
    return np.where(moving, dx / safe, 1.0), np.where(moving, dy / safe, 0.0)


def write_jupedsim(sc: CrowdScenario, path: Path, meta: TrackMetadata, *, walkable: Any = None, **_: Any) -> None:
    if sc.coords != "world":
        raise ValidationError("JuPedSim files hold world metres: convert pixel tracks first "
                              "(tracks.to_world(scene), or crowdes convert --scene)")
    wkt = _walkable_wkt(sc, walkable)
    ghash = int.from_bytes(hashlib.sha256(wkt.encode()).digest()[:7], "big")  # a stable 56-bit hash
    ox, oy = _orientation(sc)
    if path.exists():
        path.unlink()
    con = sqlite3.connect(path)
    try:
        with con:
            con.execute("CREATE TABLE trajectory_data (frame INTEGER NOT NULL, id INTEGER NOT NULL, "
                        "pos_x REAL NOT NULL, pos_y REAL NOT NULL, ori_x REAL NOT NULL, ori_y REAL NOT NULL)")
            con.executemany("INSERT INTO trajectory_data VALUES(?, ?, ?, ?, ?, ?)", zip(
                sc.frame.tolist(), sc.agent_id.tolist(), sc.x.tolist(), sc.y.tolist(), ox.tolist(), oy.tolist(),
                strict=True))
            con.execute("CREATE INDEX frame_id_idx ON trajectory_data(frame, id)")
            con.execute("CREATE TABLE metadata(key TEXT NOT NULL UNIQUE PRIMARY KEY, value TEXT NOT NULL)")
            x0, x1 = (float(sc.x.min()), float(sc.x.max())) if sc.n_rows else (0.0, 0.0)
            y0, y1 = (float(sc.y.min()), float(sc.y.max())) if sc.n_rows else (0.0, 0.0)
            con.executemany("INSERT INTO metadata VALUES(?, ?)", [
                ("version", "2"), ("fps", repr(sc.fps)), ("xmin", repr(x0)), ("xmax", repr(x1)),
                ("ymin", repr(y0)), ("ymax", repr(y1)), ("crowdes", json.dumps(meta.to_json_dict()))])
            con.execute("CREATE TABLE geometry(hash INTEGER NOT NULL, wkt TEXT NOT NULL)")
            con.execute("CREATE UNIQUE INDEX geometry_hash on geometry(hash)")
            con.execute("INSERT INTO geometry VALUES(?, ?)", (ghash, wkt))
            con.execute("CREATE TABLE frame_data(frame INTEGER NOT NULL, geometry_hash INTEGER NOT NULL)")
            con.executemany("INSERT INTO frame_data VALUES(?, ?)", ((f, ghash) for f in range(sc.n_frames)))
            con.execute("CREATE TABLE crowdes_agents(id INTEGER NOT NULL PRIMARY KEY, agent_type INTEGER NOT NULL, "
                        "params TEXT)")
            starts, _ends = sc.agent_bounds
            ids = sc.agent_ids.tolist()
            dicts = dict(zip(sc.params, params_to_dicts(sc.params.values()), strict=True))
            con.executemany("INSERT INTO crowdes_agents VALUES(?, ?, ?)", zip(
                ids, sc.agent_type[starts].tolist(),
                (json.dumps(dicts[a]) if a in dicts else None for a in ids), strict=True))
    finally:
        con.close()


def _connect(path: Path) -> sqlite3.Connection:
    try:
        con = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        names = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    except sqlite3.Error as exc:
        raise DataFormatError(f"not a readable SQLite database: {exc}", path=path) from None
    missing = [t for t in _TABLES if t not in names]
    if missing:
        con.close()
        raise DataFormatError(f"not a JuPedSim trajectory file: no table {', '.join(missing)} "
                              f"(tables: {', '.join(sorted(names)) or 'none'})", path=path)
    return con


def _meta(con: sqlite3.Connection, path: Path) -> tuple[dict[str, str], TrackMetadata | None]:
    kv = {str(k): str(v) for k, v in con.execute("SELECT key, value FROM metadata")}
    if kv.get("version") not in ("1", "2"):
        raise DataFormatError(f"unsupported JuPedSim database version {kv.get('version')!r} (reads 1 and 2)",
                              path=path, column="version")
    if "crowdes" in kv:
        try:
            return kv, TrackMetadata.from_json_dict(json.loads(kv["crowdes"]), path=path)
        except json.JSONDecodeError as exc:
            raise DataFormatError(f"metadata 'crowdes' is not JSON: {exc}", path=path) from None
    return kv, None


def read_jupedsim_metadata(path: Path) -> TrackMetadata | None:
    con = _connect(path)
    try:
        kv, meta = _meta(con, path)
    finally:
        con.close()
    if meta is None and "fps" in kv:
        try:
            return TrackMetadata(coords="world", fps=float(kv["fps"]))
        except (ValueError, CrowdESError):
            return None
    return meta


def read_jupedsim(path: Path, *, fps: float | None, coords: str | None, **_: Any) -> CrowdScenario:
    con = _connect(path)
    try:
        kv, meta = _meta(con, path)
        rows = con.execute("SELECT id, frame, pos_x, pos_y FROM trajectory_data").fetchall()
        names = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        agents = (con.execute("SELECT id, agent_type, params FROM crowdes_agents").fetchall()
                  if "crowdes_agents" in names else [])
    except sqlite3.Error as exc:
        raise DataFormatError(f"cannot read the JuPedSim tables: {exc}", path=path) from None
    finally:
        con.close()
    own_fps = None
    if "fps" in kv:
        try:
            own_fps = float(kv["fps"])
        except ValueError:
            raise DataFormatError("metadata fps is not a number", path=path, column="fps", value=kv["fps"]) from None
    if meta is None and fps is not None and own_fps is not None and not np.isclose(fps, own_fps, rtol=1e-9):
        raise DataFormatError(f"fps={fps:g} contradicts the file's metadata (fps {own_fps:g})", path=path,
                              field="fps", value=fps)
    if coords not in (None, "world"):
        raise DataFormatError(f"coords={coords!r} contradicts the file: JuPedSim files are world metres",
                              path=path, field="coords", value=coords)
    use_fps, use_coords = reconcile(meta, path=path, fps=fps, coords=coords, default_fps=own_fps,
                                    default_coords="world")
    cols = list(zip(*rows, strict=True)) if rows else [(), (), (), ()]
    kinds = {int(i): int(t) for i, t, _ in agents}
    types = np.array([kinds.get(a, 0) for a in cols[0]], dtype=np.int64) if kinds else None
    try:
        sc = CrowdScenario.from_arrays(np.asarray(cols[0]), np.asarray(cols[1]), np.asarray(cols[2]),
                                       np.asarray(cols[3]), agent_type=types,
                                       fps=use_fps, coords=use_coords, scene=meta.scene if meta else None)
    except CrowdESError as exc:
        raise DataFormatError(f"table trajectory_data: {exc}", path=path) from None
    with_params = [(int(i), p) for i, _, p in agents if p is not None]
    if with_params:
        try:
            dicts = [json.loads(p) for _, p in with_params]
        except (TypeError, json.JSONDecodeError) as exc:
            raise DataFormatError(f"table crowdes_agents: params is not JSON: {exc}", path=path) from None
        params = params_from_dicts(dicts, path=path, where="crowdes_agents", labels=[str(i) for i, _ in with_params])
        sc = sc.with_params(dict(zip((i for i, _ in with_params), params, strict=True)))
    return sc
