"""Mask -> polygons -> triangles (private helpers of :class:`NavMesh`)."""

from __future__ import annotations

from typing import Any

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

from crowdes.errors import NavMeshError
from crowdes.navmesh import _kernels as K

__all__: list[str] = []


def check_mask(mask: Any) -> np.ndarray:
    """Validate a walkable mask: 2-D, boolean, non-empty, something walkable."""
    if not isinstance(mask, np.ndarray):
        raise NavMeshError(f"mask must be a numpy array of dtype bool, got {type(mask).__name__}")
    if mask.ndim != 2:
        raise NavMeshError(f"mask must be 2-D (H, W), got shape {mask.shape}")
    if mask.size == 0:
        raise NavMeshError(f"mask is empty (shape {mask.shape})")
    if mask.dtype != np.bool_:
        raise NavMeshError(
            f"mask must have dtype bool (True = walkable), got {mask.dtype}; "
            "convert explicitly, e.g. mask == 1"
        )
    if not mask.any():
        raise NavMeshError(f"mask has no walkable pixel (shape {mask.shape}, all False)")
    return mask


def check_homography(homography: Any) -> np.ndarray:
    """Validate a 3x3 pixel -> world homography (finite, invertible, well conditioned)."""
    try:
        h = np.asarray(homography, dtype=np.float64)
    except (TypeError, ValueError):
        raise NavMeshError(f"homography must be a 3x3 array of numbers, got {homography!r}") from None
    if h.shape != (3, 3):
        raise NavMeshError(f"homography must be 3x3, got shape {h.shape}")
    if not np.all(np.isfinite(h)):
        raise NavMeshError(f"homography contains NaN or inf: {h.tolist()}")
    det = float(np.linalg.det(h))
    if not np.isfinite(det) or abs(det) < 1e-300 or np.linalg.cond(h) > 1e12:
        raise NavMeshError(f"homography is singular (det={det:.3g}): {h.tolist()}")
    return h


def mask_geometry(mask: np.ndarray, tolerance_px: float) -> BaseGeometry:
    """Walkable region of a mask as polygons in pixel ``(col, row)`` coordinates.

    Pixel centres sit at integer coordinates; the boundary is the 0.5
    iso-line of the bilinearly interpolated mask (marching squares), with
    walkable pixels connected through edges only (diagonal touches are
    walls). Simplification is Douglas-Peucker with topology preservation,
    so the boundary moves by at most ``tolerance_px`` pixels.
    """
    from skimage import measure

    padded = np.pad(mask, 1).astype(np.float32)
    contours = measure.find_contours(padded, 0.5, fully_connected="low")  # type: ignore[no-untyped-call,unused-ignore]
    rings = []
    for c in contours:
        if len(c) < 4:
            continue
        xy = np.ascontiguousarray(c[:, ::-1] - 1.0)  # (row, col) padded -> (col, row)
        rings.append(xy)
    if not rings:
        raise NavMeshError("mask has no walkable region of positive area")
    polys = [Polygon(r) for r in rings]
    areas = np.array([p.area for p in polys])
    # Nesting depth = number of rings around a ring (rings never touch).
    tree = shapely.STRtree(polys)
    pts = shapely.points([r[0] for r in rings])
    pi, ti = tree.query(pts, predicate="within")
    depth = np.bincount(pi, minlength=len(rings))
    parent = np.full(len(rings), -1)
    for p_idx, t_idx in zip(pi, ti, strict=True):
        if depth[t_idx] == depth[p_idx] - 1:
            parent[p_idx] = t_idx
    holes: dict[int, list[np.ndarray]] = {}
    for i in range(len(rings)):
        if depth[i] % 2 == 1 and parent[i] >= 0:
            holes.setdefault(int(parent[i]), []).append(rings[i])
    out = [
        Polygon(rings[i], holes.get(i, []))
        for i in range(len(rings))
        if depth[i] % 2 == 0 and areas[i] > 0
    ]
    geom = MultiPolygon(out) if len(out) > 1 else out[0]
    if tolerance_px > 0:
        geom = simplify_bounded(geom, tolerance_px)
    return geom


def simplify_bounded(geom: BaseGeometry, tol: float) -> BaseGeometry:
    """Douglas-Peucker on every ring with a hard bound and kept topology.

    Each ring moves by at most ``tol`` (Hausdorff; GEOS's simplifiers do not
    guarantee this near ring start points, so they are not used for it). A
    ring whose simplified version would cross or touch another simplified
    ring or itself, or collapse below a triangle, is kept unsimplified;
    the originals never touch, so this converges.
    """
    polys = polygons_of(geom)
    rings: list[np.ndarray] = []
    owner: list[tuple[int, int]] = []  # (polygon, 0 = exterior / k = hole k-1)
    for pi_, p in enumerate(polys):
        for k, r in enumerate([p.exterior, *p.interiors]):
            rings.append(np.asarray(r.coords)[:-1])
            owner.append((pi_, k))
    simp: list[np.ndarray] = []
    for r in rings:
        keep = K.douglas_peucker_ring(np.ascontiguousarray(r, dtype=np.float64), float(tol))
        simp.append(r[keep] if keep.sum() >= 3 else r)
    done = np.array([len(a) == len(b) for a, b in zip(simp, rings, strict=True)])
    for _ in range(len(rings) + 1):
        lines = np.array([shapely.linearrings(r) for r in simp], dtype=object)
        bad = ~np.asarray(shapely.is_simple(lines))
        tree = shapely.STRtree(lines)
        ia, ib = tree.query(lines, predicate="intersects")
        cross = ia != ib
        bad[ia[cross]] = True
        bad[ib[cross]] = True
        bad &= ~done
        if not bad.any():
            break
        for i in np.flatnonzero(bad):
            simp[i] = rings[i]
            done[i] = True
    out: list[Polygon] = []
    by_poly: dict[int, list[np.ndarray]] = {}
    for (pi_, _k), r in zip(owner, simp, strict=True):
        by_poly.setdefault(pi_, []).append(r)
    for pi_ in range(len(polys)):
        rs = by_poly[pi_]
        out.append(Polygon(rs[0], rs[1:]))
    return MultiPolygon(out) if len(out) > 1 else out[0]


def transform_geometry(geom: BaseGeometry, h: np.ndarray) -> BaseGeometry:
    """Apply a pixel -> world homography to every vertex (straight edges stay straight)."""

    def fn(xy: np.ndarray) -> np.ndarray:
        w = h[2, 0] * xy[:, 0] + h[2, 1] * xy[:, 1] + h[2, 2]
        x = (h[0, 0] * xy[:, 0] + h[0, 1] * xy[:, 1] + h[0, 2]) / w
        y = (h[1, 0] * xy[:, 0] + h[1, 1] * xy[:, 1] + h[1, 2]) / w
        return np.stack([x, y], axis=1)

    # The image region must stay on one side of the horizon line (w > 0 or w < 0).
    return shapely.transform(geom, fn)


def polygons_of(geom: BaseGeometry) -> list[Polygon]:
    """The non-empty polygons of a (Multi)Polygon / GeometryCollection."""
    if geom.is_empty:
        return []
    if isinstance(geom, Polygon):
        return [geom]
    out: list[Polygon] = []
    for g in getattr(geom, "geoms", []):
        out.extend(polygons_of(g))
    return out


def clean_geometry(geom: BaseGeometry, *, agent_radius: float, tolerance: float) -> list[Polygon]:
    """Erode by ``agent_radius`` (mitred corners: clearance is never below the
    radius), drop slivers, remove (nearly) collinear vertices; orient rings."""
    if not geom.is_valid:
        geom = shapely.make_valid(geom)
    polys = polygons_of(geom)
    if not polys:
        return []
    geom = shapely.unary_union(polys)
    minx, miny, maxx, maxy = geom.bounds
    scale = max(maxx - minx, maxy - miny, 1e-300)
    if agent_radius > 0:
        geom = geom.buffer(-agent_radius, join_style="mitre", mitre_limit=2.0)
    if tolerance > 0:
        geom = simplify_bounded(geom, tolerance)
    # drop (nearly) collinear points only
    geom = shapely.simplify(geom, 1e-9 * scale, preserve_topology=True)
    if not geom.is_valid:
        geom = shapely.make_valid(geom)
    min_area = 1e-12 * scale * scale
    out = [shapely.geometry.polygon.orient(p, 1.0) for p in polygons_of(geom) if p.area > min_area]
    return out


def triangulate(polys: list[Polygon], engine: str = "earcut") -> tuple[np.ndarray, np.ndarray]:
    """Triangulate polygons with holes with trimesh (``engine`` "earcut" or "manifold")."""
    from trimesh.creation import triangulate_polygon

    verts: list[np.ndarray] = []
    faces: list[np.ndarray] = []
    off = 0
    for p in polys:
        try:
            v, f = triangulate_polygon(p, engine=engine)
        except Exception as exc:  # pragma: no cover - depends on the engine
            raise NavMeshError(f"could not triangulate a walkable polygon ({engine}): {exc}") from None
        v = np.asarray(v, dtype=np.float64)[:, :2]
        f = np.asarray(f, dtype=np.int64)
        if len(f) == 0:
            continue
        verts.append(v)
        faces.append(f + off)
        off += len(v)
    if not faces:
        raise NavMeshError("walkable region triangulates to nothing")
    V = np.concatenate(verts)
    T = np.concatenate(faces)
    # Weld: the engine repeats ring-closing points; shared points must be one vertex.
    V, inv = np.unique(V, axis=0, return_inverse=True)
    T = inv.reshape(-1)[T]
    V = np.ascontiguousarray(V)
    T = np.ascontiguousarray(T)
    return V, np.ascontiguousarray(T)


def _signed_area2(V: np.ndarray, T: np.ndarray) -> np.ndarray:
    a = V[T[:, 0]]
    b = V[T[:, 1]]
    c = V[T[:, 2]]
    out: np.ndarray = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    return out


def neighbours(T: np.ndarray) -> np.ndarray:
    """(F, 3) triangle across the edge opposite each corner (-1 on the boundary)."""
    F = len(T)
    a = T[:, [1, 2, 0]].ravel()
    b = T[:, [2, 0, 1]].ravel()
    lo = np.minimum(a, b)
    hi = np.maximum(a, b)
    key = lo * (int(T.max()) + 1) + hi
    order = np.argsort(key, kind="stable")
    ks = key[order]
    same = np.flatnonzero(ks[1:] == ks[:-1])
    N = np.full(3 * F, -1, dtype=np.int64)
    e1 = order[same]
    e2 = order[same + 1]
    N[e1] = e2 // 3
    N[e2] = e1 // 3
    return N.reshape(F, 3)


def _degenerate(V: np.ndarray, T: np.ndarray, eps: float) -> np.ndarray:
    """Faces whose height over their longest edge is below ``eps`` (zero-area slivers)."""
    o = np.abs(_signed_area2(V, T))
    e = np.stack(
        [np.linalg.norm(V[T[:, i]] - V[T[:, (i + 1) % 3]], axis=1) for i in range(3)], axis=1
    ).max(axis=1)
    out: np.ndarray = o <= eps * np.maximum(e, 1e-300)
    return out


def _repair(V: np.ndarray, T: np.ndarray, eps: float) -> tuple[np.ndarray, np.ndarray]:
    """Drop zero-area faces, orient the rest counter-clockwise, then split every
    face whose unpaired edge runs through another vertex until the mesh is
    conforming (ear clipping leaves both kinds of defects on collinear input)."""
    T = T[~_degenerate(V, T, 0.1 * eps)]
    o = _signed_area2(V, T)
    T = np.ascontiguousarray(np.where((o < 0)[:, None], T[:, ::-1], T))
    N = neighbours(T)
    for _ in range(256):
        T2, n_split = K.split_t_junctions(V, T, N, eps)
        if n_split == 0:
            return T, N
        T = np.ascontiguousarray(T2)
        N = neighbours(T)
    raise NavMeshError("could not repair the triangulation (too many T-junctions)")


def build_arrays(polys: list[Polygon]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices, constrained-Delaunay triangles and neighbours of polygons.

    The engine is earcut (fast); should its output be beyond repair, the
    polygons are triangulated again with manifold3d (robust; an optional
    dependency) before giving up.
    """
    try:
        return _build_arrays(polys, "earcut")
    except NavMeshError as first:
        try:
            import manifold3d  # noqa: F401
        except ImportError:
            raise first from None
        return _build_arrays(polys, "manifold")


def _build_arrays(polys: list[Polygon], engine: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    V, T = triangulate(polys, engine)
    eps = 1e-9 * float(np.ptp(V, axis=0).max())
    area = sum(p.area for p in polys)
    for _ in range(4):
        T, N = _repair(V, T, eps)
        K.delaunay_flip(V, T, N, 200, 0.1 * eps)
        if not _degenerate(V, T, 0.1 * eps).any():
            break
    bad = _degenerate(V, T, 0.1 * eps)
    mesh_area = 0.5 * float(np.abs(_signed_area2(V, T)).sum())
    if bad.any() or abs(mesh_area - area) > 1e-7 * area:
        raise NavMeshError(
            f"triangulation failed (area {mesh_area:.9g} vs polygons {area:.9g}, "
            f"{int(bad.sum())} degenerate faces); try a small simplify_tolerance"
        )
    return V, T, N
