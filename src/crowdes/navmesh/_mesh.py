"""``NavMesh``: triangulated walkable region with exact shortest paths."""

from __future__ import annotations

import json
import math
from collections import OrderedDict
from collections.abc import Iterable
from pathlib import Path
from typing import Any, Literal, overload

import numpy as np
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.sparse.csgraph import shortest_path as _csgraph_shortest_path
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

from crowdes._types import BoolArray, FloatArray, IntArray, as_generator
from crowdes.errors import NavMeshError
from crowdes.navmesh import _build
from crowdes.navmesh import _kernels as K

__all__ = ["NavMesh"]

_FORMAT = "crowdes.navmesh"
_VERSION = 1
_CHUNK = 8192  # queries per kernel call (bounds the per-goal table memory)
_NUDGE = 1e-9  # relative barycentric margin that keeps query points off edges


class NavMesh:
    """A walkable region as a triangle mesh, with exact Euclidean shortest paths.

    Build it with :meth:`from_mask` (a walkable image), :meth:`from_polygons`
    (geometry) or :meth:`load`. All query points are world coordinates
    (metres), shape (N, 2), float.

    Shortest paths are exact: a Euclidean shortest path inside a polygonal
    domain is straight except at reflex corners of the domain, so the mesh
    precomputes the visibility graph of those corners and all-pairs distances
    between them; a query joins its start and goal to the corners they see
    (straight walks through the triangles). See ``docs/navmesh.md``.

    Attributes:
        vertices: (V, 2) float vertex coordinates, metres.
        triangles: (F, 3) int counter-clockwise vertex indices.
        neighbors: (F, 3) int triangle across the edge opposite each corner, -1 on the border.
        triangle_components: (F,) int island id of each triangle.
        agent_radius: Clearance (metres) the region was eroded by.
        homography: (3, 3) pixel ``(col, row, 1)`` -> world of the source mask, or None.
        mask_shape: (H, W) of the source mask, or None.

    Example:
        >>> mask = np.zeros((20, 30), dtype=bool)
        >>> mask[2:18, 2:28] = True
        >>> mask[2:14, 14:16] = False  # a wall from the top
        >>> nav = NavMesh.from_mask(mask, meters_per_pixel=0.1)
        >>> nav.n_components, bool(nav.contains(np.array([[0.5, 0.5]]))[0])
        (1, True)
        >>> L = nav.path_length(np.array([[0.5, 0.5]]), np.array([[2.5, 0.5]]))
        >>> bool(L[0] > 2.0 + 0.1)  # goes around the wall
        True
    """

    def __init__(
        self,
        vertices: FloatArray,
        triangles: IntArray,
        *,
        agent_radius: float = 0.0,
        homography: FloatArray | None = None,
        mask_shape: tuple[int, int] | None = None,
        _neighbors: IntArray | None = None,
    ) -> None:
        V = np.ascontiguousarray(vertices, dtype=np.float64)
        T = np.ascontiguousarray(triangles, dtype=np.int64)
        if V.ndim != 2 or V.shape[1] != 2 or len(V) < 3 or not np.all(np.isfinite(V)):
            raise NavMeshError(f"vertices must be a finite (V>=3, 2) array, got shape {V.shape}")
        if T.ndim != 2 or T.shape[1] != 3 or len(T) == 0 or T.min() < 0 or T.max() >= len(V):
            raise NavMeshError(f"triangles must be (F>=1, 3) indices into vertices, got shape {T.shape}")
        N = _build.neighbours(T) if _neighbors is None else np.ascontiguousarray(_neighbors, np.int64)
        self.vertices = V
        self.triangles = T
        self.neighbors = N
        self.agent_radius = float(agent_radius)
        self.homography = None if homography is None else np.asarray(homography, np.float64)
        self.mask_shape = None if mask_shape is None else (int(mask_shape[0]), int(mask_shape[1]))
        for arr in (V, T, N):
            arr.setflags(write=False)
        self._setup()

    # ---------------------------------------------------------------- building
    @classmethod
    def from_scene(cls, scene: Any, *, what: str | None = None) -> NavMesh:
        """The mesh of a scene's walkable mask in its world frame.

        Args:
            scene: Anything with ``walkable`` ((H, W) bool or None) and
                ``homography`` (3x3 pixel -> world), e.g. a :class:`crowdes.Scene`.
            what: How to name the scene in an error (default: its ``name``).

        Raises:
            NavMeshError: the scene has no walkable map (or a bad one).
        """
        walkable = getattr(scene, "walkable", None)
        if walkable is None:
            label = what or (f"scene {scene.name!r}" if getattr(scene, "name", None) else "the scene")
            raise NavMeshError(f"{label} has no walkable map")
        return cls.from_mask(walkable, homography=scene.homography)

    @classmethod
    def from_mask(
        cls,
        mask: BoolArray,
        *,
        meters_per_pixel: float | None = None,
        homography: FloatArray | None = None,
        agent_radius: float = 0.0,
        simplify_tolerance: float = 0.5,
    ) -> NavMesh:
        """Build the mesh of a walkable mask.

        Args:
            mask: (H, W) bool, True = walkable; pixel ``(row, col)`` is the
                point ``(x=col, y=row)``. The image border is a wall.
            meters_per_pixel: Nadir scale, world = pixel x scale (y down).
            homography: (3, 3) pixel ``(col, row, 1)`` -> world metres (give
                this or ``meters_per_pixel``; with neither, world = pixels).
            agent_radius: Clearance in world units: the region is eroded by
                it, so passages narrower than ``2 * agent_radius`` close.
            simplify_tolerance: Douglas-Peucker tolerance in **pixels**; the
                boundary moves by at most this much (0 keeps every contour vertex).

        Raises:
            NavMeshError: bad mask (not 2-D / not bool / empty / nothing
                walkable), bad scale or singular homography, or nothing left
                after erosion.
        """
        m = _build.check_mask(mask)
        if meters_per_pixel is not None and homography is not None:
            raise NavMeshError("give meters_per_pixel or homography, not both")
        if meters_per_pixel is not None:
            mpp = _finite_float(meters_per_pixel, "meters_per_pixel")
            if mpp <= 0:
                raise NavMeshError(f"meters_per_pixel must be positive, got {meters_per_pixel!r}")
            h = np.diag([mpp, mpp, 1.0])
        elif homography is not None:
            h = _build.check_homography(homography)
        else:
            h = np.eye(3)
        r = _finite_float(agent_radius, "agent_radius")
        tol = _finite_float(simplify_tolerance, "simplify_tolerance")
        if r < 0 or tol < 0:
            raise NavMeshError(
                f"agent_radius and simplify_tolerance must be >= 0, got {agent_radius!r}, "
                f"{simplify_tolerance!r}"
            )
        # The homography must not send any part of the image through the horizon.
        H_, W_ = m.shape
        corners = np.array([[-1, -1, 1], [W_, -1, 1], [W_, H_, 1], [-1, H_, 1]], float)
        w = corners @ h[2]
        if not (np.all(w > 0) or np.all(w < 0)):
            raise NavMeshError("homography maps part of the image to infinity (horizon inside the image)")
        geom = _build.mask_geometry(m, tol)
        geom = _build.transform_geometry(geom, h)
        polys = _build.clean_geometry(geom, agent_radius=r, tolerance=0.0)
        if not polys:
            raise NavMeshError(
                f"nothing walkable is left after eroding the mask by agent_radius={r} "
                "(every passage is narrower than 2 * agent_radius)"
            )
        V, T, N = _build.build_arrays(polys)
        return cls(V, T, agent_radius=r, homography=h, mask_shape=(H_, W_), _neighbors=N)

    @classmethod
    def from_polygons(
        cls,
        polys: Any,
        *,
        agent_radius: float = 0.0,
        simplify_tolerance: float = 0.0,
    ) -> NavMesh:
        """Build the mesh of polygons given in world coordinates.

        Args:
            polys: A shapely ``Polygon`` / ``MultiPolygon``, or an iterable
                whose items are shapely polygons, (K, 2) exterior rings, or
                sequences ``(exterior, hole, ...)`` of (K, 2) rings.
                Overlapping polygons are merged.
            agent_radius: Clearance to erode by (world units).
            simplify_tolerance: Douglas-Peucker tolerance (world units).

        Raises:
            NavMeshError: malformed rings, NaN coordinates, or no area.
        """
        r = _finite_float(agent_radius, "agent_radius")
        tol = _finite_float(simplify_tolerance, "simplify_tolerance")
        if r < 0 or tol < 0:
            raise NavMeshError("agent_radius and simplify_tolerance must be >= 0")
        geom = _as_geometry(polys)
        polys_ = _build.clean_geometry(geom, agent_radius=r, tolerance=tol)
        if not polys_:
            raise NavMeshError("the polygons have no walkable area (after erosion by agent_radius)")
        V, T, N = _build.build_arrays(polys_)
        return cls(V, T, agent_radius=r, _neighbors=N)

    def _setup(self) -> None:
        V, T, N = self.vertices, self.triangles, self.neighbors
        a, b, c = V[T[:, 0]], V[T[:, 1]], V[T[:, 2]]
        self._tri_area = 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
        if np.any(self._tri_area <= 0):
            raise NavMeshError("triangles must be counter-clockwise with positive area")
        F = len(T)
        # islands
        ti = np.repeat(np.arange(F), 3)
        tj = N.ravel()
        ok = tj >= 0
        graph = coo_matrix((np.ones(int(ok.sum())), (ti[ok], tj[ok])), shape=(F, F)).tocsr()
        n_comp, labels = connected_components(graph, directed=False)
        self._n_components = int(n_comp)
        self.triangle_components = labels.astype(np.int64)
        # boundary edges (counter-clockwise: interior on the left)
        bt, bi = np.nonzero(N < 0)
        self._bedges = np.ascontiguousarray(
            np.stack([T[bt, (bi + 1) % 3], T[bt, (bi + 2) % 3]], axis=1).astype(np.int64)
        )
        self._btri = np.ascontiguousarray(bt.astype(np.int64))
        self._bcomp = np.ascontiguousarray(self.triangle_components[bt])
        lo = V.min(axis=0)
        hi = V.max(axis=0)
        self._scale = float(max(hi[0] - lo[0], hi[1] - lo[1], 1e-300))
        self._eps = 1e-9 * self._scale
        # point-location grid: about two cells per triangle
        ext = np.maximum(hi - lo, 1e-12 * self._scale)
        cs = math.sqrt(float(ext[0] * ext[1]) / (2.0 * F)) if F > 0 else self._scale
        cs = max(cs, self._scale / 4096.0)
        x0 = float(lo[0] - 2 * self._eps)
        y0 = float(lo[1] - 2 * self._eps)
        nx = int((hi[0] + 2 * self._eps - x0) / cs) + 1
        ny = int((hi[1] + 2 * self._eps - y0) / cs) + 1
        start, items = K.build_grid(V, T, x0, y0, cs, nx, ny, 2 * self._eps)
        self._grid = (x0, y0, cs, nx, ny, start, items)
        # reflex corners (interior angle >= pi, with slack for collinear ones)
        wv, wp, wn, wa, fan_start, fan = K.boundary_wedges(V, T, N)
        keep = np.flatnonzero(wa >= math.pi - 1e-9)
        self._fan_start = fan_start
        self._fan = fan
        self._nv = np.ascontiguousarray(wv[keep])
        self._wedge_of = np.ascontiguousarray(keep.astype(np.int64))
        self._np = np.ascontiguousarray(V[self._nv])
        self._nprev = np.ascontiguousarray(V[wp[keep]])
        self._nnext = np.ascontiguousarray(V[wn[keep]])
        fan_first = fan[fan_start[keep]] if len(keep) else np.zeros(0, np.int64)
        self._ncomp = np.ascontiguousarray(self.triangle_components[fan_first].astype(np.int64))
        R = len(self._nv)
        # corners of each vertex (CSR): a pinch vertex has two
        order = np.argsort(self._nv, kind="stable")
        counts = np.bincount(self._nv, minlength=len(V))
        self._vn_start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        self._vn = np.ascontiguousarray(order.astype(np.int64))
        # Triangular expansion needs every vertex on the border (true for meshes
        # built here: no Steiner points); other meshes use straight walks.
        on_border = np.zeros(len(V), bool)
        on_border[self._bedges.ravel()] = True
        used = np.zeros(len(V), bool)
        used[T.ravel()] = True
        self._use_expansion = bool(np.all(on_border[used]))
        if R:
            ei, ej, ew = K.node_graph(
                self._nv, self._np, self._nprev, self._nnext, self._ncomp, fan_start, fan,
                self._wedge_of, self._vn_start, self._vn, self._use_expansion, V, T, N,
            )
            ew = np.maximum(ew, 1e-300)  # csgraph drops explicit zeros
            g = coo_matrix((ew, (ei, ej)), shape=(R, R)).tocsr()
            D, pred = _csgraph_shortest_path(g, method="D", directed=False, return_predecessors=True)
            self._D = np.ascontiguousarray(D)
            # next corner after a on the path a -> b is a's predecessor on b -> a
            self._nxt = np.ascontiguousarray(pred.T.astype(np.int32))
            self._n_graph_edges = len(ei)
        else:
            self._D = np.zeros((0, 0))
            self._nxt = np.zeros((0, 0), np.int32)
            self._n_graph_edges = 0
        # lazily filled (triangle, corner) visibility classes (-1 = not yet known)
        self._bverts = _ring_representatives(self._bedges, len(V))
        self._use_state = F * max(R, 1) <= 64_000_000
        self._cstate = np.full((F, R) if self._use_state else (1, 1), -1, dtype=np.int8)
        self._goal_cache: OrderedDict[bytes, tuple[np.ndarray, np.ndarray]] = OrderedDict()
        self._goal_cache_max = max(64, int(2**21 // max(R, 1)))  # <= 32 MB of tables
        self._pixel_member: np.ndarray | None = None
        self._geometry: BaseGeometry | None = None

    # ---------------------------------------------------------------- properties
    @property
    def area(self) -> float:
        """Walkable area in square world units."""
        return float(self._tri_area.sum())

    @property
    def n_components(self) -> int:
        """Number of disconnected walkable islands."""
        return self._n_components

    @property
    def n_corners(self) -> int:
        """Number of reflex corners (visibility-graph nodes)."""
        return len(self._nv)

    @property
    def corners(self) -> FloatArray:
        """(R, 2) reflex corners: the only points where shortest paths bend."""
        return self._np.copy()

    @property
    def boundary_edges(self) -> IntArray:
        """(E, 2) vertex indices of border edges, walkable side on the left."""
        return self._bedges.copy()

    @property
    def geometry(self) -> BaseGeometry:
        """The walkable region as a shapely (Multi)Polygon (union of the triangles)."""
        if self._geometry is None:
            self._geometry = shapely.unary_union(shapely.polygons(self.vertices[self.triangles]))
        return self._geometry

    def to_trimesh(self) -> Any:
        """The mesh as a flat ``trimesh.Trimesh`` (z = 0)."""
        import trimesh

        v3 = np.column_stack([self.vertices, np.zeros(len(self.vertices))])
        return trimesh.Trimesh(vertices=v3, faces=self.triangles, process=False)

    def __repr__(self) -> str:
        return (
            f"NavMesh(vertices={len(self.vertices)}, triangles={len(self.triangles)}, "
            f"corners={self.n_corners}, components={self.n_components}, area={self.area:.6g})"
        )

    # ---------------------------------------------------------------- I/O
    def save(self, path: str | Path) -> None:
        """Write the mesh to a ``.npz`` file (vertices, triangles, metadata)."""
        meta = {
            "format": _FORMAT,
            "version": _VERSION,
            "agent_radius": self.agent_radius,
            "homography": None if self.homography is None else self.homography.tolist(),
            "mask_shape": None if self.mask_shape is None else list(self.mask_shape),
        }
        with open(Path(path), "wb") as fh:
            np.savez_compressed(
                fh, vertices=self.vertices, triangles=self.triangles, meta=np.array(json.dumps(meta))
            )

    @classmethod
    def load(cls, path: str | Path) -> NavMesh:
        """Read a mesh written by :meth:`save`.

        Raises:
            NavMeshError: missing file, not a crowdes navmesh, or unknown version.
        """
        p = Path(path)
        try:
            with np.load(p, allow_pickle=False) as z:
                meta = json.loads(str(z["meta"]))
                V = np.asarray(z["vertices"])
                T = np.asarray(z["triangles"])
        except FileNotFoundError:
            raise NavMeshError(f"{p}: no such navmesh file") from None
        except (OSError, KeyError, ValueError) as exc:
            raise NavMeshError(f"{p}: not a crowdes navmesh file ({exc})") from None
        if meta.get("format") != _FORMAT or meta.get("version") != _VERSION:
            raise NavMeshError(
                f"{p}: unsupported navmesh format {meta.get('format')!r} version {meta.get('version')!r} "
                f"(expected {_FORMAT!r} version {_VERSION})"
            )
        h = meta.get("homography")
        shape = meta.get("mask_shape")
        return cls(
            V, T, agent_radius=float(meta.get("agent_radius", 0.0)),
            homography=None if h is None else np.asarray(h, float),
            mask_shape=None if shape is None else (int(shape[0]), int(shape[1])),
        )

    # ---------------------------------------------------------------- queries
    def _locate(self, P: FloatArray) -> IntArray:
        x0, y0, cs, nx, ny, start, items = self._grid
        loc: IntArray = K.locate(P, self.vertices, self.triangles, x0, y0, cs, nx, ny, start, items, self._eps)
        return loc

    def locate(self, points: FloatArray) -> IntArray:
        """(N,) index of the triangle containing each point, -1 outside the mesh."""
        return self._locate(_points(points, "points"))

    def contains(self, points: FloatArray) -> BoolArray:
        """(N,) whether each point is on the walkable mesh (borders included)."""
        out: BoolArray = self._locate(_points(points, "points")) >= 0
        return out

    def component(self, points: FloatArray) -> IntArray:
        """(N,) island id of each point (0..n_components-1), -1 outside the mesh."""
        loc = self._locate(_points(points, "points"))
        out = np.where(loc >= 0, self.triangle_components[np.maximum(loc, 0)], -1)
        return out.astype(np.int64)

    def _snap(self, P: FloatArray, comp: IntArray | None = None) -> tuple[FloatArray, IntArray, BoolArray]:
        """Project points outside the mesh (or outside island ``comp``) onto it.

        Returns the points, their triangles and which of them were projected.
        """
        loc = self._locate(P)
        if comp is None:
            bad = loc < 0
        else:
            cur = np.where(loc >= 0, self.triangle_components[np.maximum(loc, 0)], -1)
            bad = cur != comp
        if bad.any():
            want = np.full(int(bad.sum()), -1, np.int64) if comp is None else np.ascontiguousarray(comp[bad])
            Q, _ = K.nearest_on_boundary(
                np.ascontiguousarray(P[bad]), self.vertices, self._bedges, self._btri,
                self._bcomp, want, self.triangles, 1e-6,
            )
            P = P.copy()
            P[bad] = Q
            loc[bad] = self._locate(Q)
        return P, loc, bad

    def nearest_walkable(self, points: FloatArray) -> FloatArray:
        """(N, 2) the closest point of the mesh to each point.

        Points on the mesh are returned unchanged; others go to the closest
        border point, pulled inside by a relative 1e-6 of its triangle so that
        :meth:`contains` is True for every result.
        """
        P = _points(points, "points")
        Q, _, _ = self._snap(P)
        return Q

    def _prepare_pairs(
        self, starts: Any, goals: Any, snap: bool
    ) -> tuple[FloatArray, FloatArray, IntArray, IntArray, BoolArray]:
        S = _points(starts, "starts")
        G = _points(goals, "goals")
        if len(G) == 1 and len(S) > 1:
            G = np.repeat(G, len(S), axis=0)
        if len(S) != len(G):
            raise NavMeshError(f"starts and goals must have the same length, got {len(S)} and {len(G)}")
        if snap:
            S, TS, _ = self._snap(S)
            G, TG, _ = self._snap(G)
        else:
            TS = self._locate(S)
            TG = self._locate(G)
        ok = (TS >= 0) & (TG >= 0)
        ok &= self.triangle_components[np.maximum(TS, 0)] == self.triangle_components[np.maximum(TG, 0)]
        return S, G, TS, TG, ok

    def _route(
        self, S: FloatArray, G: FloatArray, TS: IntArray, TG: IntArray
    ) -> tuple[IntArray, IntArray, FloatArray, FloatArray, FloatArray]:
        """Core: located, same-island pairs -> (first corner, last corner, length, S', G')."""
        V, T, N = self.vertices, self.triangles, self.neighbors
        S = K.nudge_inside(S, TS, V, T, _NUDGE)
        G = K.nudge_inside(G, TG, V, T, _NUDGE)
        M = len(S)
        A = np.full(M, -1, np.int64)
        B = np.full(M, -1, np.int64)
        L = np.hypot(G[:, 0] - S[:, 0], G[:, 1] - S[:, 1])
        direct = K.direct_visible(S, TS, G, TG, V, T, N)
        idx = np.flatnonzero(~direct)
        for c0 in range(0, len(idx), _CHUNK):
            sub = idx[c0 : c0 + _CHUNK]
            a, b, ln = self._route_blocked(S[sub], TS[sub], G[sub], TG[sub])
            A[sub] = a
            B[sub] = b
            L[sub] = ln
        return A, B, L, S, G

    def _route_blocked(
        self, S: FloatArray, TS: IntArray, G: FloatArray, TG: IntArray
    ) -> tuple[IntArray, IntArray, FloatArray]:
        R = len(self._nv)
        if R == 0:  # convex islands: every pair sees each other (numerically blocked: inf)
            return np.full(len(S), -1), np.full(len(S), -1), np.full(len(S), np.inf)
        # distinct goals by their bytes (np.unique(axis=0) costs ~3x more at rollout sizes);
        # their order does not matter: each goal's table is computed on its own
        rows = np.ascontiguousarray(G).view(np.dtype((np.void, 2 * G.itemsize))).reshape(-1)
        _, first, inv = np.unique(rows, return_index=True, return_inverse=True)
        G_u = G[first]
        inv = inv.reshape(-1)
        TG_u = np.empty(len(G_u), np.int64)
        TG_u[inv] = TG
        rows_dg = np.empty((len(G_u), R))
        rows_last = np.empty((len(G_u), R), np.int64)
        missing = []
        for u in range(len(G_u)):
            key = G_u[u].tobytes()
            hit = self._goal_cache.get(key)
            if hit is None:
                missing.append(u)
            else:
                self._goal_cache.move_to_end(key)
                rows_dg[u], rows_last[u] = hit
        if missing:
            mi = np.asarray(missing, np.int64)
            gcomp = self.triangle_components[TG_u[mi]]
            dg, last = K.goal_tables(
                np.ascontiguousarray(G_u[mi]), np.ascontiguousarray(TG_u[mi]), gcomp, self._nv,
                self._np, self._nprev, self._nnext, self._ncomp, self._D,
                self._vn_start, self._vn, self._use_expansion, *self._vis_args(),
            )
            rows_dg[mi] = dg
            rows_last[mi] = last
            for k, u in enumerate(mi):
                self._goal_cache[G_u[u].tobytes()] = (dg[k].copy(), last[k].copy())  # no views: free the batch
            while len(self._goal_cache) > self._goal_cache_max:
                self._goal_cache.popitem(last=False)
        scomp = self.triangle_components[TS]
        A, B, L = K.first_hops(
            S, TS, scomp, inv.astype(np.int64), rows_dg, rows_last, self._nv, self._np,
            self._nprev, self._nnext, self._ncomp, *self._vis_args(),
        )
        return A, B, L

    def _vis_args(self) -> tuple[Any, ...]:
        return (
            self._cstate, self._use_state, self._fan_start, self._fan, self._wedge_of, self._bverts,
            self.vertices, self.triangles, self.neighbors,
        )

    def path_length(self, starts: FloatArray, goals: FloatArray, *, snap: bool = False) -> FloatArray:
        """(N,) exact shortest walkable path length from each start to its goal.

        Args:
            starts: (N, 2) start points.
            goals: (N, 2) goal points, or one (2,) goal for all starts.
            snap: Project points off the mesh onto it first (else their length is inf).

        Returns:
            (N,) lengths; ``inf`` for pairs on different islands or off the mesh.
        """
        S, G, TS, TG, ok = self._prepare_pairs(starts, goals, snap)
        out = np.full(len(S), np.inf)
        if ok.any():
            _, _, L, _, _ = self._route(S[ok], G[ok], TS[ok], TG[ok])
            out[ok] = L
        return out

    def shortest_path(self, start: FloatArray, goal: FloatArray, *, snap: bool = False) -> FloatArray:
        """(K, 2) the exact shortest polyline from ``start`` to ``goal`` (both included).

        Args:
            start: (2,) start point.
            goal: (2,) goal point.
            snap: Project points off the mesh onto it first.

        Raises:
            NavMeshError: a point is off the mesh (and ``snap`` is False), or
                start and goal are on different islands (no path exists).
        """
        S = _points(start, "start")
        G = _points(goal, "goal")
        if len(S) != 1 or len(G) != 1:
            raise NavMeshError("shortest_path takes one start and one goal point, each of shape (2,)")
        S0, G0, TS, TG, ok = self._prepare_pairs(S, G, snap)
        if TS[0] < 0 or TG[0] < 0:
            which = "start" if TS[0] < 0 else "goal"
            pt = (S if TS[0] < 0 else G)[0].tolist()
            raise NavMeshError(f"{which} {pt} is outside the walkable mesh (use snap=True to project it)")
        if not ok[0]:
            raise NavMeshError(
                f"start {S[0].tolist()} and goal {G[0].tolist()} are on different islands "
                f"({self.triangle_components[TS[0]]} and {self.triangle_components[TG[0]]}): no path"
            )
        A, B, L, _, _ = self._route(S0, G0, TS, TG)
        if not np.isfinite(L[0]):  # pragma: no cover - would be a bug
            raise NavMeshError(f"no path found from {S[0].tolist()} to {G[0].tolist()}")
        pts = [S0[0]]
        a, b = int(A[0]), int(B[0])
        if a >= 0:
            cur = a
            for _ in range(len(self._nv) + 1):
                pts.append(self._np[cur])
                if cur == b:
                    break
                cur = int(self._nxt[cur, b])
        pts.append(G0[0])
        path = np.asarray(pts, dtype=np.float64)
        keep = np.ones(len(path), bool)
        keep[1:] = np.any(np.diff(path, axis=0) != 0, axis=1)
        keep[-1] = True
        path = path[keep]
        if len(path) == 1:
            path = np.vstack([path, path])
        return path

    @overload
    def control_points(
        self, positions: FloatArray, goals: FloatArray, distance: float | FloatArray,
        *, return_length: Literal[False] = False,
    ) -> FloatArray: ...

    @overload
    def control_points(
        self, positions: FloatArray, goals: FloatArray, distance: float | FloatArray,
        *, return_length: Literal[True],
    ) -> tuple[FloatArray, FloatArray]: ...

    @overload
    def control_points(
        self, positions: FloatArray, goals: FloatArray, distance: float | FloatArray, *, return_length: bool = False
    ) -> FloatArray | tuple[FloatArray, FloatArray]: ...

    def control_points(
        self, positions: FloatArray, goals: FloatArray, distance: float | FloatArray, *, return_length: bool = False
    ) -> FloatArray | tuple[FloatArray, FloatArray]:
        """(N, 2) the point at arc length ``distance`` along each shortest path.

        This is the paper's navigation control point ``c_nav``. If the path is
        shorter than ``distance`` the point is extrapolated past the goal
        along the path's last segment (a start equal to its goal gives the goal).

        Never raises inside a batch for reachability: positions and goals
        off the mesh are first projected with :meth:`nearest_walkable`, and a
        goal on another island than its position is replaced by the closest
        point of the position's island to it (the agent heads for the
        nearest reachable place). Results for a goal are cached, so repeated
        calls with the same goals (one rollout) are cheap.

        Args:
            positions: (N, 2) current positions.
            goals: (N, 2) goals, or one (2,) goal for all.
            distance: scalar or (N,) arc length, >= 0 (world units).
            return_length: Also return ``path_length(positions, goals)`` (no
                snapping: ``inf`` off the mesh or across islands), from the
                same routing.

        Returns:
            (N, 2) control points, and with ``return_length`` (N,) path lengths.

        Raises:
            NavMeshError: NaN/inf coordinates or distances, negative distance,
                mismatched lengths.
        """
        S = _points(positions, "positions")
        G = _points(goals, "goals")
        if len(G) == 1 and len(S) > 1:
            G = np.repeat(G, len(S), axis=0)
        if len(S) != len(G):
            raise NavMeshError(f"positions and goals must have the same length, got {len(S)} and {len(G)}")
        d = np.asarray(distance, dtype=np.float64)
        if d.ndim == 0:
            d = np.full(len(S), float(d))
        if d.shape != (len(S),):
            raise NavMeshError(f"distance must be a scalar or shape ({len(S)},), got {d.shape}")
        if not np.all(np.isfinite(d)) or np.any(d < 0):
            raise NavMeshError("distance must be finite and >= 0")
        if len(S) == 0:
            return (np.zeros((0, 2)), np.zeros(0)) if return_length else np.zeros((0, 2))
        S, TS, off_s = self._snap(S)
        G, TG, off_g = self._snap(G)
        cs = self.triangle_components[TS]
        other = self.triangle_components[TG] != cs
        if other.any():
            Gs, TGs, _ = self._snap(np.ascontiguousarray(G[other]), np.ascontiguousarray(cs[other]))
            G[other] = Gs
            TG[other] = TGs
        A, B, L, S2, G2 = self._route(S, G, TS, TG)
        out: FloatArray = K.control_along(S2, G2, A, B, d, self._np, self._nxt)
        # A start or goal that was only nudged keeps the exact user point at the ends.
        if not return_length:
            return out
        # pairs routed unsnapped (both on the mesh, one island) have path_length's exact length
        return out, np.where(off_s | off_g | other, np.inf, L)

    def random_points(
        self, n: int, seed: int | np.random.Generator | None = None, weights: FloatArray | None = None
    ) -> FloatArray:
        """(n, 2) random points on the mesh.

        Args:
            n: Number of points.
            seed: Seed or generator (no global state is used).
            weights: Optional (H, W) non-negative density map in the pixel
                space of the source mask (needs a mesh built by
                :meth:`from_mask`): a pixel is picked with probability
                proportional to its weight (pixels whose centre is off the
                mesh get none), then a uniform point in that pixel's square
                that lies on the mesh. Without weights: uniform by area.

        Raises:
            NavMeshError: bad ``n`` or ``weights`` (shape, NaN, negative, no
                mass on the mesh).
        """
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise NavMeshError(f"n must be a non-negative integer, got {n!r}")
        rng = as_generator(seed)
        n = int(n)
        if weights is None:
            p = self._tri_area / self._tri_area.sum()
            t = rng.choice(len(p), size=n, p=p)
            r1 = rng.random(n)
            r2 = rng.random(n)
            flip = r1 + r2 > 1
            r1[flip] = 1 - r1[flip]
            r2[flip] = 1 - r2[flip]
            V, T = self.vertices, self.triangles
            a = V[T[t, 0]]
            out: FloatArray = a + r1[:, None] * (V[T[t, 1]] - a) + r2[:, None] * (V[T[t, 2]] - a)
            return out
        if self.homography is None or self.mask_shape is None:
            raise NavMeshError("weights need a mesh built from a mask (pixel space unknown)")
        w = np.asarray(weights, dtype=np.float64)
        if w.shape != self.mask_shape:
            raise NavMeshError(f"weights must have the mask's shape {self.mask_shape}, got {w.shape}")
        if not np.all(np.isfinite(w)) or np.any(w < 0):
            raise NavMeshError("weights must be finite and >= 0")
        member = self._pixel_membership()
        wm = (w * member).ravel()
        total = wm.sum()
        if not total > 0:
            raise NavMeshError("weights have no mass on the walkable mesh")
        W_ = self.mask_shape[1]
        out = np.empty((n, 2))
        todo = np.arange(n)
        pix = rng.choice(wm.size, size=n, p=wm / total)
        for _ in range(64):
            if len(todo) == 0:
                break
            col = (pix[todo] % W_) + rng.random(len(todo)) - 0.5
            row = (pix[todo] // W_) + rng.random(len(todo)) - 0.5
            pts = _apply_h(self.homography, np.column_stack([col, row]))
            ok = self._locate(pts) >= 0
            out[todo[ok]] = pts[ok]
            todo = todo[~ok]
        if len(todo):  # the pixel centre is on the mesh by construction
            c = np.column_stack([pix[todo] % W_, pix[todo] // W_]).astype(float)
            out[todo] = _apply_h(self.homography, c)
        return out

    def _pixel_membership(self) -> np.ndarray:
        if self._pixel_member is None:
            assert self.homography is not None and self.mask_shape is not None
            H_, W_ = self.mask_shape
            rr, cc = np.mgrid[0:H_, 0:W_]
            pts = _apply_h(self.homography, np.column_stack([cc.ravel(), rr.ravel()]).astype(float))
            self._pixel_member = (self._locate(pts) >= 0).reshape(H_, W_)
        return self._pixel_member


# -------------------------------------------------------------------- helpers
def _ring_representatives(bedges: np.ndarray, n_vertices: int) -> np.ndarray:
    """A few vertices of every border ring (all of a ring that has a pinch vertex).

    The (triangle, corner) visibility classification must detect a hole
    lying wholly inside a convex region; testing five vertices per ring
    suffices, since at most four of them can be excluded as the region's own
    corners.
    """
    if len(bedges) == 0:
        return np.zeros(0, np.int64)
    a, b = bedges[:, 0], bedges[:, 1]
    g = coo_matrix((np.ones(len(a)), (a, b)), shape=(n_vertices, n_vertices))
    _, lab = connected_components(g, directed=False)
    verts = np.unique(bedges)
    deg = np.bincount(bedges.ravel(), minlength=n_vertices)
    out: list[np.ndarray] = []
    ring_of = lab[verts]
    order = np.argsort(ring_of, kind="stable")
    verts = verts[order]
    ring_of = ring_of[order]
    cuts = np.flatnonzero(np.diff(ring_of)) + 1
    for group in np.split(verts, cuts):
        out.append(group if np.any(deg[group] > 2) else group[:5])
    return np.ascontiguousarray(np.concatenate(out).astype(np.int64))


def _finite_float(v: Any, name: str) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise NavMeshError(f"{name} must be a number, got {v!r}") from None
    if not math.isfinite(f):
        raise NavMeshError(f"{name} must be finite, got {v!r}")
    return f


def _points(points: Any, name: str) -> FloatArray:
    try:
        P = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError):
        raise NavMeshError(f"{name} must be an (N, 2) array of numbers") from None
    if P.ndim == 1 and P.shape[0] == 2:
        P = P[None, :]
    if P.ndim != 2 or P.shape[1] != 2:
        raise NavMeshError(f"{name} must have shape (N, 2) or (2,), got {P.shape}")
    if not np.isfinite(P).all():  # the method: np.all's dispatch costs more than the check here
        i = int(np.flatnonzero(~np.isfinite(P).all(axis=1))[0])
        raise NavMeshError(f"{name}[{i}] = {P[i].tolist()} is not finite (NaN or inf)")
    return np.ascontiguousarray(P)


def _apply_h(h: np.ndarray, pts: np.ndarray) -> np.ndarray:
    w = h[2, 0] * pts[:, 0] + h[2, 1] * pts[:, 1] + h[2, 2]
    x = (h[0, 0] * pts[:, 0] + h[0, 1] * pts[:, 1] + h[0, 2]) / w
    y = (h[1, 0] * pts[:, 0] + h[1, 1] * pts[:, 1] + h[1, 2]) / w
    return np.column_stack([x, y])


def _as_geometry(polys: Any) -> BaseGeometry:
    if isinstance(polys, BaseGeometry):
        geoms: list[BaseGeometry] = [polys]
    elif isinstance(polys, np.ndarray) and polys.ndim == 2:
        geoms = [_ring_polygon([polys])]
    elif isinstance(polys, Iterable):
        geoms = []
        for i, item in enumerate(polys):
            if isinstance(item, BaseGeometry):
                geoms.append(item)
                continue
            try:
                arr = np.asarray(item, dtype=np.float64)
            except (TypeError, ValueError):
                arr = None
            if arr is not None and arr.ndim == 2:
                geoms.append(_ring_polygon([arr], i))
            else:
                geoms.append(_ring_polygon(list(item), i))
    else:
        raise NavMeshError(f"polys must be shapely polygons or vertex rings, got {type(polys).__name__}")
    out: list[Polygon] = []
    for g in geoms:
        if not isinstance(g, (Polygon, MultiPolygon)):
            raise NavMeshError(f"expected a Polygon or MultiPolygon, got {g.geom_type}")
        if g.is_empty:
            continue
        c = shapely.get_coordinates(g)
        if not np.all(np.isfinite(c)):
            raise NavMeshError("polygon coordinates contain NaN or inf")
        out.extend(_build.polygons_of(g))
    if not out:
        raise NavMeshError("no polygons given")
    return MultiPolygon(out) if len(out) > 1 else out[0]


def _ring_polygon(rings: list[Any], index: int | None = None) -> Polygon:
    where = "" if index is None else f"polys[{index}]: "
    arrs = []
    for r in rings:
        try:
            a = np.asarray(r, dtype=np.float64)
        except (TypeError, ValueError):
            raise NavMeshError(f"{where}a ring must be a (K, 2) array of numbers") from None
        if a.ndim != 2 or a.shape[1] != 2 or len(a) < 3:
            raise NavMeshError(f"{where}a ring must have shape (K>=3, 2), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise NavMeshError(f"{where}ring coordinates contain NaN or inf")
        arrs.append(a)
    if not arrs:
        raise NavMeshError(f"{where}empty polygon")
    return Polygon(arrs[0], arrs[1:])
