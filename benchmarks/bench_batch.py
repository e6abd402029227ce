"""Batch generation throughput: specs per minute for 1 and 2 workers on each engine, and per-task overhead.

For each engine (local process pool, Ray, Dask; an engine whose extra is not installed is skipped) and
each worker count (``--workers``, default 1 2), the same ``--specs`` specs (campus, ``--duration`` s,
``--population`` agents, distinct seeds) are generated into a fresh folder with ``generate_many``.
Printed per run:

* end-to-end specs/min (worker start-up and model loading included);
* steady specs/min: after each worker's first result, (n - w) specs over the time from the w-th
  result to the last (start-up excluded);
* the ratio of each to the same engine's 1-worker run (target on 2 cores: >= 1.7x with 2 workers);
* per-task overhead: steady wall seconds per spec x workers minus the mean seconds a task spent
  inside its worker (scheduling, pickling, result transfer, manifest), and its difference to the
  local pool's;
* CPU-seconds per generated hour (the CPU time of a warm task, ``TaskRecord.cpu_seconds``, over the
  spec's hours: robust to a shared machine, unlike wall times) and the projected wall time of
  10,000 scenario-hours on ``--project-cores`` cores, each core losing the measured per-task overhead.

A sequential in-process baseline (``CrowdES.generate`` one spec after another, one thread) is
measured first, in the same run. Compare numbers only within one run: the machine may be shared.

Usage::

    OMP_NUM_THREADS=1 python benchmarks/bench_batch.py [--specs 12] [--duration 120] [--population 40] \
        [--engines local ray dask] [--workers 1 2] [--project-cores 64 512] [--json out.json]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any


def _specs(n: int, duration: float, population: int) -> list[Any]:
    from crowdes.batch import specs_from_grid

    return specs_from_grid(scenes="campus", seeds=range(100, 100 + n), controls={"population": population},
                           duration=duration)


def _sequential(specs: list[Any]) -> dict[str, float]:
    import torch

    from crowdes import CrowdES

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    model = CrowdES.from_pretrained()
    model.generate("campus", 5, seed=0, progress=False)  # numba kernels loaded
    t1, c1 = time.perf_counter(), time.process_time()
    for s in specs:
        model.generate(s.scene, s.duration, s.controls, seed=s.seed, fps=s.fps, progress=False)
    t2, c2 = time.perf_counter(), time.process_time()
    return {"startup_s": t1 - t0, "wall_s": t2 - t1, "cpu_s_per_spec": (c2 - c1) / len(specs),
            "specs_per_min": 60.0 * len(specs) / (t2 - t1)}


def _run(engine: str, workers: int, specs: list[Any]) -> dict[str, Any]:
    from crowdes.batch import generate_many

    stamps: list[float] = []
    arrived: list[Any] = []

    def on_result(rec: Any) -> None:
        stamps.append(time.perf_counter())
        arrived.append(rec)

    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        res = generate_many(specs, Path(d) / "out", engine=engine, workers=workers, progress=False,
                            on_result=on_result)
        wall = time.perf_counter() - t0
    if res.n_failed:
        raise SystemExit(f"{engine} x{workers}: {res.n_failed} specs failed: {res.failed[0].error}")
    n = len(specs)
    seen: set[str] = set()
    warm = []  # the tasks after each worker's first (which also loaded the model)
    for r in arrived:
        if r.worker in seen:
            warm.append(r)
        seen.add(str(r.worker))
    warm = warm or arrived
    mean_task = sum(r.seconds for r in warm) / len(warm)
    mean_cpu = sum(float(r.cpu_seconds or 0.0) for r in warm) / len(warm)
    steady_n = n - workers
    steady_t = stamps[-1] - stamps[workers - 1] if steady_n > 0 else float("nan")
    steady_rate = 60.0 * steady_n / steady_t if steady_n > 0 else float("nan")
    overhead = steady_t * workers / steady_n - mean_task if steady_n > 0 else float("nan")
    return {"engine": engine, "workers": workers, "wall_s": wall, "specs_per_min": 60.0 * n / wall,
            "steady_specs_per_min": steady_rate, "mean_task_s": mean_task, "mean_task_cpu_s": mean_cpu,
            "overhead_s": overhead, "worker_processes": len(seen)}


def _installed(engine: str) -> bool:
    return engine == "local" or importlib.util.find_spec({"ray": "ray", "dask": "distributed"}[engine]) is not None


def _report(args: argparse.Namespace, seq: dict[str, float], runs: list[dict[str, Any]]) -> None:
    print(f"\nsequential in-process (1 thread): {seq['specs_per_min']:.1f} specs/min "
          f"({seq['wall_s'] / args.specs:.2f} s/spec wall, {seq['cpu_s_per_spec']:.2f} CPU-s/spec; start-up "
          f"{seq['startup_s']:.1f} s)")
    print(f"{'engine':<7}{'workers':>8}{'wall s':>9}{'specs/min':>11}{'x1':>7}{'steady/min':>12}{'x1':>7}"
          f"{'task s':>8}{'overhead s':>12}{'vs local':>10}")
    base = {(r["engine"]): r for r in runs if r["workers"] == min(args.workers)}
    local_over = {r["workers"]: r["overhead_s"] for r in runs if r["engine"] == "local"}
    for r in runs:
        b = base[r["engine"]]
        lo = local_over.get(r["workers"])
        vs = f"{r['overhead_s'] - lo:+.3f}" if lo is not None else "n/a"
        print(f"{r['engine']:<7}{r['workers']:>8}{r['wall_s']:>9.1f}{r['specs_per_min']:>11.1f}"
              f"{r['specs_per_min'] / b['specs_per_min']:>7.2f}{r['steady_specs_per_min']:>12.1f}"
              f"{r['steady_specs_per_min'] / b['steady_specs_per_min']:>7.2f}{r['mean_task_s']:>8.3f}"
              f"{r['overhead_s']:>12.3f}{vs:>10}")
    hours = args.duration / 3600.0
    cpu = [r["mean_task_cpu_s"] for r in runs]
    cpu_per_hour = sorted(cpu)[len(cpu) // 2] / hours  # the median run's warm task
    over = sorted(r["overhead_s"] for r in runs)[len(runs) // 2]
    eff = cpu_per_hour * hours / (cpu_per_hour * hours + max(over, 0.0))
    print(f"\nCPU-seconds per generated hour (campus, {args.population} agents, warm task, median over runs): "
          f"{cpu_per_hour:.1f} (task CPU {', '.join(f'{c:.3f}' for c in cpu)} s per {args.duration:g} s spec)")
    print(f"per-task overhead (median run) {over:.3f} s -> efficiency {eff:.0%} of the cores")
    for cores in args.project_cores:
        wall_h = 10_000 * cpu_per_hour / (cores * eff) / 3600.0
        print(f"10,000 scenario-hours on {cores} cores: {10_000 * cpu_per_hour / 3600:.0f} CPU-hours, "
              f"{wall_h:.2f} h wall (+ start-up of each worker, ~{args.startup_note:.0f} s)")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--specs", type=int, default=12)
    ap.add_argument("--duration", type=float, default=120.0)
    ap.add_argument("--population", type=int, default=40)
    ap.add_argument("--engines", nargs="+", default=["local", "ray", "dask"], choices=["local", "ray", "dask"])
    ap.add_argument("--workers", nargs="+", type=int, default=[1, 2])
    ap.add_argument("--project-cores", nargs="+", type=int, default=[64, 512])
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    args.startup_note = 0.0
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    specs = _specs(args.specs, args.duration, args.population)
    print(f"{time.strftime('%Y-%m-%d %H:%M:%S UTC', time.gmtime())}, {os.cpu_count()} CPUs, load average "
          f"{' '.join(f'{v:.2f}' for v in os.getloadavg())}; {args.specs} specs of {args.duration:g} s")
    seq = _sequential(specs)
    args.startup_note = seq["startup_s"]
    runs = []
    for engine in args.engines:
        if not _installed(engine):
            print(f"{engine}: not installed (pip install \"crowdes[{engine}]\"), skipped")
            continue
        for w in sorted(args.workers):
            r = _run(engine, w, specs)
            print(f"  {engine} x{w}: {r['wall_s']:.1f} s, steady {r['steady_specs_per_min']:.1f} specs/min",
                  flush=True)
            runs.append(r)
    _report(args, seq, runs)
    print(f"load average at the end: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    if args.json:
        args.json.write_text(json.dumps({"sequential": seq, "runs": runs}, indent=1), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
