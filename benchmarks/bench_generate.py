"""Generation speed and streaming memory of ``CrowdES`` (issue 7 targets).

    python benchmarks/bench_generate.py [--duration 3600] [--gcs-duration 120] [--threads 1,2]

Cases, all on the built-in campus scene with the shipped default model and no data:

1. ETH/UCY scale: ``Controls(population=20)`` (the ETH/UCY recordings hold
   10-30 agents at a time) for ``--duration`` seconds at 5 fps. Target: one
   hour in <= 10 s on 2 cores (the paper reports 48 s per hour on an RTX 4090).
2. GCS scale: ``Controls(population=300)`` (>= 300 simultaneous agents).
   Target: >= 20x real time.
3. ``stream``: memory (tracemalloc, Python heap) after 10 and after 60
   minutes of crowd: flat means the same.

Cases 1 and 2 run once per torch thread count in ``--threads`` (the output
of a seed is identical for one thread count, not across thread counts).
References measured in the same run: real time (the real-time factor), and
SE-ORCA (surface emitter + ORCA, ``crowdes.baselines``) generating case 1 with
the same population (if the ``orca`` extra is installed). Wall time and
process CPU time are both printed, with the load average of the machine:
on a shared machine the CPU time is what an idle core would take.
"""

from __future__ import annotations

import argparse
import os
import time
import tracemalloc

import numpy as np
import torch

from crowdes import Controls, CrowdES, scenes

_CPU: list[float] = []


def _timed(fn):  # type: ignore[no-untyped-def]
    """(result, wall seconds); the process CPU seconds go to ``_CPU``."""
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    _CPU.append(time.process_time() - c0)
    return out, time.perf_counter() - t0


def _load() -> str:
    return "load average {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=3600.0, help="case 1 length (s)")
    ap.add_argument("--gcs-duration", type=float, default=120.0, help="case 2 length (s)")
    ap.add_argument("--stream-minutes", type=float, default=60.0, help="case 3 length (min)")
    ap.add_argument("--threads", default="1", help="comma-separated torch thread counts for cases 1-2 (e.g. 1,2)")
    ap.add_argument("--skip-orca", action="store_true")
    ap.add_argument("--skip-stream", action="store_true")
    args = ap.parse_args()
    threads = [int(t) for t in str(args.threads).split(",")]
    model = CrowdES.from_pretrained()
    scene = scenes.load("campus")
    torch.set_num_threads(threads[0])
    model.generate(scene, 10, Controls(population=5), seed=0, progress=False)  # warm caches / JIT
    print(f"device {model.device}, {os.cpu_count()} CPUs, {_load()}")
    for nt in threads:
        torch.set_num_threads(nt)
        print(f"--- torch threads {torch.get_num_threads()} ({_load()})")
        sc, dt = _timed(lambda: model.generate(scene, args.duration, Controls(population=20), seed=0,
                                               progress=False))
        cpu = _CPU[-1]
        per_frame = np.bincount(sc.frame).mean()
        per_hour, cpu_hour = dt * 3600.0 / args.duration, cpu * 3600.0 / args.duration
        print(f"[1] ETH/UCY scale: {args.duration:g} s, {sc.n_agents} agents, {per_frame:.1f} at a time: "
              f"{dt:.1f} s = {per_hour:.1f} s per hour ({args.duration / dt:.0f}x real time); "
              f"CPU time {cpu_hour:.1f} s per hour; target <= 10 s/h: "
              f"{'MET' if per_hour <= 10 else 'NOT MET'} ({per_hour / 10:.2f}x the target; "
              f"paper: 48 s/h on an RTX 4090)")
        if not args.skip_orca and nt == threads[0]:
            from crowdes.baselines import SEOrca, SurfaceEmitter, orca_available

            if orca_available():
                se = SEOrca(SurfaceEmitter(paces={0: np.array([1.1, 1.3, 1.5])}, type_probs=(1.0, 0.0, 0.0),
                                           population=np.array([20])))
                nav = model.navmesh(scene)
                n = round(args.duration * 5)
                _, dto = _timed(lambda se=se, nav=nav, n=n: se.generate(scene, nav, n_frames=n, seed=0))
                print(f"    SE-ORCA, same population and length: {dto:.1f} s (CPU {_CPU[-1]:.1f} s) -> "
                      f"CrowdES / SE-ORCA = {dt / dto:.2f}x wall, {cpu / _CPU[-1]:.2f}x CPU")
            else:
                print("    (SE-ORCA reference skipped: pip install 'crowdes[orca]')")
        g, dg = _timed(lambda: model.generate(scene, args.gcs_duration, Controls(population=300), seed=0,
                                              progress=False))
        c = np.bincount(g.frame)
        print(f"[2] GCS scale: {args.gcs_duration:g} s, {c[50:].mean():.0f} agents at a time (max {c.max()}): "
              f"{dg:.1f} s = {args.gcs_duration / dg:.1f}x real time; CPU time {_CPU[-1]:.1f} s = "
              f"{args.gcs_duration / _CPU[-1]:.1f}x real time; target >= 20x: "
              f"{'MET' if args.gcs_duration / dg >= 20 else 'NOT MET'}")
    if args.skip_stream:
        return
    torch.set_num_threads(threads[0])
    s = model.stream(scene, Controls(population=20), seed=0)
    n_windows = round(args.stream_minutes * 60 / 10)
    tracemalloc.start()
    marks = {}
    t0 = time.perf_counter()
    for k in range(1, n_windows + 1):
        next(s)
        if k in (n_windows // 6, n_windows):
            snap = tracemalloc.take_snapshot().filter_traces([tracemalloc.Filter(False, tracemalloc.__file__)])
            rest = snap.filter_traces([tracemalloc.Filter(False, "*navmesh*")])
            marks[k] = (sum(t.size for t in snap.traces) / 1e6, sum(t.size for t in rest.traces) / 1e6,
                        s._eng.state.ids.size)
            del snap, rest  # the snapshots themselves are traced
    tracemalloc.stop()
    ds = time.perf_counter() - t0
    (k1, (m1, r1, n1)), (k2, (m2, r2, n2)) = sorted(marks.items())
    print(f"[3] stream: {args.stream_minutes:g} min in {ds:.1f} s (traced); Python heap {m1:.2f} MB after "
          f"{k1 * 10 / 60:.0f} min ({n1} slots), {m2:.2f} MB after {k2 * 10 / 60:.0f} min ({n2} slots): "
          f"ratio {m2 / max(m1, 1e-9):.2f}; without the navmesh's route caches (LRU, capped at 32 MB) "
          f"{r1:.2f} -> {r2:.2f} MB: ratio {r2 / max(r1, 1e-9):.2f} (flat = ~1)")
    print(f"({_load()})")


if __name__ == "__main__":
    main()
