"""``crowdes evaluate``: the eight metrics of generated tracks against reference tracks.

Each track file is read as its metadata says (coordinates, frame rate: the CSV's ``PATH.meta.json``
sidecar that ``crowdes generate`` and ``crowdes data export`` write); ``--coords`` / ``--fps`` /
``--generated-fps`` only choose for plain files without metadata and are an error when they
contradict a file. See docs/metrics.md ("crowdes evaluate").
"""

from __future__ import annotations

import argparse
import math
import sys
import warnings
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
            "REFERENCE (benchmark CSVs: scene, agent_id, agent_type, frame, x, y). Each file is read "
            "in the coordinates and at the frame rate its metadata records (PATH.meta.json, written "
            "by crowdes generate / data export); the flags choose only for plain CSVs."
        ),
    )
    p.add_argument("generated", type=Path, help="generated tracks (.csv or .csv.gz)")
    p.add_argument("reference", type=Path, help="reference (ground-truth) tracks")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--scene", default=None, metavar="SCENE",
                       help="scene.json (size, fps, length, homography; see docs/metrics.md) or a built-in "
                       "scene name (crowdes scenes list): quadrats over its image")
    where.add_argument("--extent", type=float, nargs=4, default=None, metavar=("XMIN", "XMAX", "YMIN", "YMAX"),
                       help="quadrats over this world rectangle in metres instead of a scene image "
                       "(tracks in world metres)")
    p.add_argument("--json", type=Path, default=None, help="write the flat metric dict here")
    p.add_argument(
        "--coords", choices=("pixel", "world"), default=None,
        help="coordinates of a file without metadata (default: pixel with a scene.json, world with "
        "--extent or a built-in scene); an error if it contradicts a file's metadata",
    )
    p.add_argument("--fps", type=float, default=None,
                   help="frame rate of REFERENCE if its file records none (default: the scene.json's); "
                   "the metrics compare at the reference's rate")
    p.add_argument(
        "--generated-fps", type=float, default=None,
        help="frame rate of GENERATED if its file records none (default: the reference's); another "
        "rate than the reference's is resampled linearly to it",
    )
    p.add_argument("--length", type=float, default=None, metavar="SECONDS",
                   help="compare the first SECONDS (default: the scene.json's length, else the reference's); "
                   "longer tracks are cut, with a warning when the cut is implicit")
    p.add_argument("--fill-gaps", action="store_true",
                   help="interpolate missing frames inside an agent's track linearly (default: such a gap "
                   "is an error naming the agent and the frames)")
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


def _check_flags(args: argparse.Namespace) -> None:
    from crowdes._cli_io import check_output_paths
    from crowdes._limits import FPS_RANGE, check_range
    from crowdes.errors import ValidationError
    from crowdes.metrics._api import MAX_GRID

    check_output_paths(json=args.json)
    if args.json is not None and args.json.suffix.lower() != ".json":
        raise ValidationError(f"--json {args.json}: expected a .json file name")
    if not 1 <= args.grid <= MAX_GRID:
        raise ValidationError(f"--grid must be in 1..{MAX_GRID} quadrats per side, got {args.grid}")
    for flag, v in (("--generated-fps", args.generated_fps), ("--fps", args.fps)):
        if v is not None:
            check_range(v, flag, *FPS_RANGE, unit="frames per second")
    if args.length is not None:
        check_range(args.length, "--length", 0.0, None, unit="seconds", lo_open=True)
    if args.extent is not None:
        xmin, xmax, ymin, ymax = args.extent
        if not all(math.isfinite(v) for v in args.extent) or not (xmax > xmin and ymax > ymin):
            raise ValidationError(f"--extent must be XMIN XMAX YMIN YMAX in metres with XMAX > XMIN and "
                                  f"YMAX > YMIN, all finite, got {' '.join(f'{v:g}' for v in args.extent)}")


def _scene_file(args: argparse.Namespace) -> Any:
    """The scene.json's Scene (None for a built-in name or --extent), its length checked."""
    from crowdes import scenes
    from crowdes._limits import LimitError
    from crowdes.errors import DataFormatError
    from crowdes.metrics._costs import check_length
    from crowdes.scene import Scene

    name = args.scene
    if name is None or (name in scenes.available() and not Path(name).exists()):
        return None
    if not (name.lower().endswith(".json") or Path(name).is_file()):
        raise DataFormatError(f"--scene {name}: not a scene.json file and not a built-in scene "
                              f"({', '.join(scenes.available())})")
    scene = Scene.from_json(name)
    if scene.length is not None:  # the series of that length are allocated later: refuse it now, naming the file
        try:
            check_length(scene.length, scene.fps)
        except LimitError as exc:
            raise DataFormatError(str(exc), path=name, field="length", value=scene.length) from None
    return scene


def _read_pair(args: argparse.Namespace, scene_file: Any) -> tuple[Any, Any]:
    """(generated at the reference's rate, reference), each read as its metadata says; the warnings of
    the reading only once both files are read (a bad file: its one error line alone)."""
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        pair = _read_both(args, scene_file)
    for w in seen:
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return pair


def _read_both(args: argparse.Namespace, scene_file: Any) -> tuple[Any, Any]:
    from crowdes._cli_io import check_gaps, read_cli_tracks
    from crowdes.errors import DataFormatError
    from crowdes.metrics._costs import check_resample

    coords = "pixel" if scene_file is not None else "world"
    ref_fps, fps_from = (scene_file.fps, "the scene.json's") if scene_file is not None else (None, "")
    ref = read_cli_tracks(args.reference, what="REFERENCE", fps=args.fps, coords=args.coords,
                          default_fps=ref_fps, default_fps_from=fps_from, default_coords=coords)
    if scene_file is not None and not math.isclose(ref.fps, scene_file.fps, rel_tol=1e-9):
        raise DataFormatError(f"REFERENCE {args.reference} is at {ref.fps:g} fps but the scene.json says "
                              f"{scene_file.fps:g} fps (its length is in those frames): export both at one rate",
                              path=args.scene, field="fps", value=scene_file.fps)
    gen = read_cli_tracks(args.generated, what="GENERATED", fps=args.generated_fps, coords=args.coords,
                          default_fps=ref.fps, default_fps_from="the reference's", default_coords=coords,
                          fps_flag="--generated-fps")
    for s, what, path in ((gen, "GENERATED", args.generated), (ref, "REFERENCE", args.reference)):
        if args.extent is not None and s.coords == "pixel":
            raise DataFormatError(f"{what} {path} is in image pixels; --extent needs world metres (give "
                                  "--scene scene.json to convert it)")
    gen = check_gaps(gen, f"GENERATED {args.generated}", fill=args.fill_gaps)
    ref = check_gaps(ref, f"REFERENCE {args.reference}", fill=args.fill_gaps)
    if gen.fps != ref.fps:
        check_resample(gen, ref.fps, f"GENERATED {args.generated}")
        gen = gen.resample(ref.fps)
    return gen, ref


def _check_scene_names(args: argparse.Namespace, name: str) -> None:
    """Warn when a file's metadata records another scene than the built-in ``--scene NAME``."""
    from crowdes.io import read_metadata

    for what, path in (("GENERATED", args.generated), ("REFERENCE", args.reference)):
        meta = read_metadata(path)
        if meta is not None and meta.scene not in (None, name):
            warnings.warn(f"{what} {path}: its metadata records scene {meta.scene!r}, not the built-in {name!r} "
                          "given by --scene", UserWarning, stacklevel=2)


def _length(args: argparse.Namespace, scene_file: Any, gen: Any, ref: Any) -> int:
    """Frames compared, with a warning when GENERATED is implicitly cut (or shorter)."""
    from crowdes.metrics._costs import check_length

    fps = ref.fps
    if args.length is not None:
        length = max(1, round(args.length * fps))
        check_length(length, fps)
        return int(length)
    if scene_file is not None and scene_file.length:
        length, source = int(scene_file.length), "the scene.json's length"
    else:
        length, source = int(ref.n_frames), "the reference's length"
    n = int(gen.n_frames)
    if n > length:
        warnings.warn(f"GENERATED {args.generated}: {n} frames ({n / fps:.1f} s) cut to {length} frames "
                      f"({length / fps:.1f} s), {source}; give --length SECONDS to choose", UserWarning,
                      stacklevel=2)
    elif n < length - max(1, round(fps)):  # more than one sampled second missing
        warnings.warn(f"GENERATED {args.generated}: {n} frames ({n / fps:.1f} s) is shorter than the "
                      f"{length} frames ({length / fps:.1f} s) compared ({source}); its missing seconds "
                      "count as empty scenes (give --length SECONDS to compare less)", UserWarning, stacklevel=2)
    return length


def _evaluate(args: argparse.Namespace) -> int:
    from crowdes import scenes
    from crowdes.errors import MetricError
    from crowdes.metrics import evaluate

    _check_flags(args)
    scene_file = _scene_file(args)
    gen, ref = _read_pair(args, scene_file)
    scene = scene_file
    if scene is None and args.scene is not None:
        scene = scenes.load(args.scene, fps=ref.fps)
        _check_scene_names(args, args.scene)
    length = _length(args, scene_file, gen, ref)
    extent = tuple(args.extent) if args.extent is not None else None

    bar = None
    progress = None
    if not args.no_progress and sys.stderr.isatty() and gen.n_agents * ref.n_agents > 2000:
        from tqdm import tqdm

        bar = tqdm(total=gen.n_agents + ref.n_agents, desc="DTW", unit="track", leave=False)

        def progress(done: int, total: int) -> None:
            assert bar is not None
            bar.update(done - bar.n)

    try:
        report = evaluate(gen, ref, scene=scene, extent=extent, length=length, grid=args.grid, progress=progress)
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
