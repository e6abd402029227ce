"""Soak test of ``CrowdES.stream``: does memory plateau over a long run? (issue 20)

Streams ``--hours`` simulated hours (default 24: 8640 chunks of 50 frames at 5 fps) of the
built-in campus with a small fixed population (``Controls(population=--population)``, default
3, so that a day runs in minutes on one core: the memory question is about what the stream
*keeps*, which a small crowd exercises the same way), and every ``--every`` chunks samples

* RSS (``/proc/self/statm``; ``resource.getrusage`` peak where /proc is missing),
* live Python objects (``len(gc.get_objects())`` after a ``gc.collect()``),
* the stream's agent slots (``CrowdStream.n_slots``) and
* the navmesh route cache fill (entries / cap; its a bounded LRU of goal tables).

It prints a table and a verdict, in the style of the other benchmarks (a ratio against a
reference measured in the same run): the RSS slope over the last half of the run in MB per
simulated hour, against the slope over the first half (where caches fill). ``plateau`` when the
last-half slope is under ``--tolerance`` MB/h (default 0.25: < 6 MB a day), else ``grows``; the
same verdict is given for RSS net of the route cache's tables (bounded by its cap, ~32 MB, which a
3-agent campus fills in ~90 simulated hours: until then it grows RSS in a straight line).

    python benchmarks/soak_stream.py [--hours 24] [--population 3] [--every 360] [--seed 0]
"""

from __future__ import annotations

import argparse
import gc
import os
import resource
import sys
import time
from typing import Any

import numpy as np
import torch


def rss_mb() -> float:
    """Resident set size now (MB); the peak so far where /proc is missing."""
    try:
        with open("/proc/self/statm", encoding="ascii") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except OSError:
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return peak / 2**20 if sys.platform == "darwin" else peak / 2**10


def cache_fill(nav: Any) -> tuple[int, int, float]:
    """(entries, cap, MB of tables) of the navmesh's goal-table LRU (no public accessor yet: read only)."""
    cache = getattr(nav, "_goal_cache", None)
    if cache is None:
        return -1, -1, 0.0
    mb = sum(a.nbytes for v in cache.values() for a in v) / 2**20
    return len(cache), int(getattr(nav, "_goal_cache_max", -1)), mb


def slope(h: np.ndarray, y: np.ndarray) -> float:
    """Least-squares slope of y over h (MB per hour)."""
    return float(np.polyfit(h, y, 1)[0]) if h.size >= 2 else 0.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--hours", type=float, default=24.0, help="simulated hours (default 24)")
    ap.add_argument("--population", type=int, default=3, help="fixed crowd size (default 3)")
    ap.add_argument("--every", type=int, default=360, help="sample every N chunks (default 360 = 30 min)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tolerance", type=float, default=0.25, help="plateau: last-half slope under this MB/h")
    args = ap.parse_args()
    if not (args.hours > 0 and args.population >= 0 and args.every >= 1):
        ap.error("--hours must be > 0, --population >= 0, --every >= 1")
    torch.set_num_threads(1)
    from crowdes import Controls, CrowdES

    model = CrowdES.from_pretrained()
    s = model.stream("campus", Controls(population=args.population), seed=args.seed, chunk_frames=50)
    chunk_h = s.chunk_frames / model.fps / 3600.0
    n_chunks = int(np.ceil(args.hours / chunk_h))
    rows = []
    t0 = time.perf_counter()
    n_rows = n_agents = 0
    for k in range(n_chunks + 1):
        if k % args.every == 0:
            gc.collect()
            fill, cap, cmb = cache_fill(s.navmesh)
            rows.append((k * chunk_h, rss_mb(), len(gc.get_objects()), s.n_slots, fill, cap, cmb,
                         time.perf_counter() - t0))
        if k == n_chunks:
            break
        w = next(s)
        n_rows += w.tracks.n_rows
        n_agents += len(w.arrivals)
    a = np.array([(r[0], r[1], r[1] - r[6]) for r in rows])
    print(f"soak: campus, population {args.population}, {n_chunks} chunks of 50 frames = "
          f"{n_chunks * chunk_h:.1f} simulated h, {n_agents} agents, {n_rows:,} rows, "
          f"{rows[-1][7]:.0f} s wall")
    print(f"{'sim h':>6} {'RSS MB':>8} {'objects':>9} {'slots':>6} {'route cache':>13} {'cache MB':>9} {'wall s':>7}")
    for h, mb, objs, slots, fill, cap, cmb, wall in rows:
        print(f"{h:6.1f} {mb:8.1f} {objs:9d} {slots:6d} {fill:6d}/{cap:<6d} {cmb:9.2f} {wall:7.0f}")
    half = a[:, 0] >= a[-1, 0] / 2
    first, last = slope(a[~half, 0], a[~half, 1]), slope(a[half, 0], a[half, 1])
    objs = np.array([r[2] for r in rows], np.float64)
    print(f"RSS slope: first half {first:+.3f} MB/h, last half {last:+.3f} MB/h "
          f"(ratio last / first {last / first if first else float('nan'):.2f}); "
          f"live objects {int(objs[0])} -> {int(objs[-1])} ({objs[-1] / objs[0]:.3f}x)")
    net = slope(a[half, 0], a[half, 2])  # what is not the (capped) route cache
    cap_mb = rows[-1][6] / max(rows[-1][4], 1) * rows[-1][5]
    print(f"RSS net of the route cache: last-half slope {net:+.3f} MB/h; the cache is capped at {rows[-1][5]} "
          f"entries = ~{cap_mb:.0f} MB ({100 * rows[-1][4] / max(rows[-1][5], 1):.0f} % full now)")
    verdict = "plateau" if last < args.tolerance else "grows"
    print(f"verdict: {verdict} (last-half RSS slope {last:+.3f} MB/h vs tolerance {args.tolerance} MB/h; "
          f"net of the route cache: {'plateau' if net < args.tolerance else 'grows'}; peak RSS {a[:, 1].max():.1f} MB)")


if __name__ == "__main__":
    main()
