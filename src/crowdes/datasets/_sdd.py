"""Stanford Drone Dataset: raw ``annotations.txt`` per video -> ``hyang_8`` etc.

Box centres in pixels of ``reference.jpg``, metres = pixels x the video's
``estimated_scales.yaml`` scale (SDD is near-nadir: no homography), 30 fps.
Rows with ``lost=1`` are dropped; a track is split where it is lost for more
than :data:`MAX_GAP_FRAMES` frames (shorter gaps are interpolated).
"""

from __future__ import annotations

import functools
import re
from pathlib import Path
from typing import Any

import numpy as np

from crowdes._types import FloatArray, IntArray
from crowdes.datasets._common import Recording, build_scenario, densify, read_gray, require
from crowdes.errors import DataFormatError, DatasetError
from crowdes.params import AgentType
from crowdes.scene import Scene, SemanticClass, read_image_size

__all__ = [
    "LUNA_SDD_CLASSES",
    "MAX_GAP_FRAMES",
    "SDD_FPS",
    "SDD_LABELS",
    "SDD_TEST",
    "YNET_CLASSES",
    "load_sdd",
    "read_sdd_annotations",
    "sdd_present",
    "sdd_videos",
]

SDD_FPS = 30.0

#: SDD label -> agent type.
SDD_LABELS: dict[str, AgentType] = {
    "Pedestrian": AgentType.PEDESTRIAN,
    "Biker": AgentType.RIDER,
    "Skater": AgentType.RIDER,
    "Cart": AgentType.VEHICLE,
    "Car": AgentType.VEHICLE,
    "Bus": AgentType.VEHICLE,
}

#: Longest lost stretch (frames) still interpolated; longer gaps split the track.
MAX_GAP_FRAMES = 10

#: The paper's 17 SDD test videos (TrajNet / Y-Net test split).
SDD_TEST: tuple[str, ...] = (
    "coupa_0", "coupa_1", "gates_2", "hyang_0", "hyang_1", "hyang_3", "hyang_8",
    "little_0", "little_1", "little_2", "little_3", "nexus_5", "nexus_6",
    "quad_0", "quad_1", "quad_2", "quad_3",
)

#: Y-Net semantic mask ids -> our classes, worked out from the data (docs/datasets.md):
#: 1 carries 76 % of pedestrian positions (pavement), 2 carries 85-89 % of carts
#: and buses (road), 3 covers the roofs (structure / building), 4 is green
#: ground (terrain), 5 is trees and hedges (NSP treats it as the obstacle class).
YNET_CLASSES: dict[int, SemanticClass] = {
    0: SemanticClass.BUILDING,
    1: SemanticClass.SIDEWALK,
    2: SemanticClass.ROAD,
    3: SemanticClass.BUILDING,
    4: SemanticClass.GRASS,
    5: SemanticClass.TREE,
}

#: Luna ``segmentation.jpg`` grey levels -> our classes: black = walkable
#: (sidewalk), grey = intermediate (walkable, used by a few pedestrians:
#: grass), white = not walkable (building).
LUNA_SDD_CLASSES = ((64, SemanticClass.SIDEWALK), (192, SemanticClass.GRASS),
                    (256, SemanticClass.BUILDING))

_NAME = re.compile(r"(?P<scene>[A-Za-z]+)_(?P<video>\d+)")


def _sdd_root(root: Path) -> Path:
    return root / "sdd"


def sdd_videos(root: Path) -> tuple[str, ...]:
    """All SDD video names of the dataset (folders with a ``reference.jpg``)."""
    base = _sdd_root(root) / "annotations"
    out = []
    for ref in base.glob("*/video*/reference.jpg"):
        out.append(f"{ref.parent.parent.name}_{ref.parent.name[5:]}")
    return tuple(sorted(out, key=_sort_key))


def sdd_present(root: Path) -> list[str]:
    """SDD videos with raw annotations present."""
    base = _sdd_root(root) / "annotations"
    out = [f"{p.parent.parent.name}_{p.parent.name[5:]}" for p in base.glob("*/video*/annotations.txt")]
    return sorted(out, key=_sort_key)


def _sort_key(name: str) -> tuple[str, int]:
    m = _NAME.fullmatch(name)
    return (m["scene"], int(m["video"])) if m else (name, 0)


@functools.lru_cache(maxsize=32)
def _read_cached(path: str) -> tuple[IntArray, IntArray, FloatArray, IntArray, IntArray]:
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise DataFormatError(f"not UTF-8 text (byte {exc.start})", path=p) from None
    tid: list[int] = []
    frame: list[int] = []
    cx: list[float] = []
    cy: list[float] = []
    lost: list[int] = []
    label: list[int] = []
    codes = {name: int(t) for name, t in SDD_LABELS.items()}
    names = ("track_id", "xmin", "ymin", "xmax", "ymax", "frame", "lost", "occluded", "generated")
    for ln, raw in enumerate(text.splitlines(), start=1):
        f = raw.split()
        if not f:
            continue
        if len(f) != 10:
            raise DataFormatError(
                "expected 10 fields 'track_id xmin ymin xmax ymax frame lost occluded generated \"label\"'",
                path=p, line=ln, value=raw.strip()[:80],
            )
        try:
            v = [int(x) for x in f[:9]]
        except ValueError:
            j = next(i for i, x in enumerate(f[:9]) if not x.lstrip("-").isdigit())
            raise DataFormatError("not an integer", path=p, line=ln, column=names[j], value=f[j]) from None
        lab = f[9].strip('"')
        if lab not in codes:
            raise DataFormatError(
                f"unknown label (expected one of {', '.join(SDD_LABELS)})",
                path=p, line=ln, column="label", value=f[9],
            )
        if v[5] < 0:
            raise DataFormatError("frame must be >= 0", path=p, line=ln, column="frame", value=f[5])
        tid.append(v[0])
        frame.append(v[5])
        cx.append((v[1] + v[3]) / 2.0)
        cy.append((v[2] + v[4]) / 2.0)
        lost.append(v[6])
        label.append(codes[lab])
    if not tid:
        raise DataFormatError("file holds no annotation rows", path=p)
    arrs = (
        np.asarray(tid, dtype=np.int64), np.asarray(frame, dtype=np.int64),
        np.stack([np.asarray(cx), np.asarray(cy)], axis=1),
        np.asarray(lost, dtype=np.int64), np.asarray(label, dtype=np.int64),
    )
    for a in arrs:
        a.setflags(write=False)
    return arrs


def read_sdd_annotations(path: Path) -> tuple[IntArray, IntArray, FloatArray, IntArray, IntArray]:
    """Raw SDD ``annotations.txt`` -> (track_id, frame, box centre (col, row) px, lost, agent type)."""
    return _read_cached(str(path))


@functools.lru_cache(maxsize=4)
def _scales(path: str) -> dict[str, Any]:
    import yaml

    p = Path(path)
    try:
        data = yaml.safe_load(p.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        raise DataFormatError(f"invalid YAML: {exc}", path=p,
                              line=None if mark is None else mark.line + 1) from None
    if not isinstance(data, dict):
        raise DataFormatError("expected a mapping scene -> video -> {scale, certainty}", path=p)
    return data


def sdd_scale(root: Path, scene: str, video: str) -> tuple[float, float]:
    """(metres per pixel, certainty) of one video from ``estimated_scales.yaml``."""
    p = require(_sdd_root(root) / "estimated_scales.yaml", "sdd")
    data = _scales(str(p))
    try:
        entry = data[scene][f"video{video}"]
        s, c = float(entry["scale"]), float(entry.get("certainty", 1.0))
    except (KeyError, TypeError, ValueError):
        raise DataFormatError(
            f"no usable 'scale' for {scene}/video{video}", path=p, column=f"{scene}.video{video}"
        ) from None
    if not (np.isfinite(s) and s > 0):
        raise DataFormatError("scale must be a positive number", path=p,
                              column=f"{scene}.video{video}.scale", value=s)
    return s, c


def sdd_semantic(root: Path, scene: str, video: str, shape: tuple[int, int]) -> tuple[np.ndarray[Any, np.dtype[np.uint8]], bool, str]:
    """(semantic map, semantics_known, source) of an SDD video: Y-Net mask, else Luna map."""
    base = _sdd_root(root)
    for split in ("train_masks", "test_masks"):
        p = base / "ynet_masks" / split / f"{scene}_{video}_mask.png"
        if p.exists():
            ids = read_gray(p)
            if ids.shape != shape:
                raise DatasetError(f"Y-Net mask {p} has shape {ids.shape}, reference.jpg {shape}")
            lut = np.full(256, int(SemanticClass.BUILDING), dtype=np.uint8)
            for k, c in YNET_CLASSES.items():
                lut[k] = int(c)
            return lut[ids], True, f"{p.relative_to(root)} (Y-Net classes)"
    p = base / "annotations" / scene / f"video{video}" / "segmentation.jpg"
    if p.exists():
        g = read_gray(p)
        if g.shape[0] == shape[0] + 1 and g.shape[1] == shape[1]:
            g = g[: shape[0]]  # six Luna maps are 1 px taller than their frame: drop the last row
        if g.shape != shape:
            raise DatasetError(f"Luna map {p} has shape {g.shape}, reference.jpg {shape}")
        sem = np.empty(shape, dtype=np.uint8)
        lo = 0
        for hi, c in LUNA_SDD_CLASSES:
            sem[(g >= lo) & (g < hi)] = int(c)
            lo = hi
        return sem, False, f"{p.relative_to(root)} (Luna: black walkable, grey intermediate)"
    sem = np.full(shape, int(SemanticClass.SIDEWALK), dtype=np.uint8)
    return sem, False, "none (whole frame walkable)"


def load_sdd(name: str, root: Path) -> Recording:
    """One SDD video (``<scene>_<n>``) from its raw annotations."""
    m = _NAME.fullmatch(name)
    if m is None:
        raise DatasetError(f"SDD names look like 'hyang_8', got {name!r}")
    scene, video = m["scene"], m["video"]
    folder = _sdd_root(root) / "annotations" / scene / f"video{video}"
    ann = require(folder / "annotations.txt", "sdd")
    ref = require(folder / "reference.jpg", "sdd")
    scale, certainty = sdd_scale(root, scene, video)
    tid, frame, centre, lost, atype = read_sdd_annotations(ann)
    keep = lost == 0
    tid, frame, centre, atype = tid[keep], frame[keep], centre[keep], atype[keep]
    order = np.lexsort((frame, tid))
    tid, frame, centre, atype = tid[order], frame[order], centre[order], atype[order]
    dup = np.flatnonzero((np.diff(tid) == 0) & (np.diff(frame) == 0))
    if dup.size:
        raise DataFormatError(
            f"track {tid[dup[0]]} has two rows for frame {frame[dup[0]]}", path=ann,
            column="frame", value=int(frame[dup[0]]),
        )
    pieces: list[tuple[int, int, IntArray, FloatArray]] = []
    cut = np.flatnonzero(np.diff(tid)) + 1
    for a, b in zip([0, *cut.tolist()], [*cut.tolist(), tid.size], strict=True):
        parts = densify(frame[a:b].astype(np.float64), centre[a:b] * scale, max_gap=MAX_GAP_FRAMES)
        for k, (fr, xy) in enumerate(parts):
            # a split track keeps its id for the first part; later parts get
            # id + 100000 * k, so ids stay unique and traceable to the file
            pieces.append((int(tid[a]) + 100000 * k, int(atype[a]), fr, xy))
    tracks, offset = build_scenario(pieces, fps=SDD_FPS, name=name)
    h, w = read_image_size(ref)
    sem, known, src = sdd_semantic(root, scene, video, (h, w))
    sc = Scene.from_semantic(sem, meters_per_pixel=scale, fps=SDD_FPS, length=tracks.n_frames, name=name)
    if not known:
        sc = sc.replace(semantics_known=False)
    note = f"metres = pixels x {scale:g} (estimated_scales.yaml, certainty {certainty:g})"
    return Recording(
        name=name, dataset="sdd", scene=sc, tracks=tracks, native_fps=SDD_FPS, frame_offset=offset,
        sources=(str(ann), str(_sdd_root(root) / "estimated_scales.yaml")), image_path=str(ref),
        map_source=src, notes=note,
    )
