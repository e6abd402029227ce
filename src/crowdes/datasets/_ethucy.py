"""ETH (BIWI ``obsmat.txt``) and UCY (``annotation.vsp`` splines) readers.

World frames: ETH recordings keep the world frame of their ``obsmat.txt`` /
``H.txt``; UCY recordings use the calibrated homographies (zara ``H.txt``,
students ``H-old.txt``), which take pixel ``(row, col, 1)``. The scene's
homography maps ``(col, row, 1)``, so the raw matrix is composed with a swap
once, here (:func:`rowcol_to_colrow`).
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

from crowdes._types import FloatArray, IntArray
from crowdes.datasets._common import (
    Recording,
    build_scenario,
    densify,
    parse_float_rows,
    require,
)
from crowdes.datasets._maps import ethucy_scene
from crowdes.errors import DataFormatError
from crowdes.scene import apply_homography

__all__ = [
    "ETH_RECORDINGS",
    "ETH_UCY",
    "UCY_FRAME",
    "UCY_RECORDINGS",
    "UCY_ROW_SHIFT",
    "load_eth",
    "load_ucy",
    "read_homography_txt",
    "read_obsmat",
    "read_vsp",
    "rowcol_to_colrow",
]

#: ETH recordings: name -> (folder under eth_ucy/ETH, annotation step in frames, native fps)
ETH_RECORDINGS: dict[str, tuple[str, int, float]] = {
    "seq_eth": ("seq_eth", 6, 15.0),
    "seq_hotel": ("seq_hotel", 10, 25.0),
}

#: UCY recordings: name -> (vsp folder under eth_ucy/UCY, homography file, reference frame)
UCY_RECORDINGS: dict[str, tuple[str, str, str]] = {
    "crowds_zara01": ("zara01", "zara01/H.txt", "zara01/reference.png"),
    "crowds_zara02": ("zara02", "zara02/H.txt", "zara02/reference.png"),
    "crowds_zara03": ("zara03", "zara03/H.txt", "zara01/reference.png"),
    "students001": ("students01", "students03/H-old.txt", "students03/reference.png"),
    "students003": ("students03", "students03/H-old.txt", "students03/reference.png"),
    "uni_examples": ("uni_examples", "students03/H-old.txt", "students03/reference.png"),
}

#: All ETH/UCY recordings, in benchmark order.
ETH_UCY: tuple[str, ...] = (
    "seq_eth", "seq_hotel", "crowds_zara01", "crowds_zara02", "crowds_zara03",
    "students001", "students003", "uni_examples",
)

#: Vertical correction (pixel rows, added to ``row = H/2 - y``) of the vsp tracks
#: of the zara02/zara03 videos. Their splines sit ~50 rows above the ground
#: the people walk on (tracks cross the shop windows and the parked car); the
#: ETH group's zara02 ``obsmat.txt`` equals ``H.txt`` applied at exactly
#: ``row + 50`` (its x offset is 50 x H[0, 0] = 1.29783 m), and both the NSP and
#: the Luna maps fit best at +45..+51 rows. See docs/datasets.md.
UCY_ROW_SHIFT: dict[str, float] = {"crowds_zara02": 50.0, "crowds_zara03": 50.0}

#: (height, width) of the UCY video frame (the vsp origin is its centre).
UCY_FRAME = (576, 720)
UCY_FPS = 25.0

_SWAP = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def rowcol_to_colrow(h_rowcol: FloatArray) -> FloatArray:
    """A homography taking ``(row, col, 1)`` -> the same map taking ``(col, row, 1)``.

    >>> h = np.array([[0.0, 2.0, 0.0], [3.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    >>> rowcol_to_colrow(h)  # world x = 2 col, y = 3 row
    array([[2., 0., 0.],
           [0., 3., 0.],
           [0., 0., 1.]])
    """
    out: FloatArray = np.asarray(h_rowcol, dtype=np.float64) @ _SWAP
    return out


def read_homography_txt(path: Path) -> FloatArray:
    """A 3x3 whitespace-separated matrix (as stored; no convention applied)."""
    m = parse_float_rows(path, ncols=3)
    if m.shape != (3, 3):
        raise DataFormatError(f"expected a 3x3 matrix, found {m.shape[0]} rows", path=path)
    if abs(np.linalg.det(m)) < 1e-300:
        raise DataFormatError("homography is singular", path=path)
    return m


_OBSMAT_COLS = ("frame", "ped_id", "pos_x", "pos_z", "pos_y", "v_x", "v_z", "v_y")


@functools.lru_cache(maxsize=16)
def _read_obsmat_cached(path: str) -> tuple[IntArray, IntArray, FloatArray]:
    p = Path(path)
    a = parse_float_rows(p, ncols=8, names=_OBSMAT_COLS)
    for j, name in ((0, "frame"), (1, "ped_id")):
        nonint = np.flatnonzero(a[:, j] != np.round(a[:, j]))
        if nonint.size:
            i = int(nonint[0])
            raise DataFormatError(
                f"{name} must be an integer", path=p, line=_line_of(p, i), column=name,
                value=a[i, j],
            )
    neg = np.flatnonzero(a[:, 0] < 0)
    if neg.size:
        i = int(neg[0])
        raise DataFormatError("frame must be >= 0", path=p, line=_line_of(p, i), column="frame",
                              value=a[i, 0])
    fr = a[:, 0].astype(np.int64)
    ids = a[:, 1].astype(np.int64)
    xy = np.ascontiguousarray(a[:, [2, 4]])
    for arr in (fr, ids, xy):
        arr.setflags(write=False)
    return fr, ids, xy


def _line_of(path: Path, row: int) -> int:
    """1-based file line of the ``row``-th non-blank line."""
    k = -1
    with path.open(encoding="utf-8") as fh:
        for ln, raw in enumerate(fh, start=1):
            if raw.strip():
                k += 1
                if k == row:
                    return ln
    return row + 1


def read_obsmat(path: Path) -> tuple[IntArray, IntArray, FloatArray]:
    """ETH ``obsmat.txt`` -> (frame (R,), ped_id (R,), world (pos_x, pos_y) (R, 2) metres)."""
    return _read_obsmat_cached(str(path))


@functools.lru_cache(maxsize=16)
def _read_vsp_cached(path: str, height: int, width: int) -> tuple[tuple[FloatArray, FloatArray], ...]:
    p = Path(path)
    try:
        lines = p.read_text(encoding="utf-8").splitlines()
    except UnicodeDecodeError as exc:
        raise DataFormatError(f"not UTF-8 text (byte {exc.start})", path=p) from None

    def head_int(i: int, what: str) -> int:
        if i >= len(lines):
            raise DataFormatError(f"file ends early: expected '{what}'", path=p, line=i + 1)
        tok = lines[i].split()
        try:
            v = int(tok[0]) if tok else -1
        except ValueError:
            v = -1
        if v < 0:
            raise DataFormatError(
                f"expected '<integer> - {what}'", path=p, line=i + 1, value=lines[i].strip()[:60]
            )
        return v

    n = head_int(0, "the number of splines")
    i = 1
    out = []
    for s in range(n):
        k = head_int(i, f"Num of control points (spline {s + 1} of {n})")
        i += 1
        pts = np.empty((k, 3), dtype=np.float64)
        for j in range(k):
            if i >= len(lines):
                raise DataFormatError(
                    f"file ends inside spline {s + 1}: expected {k} control points",
                    path=p, line=i + 1,
                )
            tok = lines[i].split()
            try:
                if len(tok) < 4:
                    raise ValueError
                x, y, f = float(tok[0]), float(tok[1]), float(tok[2])
                if not (np.isfinite(x) and np.isfinite(y) and np.isfinite(f)):
                    raise ValueError
            except ValueError:
                raise DataFormatError(
                    "expected a control point 'x y frame gaze - (2D point, m_id)'",
                    path=p, line=i + 1, value=lines[i].strip()[:60],
                ) from None
            if j and f <= pts[j - 1, 2]:
                raise DataFormatError(
                    f"control point frames must increase within a spline (previous {pts[j - 1, 2]:g})",
                    path=p, line=i + 1, column="frame", value=tok[2],
                )
            pts[j] = (x, y, f)
            i += 1
        frames = pts[:, 2].copy()
        # vsp pixels: origin at the image centre, y up -> (col, row), origin top-left
        colrow = np.stack([pts[:, 0] + width / 2.0, height / 2.0 - pts[:, 1]], axis=1)
        frames.setflags(write=False)
        colrow.setflags(write=False)
        out.append((frames, colrow))
    return tuple(out)


def read_vsp(
    path: Path, *, height: int = UCY_FRAME[0], width: int = UCY_FRAME[1]
) -> tuple[tuple[FloatArray, FloatArray], ...]:
    """UCY ``annotation.vsp`` -> per spline (frames (K,), pixel (col, row) (K, 2)).

    Anything after the splines (students03's obstacle lists) is ignored.
    """
    return _read_vsp_cached(str(path), height, width)


def load_eth(name: str, root: Path) -> Recording:
    """``seq_eth`` / ``seq_hotel`` from raw ``obsmat.txt`` + ``H.txt``, densified to native fps."""
    folder, step, fps = ETH_RECORDINGS[name]
    base = root / "eth_ucy" / "ETH" / folder
    obs = require(base / "obsmat.txt", "eth")
    hfile = require(base / "H.txt", "eth")
    ref = require(base / "reference.png", "eth")
    frame, ids, xy = read_obsmat(obs)
    h = rowcol_to_colrow(read_homography_txt(hfile))
    pieces: list[tuple[int, int, IntArray, FloatArray]] = []
    order = np.lexsort((frame, ids))
    frame, ids, xy = frame[order], ids[order], xy[order]
    cut = np.flatnonzero(np.diff(ids)) + 1
    for a, b in zip([0, *cut.tolist()], [*cut.tolist(), ids.size], strict=True):
        f = frame[a:b].astype(np.float64)
        dup = np.flatnonzero(np.diff(f) == 0)
        if dup.size:
            raise DataFormatError(
                f"ped_id {ids[a]} has two rows for frame {int(f[dup[0]])}",
                path=obs, column="frame", value=int(f[dup[0]]),
            )
        # rows are one annotation step apart; a longer gap would be a lost track
        for fr, p in densify(f, xy[a:b], max_gap=2 * step):
            pieces.append((int(ids[a]), 0, fr, p))
    tracks, offset = build_scenario(pieces, fps=fps, name=name)
    scene, map_src = ethucy_scene(name, root, homography=h, fps=fps, length=tracks.n_frames)
    return Recording(
        name=name, dataset="eth_ucy", scene=scene, tracks=tracks, native_fps=fps,
        frame_offset=offset, sources=(str(obs), str(hfile)), image_path=str(ref),
        map_source=map_src,
        notes=f"raw EWAP obsmat (one row per {step} frames = 0.4 s), linearly densified to {fps:g} fps",
    )


def ucy_pixel_tracks(name: str, root: Path) -> tuple[Path, list[tuple[int, IntArray, FloatArray]]]:
    """UCY splines of ``name`` densified to every 25 fps frame, pixel (col, row).

    Returns the vsp path and ``(agent_id, frames, colrow)`` per spline;
    agent ids are the 0-based spline indices (the CrowdES authors' convention;
    the ETH-group obsmat files number them from 1).
    The :data:`UCY_ROW_SHIFT` correction is applied.
    """
    folder = UCY_RECORDINGS[name][0]
    vsp = require(root / "eth_ucy" / "UCY" / folder / "annotation.vsp", "ucy")
    shift = np.array([0.0, UCY_ROW_SHIFT.get(name, 0.0)])
    out = []
    for k, (frames, colrow) in enumerate(read_vsp(vsp)):
        for fr, p in densify(frames, colrow + shift):
            out.append((k, fr, p))
    return vsp, out


def load_ucy(name: str, root: Path) -> Recording:
    """A UCY recording from its vsp splines and the calibrated homography, at 25 fps."""
    _, hname, refname = UCY_RECORDINGS[name]
    ucy = root / "eth_ucy" / "UCY"
    hfile = require(ucy / hname, "ucy")
    h = rowcol_to_colrow(read_homography_txt(hfile))
    vsp, px = ucy_pixel_tracks(name, root)
    pieces = [(aid, 0, fr, apply_homography(h, p)) for aid, fr, p in px]
    tracks, offset = build_scenario(pieces, fps=UCY_FPS, name=name)
    scene, map_src = ethucy_scene(name, root, homography=h, fps=UCY_FPS, length=tracks.n_frames)
    ref = ucy / refname
    return Recording(
        name=name, dataset="eth_ucy", scene=scene, tracks=tracks, native_fps=UCY_FPS,
        frame_offset=offset, sources=(str(vsp), str(hfile)),
        image_path=str(ref) if ref.exists() else None, map_source=map_src,
        notes="UCY vsp splines, linearly interpolated to every 25 fps frame; calibrated homography"
        + (f"; vsp rows shifted by +{UCY_ROW_SHIFT[name]:g} px" if name in UCY_ROW_SHIFT else ""),
    )


