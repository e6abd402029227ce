"""Exactness of ``NavMesh`` shortest paths against an independent geodesic oracle.

The oracle below shares no code with ``crowdes.navmesh``: it builds the
visibility graph over *every* vertex of the domain's rings with shapely's
``covers`` as the visibility test and runs Dijkstra. Domains: randomized
polygons with holes (including aligned pillars, which make many exactly
collinear, grazing lines of sight), synthetic mazes and the five real
ETH/UCY oracle masks.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import shapely
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from shapely.geometry import Polygon, box

from crowdes.navmesh import NavMesh

REL_TOL = 1e-6
WORST: dict[str, float] = {}  # worst relative error per domain family (printed at the end)


class GeodesicOracle:
    """Exact shortest-path lengths in a shapely polygonal domain (slow, simple)."""

    def __init__(self, domain: shapely.Geometry) -> None:
        minx, miny, maxx, maxy = domain.bounds
        self.tol = 1e-9 * max(maxx - minx, maxy - miny)
        self.domain = domain.buffer(self.tol, join_style="mitre")
        shapely.prepare(self.domain)
        rings = []
        for poly in getattr(domain, "geoms", [domain]):
            rings.append(np.asarray(poly.exterior.coords)[:-1])
            rings.extend(np.asarray(h.coords)[:-1] for h in poly.interiors)
        self.nodes = np.unique(np.concatenate(rings), axis=0)
        n = len(self.nodes)
        i, j = np.triu_indices(n, 1)
        vis = self.visible(self.nodes[i], self.nodes[j])
        w = np.maximum(np.linalg.norm(self.nodes[i] - self.nodes[j], axis=1), 1e-300)
        self.D = dijkstra(csr_matrix((w[vis], (i[vis], j[vis])), shape=(n, n)), directed=False)

    def visible(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        lines = shapely.linestrings(np.stack([p, q], axis=1))
        return np.asarray(shapely.covers(self.domain, lines))

    def length(self, s: np.ndarray, g: np.ndarray) -> float:
        s = np.asarray(s, float)
        g = np.asarray(g, float)
        if self.visible(s[None], g[None])[0]:
            return float(np.linalg.norm(g - s))
        n = len(self.nodes)
        vs = self.visible(np.repeat(s[None], n, 0), self.nodes)
        vg = self.visible(np.repeat(g[None], n, 0), self.nodes)
        if not vs.any() or not vg.any():
            return float("inf")
        ds = np.linalg.norm(self.nodes[vs] - s, axis=1)
        dg = np.linalg.norm(self.nodes[vg] - g, axis=1)
        return float((ds[:, None] + self.D[np.ix_(vs, vg)] + dg[None, :]).min())

    def covers_path(self, path: np.ndarray) -> bool:
        p = np.asarray(path, float)
        return bool(self.visible(p[:-1], p[1:]).all())


def _check_domain(nav: NavMesh, oracle: GeodesicOracle, rng: np.random.Generator, n_pairs: int,
                  family: str) -> None:
    S = nav.random_points(n_pairs, seed=rng)
    G = nav.random_points(n_pairs, seed=rng)
    L = nav.path_length(S, G)
    comp_s = nav.component(S)
    comp_g = nav.component(G)
    worst = WORST.get(family, 0.0)
    for k in range(n_pairs):
        ref = oracle.length(S[k], G[k])
        if comp_s[k] != comp_g[k]:
            assert np.isinf(L[k]) and np.isinf(ref)
            continue
        assert np.isfinite(ref), (S[k], G[k])
        rel = abs(L[k] - ref) / max(ref, 1e-12)
        worst = max(worst, rel)
        assert rel <= REL_TOL, (family, k, S[k].tolist(), G[k].tolist(), L[k], ref)
        if k < 12:  # full polylines for a subset (slower)
            path = nav.shortest_path(S[k], G[k])
            np.testing.assert_array_equal(path[0], S[k])
            np.testing.assert_array_equal(path[-1], G[k])
            assert oracle.covers_path(path)
            plen = np.linalg.norm(np.diff(path, axis=0), axis=1).sum()
            assert abs(plen - L[k]) <= 1e-9 * max(1.0, L[k])
    WORST[family] = worst


def _random_domain(rng: np.random.Generator) -> shapely.Geometry:
    """A star-shaped outer boundary minus random star-shaped and box holes."""
    k = int(rng.integers(8, 20))
    ang = np.sort(rng.uniform(0, 2 * np.pi, k))
    rad = rng.uniform(6.0, 10.0, k)
    outer = Polygon(np.column_stack([10 + rad * np.cos(ang), 10 + rad * np.sin(ang)]))
    holes: list[Polygon] = []
    for _ in range(200):
        if len(holes) >= int(rng.integers(3, 9)):
            break
        c = rng.uniform(3, 17, 2)
        if rng.random() < 0.4:
            w, h = rng.uniform(0.3, 2.5, 2)
            hole = box(c[0] - w / 2, c[1] - h / 2, c[0] + w / 2, c[1] + h / 2)
        else:
            m = int(rng.integers(3, 9))
            a = np.sort(rng.uniform(0, 2 * np.pi, m))
            r = rng.uniform(0.3, 2.0, m)
            hole = Polygon(np.column_stack([c[0] + r * np.cos(a), c[1] + r * np.sin(a)]))
        if not hole.is_valid or hole.area < 0.05:
            continue
        if not outer.buffer(-0.3).contains(hole):
            continue
        if any(hole.buffer(0.3).intersects(o) for o in holes):
            continue
        holes.append(hole)
    return outer.difference(shapely.unary_union(holes)) if holes else outer


@pytest.mark.parametrize("seed", range(6))
def test_random_polygon_domains(seed: int) -> None:
    rng = np.random.default_rng(1000 + seed)
    domain = _random_domain(rng)
    nav = NavMesh.from_polygons(domain)
    assert nav.area == pytest.approx(domain.area, rel=1e-9)
    _check_domain(nav, GeodesicOracle(domain), rng, 60, "random polygons")


def test_aligned_pillars_grazing_lines() -> None:
    # A lattice of square pillars: many exactly collinear corners and grazing lines.
    rng = np.random.default_rng(7)
    pillars = [box(2 + 3 * i, 2 + 3 * j, 3 + 3 * i, 3 + 3 * j) for i in range(5) for j in range(5)]
    domain = box(0, 0, 17, 17).difference(shapely.unary_union(pillars))
    nav = NavMesh.from_polygons(domain)
    oracle = GeodesicOracle(domain)
    _check_domain(nav, oracle, rng, 60, "pillars")
    # corner-to-corner along a row of pillars: exactly collinear with 8 corners
    s = np.array([0.5, 2.0])
    g = np.array([16.5, 2.0])
    assert nav.path_length(s[None], g[None])[0] == pytest.approx(16.0, rel=1e-9)
    # from one pillar corner diagonally to another: grazes corners exactly
    s = np.array([1.0, 1.0])
    g = np.array([16.0, 16.0])
    assert nav.path_length(s[None], g[None])[0] == pytest.approx(oracle.length(s, g), rel=1e-9)


def _mask_domain_check(mask: np.ndarray, rng: np.random.Generator, n_pairs: int, family: str,
                       **kw: float) -> NavMesh:
    nav = NavMesh.from_mask(mask, meters_per_pixel=0.05, **kw)
    _check_domain(nav, GeodesicOracle(nav.geometry), rng, n_pairs, family)
    return nav


def _oracle_mask(data_dir, name: str) -> np.ndarray:  # type: ignore[no-untyped-def]
    from PIL import Image

    img = np.asarray(Image.open(data_dir / "eth_ucy" / "maps_nsp" / name / "oracle.png"))
    return img == 1


@pytest.mark.parametrize("name", ["eth", "hotel", "univ", "zara1", "zara2"])
def test_real_masks_exact(data_dir, name: str) -> None:  # type: ignore[no-untyped-def]
    mask = _oracle_mask(data_dir, name)
    rng = np.random.default_rng(["eth", "hotel", "univ", "zara1", "zara2"].index(name))
    nav = _mask_domain_check(mask, rng, 80, "real masks")
    # The mesh follows the mask: pixels well inside / outside are classified right.
    from scipy.ndimage import distance_transform_edt

    inner = distance_transform_edt(mask) > 2.5
    outer = distance_transform_edt(~mask) > 2.5
    rr, cc = np.nonzero(inner)
    assert nav.contains(np.column_stack([cc, rr]) * 0.05).all()
    rr, cc = np.nonzero(outer)
    assert not nav.contains(np.column_stack([cc, rr]) * 0.05).any()
    assert nav.area == pytest.approx(mask.sum() * 0.05**2, rel=0.02)


# ------------------------------------------------------------------ mazes
def _u_shape() -> np.ndarray:
    m = np.zeros((60, 60), bool)
    m[5:55, 5:20] = True
    m[5:55, 40:55] = True
    m[40:55, 5:55] = True
    return m


def _rooms_with_doors() -> np.ndarray:
    m = np.ones((80, 80), bool)
    m[:, 26:29] = False  # wall 1
    m[:, 52:55] = False  # wall 2
    m[:, [0, -1]] = False
    m[60:66, 26:29] = True  # door in wall 1 (low)
    m[10:16, 52:55] = True  # door in wall 2 (high)
    m[40:43, 0:26] = False  # a half-wall inside room 1
    m[40:43, 0:3] = True
    return m


def _holes_and_islands() -> np.ndarray:
    m = np.zeros((90, 120), bool)
    m[5:85, 5:70] = True
    for r, c in [(20, 20), (20, 45), (50, 30), (60, 55)]:
        m[r : r + 8, c : c + 10] = False
    m[30:45, 38:42] = False
    m[10:40, 80:115] = True  # second island
    m[50:80, 85:110] = True  # third island
    m[60:68, 93:100] = False  # with a hole
    return m


@pytest.mark.parametrize(
    ("name", "builder"),
    [("u-shape", _u_shape), ("rooms", _rooms_with_doors), ("holes+islands", _holes_and_islands)],
)
def test_synthetic_mazes_exact(name: str, builder) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(len(name))
    nav = _mask_domain_check(builder(), rng, 60, "mazes")
    if name == "holes+islands":
        assert nav.n_components == 3
    else:
        assert nav.n_components == 1


def test_u_shape_goes_around() -> None:
    nav = NavMesh.from_mask(_u_shape(), meters_per_pixel=1.0)
    s = np.array([12.0, 10.0])
    g = np.array([47.0, 10.0])
    L = nav.path_length(s[None], g[None])[0]
    # down the arm to the inner corner (19.5, 39.5), across to (39.5, 39.5), up again
    ideal = 2 * np.hypot(7.5, 29.5) + 20.0
    assert ideal - 1.5 < L <= ideal + 1e-9  # 1 px simplification may cut the corners
    path = nav.shortest_path(s, g)
    assert path[:, 1].max() > 39.0


def test_rooms_doors_path_through_doors() -> None:
    nav = NavMesh.from_mask(_rooms_with_doors(), meters_per_pixel=1.0)
    s = np.array([10.0, 10.0])
    g = np.array([70.0, 70.0])
    path = nav.shortest_path(s, g)
    # crosses wall 1 within its door rows and wall 2 within its door rows
    x = np.linspace(0, 1, 400)[:, None]
    dense = np.concatenate([a + x * (b - a) for a, b in itertools.pairwise(path)])
    at1 = dense[np.abs(dense[:, 0] - 27.5) < 0.3]
    at2 = dense[np.abs(dense[:, 0] - 53.5) < 0.3]
    assert len(at1) and len(at2)
    assert np.all((at1[:, 1] > 59) & (at1[:, 1] < 66))
    assert np.all((at2[:, 1] > 9) & (at2[:, 1] < 16))


def test_narrow_corridor_closes_with_agent_radius() -> None:
    m = np.zeros((40, 100), bool)
    m[5:35, 5:35] = True
    m[5:35, 65:95] = True
    m[18:22, 35:65] = True  # a corridor ~4 px (0.2 m) wide
    nav0 = NavMesh.from_mask(m, meters_per_pixel=0.05)
    assert nav0.n_components == 1
    nav1 = NavMesh.from_mask(m, meters_per_pixel=0.05, agent_radius=0.15)  # needs 0.3 m
    assert nav1.n_components == 2
    a = np.array([[1.0, 1.0]])
    b = np.array([[4.0, 1.0]])
    assert np.isfinite(nav0.path_length(a, b)[0])
    assert np.isinf(nav1.path_length(a, b)[0])
    # clearance: every mesh point is at least agent_radius from the obstacles
    walls = shapely.Polygon([(-1, -1), (6, -1), (6, 3), (-1, 3)]).difference(
        NavMesh.from_mask(m, meters_per_pixel=0.05, simplify_tolerance=0.0).geometry
    )
    pts = nav1.random_points(500, seed=3)
    d = shapely.distance(walls, shapely.points(pts))
    assert d.min() >= 0.15 - 0.05 - 1e-9  # minus the 1 px simplification tolerance
    _check_domain(nav1, GeodesicOracle(nav1.geometry), np.random.default_rng(5), 30, "mazes")


def test_projective_homography_exact() -> None:
    # A real camera-like homography: straight edges stay straight, paths stay exact.
    m = _rooms_with_doors()
    h = np.array([[0.05, 0.004, -1.0], [0.001, 0.06, -2.0], [0.0001, 0.0003, 1.0]])
    nav = NavMesh.from_mask(m, homography=h)
    _check_domain(nav, GeodesicOracle(nav.geometry), np.random.default_rng(11), 30, "mazes")


@pytest.mark.parametrize("seed", range(4))
def test_noisy_masks_exact(seed: int) -> None:
    """Blob masks with many islands, holes and marching-squares collinearities,
    under random scale/homography, erosion and simplification."""
    from scipy.ndimage import gaussian_filter

    rng = np.random.default_rng(500 + seed)
    h, w = (int(v) for v in rng.integers(60, 120, 2))
    mask = gaussian_filter(rng.random((h, w)), rng.uniform(2.0, 4.0)) > 0.5
    kw: dict[str, object] = {"simplify_tolerance": [0.0, 0.5, 1.0, 2.0][seed]}
    if seed % 2:
        kw["homography"] = np.array([[0.05, 0.004, 1.0], [-0.003, 0.05, 2.0], [1e-4, -2e-4, 1.0]])
    else:
        kw["meters_per_pixel"] = 0.05
    if seed >= 2:
        kw["agent_radius"] = 0.04
    nav = NavMesh.from_mask(mask, **kw)  # type: ignore[arg-type]
    assert nav.n_components >= 1
    _check_domain(nav, GeodesicOracle(nav.geometry), rng, 30, "noisy masks")
    # The fast paths (triangular expansion, cached triangle/corner visibility
    # classes) give the same answers as plain straight walks.
    S = nav.random_points(2000, seed=rng)
    G = nav.random_points(2000, seed=rng)
    plain = NavMesh(nav.vertices, nav.triangles)
    plain._use_state = False
    plain._use_expansion = False
    np.testing.assert_allclose(nav.path_length(S, G), plain.path_length(S, G), rtol=1e-12)
    from crowdes.navmesh import _kernels as K

    args = (nav._nv, nav._np, nav._nprev, nav._nnext, nav._ncomp, nav._fan_start, nav._fan,
            nav._wedge_of, nav._vn_start, nav._vn)
    mesh = (nav.vertices, nav.triangles, nav.neighbors)
    e1 = K.node_graph(*args, True, *mesh)
    e2 = K.node_graph(*args, False, *mesh)
    fast = set(zip(e1[0].tolist(), e1[1].tolist(), strict=True))
    walks = set(zip(e2[0].tolist(), e2[1].tolist(), strict=True))
    assert walks <= fast  # the expansion also keeps lines that graze a wall exactly
    oracle = GeodesicOracle(nav.geometry)
    extra = np.array(sorted(fast - walks), dtype=np.int64).reshape(-1, 2)
    if len(extra):
        assert oracle.visible(nav._np[extra[:, 0]], nav._np[extra[:, 1]]).all()


def test_report_worst_error() -> None:
    # Runs last in this file; the figure goes into the closing note.
    print("worst relative path-length error per family:", {k: f"{v:.2e}" for k, v in WORST.items()})
    assert all(v <= REL_TOL for v in WORST.values())
