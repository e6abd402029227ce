"""Navmesh speed benchmark on the five real ETH/UCY walkable masks.

For each NSP ``oracle.png`` mask (1 = walkable, 0.05 m per pixel) it prints:

* build time of ``NavMesh.from_mask`` (median of repeats, warm numba cache),
  vertices / triangles / reflex corners;
* ``control_points`` queries per second on random walkable start/goal pairs
  (every goal distinct, one batch), and for 10,000 agents whose goals are
  cached (what a simulator rollout sees from its second step on);
* the same queries answered by a grid baseline, ``skimage.graph.MCP_Geometric``
  (8-connected geodesic on the pixel grid, one Dijkstra + traceback per
  query, then the point at the same arc length along the pixel path), on a
  subset: both rates, their ratio and the mean relative path-length
  difference (grid - mesh) / mesh. The grid is only approximate: its
  8-connected moves overestimate Euclidean lengths by up to ~8 %.

Targets (issue 3): build <= 0.3 s per mask; >= 20,000 control_points/s (aim 50,000).

Usage::

    OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 python benchmarks/bench_navmesh.py [--data-dir D]
        [--queries 100000] [--grid-queries 200] [--seed 0]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from PIL import Image
from skimage.graph import MCP_Geometric

from crowdes.navmesh import NavMesh

SCENES = ("eth", "hotel", "univ", "zara1", "zara2")
MPP = 0.05
PACE_HORIZON = 2.6  # metres: ~1.3 m/s x 2 s, the paper's control-point distance


def _default_data_dir() -> Path:
    env = os.environ.get("CROWDES_DATA")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[2] / "shared" / "data"


def _grid_control_point(
    mask: np.ndarray, start_px: np.ndarray, goal_px: np.ndarray, dist_m: float
) -> tuple[float, np.ndarray]:
    """Grid geodesic length (m) and control point (world m) for one query."""
    costs = np.where(mask, 1.0, np.inf)
    m = MCP_Geometric(costs, fully_connected=True)
    s = (int(start_px[1]), int(start_px[0]))
    g = (int(goal_px[1]), int(goal_px[0]))
    cum, _ = m.find_costs([s], [g])
    length = float(cum[g]) * MPP
    rc = np.asarray(m.traceback(g), float)  # (K, 2) row, col from start to goal
    pts = rc[:, ::-1] * MPP
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    cum_len = np.concatenate([[0.0], np.cumsum(seg)])
    if len(seg) == 0 or dist_m >= cum_len[-1]:
        return length, pts[-1]
    i = int(np.searchsorted(cum_len, dist_m, side="right")) - 1
    f = (dist_m - cum_len[i]) / max(seg[i], 1e-300)
    return length, pts[i] + f * (pts[i + 1] - pts[i])


def bench_scene(name: str, data_dir: Path, n_queries: int, n_grid: int, seed: int) -> dict[str, float]:
    img = np.asarray(Image.open(data_dir / "eth_ucy" / "maps_nsp" / name / "oracle.png"))
    mask = img == 1
    t0 = time.perf_counter()
    nav = NavMesh.from_mask(mask, meters_per_pixel=MPP)
    cold = time.perf_counter() - t0
    times = []
    for _ in range(7):
        t0 = time.perf_counter()
        nav = NavMesh.from_mask(mask, meters_per_pixel=MPP)
        times.append(time.perf_counter() - t0)
    build = statistics.median(times)

    rng = np.random.default_rng(seed)

    def walkable_points(n: int) -> np.ndarray:
        # random mesh points whose pixel is walkable in the mask too (fair to the grid)
        out: list[np.ndarray] = []
        need = n
        while need > 0:
            p = nav.random_points(2 * need + 16, seed=rng)
            px = np.rint(p / MPP).astype(int)
            ok = mask[np.clip(px[:, 1], 0, mask.shape[0] - 1), np.clip(px[:, 0], 0, mask.shape[1] - 1)]
            out.append(p[ok][:need])
            need -= len(out[-1])
        return np.concatenate(out)

    P = walkable_points(2 * n_queries)
    S, G = P[:n_queries], P[n_queries:]
    # warm-up (JIT already cached; this fills nothing that the timed run reuses)
    NavMesh.from_mask(mask, meters_per_pixel=MPP).control_points(S[:100], G[:100], PACE_HORIZON)
    fresh = NavMesh.from_mask(mask, meters_per_pixel=MPP)  # empty goal cache
    t0 = time.perf_counter()
    C = fresh.control_points(S, G, PACE_HORIZON)
    t_cp = time.perf_counter() - t0
    # a rollout step: the same agents' goals again (the LRU goal cache holds
    # ~2**21 / corners goals, so time a batch that fits: 10,000 agents)
    m = min(10_000, len(S))
    fresh.control_points(S[:m], G[:m], PACE_HORIZON)
    t0 = time.perf_counter()
    fresh.control_points(S[:m] + 0.01, G[:m], PACE_HORIZON)  # agents moved, goals cached
    t_cached = (time.perf_counter() - t0) * len(S) / m
    t0 = time.perf_counter()
    L = fresh.path_length(S, G)
    t_pl = time.perf_counter() - t0
    assert np.all(np.isfinite(C)) and np.all(np.isfinite(L))

    k = min(n_grid, len(S))
    g_len = np.empty(k)
    g_cp = np.empty((k, 2))
    sp = np.rint(S[:k] / MPP).astype(int)
    gp = np.rint(G[:k] / MPP).astype(int)
    t0 = time.perf_counter()
    for i in range(k):
        g_len[i], g_cp[i] = _grid_control_point(mask, sp[i], gp[i], PACE_HORIZON)
    t_grid = time.perf_counter() - t0
    finite = np.isfinite(g_len) & (L[:k] > 0.5)
    rel = (g_len[finite] - L[:k][finite]) / L[:k][finite]
    cp_gap = np.linalg.norm(g_cp - C[:k], axis=1)
    return {
        "cold": cold,
        "build": build,
        "verts": len(nav.vertices),
        "tris": len(nav.triangles),
        "corners": nav.n_corners,
        "n": len(S),
        "qps": len(S) / t_cp,
        "qps_cached": len(S) / t_cached,
        "qps_len": len(S) / t_pl,
        "grid_qps": k / t_grid,
        "ratio": (len(S) / t_cp) / (k / t_grid),
        "rel_mean": float(np.mean(rel)),
        "rel_absmax": float(np.max(np.abs(rel))),
        "cp_gap": float(np.median(cp_gap)),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data-dir", type=Path, default=_default_data_dir())
    ap.add_argument("--queries", type=int, default=100_000)
    ap.add_argument("--grid-queries", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if not (args.data_dir / "eth_ucy" / "maps_nsp").is_dir():
        print(f"data not found under {args.data_dir} (set --data-dir or CROWDES_DATA)", file=sys.stderr)
        return 2
    print(
        f"navmesh benchmark: {args.queries} random walkable control_points queries per mask "
        f"(distance {PACE_HORIZON} m), grid baseline on {args.grid_queries}; {MPP} m/px; "
        f"threads OMP={os.environ.get('OMP_NUM_THREADS', '-')} NUMBA={os.environ.get('NUMBA_NUM_THREADS', '-')}"
    )
    head = (
        f"{'scene':6} {'build s':>8} {'cold s':>7} {'verts':>5} {'tris':>5} {'corn':>5} "
        f"{'cp q/s':>10} {'cached q/s':>11} {'len q/s':>10} {'grid q/s':>9} {'ratio':>8} "
        f"{'grid-mesh rel':>13} {'cp gap m':>8}"
    )
    print(head)
    print("-" * len(head))
    ok = True
    for name in SCENES:
        r = bench_scene(name, args.data_dir, args.queries, args.grid_queries, args.seed)
        ok &= r["build"] <= 0.3 and r["qps"] >= 20_000
        print(
            f"{name:6} {r['build']:8.4f} {r['cold']:7.3f} {r['verts']:5d} {r['tris']:5d} {r['corners']:5d} "
            f"{r['qps']:10,.0f} {r['qps_cached']:11,.0f} {r['qps_len']:10,.0f} {r['grid_qps']:9,.1f} "
            f"{r['ratio']:8,.0f} {r['rel_mean']:+13.4f} {r['cp_gap']:8.3f}"
        )
    print(
        "build = median of 7 warm builds; cold = first build in this process (numba cache load). "
        "ratio = cp q/s / grid q/s. grid-mesh rel = mean (grid - mesh) / mesh path length; "
        "cp gap = median distance between the two control points."
    )
    print("targets (build <= 0.3 s, >= 20,000 q/s):", "met" if ok else "NOT met")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
