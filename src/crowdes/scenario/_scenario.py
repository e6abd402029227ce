"""``CrowdScenario``: columnar crowd tracks plus the agents' parameters.

The table has one row per (agent, frame), sorted by agent then frame, with the
columns of the benchmark's interchange CSV: ``scene, agent_id, agent_type,
frame, x, y``. Coordinates are world metres (``coords="world"``) or pixel
``(col, row)`` (``coords="pixel"``) as the ``coords`` attribute says.
"""

from __future__ import annotations

import gzip
import importlib
import io
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal

import numpy as np

from crowdes._types import FloatArray, IntArray
from crowdes.errors import DataFormatError, ScenarioError
from crowdes.params import AgentParams, AgentType
from crowdes.scenario._columns import as_column, check_fps, gather_columns, parse_columns
from crowdes.scenario._csv import fast_or_none, read_bytes, strict_columns
from crowdes.scenario._frames import from_pandas, to_pandas
from crowdes.scene import Scene, apply_homography

__all__ = ["MAX_RESAMPLE_ROWS", "REQUIRED_COLUMNS", "AgentTrack", "Coords", "CrowdScenario"]

Coords = Literal["world", "pixel"]
REQUIRED_COLUMNS = ("agent_id", "agent_type", "frame", "x", "y")


@dataclass(frozen=True)
class AgentTrack:
    """One agent's track (a view into a :class:`CrowdScenario`).

    Attributes:
        agent_id: The agent's id.
        agent_type: The agent's type (from its first row).
        frames: (L,) int frame indices, increasing.
        xy: (L, 2) float positions (the scenario's ``coords``).
        params: The agent's :class:`AgentParams`, if known.
    """

    agent_id: int
    agent_type: AgentType
    frames: IntArray
    xy: FloatArray
    params: AgentParams | None = None


def _check_coords(coords: Any) -> None:
    if coords not in ("world", "pixel"):
        raise ScenarioError(f"coords must be 'world' or 'pixel', got {coords!r}")


MAX_RESAMPLE_ROWS = 50_000_000
"""Default most rows :meth:`CrowdScenario.resample` builds (about 2 GB); its ``max_rows`` overrides it."""


def _check_resample_size(sc: CrowdScenario, ratio: float, fps: float, limit: int) -> None:
    """Refuse, before allocating, a resampling to more than :data:`MAX_RESAMPLE_ROWS` rows."""
    starts, ends = sc.agent_bounds
    if not starts.size:
        return
    span = (sc.frame[ends - 1].astype(np.float64) - sc.frame[starts].astype(np.float64)) * ratio
    total = float(np.sum(np.floor(span) + 2.0))
    if total > limit:
        worst = int(np.argmax(span))
        raise ScenarioError(
            f"resampling to {fps:g} fps would build about {total:.3g} rows, above the limit of {limit} "
            f"(resample's max_rows); the longest track is agent {int(sc.agent_id[starts[worst]])} "
            f"(frames {int(sc.frame[starts[worst]])} .. {int(sc.frame[ends[worst] - 1])})"
        )


def _sort_order(aid: IntArray, fr: IntArray) -> IntArray | None:
    """The (agent, frame) sort order, None when the rows are sorted already (a file crowdes wrote)."""
    if aid.size > 1:
        up = aid[1:] > aid[:-1]  # comparisons, not np.diff: ids span the whole int64 range
        if np.all(up | (aid[1:] == aid[:-1])) and np.all(up | (fr[1:] >= fr[:-1])):
            return None
        return np.lexsort((fr, aid))
    return None


def _readonly(a: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class CrowdScenario:
    """Columnar crowd tracks (immutable).

    Attributes:
        agent_id: (R,) int64 agent ids.
        agent_type: (R,) int64 :class:`AgentType` values.
        frame: (R,) int64 frame indices (>= 0).
        x: (R,) float64 x coordinate (metres or pixel column).
        y: (R,) float64 y coordinate (metres or pixel row).
        fps: Frames per second.
        scene: Optional scene name.
        coords: ``"world"`` (metres) or ``"pixel"`` (col, row).
        params: Optional mapping agent_id -> :class:`AgentParams`.

    Build one with :meth:`from_arrays`, :meth:`from_columns` or :meth:`from_csv`;
    the plain constructor expects arrays that are already validated and sorted.

    Example:
        >>> s = CrowdScenario.from_arrays(agent_id=[1, 1, 0], frame=[1, 0, 0],
        ...                               x=[1.0, 0.0, 5.0], y=[0.0, 0.0, 5.0], fps=5)
        >>> s.n_agents, s.agent_id.tolist(), s.frame.tolist()
        (2, [0, 1, 1], [0, 0, 1])
    """

    agent_id: IntArray
    agent_type: IntArray
    frame: IntArray
    x: FloatArray
    y: FloatArray
    fps: float
    scene: str | None = None
    coords: Coords = "world"
    params: Mapping[int, AgentParams] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", MappingProxyType(dict(self.params)))
        if self.coords not in ("world", "pixel"):
            raise ScenarioError(f"coords must be 'world' or 'pixel', got {self.coords!r}")
        object.__setattr__(self, "fps", check_fps(self.fps))
        for name in ("agent_id", "agent_type", "frame", "x", "y"):
            _readonly(getattr(self, name))
        ids = self.agent_id
        if ids.size:
            cut = np.flatnonzero(ids[1:] != ids[:-1]) + 1
            starts = np.concatenate([[0], cut]).astype(np.int64)
        else:
            starts = np.zeros(0, dtype=np.int64)
        ends = np.concatenate([starts[1:], [ids.size]]).astype(np.int64) if ids.size else starts.copy()
        object.__setattr__(self, "_starts", _readonly(starts))
        object.__setattr__(self, "_ends", _readonly(ends))

    # ---------------------------------------------------------- constructors
    @classmethod
    def from_arrays(
        cls,
        agent_id: Any,
        frame: Any,
        x: Any,
        y: Any,
        *,
        agent_type: Any = None,
        fps: float,
        scene: str | None = None,
        coords: Coords = "world",
        params: Mapping[int, AgentParams] | None = None,
        source: str | None = None,
    ) -> CrowdScenario:
        """Validate, sort by (agent, frame) and wrap column arrays.

        Args:
            agent_id: (R,) integer agent ids.
            frame: (R,) integer frame indices >= 0.
            x: (R,) x coordinates (metres or pixels).
            y: (R,) y coordinates.
            agent_type: (R,) agent types, or a scalar; default pedestrian.
            fps: Frame rate, frames per second.
            scene: Optional scene name.
            coords: ``"world"`` or ``"pixel"``.
            params: Optional mapping agent_id -> :class:`AgentParams`.
            source: Where the data came from, for error messages.

        Raises:
            ScenarioError / DataFormatError: naming the row and value that is wrong.
        """
        fps = check_fps(fps)
        _check_coords(coords)
        out = parse_columns(gather_columns(agent_id, frame, x, y, agent_type), source)
        line_of = (lambda i: i + 2) if source is not None else (lambda i: None)
        row_word = "line" if source is not None else "row"
        order = _sort_order(out["agent_id"], out["frame"])
        aid = out["agent_id"] if order is None else out["agent_id"][order]
        fr = out["frame"] if order is None else out["frame"][order]
        dup = np.flatnonzero((aid[1:] == aid[:-1]) & (fr[1:] == fr[:-1]))
        if dup.size:
            j = int(dup[0])
            i0, i1 = (j, j + 1) if order is None else sorted((int(order[j]), int(order[j + 1])))
            raise ScenarioError(
                f"{source + ': ' if source else ''}duplicate (agent_id, frame) = "
                f"({aid[j]}, {fr[j]}) at {row_word}s {line_of(i0) if source else i0} and "
                f"{line_of(i1) if source else i1}"
            )
        p = dict(params or {})
        unknown = set(p) - set(np.unique(aid).tolist())
        if unknown:
            raise ScenarioError(f"params given for agent ids with no track rows: {sorted(unknown)[:10]}")
        return cls(
            agent_id=aid,
            agent_type=out["agent_type"] if order is None else out["agent_type"][order],
            frame=fr,
            x=out["x"] if order is None else out["x"][order],
            y=out["y"] if order is None else out["y"][order],
            fps=fps,
            scene=scene,
            coords=coords,
            params=p,
        )

    @classmethod
    def from_columns(
        cls,
        columns: Mapping[str, Any],
        *,
        fps: float,
        coords: Coords = "world",
        params: Mapping[int, AgentParams] | None = None,
        source: str | None = None,
    ) -> CrowdScenario:
        """Build from any mapping of columns (a dict of arrays, a pandas DataFrame...).

        Needs ``agent_id, frame, x, y``; ``agent_type`` (default pedestrian) and
        ``scene`` are optional; other columns are ignored.
        """
        if not isinstance(columns, Mapping) and not (hasattr(columns, "keys") and hasattr(columns, "__getitem__")):
            raise ScenarioError(
                "columns must be a mapping of column name -> values (a dict of arrays or a pandas "
                f"DataFrame), got {type(columns).__name__}"
            )
        fps = check_fps(fps)
        keys = list(columns.keys())
        for name in ("agent_id", "frame", "x", "y"):
            if name not in keys:
                where = f"{source}: " if source else ""
                raise DataFormatError(
                    f"{where}missing required column {name!r} (have: {', '.join(map(str, keys))})",
                    column=name,
                )
        scene = None
        if "scene" in keys:
            sc = as_column(columns["scene"], "scene")
            uniq = np.unique(sc.astype(str)) if sc.size else np.zeros(0, dtype=str)
            if uniq.size == 1:
                scene = str(uniq[0])
            elif uniq.size > 1:
                raise ScenarioError(
                    f"{source + ': ' if source else ''}one scenario must hold one scene; "
                    f"column 'scene' has {uniq.size} values ({', '.join(uniq[:5].tolist())}...)"
                )
        return cls.from_arrays(
            columns["agent_id"],
            columns["frame"],
            columns["x"],
            columns["y"],
            agent_type=columns["agent_type"] if "agent_type" in keys else None,
            fps=fps,
            scene=scene,
            coords=coords,
            params=params,
            source=source,
        )

    @classmethod
    def from_csv(cls, path: str | Path, *, fps: float, coords: Coords = "world") -> CrowdScenario:
        """Read the benchmark CSV (``scene, agent_id, agent_type, frame, x, y``).

        ``scene`` and ``agent_type`` are optional, extra columns are ignored,
        ``.csv.gz`` is read transparently. Errors name the file, line, column
        and value.

        Args:
            path: CSV file.
            fps: Frame rate of the tracks, frames per second.
            coords: Whether ``x, y`` are world metres or pixel ``(col, row)``.
        """
        fps = check_fps(fps)
        _check_coords(coords)
        p = Path(path)
        raw = read_bytes(p)
        fast = fast_or_none(cls, raw, p, fps, coords)
        if fast is not None:
            return fast  # type: ignore[no-any-return]
        return cls.from_columns(strict_columns(raw, p), fps=fps, coords=coords, source=str(p))

    def to_csv(self, path: str | Path, *, scene: str | None = None) -> None:
        """Write the benchmark CSV (gzip-compressed if the name ends in ``.gz``).

        Floats are written with ``repr`` precision, so a round trip is exact.
        """
        name = scene if scene is not None else (self.scene or "")
        buf = io.StringIO()
        buf.write("scene,agent_id,agent_type,frame,x,y\n")
        for a, t, f, x, y in zip(
            self.agent_id.tolist(), self.agent_type.tolist(), self.frame.tolist(),
            self.x.tolist(), self.y.tolist(), strict=True,
        ):
            buf.write(f"{name},{a},{t},{f},{x!r},{y!r}\n")
        data = buf.getvalue().encode("utf-8")
        p = Path(path)
        if p.suffix == ".gz":
            data = gzip.compress(data, mtime=0)
        p.write_bytes(data)

    # ------------------------------------------------------------- files
    def save(self, path: str | Path, **kw: Any) -> Path:
        """Write the tracks, their params and metadata; the format comes from the suffix.

        Calls :func:`crowdes.io.write_tracks` (``fmt=``, ``metadata=``, format options in ``kw``).
        ``crowdes.io`` sits above this layer: it is reached through ``importlib`` as a plugin
        dispatch at call time (the scenario layer has no import of it).
        """
        out: Path = importlib.import_module("crowdes.io").write_tracks(self, path, **kw)
        return out

    @classmethod
    def load(cls, path: str | Path, **kw: Any) -> CrowdScenario:
        """Read any track file of :data:`crowdes.io.FORMATS` (calls :func:`crowdes.io.read_tracks`:
        ``fmt=``, ``fps=``, ``coords=``; see :meth:`save` for why through ``importlib``)."""
        out: CrowdScenario = importlib.import_module("crowdes.io").read_tracks(path, **kw)
        return out

    def to_pandas(self) -> Any:
        """A pandas DataFrame of the CSV's columns (pandas needed: the ``io`` extra); see
        ``crowdes.scenario._frames.to_pandas``."""
        return to_pandas(self)

    @classmethod
    def from_pandas(cls, df: Any, *, fps: float | None = None, coords: Coords | None = None,
                    params: Mapping[int, AgentParams] | None = None) -> CrowdScenario:
        """Build from a DataFrame with ``agent_id, frame, x, y`` (``agent_type``, ``scene`` optional).

        ``fps`` / ``coords`` default to what :meth:`to_pandas` recorded in ``df.attrs["crowdes"]``
        (a contradicting argument is a ScenarioError); without it ``fps`` is required and coords
        default to ``"world"``.
        """
        out: CrowdScenario = from_pandas(cls, df, fps, coords, params)
        return out

    # ------------------------------------------------------------- queries
    @property
    def n_rows(self) -> int:
        """Number of (agent, frame) rows."""
        return int(self.agent_id.size)

    @property
    def n_agents(self) -> int:
        """Number of distinct agents."""
        starts: IntArray = object.__getattribute__(self, "_starts")
        return int(starts.size)

    @property
    def agent_bounds(self) -> tuple[IntArray, IntArray]:
        """(starts, ends): row ranges ``[starts[i], ends[i])`` of each agent."""
        return object.__getattribute__(self, "_starts"), object.__getattribute__(self, "_ends")

    @property
    def agent_ids(self) -> IntArray:
        """(N,) the distinct agent ids, ascending."""
        starts, _ = self.agent_bounds
        return self.agent_id[starts]

    @property
    def n_frames(self) -> int:
        """Frames from frame 0 to the last frame with data (``max(frame) + 1``)."""
        return int(self.frame.max()) + 1 if self.frame.size else 0

    @property
    def duration(self) -> float:
        """Seconds covered from frame 0: ``n_frames / fps``."""
        return self.n_frames / self.fps

    @property
    def xy(self) -> FloatArray:
        """(R, 2) positions."""
        return np.stack([self.x, self.y], axis=1)

    def agents(self) -> Iterator[AgentTrack]:
        """Iterate over agents in id order."""
        starts, ends = self.agent_bounds
        for s, e in zip(starts.tolist(), ends.tolist(), strict=True):
            aid = int(self.agent_id[s])
            yield AgentTrack(
                agent_id=aid,
                agent_type=AgentType(int(self.agent_type[s])),
                frames=self.frame[s:e],
                xy=np.stack([self.x[s:e], self.y[s:e]], axis=1),
                params=self.params.get(aid),
            )

    def __len__(self) -> int:
        return self.n_rows

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        # the params mapping proxy cannot be pickled; rebuild from a plain dict
        return (
            CrowdScenario,
            (self.agent_id, self.agent_type, self.frame, self.x, self.y, self.fps, self.scene,
             self.coords, dict(self.params)),
        )

    def __repr__(self) -> str:
        return (
            f"CrowdScenario(scene={self.scene!r}, agents={self.n_agents}, rows={self.n_rows}, "
            f"frames={self.n_frames}, fps={self.fps:g}, coords={self.coords!r})"
        )

    # ------------------------------------------------------- transformations
    def _replace(self, **kw: Any) -> CrowdScenario:
        base: dict[str, Any] = {
            "agent_id": self.agent_id, "agent_type": self.agent_type, "frame": self.frame,
            "x": self.x, "y": self.y, "fps": self.fps, "scene": self.scene,
            "coords": self.coords, "params": self.params,
        }
        base.update(kw)
        return CrowdScenario(**base)

    def with_params(self, params: Mapping[int, AgentParams]) -> CrowdScenario:
        """A copy with the given per-agent parameters."""
        unknown = set(params) - set(self.agent_ids.tolist())
        if unknown:
            raise ScenarioError(f"params given for agent ids with no track rows: {sorted(unknown)[:10]}")
        return self._replace(params=dict(params))

    def to_world(self, scene: Scene) -> CrowdScenario:
        """Pixel ``(col, row)`` -> world metres with ``scene.homography`` (no-op if already world)."""
        if self.coords == "world":
            return self
        xy = apply_homography(scene.homography, self.xy)
        return self._replace(x=xy[:, 0].copy(), y=xy[:, 1].copy(), coords="world")

    def to_pixels(self, scene: Scene) -> CrowdScenario:
        """World metres -> pixel ``(col, row)`` (no-op if already pixel)."""
        if self.coords == "pixel":
            return self
        xy = apply_homography(scene.inverse_homography, self.xy)
        return self._replace(x=xy[:, 0].copy(), y=xy[:, 1].copy(), coords="pixel")

    def slice_frames(self, start: int, stop: int) -> CrowdScenario:
        """Rows with ``start <= frame < stop`` (frame numbers are kept as they are)."""
        keep = (self.frame >= start) & (self.frame < stop)
        left = set(np.unique(self.agent_id[keep]).tolist())
        return self._replace(
            agent_id=self.agent_id[keep], agent_type=self.agent_type[keep], frame=self.frame[keep],
            x=self.x[keep], y=self.y[keep],
            params={k: v for k, v in self.params.items() if k in left},
        )

    def resample(self, fps: float, *, max_rows: int | None = None) -> CrowdScenario:
        """Linear resampling to another frame rate.

        Each agent keeps its time span ``[first, last] / fps``; new frames are
        the integers ``k`` with ``k / new_fps`` inside that span (an agent seen
        for less than one new frame period keeps its nearest frame).

        Args:
            fps: The new frame rate (frames per second, > 0).
            max_rows: Refuse (ScenarioError, before allocating) a result of more rows
                than this; default :data:`MAX_RESAMPLE_ROWS` (50 million, about 2 GB).

        >>> s = CrowdScenario.from_arrays([0, 0], [0, 5], [0.0, 5.0], [0.0, 0.0], fps=25)
        >>> r = s.resample(5)
        >>> r.frame.tolist(), r.x.tolist()
        ([0, 1], [0.0, 5.0])
        """
        fps = check_fps(fps)
        if fps == self.fps:
            return self
        ratio = fps / self.fps
        ids, types, frames, xs, ys = [], [], [], [], []
        starts, ends = self.agent_bounds
        _check_resample_size(self, ratio, fps, MAX_RESAMPLE_ROWS if max_rows is None else max_rows)
        for s, e in zip(starts.tolist(), ends.tolist(), strict=True):
            f = self.frame[s:e].astype(np.float64) * ratio
            lo, hi = math.ceil(f[0] - 1e-9), math.floor(f[-1] + 1e-9)
            if hi < lo:
                new = np.array([round(f[0])], dtype=np.int64)
            else:
                new = np.arange(lo, hi + 1, dtype=np.int64)
            t = np.clip(new.astype(np.float64), f[0], f[-1])
            xs.append(np.interp(t, f, self.x[s:e]))
            ys.append(np.interp(t, f, self.y[s:e]))
            frames.append(new)
            ids.append(np.full(new.size, self.agent_id[s]))
            types.append(np.full(new.size, self.agent_type[s]))
        if not ids:
            return self._replace(fps=fps)
        return self._replace(
            agent_id=np.concatenate(ids), agent_type=np.concatenate(types),
            frame=np.concatenate(frames), x=np.concatenate(xs), y=np.concatenate(ys), fps=fps,
        )
