"""Grand Central Station (``gcs``): 12,684 per-pedestrian files -> one recording.

Each file holds repeating ``x y frame`` triplets (x = col, y = row of the
1920x1080 frame; 25 fps video frames annotated every 20 frames). Tracks are
split at gaps longer than 20 frames and at implausible jumps, then linearly
interpolated to every 25 fps frame. World coordinates follow OpenTraj:
``H.json`` applied to ``(row, col, 1)``, then x 0.8 -- approximate metres
(a hand-made homography from the concourse size, not a calibration).
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

import numpy as np

from crowdes._types import FloatArray, IntArray
from crowdes.datasets._common import (
    Recording,
    annotated_span,
    build_scenario_columns,
    densify_pieces,
    require,
)
from crowdes.datasets._ethucy import rowcol_to_colrow
from crowdes.datasets._maps import walkable_from_tracks
from crowdes.errors import DataFormatError
from crowdes.scene import Scene, apply_homography

__all__ = [
    "GCS_FPS",
    "GCS_FRAME",
    "GCS_MAX_GAP",
    "GCS_MAX_SPEED",
    "gcs_homography",
    "load_gcs",
    "read_gcs_file",
]

GCS_FPS = 25.0
GCS_FRAME = (1080, 1920)
#: Annotation step; a longer gap starts a new agent (as OpenTraj does).
GCS_MAX_GAP = 20
#: A step faster than this (approximate m/s) is a tracking jump: split there.
GCS_MAX_SPEED = 5.0
#: OpenTraj's scale applied after ``H.json``.
GCS_SCALE = 0.8
#: Walkable-map rule: dilation radius (px) around first-80 %-of-time positions.
GCS_MAP_RADIUS = 10


def read_gcs_file(path: Path) -> tuple[IntArray, FloatArray]:
    """One GCS annotation file -> (frames (K,), pixel (col, row) (K, 2))."""
    try:
        text = path.read_text(encoding="ascii")
    except UnicodeDecodeError as exc:
        raise DataFormatError(f"not ASCII text (byte {exc.start})", path=path) from None
    toks = text.split()
    try:
        vals = np.asarray(toks, dtype=np.float64)
    except ValueError:
        lines = text.splitlines()
        for ln, raw in enumerate(lines, start=1):
            for tok in raw.split():
                try:
                    float(tok)
                except ValueError:
                    raise DataFormatError("not a number", path=path, line=ln, value=tok) from None
        raise DataFormatError("unreadable numbers", path=path) from None
    if vals.size == 0 or vals.size % 3:
        raise DataFormatError(
            f"expected repeating 'x y frame' triplets, found {vals.size} numbers", path=path,
            line=len(text.splitlines()),
        )
    a = vals.reshape(-1, 3)
    bad = np.flatnonzero(~np.isfinite(a).all(axis=1) | (a[:, 2] != np.round(a[:, 2])) | (a[:, 2] < 0))
    if bad.size:
        i = int(bad[0])
        raise DataFormatError("frame must be a non-negative integer and x, y finite", path=path,
                              line=3 * i + 3, column="frame", value=a[i, 2])
    fr = a[:, 2].astype(np.int64)
    nonmono = np.flatnonzero(np.diff(fr) <= 0)
    if nonmono.size:
        i = int(nonmono[0]) + 1
        raise DataFormatError("frames must increase", path=path, line=3 * i + 3, column="frame",
                              value=fr[i])
    return fr, np.ascontiguousarray(a[:, :2])


@functools.lru_cache(maxsize=2)
def _read_all(folder: str) -> tuple[IntArray, IntArray, IntArray, FloatArray]:
    """All files -> (pid per file (F,), rows per file (F,), frames (R,), pixels (R, 2))."""
    base = Path(folder)
    files = sorted(base.glob("*.txt"))
    if not files:
        raise DataFormatError("no annotation files (*.txt) in the folder", path=base)
    pids = np.empty(len(files), dtype=np.int64)
    blobs = []
    counts = np.empty(len(files), dtype=np.int64)
    for i, f in enumerate(files):
        try:
            pids[i] = int(f.stem)
        except ValueError:
            raise DataFormatError("annotation file names must be numbers like 000001.txt",
                                  path=f) from None
        b = f.read_bytes()
        counts[i] = len(b.split())
        blobs.append(b)
    # one fast C parse of everything; on any inconsistency re-read file by file
    # for an error that names the file and line
    vals = np.fromstring(b" ".join(blobs).decode("ascii", "replace"), dtype=np.float64, sep=" ")
    ok = vals.size == counts.sum() and not (counts % 3).any() and (counts > 0).all()
    if ok:
        a = vals.reshape(-1, 3)
        fr = a[:, 2]
        rows = counts // 3
        first = np.zeros(fr.size, dtype=bool)
        first[np.cumsum(rows)[:-1]] = True
        first[0] = True
        dfr = np.diff(fr, prepend=-1.0)
        ok = bool(np.isfinite(a).all() and (fr == np.round(fr)).all() and (fr >= 0).all()
                  and ((dfr > 0) | first).all())
    if not ok:
        for f in files:
            read_gcs_file(f)
        raise DataFormatError("inconsistent annotation files", path=base)  # pragma: no cover
    return pids, rows, fr.astype(np.int64), np.ascontiguousarray(a[:, :2])


def gcs_homography(root: Path) -> FloatArray:
    """Scene homography (pixel (col, row) -> approximate metres) from ``gcs/H.json``."""
    p = require(root / "gcs" / "H.json", "gcs")
    try:
        h = np.asarray(json.loads(p.read_text(encoding="utf-8"))["homog"], dtype=np.float64)
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
        raise DataFormatError(f"expected {{\"homog\": 3x3}}: {exc}", path=p) from None
    if h.shape != (3, 3):
        raise DataFormatError(f"homog must be 3x3, got {h.shape}", path=p)
    out: FloatArray = np.diag([GCS_SCALE, GCS_SCALE, 1.0]) @ rowcol_to_colrow(h)
    return out


def load_gcs(name: str, root: Path) -> Recording:
    """The whole GCS recording (80 min at 25 fps; annotated over the first ~67 min, see
    :func:`~crowdes.datasets._common.annotated_span`)."""
    folder = require(root / "gcs" / "Annotation", "gcs")
    ref = root / "gcs" / "reference.jpg"
    h = gcs_homography(root)
    pids, rows, fr, px = _read_all(str(folder))
    world = apply_homography(h, px)
    file_start = np.concatenate([[0], np.cumsum(rows)[:-1]])
    first = np.zeros(fr.size, dtype=bool)
    first[file_start] = True
    dt = np.diff(fr, prepend=fr[0] - 1)
    step = np.linalg.norm(np.diff(world, axis=0, prepend=world[:1]), axis=1)
    speed = step / (np.maximum(dt, 1) / GCS_FPS)
    # a new piece starts at each file start, after a long gap, or after a jump
    new_piece = first | (dt > GCS_MAX_GAP) | (speed > GCS_MAX_SPEED)
    starts = np.flatnonzero(new_piece)
    ends = np.concatenate([starts[1:], [fr.size]])
    file_of_row = np.repeat(np.arange(pids.size), rows)
    # agent id = 1000 x file number + part index (files split at gaps / jumps)
    part = np.arange(starts.size) - np.searchsorted(starts, file_start[file_of_row[starts]])
    if part.max() >= 1000:
        raise DataFormatError("a track splits into more than 1000 parts", path=folder)
    if not (np.diff(pids) > 0).all():
        raise DataFormatError("annotation file numbers must be distinct", path=folder)
    ids = pids[file_of_row[starts]] * 1000 + part
    piece, dense_fr, dense_px = densify_pieces(fr, px, starts, ends)
    dense_world = apply_homography(h, dense_px)
    tracks, offset = build_scenario_columns(
        ids[piece], np.zeros(piece.size, dtype=np.int64), dense_fr, dense_world,
        fps=GCS_FPS, name=name,
    )
    length = tracks.n_frames
    # no published map: walkable = where people walked in the first 80 % of the annotated time
    # (the benchmark's training part; the annotation ends before the files do)
    a0, a1 = annotated_span(tracks.frame, fps=GCS_FPS)
    early = (tracks.frame >= a0) & (tracks.frame < a0 + int(0.8 * (a1 - a0)))
    sub = early & (tracks.frame % 5 == 0)
    px_all = apply_homography(np.asarray(np.linalg.inv(h), dtype=np.float64), tracks.xy[sub])
    mask = walkable_from_tracks(px_all, GCS_FRAME, radius=GCS_MAP_RADIUS)
    scene = Scene.from_walkable(mask, homography=h, fps=GCS_FPS, length=length, name=name)
    return Recording(
        name=name, dataset="gcs", scene=scene, tracks=tracks, native_fps=GCS_FPS,
        frame_offset=offset, sources=(str(folder), str(root / "gcs" / "H.json")),
        image_path=str(ref) if ref.exists() else None,
        map_source=f"derived: positions of the first 80 % of the annotated time (frames {a0}-{a1}), dilated {GCS_MAP_RADIUS} px, closed, holes filled",
        notes="approximate metres (OpenTraj H.json on (row, col) x 0.8, hand-made from the hall size); "
        f"tracks split at gaps > {GCS_MAX_GAP} frames or steps > {GCS_MAX_SPEED:g} m/s, interpolated to 25 fps",
    )
