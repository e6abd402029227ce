"""``crowdes evaluate``: the eight metrics of a generated CSV against a reference CSV."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

__all__ = ["register"]


def register(sub: Any) -> None:
    from crowdes.metrics._report import METRIC_TITLES

    *first, last = METRIC_TITLES.values()
    p: argparse.ArgumentParser = sub.add_parser(
        "evaluate",
        help="compute the 8 crowd-realism metrics of generated tracks against a reference",
        description=(
            f"Compute {', '.join(first)} and {last} of GENERATED against "
            "REFERENCE (benchmark CSVs: scene, agent_id, agent_type, frame, x, y)."
        ),
    )
    p.add_argument("generated", type=Path, help="generated tracks CSV (.csv or .csv.gz)")
    p.add_argument("reference", type=Path, help="reference (ground-truth) tracks CSV")
    p.add_argument("--scene", type=Path, required=True, help="scene.json (size, fps, length, homography)")
    p.add_argument("--json", type=Path, default=None, help="write the flat metric dict here")
    p.add_argument(
        "--coords", choices=("pixel", "world"), default="pixel",
        help="coordinates of both CSVs (default pixel)",
    )
    p.add_argument(
        "--generated-fps", type=float, default=None,
        help="frame rate of GENERATED if not the scene's (resampled linearly to the scene's fps)",
    )
    p.add_argument("--grid", type=int, default=10, help="quadrats per side, 1..1000 (default 10)")
    p.add_argument("--max-memory", type=float, default=None, metavar="GB",
                   help="memory limit of the job in GB (default $CROWDES_MAX_MEMORY or 4); a longer "
                   "length or a resampling over it is refused before it is allocated")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from crowdes._limits import memory_limit

    with memory_limit(args.max_memory):
        return _evaluate(args)


def _evaluate(args: argparse.Namespace) -> int:
    from crowdes._cli_io import check_output_paths
    from crowdes._limits import FPS_RANGE, LimitError, check_range
    from crowdes.errors import DataFormatError, MetricError, ValidationError
    from crowdes.metrics import evaluate
    from crowdes.metrics._api import MAX_GRID, check_length, check_resample
    from crowdes.scenario import CrowdScenario
    from crowdes.scene import Scene

    check_output_paths(json=args.json)
    if args.json is not None and args.json.suffix.lower() != ".json":
        raise ValidationError(f"--json {args.json}: expected a .json file name")
    if not 1 <= args.grid <= MAX_GRID:
        raise ValidationError(f"--grid must be in 1..{MAX_GRID} quadrats per side, got {args.grid}")
    if args.generated_fps is not None:
        check_range(args.generated_fps, "--generated-fps", *FPS_RANGE, unit="frames per second")
    scene = Scene.from_json(args.scene)
    if scene.length is not None:  # the series of that length are allocated later: refuse it now, naming the file
        try:
            check_length(scene.length, scene.fps)
        except LimitError as exc:
            raise DataFormatError(str(exc), path=args.scene, field="length", value=scene.length) from None
    gen_fps = args.generated_fps or scene.fps
    gen = CrowdScenario.from_csv(args.generated, fps=gen_fps, coords=args.coords)
    if gen.fps != scene.fps:
        check_resample(gen, scene.fps, f"GENERATED {args.generated}")
        gen = gen.resample(scene.fps)
    ref = CrowdScenario.from_csv(args.reference, fps=scene.fps, coords=args.coords)
    length = scene.length if scene.length else ref.n_frames

    bar = None
    progress = None
    if not args.no_progress and sys.stderr.isatty() and gen.n_agents * ref.n_agents > 2000:
        from tqdm import tqdm

        bar = tqdm(total=gen.n_agents + ref.n_agents, desc="DTW", unit="track", leave=False)

        def progress(done: int, total: int) -> None:
            assert bar is not None
            bar.update(done - bar.n)

    try:
        report = evaluate(gen, ref, scene=scene, length=length, grid=args.grid, progress=progress)
    finally:
        if bar is not None:
            bar.close()
    text = report.to_json(indent=2) if args.json is not None else ""  # strict JSON or a MetricError
    print(report)
    if args.json is not None:
        args.json.write_text(text + "\n", encoding="utf-8")
        if not args.json.is_file():  # pragma: no cover - the OS said it wrote it
            raise MetricError(f"--json {args.json}: not written")
    return 0
