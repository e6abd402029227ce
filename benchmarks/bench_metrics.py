"""Speed of ``crowdes.metrics.evaluate`` against a straightforward reference.

The reference is computed the way the published evaluation does it: group-by
loops over agents and sampled frames, POT ``emd2`` on full cost matrices, and
``dtaidistance.dtw_ndim.distance_fast`` for every (generated, reference) pair.
Both run in the same process on the same input; the script prints both times,
the ratio, and checks that the values agree.

Usage:
    python benchmarks/bench_metrics.py [--shared ../shared] [--data-dir ../shared/data]
                                       [--univ-reference]

Timing: ``evaluate`` best of 3 after one warm-up run (JIT compilation / cache
load excluded), with numba's default threads and again on one thread (the
reference is single-threaded); the reference once. The load average is printed
at the start and the end: the numbers mean something only on a quiet machine.

Cases: the golden ZARA1 pair, and a UNIV-size pair
(students003 vs students001 from ``crowdes.datasets``, about 430 x 415 agents
at 25 fps) for which only crowdes is timed unless ``--univ-reference`` is given
(the reference needs minutes there).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from crowdes import CrowdScenario, Scene
from crowdes.metrics import evaluate

REPO = Path(__file__).resolve().parents[1]


def reference_evaluate(gen: CrowdScenario, ref: CrowdScenario, scene: Scene) -> dict[str, float]:
    """The published-style computation (slow on purpose: loops, full matrices)."""
    import ot
    from dtaidistance import dtw_ndim

    length = scene.length or ref.n_frames
    fps = int(scene.fps)
    q = 10
    w, h = scene.width, scene.height

    def emd(a: np.ndarray, b: np.ndarray) -> float:
        m = np.abs(a[:, None] - b[None, :])
        return float(ot.emd2(np.full(a.size, 1 / a.size), np.full(b.size, 1 / b.size), m, numItermax=10_000_000))

    def per_second(s: CrowdScenario) -> tuple[np.ndarray, ...]:
        dens, freq, cov, cnt = [], [], [], []
        for t in range(0, length, fps):
            m = s.frame == t
            cells: dict[tuple[int, int], set[int]] = {}
            for x, y, ty in zip(s.x[m], s.y[m], s.agent_type[m], strict=False):
                qx = min(max(int(np.floor(x / (w / q))), 0), q - 1)
                qy = int(np.floor(y / (h / q)))
                if 0 <= qy < q:
                    cells.setdefault((qx, qy), set()).add(int(ty))
            dens.append(m.sum() / q**2)
            freq.append(sum(len(v) for v in cells.values()) / q**2)
            cov.append(len(cells) / q**2)
            cnt.append(m.sum())
        return tuple(np.array(v, dtype=float) for v in (dens, freq, cov, cnt))

    gp, rp = gen.slice_frames(0, length), ref.slice_frames(0, length)
    dg, fg, cg, ng = per_second(gp)
    dr, fr, cr, nr = per_second(rp)
    out = {"density": emd(dg, dr), "frequency": emd(fg, fr), "coverage": emd(cg, cr)}
    ng, nr = ng[ng > 0], nr[nr > 0]
    out["population"] = emd(ng / nr.mean(), nr / nr.mean())
    gw, rw = gp.to_world(scene), rp.to_world(scene)

    def tracks(s: CrowdScenario) -> list[np.ndarray]:
        return [np.stack([s.x[s.agent_id == a], s.y[s.agent_id == a]], 1) for a in np.unique(s.agent_id)]

    tg, tr = tracks(gw), tracks(rw)

    def kin(ts: list[np.ndarray]) -> tuple[np.ndarray, ...]:
        v, a, d, tt = [], [], [], []
        for t in ts:
            st = np.linalg.norm(np.diff(t, axis=0), axis=1)
            v.append(st.mean() * fps)
            a.append(np.linalg.norm(np.diff(t, 2, axis=0), axis=1).mean() * fps * fps)
            d.append(st.sum())
            tt.append((len(t) - 1) / fps)
        return tuple(np.array(x) for x in (v, a, d, tt))

    kg, kr = kin(tg), kin(tr)
    comps = [emd(x / y.mean(), y / y.mean()) for x, y in zip(kg, kr, strict=False)]
    out["kinematics"] = float(np.mean(comps))
    dmat = np.array([[dtw_ndim.distance_fast(a, b) for b in tr] for a in tg])
    out["dtw"] = 0.5 * (dmat.min(1).mean() / fps + dmat.min(0).mean() / fps)
    out["diversity"] = 0.5 * (np.unique(dmat.argmin(1)).size / len(tr) + np.unique(dmat.argmin(0)).size / len(tg))
    hits = total = 0
    for f in np.unique(gw.frame):
        m = gw.frame == f
        p = np.stack([gw.x[m], gw.y[m]], 1)
        dd = np.linalg.norm(p[:, None] - p[None], axis=2) + np.eye(len(p)) * 1e9
        hits += int((dd.min(1) < 0.2).sum())
        total += len(p)
    out["collision"] = 100.0 * hits / total
    return out


def load_case(case: Path) -> tuple[CrowdScenario, CrowdScenario, Scene]:
    scene = Scene.from_json(case / "scene.json")
    gen = CrowdScenario.from_csv(case / "generated.csv.gz", fps=scene.fps, coords="pixel")
    ref = CrowdScenario.from_csv(case / "reference.csv.gz", fps=scene.fps, coords="pixel")
    return gen, ref, scene


def timed(fn, repeat: int = 1):  # type: ignore[no-untyped-def]
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", type=Path, default=REPO.parent / "shared")
    ap.add_argument("--data-dir", type=Path, default=None)
    ap.add_argument("--univ-reference", action="store_true", help="also time the reference on UNIV (minutes)")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    results: dict[str, dict[str, float]] = {}

    import numba

    threads = numba.get_num_threads()
    load0 = os.getloadavg()[0]
    gen, ref, scene = load_case(args.shared / "golden" / "metrics" / "zara01_vs_zara03")
    evaluate(gen, ref, scene=scene)  # warm-up: JIT compilation / cache load
    t_ours, rep = timed(lambda: evaluate(gen, ref, scene=scene), repeat=3)
    t_ref, ref_vals = timed(lambda: reference_evaluate(gen, ref, scene))
    # the reference is single-threaded: also time crowdes on one thread
    numba.set_num_threads(1)
    try:
        t_one, _ = timed(lambda: evaluate(gen, ref, scene=scene), repeat=3)
    finally:
        numba.set_num_threads(threads)
    ours = rep.to_dict()
    worst = max(abs(ours[k] - v) / max(abs(v), 1e-300) for k, v in ref_vals.items())
    print(f"ZARA1 golden ({gen.n_agents} x {ref.n_agents} agents, {scene.fps:g} fps)")
    print(f"  reference (POT emd2 + dtaidistance per pair + loops): {t_ref:8.3f} s")
    print(f"  crowdes.metrics.evaluate ({threads} threads):               {t_ours:8.3f} s")
    print(f"  speed-up: {t_ref / t_ours:.1f}x   (target >= 50x)   max relative difference {worst:.1e}")
    print(f"  crowdes.metrics.evaluate (1 thread):                  {t_one:8.3f} s   speed-up {t_ref / t_one:.1f}x")
    results["zara1"] = {"reference_s": t_ref, "crowdes_s": t_ours, "ratio": t_ref / t_ours, "max_rel_diff": worst,
                        "crowdes_1thread_s": t_one, "ratio_1thread": t_ref / t_one, "threads": threads}

    try:
        from crowdes.datasets import load
    except ImportError:  # pragma: no cover
        print("UNIV-size case skipped: crowdes.datasets not available")
    else:
        data_dir = args.data_dir or args.shared / "data"
        a, b = load("students003", data_dir), load("students001", data_dir)
        sc = a.scene
        ga = a.tracks.to_pixels(sc)
        gb = b.tracks.to_pixels(sc)
        univ_scene = Scene(height=sc.height, width=sc.width, homography=sc.homography, fps=a.native_fps,
                           length=max(ga.n_frames, gb.n_frames))
        evaluate(gb, ga, scene=univ_scene)
        t_u, _rep_u = timed(lambda: evaluate(gb, ga, scene=univ_scene), repeat=2)
        print(f"UNIV size (students001 {gb.n_agents} vs students003 {ga.n_agents} agents, {univ_scene.fps:g} fps, "
              f"{gb.n_rows + ga.n_rows} rows)")
        print(f"  crowdes.metrics.evaluate: {t_u:.3f} s   (target <= 3 s)")
        results["univ"] = {"crowdes_s": t_u}
        if args.univ_reference:
            t_ur, _ = timed(lambda: reference_evaluate(gb, ga, univ_scene))
            print(f"  reference: {t_ur:.1f} s   speed-up {t_ur / t_u:.1f}x")
            results["univ"].update({"reference_s": t_ur, "ratio": t_ur / t_u})
    load1 = os.getloadavg()[0]
    print(f"load average (1 min) at start / end: {load0:.2f} / {load1:.2f} on {os.cpu_count()} CPUs")
    results["load_average"] = {"start": load0, "end": load1}
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
