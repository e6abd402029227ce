"""Shared pieces of the dataset readers: the ``Recording`` record, data-dir
resolution, missing-file errors, robust numeric-text parsing and image reading."""

from __future__ import annotations

import functools
import itertools
import math
import os
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ConfigDict, Field

from crowdes._model import Record
from crowdes._types import FloatArray, IntArray
from crowdes.errors import DataFormatError, DatasetError
from crowdes.scenario import CrowdScenario
from crowdes.scene import Scene, read_image

__all__ = [
    "DOWNLOAD",
    "Recording",
    "annotated_span",
    "densify",
    "parse_float_rows",
    "read_gray",
    "read_rgb",
    "require",
    "resolve_data_dir",
]

#: Where each dataset can be downloaded (official pages first; OpenTraj mirrors
#: the exact files this package reads). See docs/datasets.md.
DOWNLOAD: dict[str, str] = {
    "eth": "https://data.vision.ee.ethz.ch/cvl/aem/ewap_dataset_full.tgz "
    "(BIWI Walking Pedestrians / EWAP; mirror: https://github.com/crowdbotp/OpenTraj/tree/master/datasets/ETH)",
    "ucy": "https://graphics.cs.ucy.ac.cy/research/downloads/crowd-data "
    "(Crowds-by-Example; mirror: https://github.com/crowdbotp/OpenTraj/tree/master/datasets/UCY)",
    "maps": "https://github.com/cocoon2wong/Project-Luna (maps_luna) and "
    "https://github.com/realcrane/Human-Trajectory-Prediction-via-Neural-Social-Physics (maps_nsp, ynet_masks)",
    "sdd": "https://cvgl.stanford.edu/projects/uav_data/ "
    "(Stanford Drone Dataset; mirror: https://github.com/crowdbotp/OpenTraj/tree/master/datasets/SDD)",
    "gcs": "http://www.ee.cuhk.edu.hk/~xgwang/grandcentral.html "
    "(Grand Central Station; trajectories: https://github.com/crowdbotp/OpenTraj/tree/master/datasets/GC)",
    "edinburgh": "https://homepages.inf.ed.ac.uk/rbf/FORUMTRACKING/ "
    "(Edinburgh Informatics Forum; mirror: https://github.com/crowdbotp/OpenTraj/tree/master/datasets/Edinburgh)",
}


def annotated_span(frame: IntArray, *, fps: float, window_s: float = 10.0, fraction: float = 0.1) -> tuple[int, int]:
    """Frames ``[start, stop)`` a recording is annotated over: leading and trailing stretches
    whose agent count is a small fraction of the usual one are left out.

    A recording can outlast its annotation: GCS's files run to frame 120000 (4800 s), but
    99 % of their points lie before frame 100160 -- the paper's "1.11 hours" -- and the rest
    are a few stragglers per minute. Counting those minutes as a sparse crowd would make
    the last 20 % of time (the test part) mostly empty.

    Args:
        frame: (R,) frame index of every track row (a frame with k agents appears k times).
        fps: Frames per second of ``frame``.
        window_s: Width of the counting windows (s).
        fraction: A window counts as annotated when its mean agents per frame reach this
            fraction of the usual level (the count of the window holding the median row).

    Returns:
        ``(start, stop)``: the first frame of the first annotated window and one past the
        last frame of the last one (``(0, 0)`` for no rows).

    >>> f = np.concatenate([np.repeat(np.arange(1000), 20), np.arange(1000, 2000, 50)])
    >>> annotated_span(f, fps=10.0)
    (0, 1000)
    """
    frame = np.asarray(frame, dtype=np.int64)
    if frame.size == 0:
        return (0, 0)
    w = max(round(window_s * fps), 1)
    counts = np.bincount(frame // w).astype(np.float64) / w
    # the usual level: the count of the window that holds the median row (stragglers hold few rows,
    # however long their stretch is)
    order = np.sort(counts)
    level = float(order[np.searchsorted(np.cumsum(order), 0.5 * order.sum())])
    ok = np.flatnonzero(counts >= fraction * level)
    last = int(frame.max()) + 1
    return (int(ok[0]) * w, min((int(ok[-1]) + 1) * w, last))


def resolve_data_dir(data_dir: str | Path | None) -> Path:
    """The dataset root: ``data_dir``, else ``$CROWDES_DATA``.

    Raises:
        DatasetError: neither is set, or the folder does not exist.
    """
    if data_dir is None:
        env = os.environ.get("CROWDES_DATA")
        if not env:
            raise DatasetError(
                "no data directory: pass data_dir=... (or --data-dir) or set CROWDES_DATA to the "
                "folder holding eth_ucy/, sdd/, gcs/, edinburgh/ (see docs/datasets.md)"
            )
        data_dir = env
    root = Path(data_dir).expanduser()
    if not root.is_dir():
        raise DatasetError(f"data directory {root} does not exist or is not a folder")
    return root.resolve()


def require(path: Path, dataset: str) -> Path:
    """``path`` if it exists, else a :class:`DatasetError` saying where to get it."""
    if not path.exists():
        raise DatasetError(
            f"missing dataset file {path}; download the {dataset} data from "
            f"{DOWNLOAD.get(dataset, 'its official site')} and place it there "
            "(layout: docs/datasets.md)"
        )
    return path


def parse_float_rows(
    path: Path, *, ncols: int | None = None, min_cols: int | None = None, names: Iterable[str] = ()
) -> FloatArray:
    """Whitespace-separated numeric text -> (R, C) float64 (blank lines skipped).

    Errors name the file, the 1-based line, the field and the value.
    """
    cols = list(names)
    try:
        text = path.read_text(encoding="utf-8", errors="strict")
    except UnicodeDecodeError as exc:
        raise DataFormatError(f"not UTF-8 text (byte {exc.start})", path=path) from None
    except OSError as exc:
        raise DataFormatError(f"cannot read file: {exc.strerror}", path=path) from None
    rows: list[list[float]] = []
    width = ncols
    for ln, raw in enumerate(text.splitlines(), start=1):
        fields = raw.split()
        if not fields:
            continue
        if width is None:
            width = len(fields)
            if min_cols is not None and width < min_cols:
                raise DataFormatError(
                    f"expected at least {min_cols} numeric fields, found {width}", path=path, line=ln
                )
        if len(fields) != width:
            raise DataFormatError(
                f"expected {width} whitespace-separated numbers, found {len(fields)}",
                path=path, line=ln, value=raw.strip()[:80],
            )
        try:
            vals = [float(f) for f in fields]
        except ValueError:
            j = next(i for i, f in enumerate(fields) if not _is_float(f))
            raise DataFormatError(
                "not a number", path=path, line=ln,
                column=cols[j] if j < len(cols) else f"field {j + 1}", value=fields[j],
            ) from None
        bad = [i for i, v in enumerate(vals) if not math.isfinite(v)]
        if bad:
            j = bad[0]
            raise DataFormatError(
                "NaN or infinite value", path=path, line=ln,
                column=cols[j] if j < len(cols) else f"field {j + 1}", value=fields[j],
            )
        rows.append(vals)
    if not rows:
        raise DataFormatError("file holds no data rows", path=path)
    return np.asarray(rows, dtype=np.float64)


def _is_float(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def densify(
    frames: FloatArray, xy: FloatArray, *, max_gap: float | None = None
) -> list[tuple[IntArray, FloatArray]]:
    """Linearly interpolate one track at every integer frame of its span.

    Args:
        frames: (K,) strictly increasing frame numbers of the annotations.
        xy: (K, 2) positions at those frames.
        max_gap: Split the track where consecutive annotations are more than
            this many frames apart (no interpolation across the gap).

    Returns:
        Pieces ``(frames (L,) int64, xy (L, 2))``, one per part of the track.
    """
    cuts = [0, frames.size]
    if max_gap is not None and frames.size > 1:
        inner = np.flatnonzero(np.diff(frames) > max_gap) + 1
        cuts = [0, *inner.tolist(), frames.size]
    out = []
    for a, b in itertools.pairwise(cuts):
        f = frames[a:b]
        p = xy[a:b]
        lo, hi = math.ceil(f[0] - 1e-9), math.floor(f[-1] + 1e-9)
        if hi < lo:
            continue
        new = np.arange(lo, hi + 1, dtype=np.int64)
        t = new.astype(np.float64)
        out.append((new, np.stack([np.interp(t, f, p[:, 0]), np.interp(t, f, p[:, 1])], axis=1)))
    return out


def densify_pieces(
    frames: IntArray, xy: FloatArray, starts: IntArray, ends: IntArray
) -> tuple[IntArray, IntArray, FloatArray]:
    """Vectorised :func:`densify` of many integer-frame pieces at once.

    Args:
        frames: (R,) int annotation frames, strictly increasing within each piece.
        xy: (R, 2) positions.
        starts: (P,) first row of each piece; ``ends``: (P,) one past its last row.

    Returns:
        (piece index (M,), frames (M,), xy (M, 2)): every integer frame of each
        piece's span, linearly interpolated, pieces in order.
    """
    n = frames.size
    last = np.zeros(n, dtype=bool)
    last[ends - 1] = True
    nxt = np.minimum(np.arange(n) + 1, n - 1)
    seg_len = np.where(last, 1, frames[nxt] - frames).astype(np.int64)
    dxy = np.where(last[:, None], 0.0, xy[nxt] - xy)
    piece_of_row = np.repeat(np.arange(starts.size), ends - starts)
    total = int(seg_len.sum())
    out_piece = np.empty(total, dtype=np.int64)
    out_frame = np.empty(total, dtype=np.int64)
    out_xy = np.empty((total, 2), dtype=np.float64)
    # in chunks of annotation rows, to bound the temporaries on big datasets
    pos = 0
    for a in range(0, n, 1 << 16):
        b = min(a + (1 << 16), n)
        ln = seg_len[a:b]
        rep = np.repeat(np.arange(a, b), ln)
        k = np.arange(rep.size) - np.repeat(np.cumsum(ln) - ln, ln)
        alpha = k / seg_len[rep]
        sl = slice(pos, pos + rep.size)
        out_piece[sl] = piece_of_row[rep]
        out_frame[sl] = frames[rep] + k
        out_xy[sl] = xy[rep] + alpha[:, None] * dxy[rep]
        pos += rep.size
    return out_piece, out_frame, out_xy


@functools.lru_cache(maxsize=64)
def _read_image_cached(path: str, mode: str) -> np.ndarray[Any, np.dtype[np.uint8]]:
    if not os.path.exists(path):
        raise DatasetError(f"missing image {path}")
    arr = np.array(read_image(path, mode=mode))
    arr.setflags(write=False)
    return arr


def read_rgb(path: Path) -> np.ndarray[Any, np.dtype[np.uint8]]:
    """(H, W, 3) uint8 image (read-only, cached per process)."""
    return _read_image_cached(str(path), "RGB")


def read_gray(path: Path) -> np.ndarray[Any, np.dtype[np.uint8]]:
    """(H, W) uint8 grayscale image (read-only, cached per process)."""
    return _read_image_cached(str(path), "L")


class Recording(Record):
    """One real recording: its scene (maps + calibration) and its tracks.

    Attributes:
        name: Recording name (``seq_eth``, ``crowds_zara01``, ``hyang_8``, ``gcs``...).
        dataset: Dataset family (``eth_ucy``, ``sdd``, ``gcs``, ``edinburgh``).
        scene: :class:`~crowdes.scene.Scene` with semantic and walkable maps;
            ``scene.fps`` = ``native_fps``; ``scene.length`` = frames.
        tracks: :class:`~crowdes.scenario.CrowdScenario` in world metres at
            ``native_fps``; frame 0 is the first annotated frame.
        native_fps: Frame rate of ``tracks`` (frames per second).
        frame_offset: Frame 0's number on the source's own native-rate
            timeline (raw video frame for ETH/UCY/SDD/GCS; for Edinburgh,
            10 fps frames since capture index 0).
        sources: The files read.
        image_path: The reference video frame, if any (see :attr:`image`).
        map_source: Which map the scene's maps come from, in words.
        notes: Caveats (approximate metres, resampling...).
    """

    model_config = ConfigDict(frozen=True, extra="forbid", arbitrary_types_allowed=True)

    name: str
    dataset: str
    scene: Scene
    tracks: CrowdScenario
    native_fps: float = Field(gt=0)
    frame_offset: int = 0
    sources: tuple[str, ...] = ()
    image_path: str | None = None
    map_source: str = ""
    notes: str = ""

    @property
    def image(self) -> np.ndarray[Any, np.dtype[np.uint8]] | None:
        """(H, W, 3) uint8 reference frame (read lazily, cached), or ``None``."""
        if self.image_path is None:
            return None
        return read_rgb(Path(self.image_path))

    @property
    def fps(self) -> float:
        """Frame rate of :attr:`tracks` (equals ``native_fps`` unless resampled)."""
        return self.tracks.fps

    def at_fps(self, fps: float) -> Recording:
        """The same recording with tracks linearly resampled to ``fps``.

        Frame ``k`` at the new rate is time ``k / fps`` from frame 0; the scene's
        ``fps`` and ``length`` follow.

        Example: ``load("crowds_zara01", d).at_fps(5)`` takes every 5th frame.
        """
        if fps == self.tracks.fps:
            return self
        tracks = self.tracks.resample(fps)
        length = self.scene.length
        if length is not None:
            length = math.floor((length - 1) * fps / self.tracks.fps + 1e-9) + 1
        scene = self.scene.replace(fps=float(fps), length=length)
        return self.model_copy(update={"tracks": tracks, "scene": scene})

    def tracks_to_pixels(self) -> CrowdScenario:
        """Tracks in pixel ``(col, row)`` coordinates of the scene (benchmark CSV frame)."""
        return self.tracks.to_pixels(self.scene)

    def slice_time(self, start_s: float, stop_s: float, *, name: str | None = None) -> Recording:
        """The part ``start_s <= t < stop_s`` (seconds from frame 0), renumbered from frame 0.

        Tracks crossing a boundary are cut there. See :meth:`slice_frames`.
        """
        fps = self.tracks.fps
        return self.slice_frames(
            math.ceil(start_s * fps - 1e-9), math.ceil(stop_s * fps - 1e-9), name=name
        )

    def slice_frames(self, start: int, stop: int, *, name: str | None = None) -> Recording:
        """Frames ``start <= frame < stop``, renumbered so that ``start`` becomes frame 0.

        The scene's ``length`` becomes the number of frames kept; ``frame_offset``
        moves with the cut. Used for the GCS / EDIN time splits.
        """
        fps = self.tracks.fps
        f0 = max(int(start), 0)
        f1 = int(stop)
        if self.scene.length is not None:
            f1 = min(f1, self.scene.length)
        part = self.tracks.slice_frames(f0, f1)
        new_name = name or self.name
        # rows stay sorted by (agent, frame): shift frames without re-sorting
        shifted = CrowdScenario(
            agent_id=part.agent_id, agent_type=part.agent_type, frame=part.frame - f0,
            x=part.x, y=part.y, fps=fps, scene=new_name,
        )
        scene = self.scene.replace(length=max(f1 - f0, 0), name=new_name)
        step = self.native_fps / fps
        return self.model_copy(update={
            "name": new_name, "tracks": shifted, "scene": scene,
            "frame_offset": self.frame_offset + round(f0 * step),
        })

    def __str__(self) -> str:
        return self.__repr__()

    def __repr__(self) -> str:
        return (
            f"Recording(name={self.name!r}, agents={self.tracks.n_agents}, "
            f"frames={self.tracks.n_frames}, fps={self.tracks.fps:g}, "
            f"size={self.scene.width}x{self.scene.height})"
        )


def build_scenario(
    pieces: Iterable[tuple[int, int, IntArray, FloatArray]], *, fps: float, name: str
) -> tuple[CrowdScenario, int]:
    """(agent_id, agent_type, frames, xy) pieces -> a scenario whose first frame is 0.

    Pieces may come in any order but each must have strictly increasing frames
    and a distinct agent id. Returns the scenario and the frame offset that was
    subtracted (the raw frame number of frame 0).
    """
    plist = sorted(pieces, key=lambda p: p[0])
    if not plist:
        raise DatasetError(f"{name}: no tracks could be read")
    ids = np.asarray([p[0] for p in plist], dtype=np.int64)
    if ids.size > 1 and not (np.diff(ids) > 0).all():
        j = int(np.flatnonzero(np.diff(ids) <= 0)[0])
        raise DatasetError(f"{name}: agent id {ids[j]} is used by two tracks")
    lens = np.asarray([p[2].size for p in plist], dtype=np.int64)
    frame = np.concatenate([p[2] for p in plist]).astype(np.int64)
    xy = np.concatenate([p[3] for p in plist]).astype(np.float64)
    if not np.isfinite(xy).all():
        raise DatasetError(f"{name}: non-finite coordinates after conversion")
    offset = int(frame.min())
    frame -= offset
    # already sorted by (agent, frame) and validated: build the table directly
    # (CrowdScenario.from_arrays would re-sort millions of GCS rows)
    inner = np.ones(frame.size, dtype=bool)
    inner[np.cumsum(lens)[:-1]] = False
    inner[0] = False
    if not (np.diff(frame)[inner[1:]] > 0).all():
        raise DatasetError(f"{name}: frames do not increase within a track")
    sc = CrowdScenario(
        agent_id=np.repeat(ids, lens),
        agent_type=np.repeat(np.asarray([p[1] for p in plist], dtype=np.int64), lens),
        frame=frame, x=np.ascontiguousarray(xy[:, 0]), y=np.ascontiguousarray(xy[:, 1]),
        fps=fps, scene=name,
    )
    return sc, offset


def build_scenario_columns(
    agent_id: IntArray, agent_type: IntArray, frame: IntArray, xy: FloatArray, *, fps: float,
    name: str,
) -> tuple[CrowdScenario, int]:
    """Like :func:`build_scenario` from columns already grouped by agent (frames increasing)."""
    if agent_id.size == 0:
        raise DatasetError(f"{name}: no tracks could be read")
    order = np.argsort(agent_id, kind="stable")
    if not (np.diff(order) == 1).all():
        agent_id, agent_type, frame, xy = agent_id[order], agent_type[order], frame[order], xy[order]
    same = np.diff(agent_id) == 0
    if not (np.diff(frame)[same] > 0).all():
        raise DatasetError(f"{name}: frames do not increase within a track")
    offset = int(frame.min())
    sc = CrowdScenario(
        agent_id=np.ascontiguousarray(agent_id, dtype=np.int64),
        agent_type=np.ascontiguousarray(agent_type, dtype=np.int64),
        frame=np.asarray(frame - offset, dtype=np.int64),
        x=np.ascontiguousarray(xy[:, 0]), y=np.ascontiguousarray(xy[:, 1]), fps=fps, scene=name,
    )
    return sc, offset


Loader = Callable[[Path], Recording]
