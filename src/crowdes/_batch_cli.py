"""``crowdes batch generate`` and ``crowdes batch evaluate`` (docs/scale.md)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

__all__ = ["register"]


def _engine_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--engine", choices=("local", "ray", "dask"), default="local",
                   help="local: a process pool on this machine (default); ray / dask: the crowdes[ray] / "
                   "crowdes[dask] extra, a local cluster started and stopped here unless --address")
    p.add_argument("--workers", type=int, default=None,
                   help="tasks at a time, one thread each (default: the CPUs of this machine or the cluster)")
    p.add_argument("--address", default=None,
                   help="an existing Ray or Dask cluster (ray://HOST:10001, auto, tcp://HOST:8786); used, "
                   "never started or stopped")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def register(sub: Any) -> None:
    """Add ``crowdes batch generate`` and ``crowdes batch evaluate``."""
    b: argparse.ArgumentParser = sub.add_parser(
        "batch", help="many scenarios at once on a process pool, Ray or Dask (docs/scale.md)",
        description="Generate or evaluate many scenarios, one task per line of a JSON-lines file.",
    )
    bsub = b.add_subparsers(dest="batch_command", metavar="{generate,evaluate}", parser_class=type(b))
    g = bsub.add_parser(
        "generate", help="one Parquet file per spec line, plus OUT/manifest.jsonl",
        description="Generate each spec of SPECS.jsonl (one JSON object per line: scene, duration, fps, seed, "
        "controls, model, name, meters_per_pixel) as one single-threaded task; write "
        "OUT/scene=S/seed=N/NAME.parquet and OUT/manifest.jsonl. A rerun skips the specs already done. "
        "Exit code 1 when any spec failed (the manifest says why).",
    )
    g.add_argument("specs", help="JSON-lines spec file")
    g.add_argument("--out", required=True, help="output folder")
    g.add_argument("--no-resume", action="store_true", help="regenerate the specs an earlier run completed")
    _engine_flags(g)
    g.set_defaults(func=_generate)
    e = bsub.add_parser(
        "evaluate", help="the eight metrics of many (generated, reference) pairs, one CSV table",
        description="Evaluate each pair of PAIRS.jsonl (one JSON object per line: generated, reference or "
        "recording, scene or extent, fps, generated_fps, length, grid, name) as crowdes evaluate does; "
        "write one CSV row per pair. Exit code 1 when any pair failed.",
    )
    e.add_argument("pairs", help="JSON-lines pair file")
    e.add_argument("--out", required=True, help="the table (.csv)")
    e.add_argument("--scene", default=None, help="default scene (built-in name or scene.json) of the lines without "
                   "scene or extent")
    e.add_argument("--extent", type=float, nargs=4, default=None, metavar=("XMIN", "XMAX", "YMIN", "YMAX"),
                   help="default extent (world metres) of the lines without scene or extent")
    e.add_argument("--grid", type=int, default=None, help="default quadrats per side (10)")
    e.add_argument("--fps", type=float, default=None, help="default frame rate of references without metadata")
    _engine_flags(e)
    e.set_defaults(func=_evaluate)
    b.set_defaults(func=lambda args: _usage(b))


def _usage(b: argparse.ArgumentParser) -> int:
    b.print_help()
    return 2


def _failures(n_failed: int, total: int, what: str, where: str) -> int:
    if n_failed:
        print(f"crowdes: error: {n_failed} of {total} {what} failed (see {where})", file=sys.stderr)
        return 1
    return 0


def _generate(args: argparse.Namespace) -> int:
    import importlib.util

    from crowdes.batch import generate_many, read_specs
    from crowdes.errors import ValidationError

    if importlib.util.find_spec("torch") is None:  # 'batch evaluate' needs no torch, 'batch generate' does
        raise ValidationError("'crowdes batch generate' needs the model extra: pip install torch==2.13.0 && "
                              'pip install "crowdes[model]"')
    specs = read_specs(args.specs)
    res = generate_many(specs, args.out, engine=args.engine, workers=args.workers, address=args.address,
                        resume=not args.no_resume, progress=not args.quiet)
    for r in res.failed:
        print(f"failed: {r.name}: {r.error}", file=sys.stderr)
    print(f"{res.n_ok} generated, {res.n_skipped} already done, {res.n_failed} failed -> {args.out} "
          f"(manifest {res.manifest})")
    return _failures(res.n_failed, len(res.records), "specs", res.manifest)


def _evaluate(args: argparse.Namespace) -> int:
    from crowdes.batch import evaluate_many, read_pairs
    from crowdes.errors import ValidationError

    if not str(args.out).lower().endswith(".csv"):
        raise ValidationError(f"--out {args.out}: expected a .csv file name")
    defaults = {"scene": args.scene, "extent": args.extent, "grid": args.grid, "fps": args.fps}
    pairs = read_pairs(args.pairs, defaults=defaults)
    rows = evaluate_many(pairs, args.out, engine=args.engine, workers=args.workers, address=args.address,
                         progress=not args.quiet)
    failed = [r for r in rows if r["status"] == "failed"]
    for r in failed:
        print(f"failed: {r['name']}: {r['error']}", file=sys.stderr)
    print(f"{len(rows) - len(failed)} pairs evaluated, {len(failed)} failed -> {args.out}")
    return _failures(len(failed), len(rows), "pairs", args.out)
