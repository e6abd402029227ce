"""``NavMesh``: triangulated walkable region with exact shortest paths.

The class and its public API. The work is in private modules of the
package: ``_inputs`` (argument checks, polygon inputs), ``_build`` (mask ->
polygons -> triangles), ``_index`` (search structures precomputed from the
triangles), ``_routing`` (exact shortest paths), ``_sampling`` (random
points), ``_io`` (the ``.npz`` format) and ``_kernels`` (numba).
"""

from __future__ import annotations

from collections import OrderedDict
from pathlib import Path
from typing import Any, Literal, overload

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from crowdes._types import BoolArray, FloatArray, IntArray, as_generator
from crowdes.errors import NavMeshError
from crowdes.navmesh import _build, _index, _inputs, _io, _routing, _sampling
from crowdes.navmesh import _kernels as K

__all__ = ["NavMesh"]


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
        h = _inputs.pixel_to_world(meters_per_pixel, homography)
        r, tol = _inputs.clearances(agent_radius, simplify_tolerance)
        _inputs.check_horizon(m.shape, h)
        geom = _build.mask_geometry(m, tol)
        geom = _build.transform_geometry(geom, h)
        polys = _build.clean_geometry(geom, agent_radius=r, tolerance=0.0)
        if not polys:
            raise NavMeshError(
                f"nothing walkable is left after eroding the mask by agent_radius={r} "
                "(every passage is narrower than 2 * agent_radius)"
            )
        V, T, N = _build.build_arrays(polys)
        return cls(V, T, agent_radius=r, homography=h, mask_shape=(m.shape[0], m.shape[1]), _neighbors=N)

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
        r, tol = _inputs.clearances(
            agent_radius, simplify_tolerance, "agent_radius and simplify_tolerance must be >= 0"
        )
        geom = _inputs.as_geometry(polys)
        polys_ = _build.clean_geometry(geom, agent_radius=r, tolerance=tol)
        if not polys_:
            raise NavMeshError("the polygons have no walkable area (after erosion by agent_radius)")
        V, T, N = _build.build_arrays(polys_)
        return cls(V, T, agent_radius=r, _neighbors=N)

    def _setup(self) -> None:
        """Precompute the search structures (see :mod:`crowdes.navmesh._index`) and empty the caches."""
        V, T, N = self.vertices, self.triangles, self.neighbors
        F = len(T)
        self._tri_area = _index.triangle_areas(V, T)
        self._n_components, self.triangle_components = _index.islands(N)
        self._bedges, self._btri, self._bcomp = _index.border(T, N, self.triangle_components)
        lo, hi, self._scale = _index.extent(V)
        self._eps = 1e-9 * self._scale
        self._grid = _index.point_grid(V, T, lo, hi, self._scale, self._eps)
        c = _index.reflex_corners(V, T, N, self.triangle_components)
        self._fan_start, self._fan = c.fan_start, c.fan
        self._nv, self._wedge_of, self._ncomp = c.nv, c.wedge_of, c.comp
        self._np, self._nprev, self._nnext = c.pos, c.prev, c.next
        self._vn_start, self._vn = c.vn_start, c.vn
        R = len(self._nv)
        self._use_expansion = _index.all_on_border(len(V), T, self._bedges)
        self._D, self._nxt, self._n_graph_edges = _index.corner_graph(c, self._use_expansion, V, T, N)
        # lazily filled (triangle, corner) visibility classes (-1 = not yet known)
        self._bverts = _index.ring_representatives(self._bedges, len(V))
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
        _io.write(
            path, self.vertices, self.triangles, agent_radius=self.agent_radius,
            homography=self.homography, mask_shape=self.mask_shape,
        )

    @classmethod
    def load(cls, path: str | Path) -> NavMesh:
        """Read a mesh written by :meth:`save`.

        Raises:
            NavMeshError: missing file, not a crowdes navmesh, or unknown version.
        """
        V, T, kwargs = _io.read(path)
        return cls(V, T, **kwargs)

    # ---------------------------------------------------------------- queries
    def _locate(self, P: FloatArray) -> IntArray:
        x0, y0, cs, nx, ny, start, items = self._grid
        loc: IntArray = K.locate(P, self.vertices, self.triangles, x0, y0, cs, nx, ny, start, items, self._eps)
        return loc

    def locate(self, points: FloatArray) -> IntArray:
        """(N,) index of the triangle containing each point, -1 outside the mesh."""
        return self._locate(_inputs.points(points, "points"))

    def contains(self, points: FloatArray) -> BoolArray:
        """(N,) whether each point is on the walkable mesh (borders included)."""
        out: BoolArray = self._locate(_inputs.points(points, "points")) >= 0
        return out

    def component(self, points: FloatArray) -> IntArray:
        """(N,) island id of each point (0..n_components-1), -1 outside the mesh."""
        loc = self._locate(_inputs.points(points, "points"))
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
        P = _inputs.points(points, "points")
        Q, _, _ = self._snap(P)
        return Q

    def _prepare_pairs(
        self, starts: Any, goals: Any, snap: bool
    ) -> tuple[FloatArray, FloatArray, IntArray, IntArray, BoolArray]:
        S = _inputs.points(starts, "starts")
        G = _inputs.points(goals, "goals")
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
            _, _, L, _, _ = _routing.route(self, S[ok], G[ok], TS[ok], TG[ok])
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
        S = _inputs.points(start, "start")
        G = _inputs.points(goal, "goal")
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
        A, B, L, _, _ = _routing.route(self, S0, G0, TS, TG)
        if not np.isfinite(L[0]):  # pragma: no cover - would be a bug
            raise NavMeshError(f"no path found from {S[0].tolist()} to {G[0].tolist()}")
        return _routing.polyline(self, S0[0], G0[0], int(A[0]), int(B[0]))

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
        S = _inputs.points(positions, "positions")
        G = _inputs.points(goals, "goals")
        if len(G) == 1 and len(S) > 1:
            G = np.repeat(G, len(S), axis=0)
        if len(S) != len(G):
            raise NavMeshError(f"positions and goals must have the same length, got {len(S)} and {len(G)}")
        d = _inputs.distances(distance, len(S))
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
        A, B, L, S2, G2 = _routing.route(self, S, G, TS, TG)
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
        if weights is None:
            return _sampling.uniform_points(self.vertices, self.triangles, self._tri_area, int(n), rng)
        return _sampling.weighted_points(self, weights, int(n), rng)
