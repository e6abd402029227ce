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
from pydantic import BaseModel, ConfigDict, Field

from crowdes._types import FloatArray, IntArray
from crowdes.errors import DataFormatError, DatasetError
from crowdes.scenario import CrowdScenario
from crowdes.scene import Scene

__all__ = [
    "DOWNLOAD",
    "Recording",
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


@functools.lru_cache(maxsize=64)
def _read_image_cached(path: str, mode: str) -> np.ndarray[Any, np.dtype[np.uint8]]:
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            arr = np.asarray(im.convert(mode), dtype=np.uint8)
    except FileNotFoundError:
        raise DatasetError(f"missing image {path}") from None
    except (OSError, UnidentifiedImageError) as exc:
        raise DataFormatError(f"cannot read image: {exc}", path=path) from None
    arr = np.array(arr)
    arr.setflags(write=False)
    return arr


def read_rgb(path: Path) -> np.ndarray[Any, np.dtype[np.uint8]]:
    """(H, W, 3) uint8 image (read-only, cached per process)."""
    return _read_image_cached(str(path), "RGB")


def read_gray(path: Path) -> np.ndarray[Any, np.dtype[np.uint8]]:
    """(H, W) uint8 grayscale image (read-only, cached per process)."""
    return _read_image_cached(str(path), "L")


class Recording(BaseModel):
    """One real recording: its scene (maps + calibration) and its tracks.

    Attributes:
        name: Recording name (``seq_eth``, ``crowds_zara01``, ``hyang_8``, ``gcs``...).
        dataset: Dataset family (``eth_ucy``, ``sdd``, ``gcs``, ``edinburgh``).
        scene: :class:`~crowdes.scene.Scene` with semantic and walkable maps;
            ``scene.fps`` = ``native_fps``; ``scene.length`` = frames.
        tracks: :class:`~crowdes.scenario.CrowdScenario` in world metres at
            ``native_fps``; frame 0 is the first annotated frame.
        native_fps: Frame rate of ``tracks`` (frames per second).
        frame_offset: Raw frame number (of the source files) of frame 0,
            in native frames.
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

        Tracks crossing a boundary are cut there. Used for the GCS / EDIN time splits.
        """
        fps = self.tracks.fps
        f0 = math.ceil(start_s * fps - 1e-9)
        f1 = math.ceil(stop_s * fps - 1e-9)
        part = self.tracks.slice_frames(f0, f1)
        shifted = CrowdScenario.from_arrays(
            part.agent_id, part.frame - f0, part.x, part.y, agent_type=part.agent_type,
            fps=fps, scene=name or self.name,
        ) if part.n_rows else part
        n = max(f1 - f0, 0)
        if self.scene.length is not None:
            n = max(min(f1, self.scene.length) - f0, 0)
        scene = self.scene.replace(length=n, name=name or self.name)
        step = self.native_fps / fps
        return self.model_copy(update={
            "name": name or self.name, "tracks": shifted, "scene": scene,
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

    Returns the scenario and the frame offset that was subtracted.
    """
    ids, types, frs, xs, ys = [], [], [], [], []
    for aid, atype, fr, xy in pieces:
        ids.append(np.full(fr.size, aid, dtype=np.int64))
        types.append(np.full(fr.size, atype, dtype=np.int64))
        frs.append(fr)
        xs.append(xy[:, 0])
        ys.append(xy[:, 1])
    if not ids:
        raise DatasetError(f"{name}: no tracks could be read")
    frame = np.concatenate(frs)
    offset = int(frame.min())
    sc = CrowdScenario.from_arrays(
        np.concatenate(ids), frame - offset, np.concatenate(xs), np.concatenate(ys),
        agent_type=np.concatenate(types), fps=fps, scene=name,
    )
    return sc, offset


Loader = Callable[[Path], Recording]
