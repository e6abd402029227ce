"""Plain-text trajectories: PedPy's ``id frame x y`` and the ETH/UCY (Social-GAN) ``frame id x y``.

PedPy text (``.txt``): whitespace columns ``id frame x y`` (more columns are ignored, as PedPy does),
``#`` comment lines before the data with the frame rate (``# framerate: 25``) and the unit
(``# id frame x/m y/m``; ``x/cm`` files are read as centimetres and converted to metres).
crowdes adds one comment ``# crowdes: {...}`` with the TrackMetadata JSON, the non-pedestrian agent
types and the agents' parameters; PedPy ignores it.

ETH/UCY text (``.ethucy.txt`` or ``fmt="ethucy"``): tab-separated ``frame id x y`` in world
metres, frames as they are, no header and no metadata (``fps`` is needed to read it).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from crowdes.errors import CrowdESError, DataFormatError, ValidationError
from crowdes.io._metadata import TrackMetadata, reconcile
from crowdes.io._params import params_from_dicts, params_to_dicts
from crowdes.scenario import CrowdScenario

__all__ = ["read_ethucy", "read_ethucy_metadata", "read_pedpy", "read_pedpy_metadata", "write_ethucy",
           "write_pedpy"]

_TAG = "# crowdes:"


def _world_only(sc: CrowdScenario, what: str) -> None:
    if sc.coords != "world":
        raise ValidationError(f"{what} files hold world metres: convert pixel tracks first "
                              "(tracks.to_world(scene), or crowdes convert --scene)")


def write_pedpy(sc: CrowdScenario, path: Path, meta: TrackMetadata, **_: Any) -> None:
    _world_only(sc, "PedPy")
    extra: dict[str, Any] = meta.to_json_dict()
    starts, _ends = sc.agent_bounds
    types = {str(a): t for a, t in zip(sc.agent_ids.tolist(), sc.agent_type[starts].tolist(), strict=True) if t}
    if types:
        extra["agent_types"] = types
    if sc.params:
        keys = list(sc.params)
        extra["agents"] = dict(zip(map(str, keys), params_to_dicts(sc.params[k] for k in keys), strict=True))
    lines = [f"# crowdes {meta.crowdes_version} trajectories (PedPy text format)", f"# framerate: {sc.fps!r}",
             "# id frame x/m y/m", f"{_TAG} {json.dumps(extra)}"]
    body = "".join(f"{a} {f} {x!r} {y!r}\n" for a, f, x, y in zip(
        sc.agent_id.tolist(), sc.frame.tolist(), sc.x.tolist(), sc.y.tolist(), strict=True))
    path.write_text("\n".join(lines) + "\n" + body, encoding="utf-8")


def write_ethucy(sc: CrowdScenario, path: Path, meta: TrackMetadata, **_: Any) -> None:
    _world_only(sc, "ETH/UCY")
    path.write_text("".join(f"{f}\t{a}\t{x!r}\t{y!r}\n" for a, f, x, y in zip(
        sc.agent_id.tolist(), sc.frame.tolist(), sc.x.tolist(), sc.y.tolist(), strict=True)), encoding="utf-8")


def _read_text(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise DataFormatError(f"cannot read file: {exc.strerror}", path=path) from None
    except UnicodeDecodeError as exc:
        raise DataFormatError(f"not UTF-8 text (byte {exc.start})", path=path) from None


def _table(text: str, path: Path, names: tuple[str, ...]) -> tuple[list[str], dict[str, np.ndarray[Any, Any]]]:
    """(comment lines before the data, numeric columns by name); errors name the line."""
    comments: list[str] = []
    rows: list[list[str]] = []
    line_no: list[int] = []
    for n, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s:
            continue
        if s.startswith("#"):
            if not rows:
                comments.append(s)
            continue
        f = s.split()
        if len(f) < len(names):
            raise DataFormatError(f"expected at least {len(names)} columns ({' '.join(names)}), found {len(f)}",
                                  path=path, line=n)
        rows.append(f[:len(names)])
        line_no.append(n)
    if not rows:
        raise DataFormatError(f"no data rows ({' '.join(names)} per line)", path=path)
    cols: dict[str, np.ndarray[Any, Any]] = {}
    for j, name in enumerate(names):
        raw = [r[j] for r in rows]
        try:
            cols[name] = np.array([float(v) for v in raw], dtype=np.float64)
        except ValueError:
            i = next(i for i, v in enumerate(raw) if not _is_float(v))
            raise DataFormatError("not a number", path=path, line=line_no[i], column=name, value=raw[i]) from None
        if name in ("id", "frame"):
            c = cols[name]
            bad = np.flatnonzero(~np.isfinite(c) | (c != np.round(c)) | (np.abs(c) >= 2.0**53))
            if bad.size:
                i = int(bad[0])
                raise DataFormatError("must be an integer", path=path, line=line_no[i], column=name, value=raw[i])
            try:  # exact for big ids
                cols[name] = np.array([int(v) for v in raw], dtype=np.int64)
            except ValueError:
                cols[name] = c.astype(np.int64)
    return comments, cols


def _is_float(v: str) -> bool:
    try:
        float(v)
    except ValueError:
        return False
    return True


def _pedpy_header(comments: list[str], path: Path) -> tuple[float | None, float, dict[str, Any] | None]:
    """(framerate, scale to metres, crowdes JSON) of PedPy comment lines."""
    rate: float | None = None
    scale = 1.0
    extra = None
    for c in comments:
        if c.startswith(_TAG):
            try:
                extra = json.loads(c[len(_TAG):])
            except json.JSONDecodeError as exc:
                raise DataFormatError(f"the '# crowdes:' line is not JSON: {exc}", path=path) from None
            continue
        low = c.lower()
        if "framerate" in low and rate is None:
            for tok in c.replace(":", " ").split():
                if _is_float(tok):
                    rate = float(tok)
                    break
        if "x/cm" in low or "in cm" in low:
            scale = 0.01
        elif "x/m" in low or "in m" in low:
            scale = 1.0
    return rate, scale, extra


def read_pedpy_metadata(path: Path) -> TrackMetadata | None:
    comments, _ = _table(_read_text(path), path, ("id", "frame", "x", "y"))
    rate, _, extra = _pedpy_header(comments, path)
    if extra is not None:
        return TrackMetadata.from_json_dict(extra, path=path)
    return None if rate is None else TrackMetadata(coords="world", fps=rate)


def read_pedpy(path: Path, *, fps: float | None, coords: str | None, **_: Any) -> CrowdScenario:
    comments, cols = _table(_read_text(path), path, ("id", "frame", "x", "y"))
    rate, scale, extra = _pedpy_header(comments, path)
    meta = None if extra is None else TrackMetadata.from_json_dict(extra, path=path)
    if meta is None and rate is not None:
        meta = TrackMetadata(coords="world", fps=rate)
    if meta is None and coords not in (None, "world"):
        raise DataFormatError(f"coords={coords!r}: PedPy text files are world metres", path=path, field="coords")
    use_fps, use_coords = reconcile(meta, path=path, fps=fps, coords=coords, default_coords="world")
    types = None
    if extra and extra.get("agent_types"):
        table = {int(k): int(v) for k, v in extra["agent_types"].items()}
        types = np.array([table.get(a, 0) for a in cols["id"].tolist()], dtype=np.int64)
    try:
        sc = CrowdScenario.from_arrays(cols["id"], cols["frame"], cols["x"] * scale, cols["y"] * scale,
                                       agent_type=types, fps=use_fps, coords=use_coords,
                                       scene=meta.scene if meta else None)
    except CrowdESError as exc:
        raise DataFormatError(str(exc), path=path) from None
    if extra and extra.get("agents"):
        raw = extra["agents"]
        params = params_from_dicts(list(raw.values()), path=path, labels=list(raw))
        sc = sc.with_params(dict(zip((int(k) for k in raw), params, strict=True)))
    return sc


def read_ethucy_metadata(path: Path) -> TrackMetadata | None:
    return None


def read_ethucy(path: Path, *, fps: float | None, coords: str | None, **_: Any) -> CrowdScenario:
    _comments, cols = _table(_read_text(path), path, ("frame", "id", "x", "y"))
    use_fps, use_coords = reconcile(None, path=path, fps=fps, coords=coords, default_coords="world")
    try:
        return CrowdScenario.from_arrays(cols["id"], cols["frame"], cols["x"], cols["y"], fps=use_fps,
                                         coords=use_coords)
    except CrowdESError as exc:
        raise DataFormatError(str(exc), path=path) from None
