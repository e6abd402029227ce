"""Edinburgh Informatics Forum: ``tracks.<day>.txt`` -> ``edin_<day>``.

Each ``TRACK.R<k>=[[x y t];...];`` line is one target: blob centre in pixels
of the 640x480 overhead frame, ``t`` the capture-frame index (about 9 per
second, with dropped and repeated frames). Times are ``t / 9`` s; samples
that share a ``t`` are averaged; tracks are split where no sample was taken
for more than :data:`EDIN_MAX_GAP_S`; positions are linearly resampled to a
uniform 10 fps. Metres = pixels x 0.0247 (the dataset README's 24.7 mm/px).
"""

from __future__ import annotations

import functools
import itertools
import math
import re
from pathlib import Path

import numpy as np

from crowdes._types import FloatArray, IntArray
from crowdes.datasets._common import Recording, build_scenario, require
from crowdes.datasets._maps import walkable_from_tracks
from crowdes.errors import DataFormatError
from crowdes.scene import Scene

__all__ = [
    "EDIN_CAPTURE_FPS",
    "EDIN_FPS",
    "EDIN_FRAME",
    "EDIN_MAX_GAP_S",
    "EDIN_MPP",
    "edin_days",
    "edin_shared_map",
    "load_edinburgh",
    "read_edinburgh_tracks",
    "resample_track",
]

EDIN_CAPTURE_FPS = 9.0
EDIN_FPS = 10.0
EDIN_MPP = 0.0247
EDIN_FRAME = (480, 640)
EDIN_MAX_GAP_S = 2.0
EDIN_MAP_RADIUS = 8

_TRACK = re.compile(r"\s*TRACK\.R(\d+)\s*=\s*\[(.*)\]\s*;?\s*$")
_PROPS = re.compile(r"\s*Properties\.R(\d+)\s*=\s*\[.*\]\s*;?\s*$")


def edin_days(root: Path) -> list[str]:
    """``edin_<day>`` for each ``edinburgh/annotations/tracks.<day>.txt`` present."""
    base = root / "edinburgh" / "annotations"
    return sorted(f"edin_{p.name[len('tracks.'):-len('.txt')]}" for p in base.glob("tracks.*.txt"))


@functools.lru_cache(maxsize=8)
def _read_cached(path: str) -> tuple[tuple[int, FloatArray], ...]:
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise DataFormatError(f"not UTF-8 text (byte {exc.start})", path=p) from None
    out = []
    for ln, raw in enumerate(text.splitlines(), start=1):
        s = raw.strip()
        if not s or s.startswith("%") or _PROPS.match(s):
            continue
        m = _TRACK.match(s)
        if m is None:
            raise DataFormatError(
                "expected 'TRACK.R<k>=[[x y t];...];', 'Properties.R<k>=[...];' or a % comment",
                path=p, line=ln, value=s[:60],
            )
        body = m.group(2).strip()
        if not (body.startswith("[") and body.endswith("]")):
            raise DataFormatError("track points must be written [[x y t];[x y t];...]",
                                  path=p, line=ln, value=body[:40])
        pts = body[1:-1].split("];[")
        arr = np.empty((len(pts), 3), dtype=np.float64)
        for i, q in enumerate(pts):
            f = q.split()
            try:
                if len(f) != 3:
                    raise ValueError
                arr[i] = (float(f[0]), float(f[1]), float(f[2]))
            except ValueError:
                raise DataFormatError(
                    f"point {i + 1} of TRACK.R{m.group(1)} must be 'x y t'", path=p, line=ln,
                    column=f"TRACK.R{m.group(1)}[{i + 1}]", value=q.strip()[:40],
                ) from None
        if not np.isfinite(arr).all():
            raise DataFormatError("NaN or infinite value", path=p, line=ln, column=f"TRACK.R{m.group(1)}")
        dt = np.diff(arr[:, 2])
        if (dt < 0).any():
            i = int(np.flatnonzero(dt < 0)[0]) + 1
            raise DataFormatError(
                "time stamps must not decrease within a track", path=p, line=ln,
                column=f"TRACK.R{m.group(1)}[{i + 1}]", value=arr[i, 2],
            )
        arr.setflags(write=False)
        out.append((int(m.group(1)), arr))
    if not out:
        raise DataFormatError("no TRACK.R<k>= lines found", path=p)
    return tuple(out)


def read_edinburgh_tracks(path: Path) -> tuple[tuple[int, FloatArray], ...]:
    """``tracks.<day>.txt`` -> per track (k, (K, 3) array of pixel x, pixel y, capture index t)."""
    return _read_cached(str(path))


def resample_track(
    times: FloatArray, xy: FloatArray, *, fps: float, t0: float, max_gap: float
) -> list[tuple[IntArray, FloatArray]]:
    """Irregular samples -> uniform frames ``k`` at times ``t0 + k / fps``.

    Samples with equal times are averaged; the track is split where two
    samples are more than ``max_gap`` seconds apart.

    >>> f, p = resample_track(np.array([0.0, 0.1, 0.1, 0.4]), np.array([[0., 0], [1, 0], [3, 0], [4, 0]]),
    ...                       fps=5, t0=0.0, max_gap=1.0)[0]
    >>> f.tolist(), p[:, 0].round(6).tolist()
    ([0, 1, 2], [0.0, 2.666667, 4.0])
    """
    uniq, inv = np.unique(times, return_inverse=True)
    cnt = np.bincount(inv).astype(np.float64)
    pts = np.stack([np.bincount(inv, weights=xy[:, 0]) / cnt, np.bincount(inv, weights=xy[:, 1]) / cnt], axis=1)
    cuts = [0, *(np.flatnonzero(np.diff(uniq) > max_gap) + 1).tolist(), uniq.size]
    out = []
    for a, b in itertools.pairwise(cuts):
        t = uniq[a:b]
        lo = math.ceil((t[0] - t0) * fps - 1e-9)
        hi = math.floor((t[-1] - t0) * fps + 1e-9)
        if hi < lo:
            continue
        k = np.arange(lo, hi + 1, dtype=np.int64)
        tk = t0 + k / fps
        out.append((k, np.stack([np.interp(tk, t, pts[a:b, 0]), np.interp(tk, t, pts[a:b, 1])], axis=1)))
    return out


def load_edinburgh(name: str, root: Path) -> Recording:
    """One Edinburgh day ``edin_<day>``, resampled to 10 fps."""
    day = name[len("edin_"):]
    path = require(root / "edinburgh" / "annotations" / f"tracks.{day}.txt", "edinburgh")
    tracks_raw = read_edinburgh_tracks(path)
    t0 = min(float(a[0, 2]) for _, a in tracks_raw) / EDIN_CAPTURE_FPS
    pieces: list[tuple[int, int, IntArray, FloatArray]] = []
    for k, a in tracks_raw:
        parts = resample_track(a[:, 2] / EDIN_CAPTURE_FPS, a[:, :2], fps=EDIN_FPS, t0=t0,
                               max_gap=EDIN_MAX_GAP_S)
        for j, (fr, px) in enumerate(parts):
            # agent id = 1000 x track number + part index
            pieces.append((k * 1000 + j, 0, fr, px * EDIN_MPP))
    tracks, offset = build_scenario(pieces, fps=EDIN_FPS, name=name)
    length = tracks.n_frames
    early = tracks.frame < int(0.8 * length)
    mask = walkable_from_tracks(tracks.xy[early] / EDIN_MPP, EDIN_FRAME, radius=EDIN_MAP_RADIUS)
    scene = Scene.from_walkable(mask, meters_per_pixel=EDIN_MPP, fps=EDIN_FPS, length=length, name=name)
    img = root / "edinburgh" / "images" / "2.jpg"
    return Recording(
        name=name, dataset="edinburgh", scene=scene, tracks=tracks, native_fps=EDIN_FPS,
        frame_offset=round(t0 * EDIN_FPS) + offset,
        sources=(str(path),), image_path=str(img) if img.exists() else None,
        map_source=f"derived: positions of the first 80 % of time, dilated {EDIN_MAP_RADIUS} px, closed, small holes filled",
        notes="metres = pixels x 0.0247; capture index / 9 = seconds, resampled to a uniform 10 fps "
        "(frame_offset: 10 fps frames since capture index 0)",
    )


def edin_shared_map(train: tuple[Recording, ...], recordings: tuple[Recording, ...]) -> tuple[Recording, ...]:
    """``recordings`` with one walkable map made from every position of the ``train`` days.

    The benchmark protocol (docs/benchmarks.md): a test day's map must not come
    from its own tracks, so with several days every day (train and test) gets
    the map of the training days (the same overhead camera), built with
    :func:`walkable_from_tracks` as a single day's map is.

    Args:
        train: The training days (their tracks make the map).
        recordings: The days to give that map (names, lengths and tracks kept).
    """
    px = np.concatenate([r.tracks.xy for r in train]) / EDIN_MPP
    mask = walkable_from_tracks(px, EDIN_FRAME, radius=EDIN_MAP_RADIUS)
    names = ", ".join(r.name for r in train)
    out = []
    for r in recordings:
        scene = Scene.from_walkable(mask, meters_per_pixel=EDIN_MPP, fps=r.scene.fps, length=r.scene.length,
                                    name=r.name)
        out.append(r.model_copy(update={
            "scene": scene,
            "map_source": f"derived: positions of the training days ({names}), dilated {EDIN_MAP_RADIUS} px, "
            "closed, small holes filled",
        }))
    return tuple(out)
