"""``crowdes.navmesh.NavMesh``: building, queries, control points, sampling, I/O, bad input."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon, box

from crowdes.errors import CrowdESError, NavMeshError
from crowdes.navmesh import NavMesh


def _room_mask() -> np.ndarray:
    """40x60 room (1 px walls of obstacle around) with a wall from the top."""
    m = np.zeros((40, 60), bool)
    m[2:38, 2:58] = True
    m[2:30, 29:31] = False
    return m


@pytest.fixture(scope="module")
def room() -> NavMesh:
    return NavMesh.from_mask(_room_mask(), meters_per_pixel=0.1)


# ------------------------------------------------------------------ building
def test_from_mask_basic_attributes(room: NavMesh) -> None:
    V, T = room.vertices, room.triangles
    assert V.ndim == 2 and V.shape[1] == 2 and V.dtype == np.float64
    assert T.ndim == 2 and T.shape[1] == 3 and np.issubdtype(T.dtype, np.integer)
    a, b, c = V[T[:, 0]], V[T[:, 1]], V[T[:, 2]]
    area2 = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    assert np.all(area2 > 0)  # counter-clockwise
    assert room.n_components == 1
    # area of the 0.5-iso region of the mask, up to the 1 px simplification
    assert room.area == pytest.approx(_room_mask().sum() * 0.01, rel=0.03)
    # neighbours are symmetric
    N = room.neighbors
    for t in range(len(T)):
        for i in range(3):
            if N[t, i] >= 0:
                assert t in N[N[t, i]]
    tm = room.to_trimesh()
    assert tm.faces.shape == T.shape
    assert float(tm.area) == pytest.approx(room.area)


def test_homography_maps_vertices() -> None:
    m = _room_mask()
    nav_px = NavMesh.from_mask(m)
    h = np.array([[0.02, 0.003, 1.0], [-0.001, 0.03, 2.0], [1e-5, 2e-4, 1.0]])
    nav_h = NavMesh.from_mask(m, homography=h)
    # the world region is the image of the pixel region (same polygon, mapped vertices)
    px = nav_px.geometry
    mapped = shapely.transform(
        px, lambda xy: (np.c_[xy, np.ones(len(xy))] @ h.T)[:, :2] / (np.c_[xy, np.ones(len(xy))] @ h.T)[:, 2:]
    )
    assert mapped.symmetric_difference(nav_h.geometry).area < 1e-9 * nav_h.area
    assert nav_h.homography is not None and np.allclose(nav_h.homography, h)
    # meters_per_pixel is the homography diag(s, s, 1)
    nav_s = NavMesh.from_mask(m, meters_per_pixel=0.1)
    nav_d = NavMesh.from_mask(m, homography=np.diag([0.1, 0.1, 1.0]))
    np.testing.assert_allclose(nav_s.vertices, nav_d.vertices)


def test_mirroring_homography_y_up() -> None:
    # world y pointing up (det < 0) mirrors the mesh; lengths are unchanged
    m = _room_mask()
    a = NavMesh.from_mask(m, meters_per_pixel=0.1)
    b = NavMesh.from_mask(m, homography=np.array([[0.1, 0, 0], [0, -0.1, 4.0], [0, 0, 1]]))
    assert b.area == pytest.approx(a.area, rel=1e-12)
    S = a.random_points(200, seed=0)
    G = a.random_points(200, seed=1)
    mirror = np.array([1.0, -1.0])
    Lb = b.path_length(S * mirror + [0, 4.0], G * mirror + [0, 4.0])
    np.testing.assert_allclose(Lb, a.path_length(S, G), rtol=1e-9)


@pytest.mark.parametrize(("seed", "sigma"), [(0, 3.0), (4, 2.5)])
def test_simplification_never_cuts_more_than_tolerance(seed: int, sigma: float) -> None:
    # (seed 4: a mask where GEOS's own simplifiers move a ring by 0.51 px at tolerance 0.35)
    from scipy.ndimage import gaussian_filter

    m = gaussian_filter(np.random.default_rng(seed).random((70, 90)), sigma) > 0.5
    exact = NavMesh.from_mask(m, simplify_tolerance=0.0).geometry
    ex_pts = shapely.points(shapely.get_coordinates(exact.boundary))
    n_exact = len(shapely.get_coordinates(exact))
    for tol in (0.35, 0.5, 1.0, 2.0):
        simp = NavMesh.from_mask(m, simplify_tolerance=tol).geometry
        assert len(shapely.get_coordinates(simp)) < n_exact
        # no part of either region is farther than tol from the other one
        assert simp.difference(exact.buffer(tol + 1e-9)).area < 1e-9
        assert exact.difference(simp.buffer(tol + 1e-9)).area < 1e-9
        # every original border point stays within tol of the simplified border
        assert shapely.distance(simp.boundary, ex_pts).max() <= tol + 1e-9


def test_pixel_centres_keep_their_side() -> None:
    # Marching-squares contours pass >= 0.5/sqrt(2) px from every pixel centre, so a
    # tolerance below that classifies every pixel centre exactly as the mask does.
    from scipy.ndimage import gaussian_filter

    m = gaussian_filter(np.random.default_rng(4).random((70, 90)), 2.5) > 0.5
    nav = NavMesh.from_mask(m, meters_per_pixel=0.05, simplify_tolerance=0.35)
    rr, cc = np.mgrid[0 : m.shape[0], 0 : m.shape[1]]
    inside = nav.contains(np.column_stack([cc.ravel(), rr.ravel()]) * 0.05).reshape(m.shape)
    np.testing.assert_array_equal(inside, m)


def test_from_polygons_rings_and_shapely() -> None:
    outer = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float)
    hole = np.array([[4, 4], [6, 4], [6, 6], [4, 6]], float)
    a = NavMesh.from_polygons([(outer, hole)])
    b = NavMesh.from_polygons(Polygon(outer, [hole]))
    c = NavMesh.from_polygons([outer, outer + np.array([20.0, 0.0])])  # two islands
    assert a.area == pytest.approx(96.0) and b.area == pytest.approx(96.0)
    assert c.n_components == 2 and c.area == pytest.approx(200.0)
    assert not a.contains(np.array([[5.0, 5.0]]))[0]
    # overlapping polygons merge
    d = NavMesh.from_polygons([box(0, 0, 2, 2), box(1, 0, 3, 2)])
    assert d.area == pytest.approx(6.0) and d.n_components == 1


def test_nested_island_in_hole_in_room() -> None:
    # walkable frame > obstacle block > walkable courtyard inside it > pillar in the courtyard
    m = np.zeros((60, 60), bool)
    m[2:58, 2:58] = True
    m[15:45, 15:45] = False
    m[22:38, 22:38] = True
    m[28:32, 28:32] = False
    nav = NavMesh.from_mask(m, meters_per_pixel=1.0, simplify_tolerance=0.0)
    assert nav.n_components == 2
    pts = np.array([[5.0, 5.0], [20.0, 20.0], [25.0, 25.0], [30.0, 30.0]])
    np.testing.assert_array_equal(nav.contains(pts), [True, False, True, False])
    c = nav.component(pts)
    assert c[0] != c[2] and c[0] >= 0 and c[2] >= 0
    assert nav.area == pytest.approx(56**2 - 30**2 + 16**2 - 4**2, rel=0.01)


def test_manifold_engine_gives_same_region() -> None:
    pytest.importorskip("manifold3d")  # the fallback engine (dev extra)
    from crowdes.navmesh import _build

    poly = box(0, 0, 10, 10).difference(box(3, 3, 5, 5)).difference(box(6, 3, 8, 5))
    V1, T1, _ = _build._build_arrays([poly], "earcut")
    V2, T2, _ = _build._build_arrays([poly], "manifold")
    a = NavMesh(V1, T1)
    b = NavMesh(V2, T2)
    assert a.area == pytest.approx(b.area) == pytest.approx(poly.area)
    S = a.random_points(100, seed=0)
    G = a.random_points(100, seed=1)
    np.testing.assert_allclose(a.path_length(S, G), b.path_length(S, G), rtol=1e-9)


def test_save_load_roundtrip(tmp_path, room: NavMesh) -> None:  # type: ignore[no-untyped-def]
    p = tmp_path / "mesh.npz"
    room.save(p)
    back = NavMesh.load(p)
    np.testing.assert_array_equal(back.vertices, room.vertices)
    np.testing.assert_array_equal(back.triangles, room.triangles)
    assert back.agent_radius == room.agent_radius and back.mask_shape == room.mask_shape
    S = room.random_points(50, seed=1)
    G = room.random_points(50, seed=2)
    np.testing.assert_array_equal(back.path_length(S, G), room.path_length(S, G))
    with pytest.raises(NavMeshError, match="no such"):
        NavMesh.load(tmp_path / "missing.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(NavMeshError, match="not a crowdes navmesh"):
        NavMesh.load(tmp_path / "junk.npz")


# ------------------------------------------------------------------ point queries
def test_contains_component_nearest(room: NavMesh) -> None:
    pts = np.array([[1.0, 1.0], [3.0, 1.0], [-1.0, 1.0], [3.0, 5.0], [100.0, 0.0]])
    np.testing.assert_array_equal(room.contains(pts), [True, False, False, False, False])
    np.testing.assert_array_equal(room.component(pts), [0, -1, -1, -1, -1])
    q = room.nearest_walkable(pts)
    assert room.contains(q).all()
    np.testing.assert_array_equal(q[0], pts[0])  # walkable points are unchanged
    d = np.linalg.norm(q - pts, axis=1)
    ref = shapely.distance(room.geometry, shapely.points(pts))
    np.testing.assert_allclose(d, ref, atol=1e-5)
    # a single (2,) point is accepted
    assert room.contains(np.array([1.0, 1.0])).shape == (1,)


def test_random_points_uniform_and_weighted(room: NavMesh) -> None:
    P = room.random_points(4000, seed=0)
    assert P.shape == (4000, 2) and room.contains(P).all()
    np.testing.assert_array_equal(P, room.random_points(4000, seed=0))
    # uniform by area: the share in the left half matches its area share
    left = room.geometry.intersection(box(-1, -1, 2.95, 5))
    share = np.mean(P[:, 0] < 2.95)
    assert share == pytest.approx(left.area / room.area, abs=0.03)
    # weighted: all mass on a 3x3 pixel block
    w = np.zeros((40, 60))
    w[34:37, 10:13] = 1.0
    Q = room.random_points(500, seed=1, weights=w)
    assert room.contains(Q).all()
    assert np.all((Q[:, 0] >= 0.95 - 1e-9) & (Q[:, 0] <= 1.25 + 1e-9))
    assert np.all((Q[:, 1] >= 3.35 - 1e-9) & (Q[:, 1] <= 3.65 + 1e-9))
    with pytest.raises(NavMeshError, match="shape"):
        room.random_points(3, weights=np.ones((3, 3)))
    with pytest.raises(NavMeshError, match="no mass"):
        room.random_points(3, weights=np.zeros((40, 60)))
    with pytest.raises(NavMeshError):
        room.random_points(-1)


# ------------------------------------------------------------------ paths
def test_shortest_path_properties(room: NavMesh) -> None:
    s = np.array([1.0, 1.0])
    g = np.array([5.0, 1.0])
    path = room.shortest_path(s, g)
    np.testing.assert_array_equal(path[0], s)
    np.testing.assert_array_equal(path[-1], g)
    assert len(path) >= 3  # bends around the wall end
    dom = room.geometry.buffer(1e-9)
    assert dom.covers(shapely.LineString(path))
    L = np.linalg.norm(np.diff(path, axis=0), axis=1).sum()
    assert L == pytest.approx(room.path_length(s[None], g[None])[0], rel=1e-12)
    # straight when visible
    p2 = room.shortest_path(np.array([0.5, 3.5]), np.array([5.0, 3.5]))
    assert len(p2) == 2
    # same point
    p3 = room.shortest_path(s, s)
    assert p3.shape == (2, 2) and np.all(p3 == s)


def test_islands_and_outside() -> None:
    m = np.zeros((20, 50), bool)
    m[2:18, 2:20] = True
    m[2:18, 30:48] = True
    nav = NavMesh.from_mask(m, meters_per_pixel=1.0, simplify_tolerance=0.0)
    assert nav.n_components == 2
    a = np.array([5.0, 5.0])
    b = np.array([40.0, 5.0])
    assert np.isinf(nav.path_length(a[None], b[None])[0])
    with pytest.raises(NavMeshError, match="different islands"):
        nav.shortest_path(a, b)
    out = np.array([25.0, 5.0])
    with pytest.raises(NavMeshError, match="outside"):
        nav.shortest_path(out, a)
    assert np.isinf(nav.path_length(out[None], a[None])[0])
    # snap=True projects the off-mesh start onto the nearest island first
    near_left = np.array([22.0, 5.0])  # closest island: the left one (edge x = 19.5)
    L = nav.path_length(near_left[None], a[None], snap=True)[0]
    assert L == pytest.approx(19.5 - 5.0, abs=1e-4)
    assert np.isinf(nav.path_length(out[None], a[None], snap=True)[0])  # snaps to the right one


# ------------------------------------------------------------------ control points
def test_control_points_along_path_and_extrapolation(room: NavMesh) -> None:
    rng = np.random.default_rng(3)
    S = room.random_points(300, seed=rng)
    G = room.random_points(300, seed=rng)
    d = rng.uniform(0.0, 8.0, 300)
    C = room.control_points(S, G, d)
    L = room.path_length(S, G)
    for k in range(300):
        path = room.shortest_path(S[k], G[k])
        seg = np.diff(path, axis=0)
        ln = np.linalg.norm(seg, axis=1)
        cum = np.concatenate([[0.0], np.cumsum(ln)])
        if d[k] <= cum[-1]:
            i = min(int(np.searchsorted(cum, d[k], side="right")) - 1, len(ln) - 1)
            while ln[i] == 0:
                i -= 1
            exp = path[i] + seg[i] / ln[i] * (d[k] - cum[i])
        else:  # past the goal, along the last segment
            j = np.flatnonzero(ln > 0)[-1]
            exp = path[-1] + seg[j] / ln[j] * (d[k] - cum[-1])
        np.testing.assert_allclose(C[k], exp, atol=1e-7)
        assert cum[-1] == pytest.approx(L[k], rel=1e-12)
    # scalar distance, shared single goal, cache hit gives identical answers
    C1 = room.control_points(S, G[0], 1.3)
    C2 = room.control_points(S, np.repeat(G[:1], 300, axis=0), 1.3)
    np.testing.assert_array_equal(C1, C2)
    # zero distance returns the position; start == goal returns the goal
    np.testing.assert_allclose(room.control_points(S[:5], G[:5], 0.0), S[:5], atol=1e-8)
    np.testing.assert_allclose(room.control_points(S[:5], S[:5], 2.0), S[:5], atol=1e-8)


def test_control_points_off_mesh_and_other_island() -> None:
    m = np.zeros((20, 50), bool)
    m[2:18, 2:20] = True
    m[2:18, 30:48] = True
    nav = NavMesh.from_mask(m, meters_per_pixel=1.0, simplify_tolerance=0.0)
    pos = np.array([[5.0, 10.0], [-3.0, 10.0], [5.0, 10.0]])
    goals = np.array([[15.0, 10.0], [15.0, 10.0], [40.0, 10.0]])
    C = nav.control_points(pos, goals, 2.0)
    # 1) straight towards the goal
    np.testing.assert_allclose(C[0], [7.0, 10.0], atol=1e-6)
    # 2) projected onto the mesh (x = 1.5) then 2 m on
    np.testing.assert_allclose(C[1], [3.5, 10.0], atol=1e-4)
    # 3) goal on the other island -> heads for the closest point of its own island
    np.testing.assert_allclose(C[2], [7.0, 10.0], atol=1e-4)
    far = nav.control_points(pos[2:], goals[2:], 100.0)  # extrapolates past the substitute goal
    assert far[0, 0] > 19.5


def test_control_points_return_length_is_path_length(room: NavMesh) -> None:
    rng = np.random.default_rng(4)
    S = room.random_points(200, seed=rng)
    G = room.random_points(200, seed=rng)
    C, L = room.control_points(S, G, 2.0, return_length=True)
    np.testing.assert_array_equal(C, room.control_points(S, G, 2.0))
    np.testing.assert_array_equal(L, room.path_length(S, G))
    # off the mesh or across islands: inf, as path_length without snapping, while the points snap
    m = np.zeros((20, 50), bool)
    m[2:18, 2:20] = True
    m[2:18, 30:48] = True
    nav = NavMesh.from_mask(m, meters_per_pixel=1.0, simplify_tolerance=0.0)
    pos = np.array([[5.0, 10.0], [-3.0, 10.0], [5.0, 10.0], [5.0, 10.0]])
    goals = np.array([[15.0, 10.0], [15.0, 10.0], [40.0, 10.0], [15.0, -5.0]])
    C, L = nav.control_points(pos, goals, 2.0, return_length=True)
    np.testing.assert_array_equal(C, nav.control_points(pos, goals, 2.0))
    np.testing.assert_array_equal(L, nav.path_length(pos, goals))
    assert L[0] == pytest.approx(10.0, abs=1e-4) and np.isinf(L[1:]).all()
    C0, L0 = nav.control_points(pos[:0], goals[:0], 2.0, return_length=True)
    assert C0.shape == (0, 2) and L0.shape == (0,)


# ------------------------------------------------------------------ bad input
@pytest.mark.parametrize(
    ("mask", "match"),
    [
        (np.zeros((0, 5), bool), "empty"),
        (np.zeros((10, 10), bool), "no walkable"),
        (np.ones((4, 4, 2), bool), "2-D"),
        (np.ones((10, 10), np.uint8), "dtype bool"),
        ([[True, True], [True, True]], "numpy array"),
    ],
)
def test_bad_masks(mask, match: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(NavMeshError, match=match):
        NavMesh.from_mask(mask)


def test_bad_build_arguments() -> None:
    m = _room_mask()
    with pytest.raises(NavMeshError, match="singular"):
        NavMesh.from_mask(m, homography=np.array([[1.0, 2, 0], [2, 4, 0], [0, 0, 1]]))
    with pytest.raises(NavMeshError, match="3x3"):
        NavMesh.from_mask(m, homography=np.eye(2))
    with pytest.raises(NavMeshError, match="NaN"):
        NavMesh.from_mask(m, homography=np.full((3, 3), np.nan))
    with pytest.raises(NavMeshError, match="positive"):
        NavMesh.from_mask(m, meters_per_pixel=-1.0)
    with pytest.raises(NavMeshError, match="not both"):
        NavMesh.from_mask(m, meters_per_pixel=1.0, homography=np.eye(3))
    with pytest.raises(NavMeshError, match="nothing walkable"):
        NavMesh.from_mask(m, meters_per_pixel=0.1, agent_radius=5.0)
    with pytest.raises(NavMeshError, match="infinity"):
        NavMesh.from_mask(m, homography=np.array([[1.0, 0, 0], [0, 1, 0], [0.1, 0, -1]]))
    with pytest.raises(NavMeshError):
        NavMesh.from_polygons([np.array([[0.0, 0.0], [1.0, np.nan], [0.0, 1.0]])])
    with pytest.raises(NavMeshError):
        NavMesh.from_polygons([np.zeros((2, 2))])
    with pytest.raises(NavMeshError):
        NavMesh.from_polygons(42)
    assert issubclass(NavMeshError, CrowdESError)


def test_bad_query_points(room: NavMesh) -> None:
    nan = np.array([[1.0, np.nan]])
    ok = np.array([[1.0, 1.0]])
    for fn in (room.contains, room.nearest_walkable, room.component):
        with pytest.raises(NavMeshError, match="not finite"):
            fn(nan)
    with pytest.raises(NavMeshError, match="not finite"):
        room.path_length(nan, ok)
    with pytest.raises(NavMeshError, match="not finite"):
        room.control_points(ok, nan, 1.0)
    with pytest.raises(NavMeshError, match="shape"):
        room.contains(np.zeros((3, 3)))
    with pytest.raises(NavMeshError, match="same length"):
        room.path_length(np.zeros((3, 2)) + 1, np.zeros((2, 2)) + 1)
    with pytest.raises(NavMeshError, match="distance"):
        room.control_points(ok, ok, -1.0)
    with pytest.raises(NavMeshError, match="distance"):
        room.control_points(ok, ok, np.array([1.0, 2.0]))


def test_import_without_torch() -> None:
    code = (
        "import sys; import crowdes.navmesh; "
        "assert 'torch' not in sys.modules, 'torch imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_from_scene_matches_from_mask_and_names_a_scene_without_walkable() -> None:
    from crowdes.scene import Scene

    mask = np.zeros((40, 60), bool)
    mask[5:35, 5:55] = True
    h = np.diag([0.1, 0.1, 1.0])
    scene = Scene.from_walkable(mask, homography=h, name="box")
    a, b = NavMesh.from_scene(scene), NavMesh.from_mask(mask, homography=h)
    p = np.array([[1.0, 1.0], [3.0, 2.0]])
    assert np.allclose(a.path_length(p[0], p[1]), b.path_length(p[0], p[1]))
    bare = Scene(height=40, width=60, homography=h, name="bare")
    with pytest.raises(NavMeshError, match="scene 'bare' has no walkable map"):
        NavMesh.from_scene(bare)
    with pytest.raises(NavMeshError, match="recording 'x' has no walkable map"):
        NavMesh.from_scene(bare, what="recording 'x'")
