"""``crowdes generate`` and ``crowdes render``."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from crowdes.errors import DataFormatError, ValidationError

__all__ = ["register"]


def register(sub: Any) -> None:
    """Add ``crowdes generate`` and ``crowdes render``."""
    p: argparse.ArgumentParser = sub.add_parser(
        "generate", help="generate a crowd for a scene map (benchmark CSV)",
        description="Generate DURATION seconds of crowd with the CrowdES model (default: the model "
        "shipped with the package, on the built-in 'campus' scene). Same seed, machine, versions and "
        "thread count -> byte-identical output.",
    )
    p.add_argument("--scene", default="campus",
                   help="built-in scene name (crowdes scenes list), a colour-coded semantic PNG or a "
                   "black/white walkable-mask PNG (default: campus)")
    p.add_argument("--meters-per-pixel", type=float, default=None, help="scale of a PNG scene (m/px)")
    p.add_argument("--scene-json", default=None, help="scene.json whose homography calibrates a PNG scene")
    p.add_argument("--duration", type=float, default=60.0, help="seconds to generate (default 60)")
    p.add_argument("--fps", type=float, default=5.0, help="output frame rate (default 5)")
    p.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    p.add_argument("--population", type=int, default=None,
                   help="fixed number of agents in the scene (0..1000, $CROWDES_MAX_POPULATION)")
    p.add_argument("--controls", default=None, help="controls.json (fields of crowdes.Controls)")
    p.add_argument("--agents", default=None, metavar="AGENTS.json",
                   help="simulate exactly these agents (a --params-out file, .json or .parquet) and no "
                   "emitter: Controls(population=0, agents=...) in Python")
    p.add_argument("--params-out", default=None, metavar="AGENTS.json",
                   help="also write the generated agents' parameters (type, pace, start time, start, end, "
                   "group; .json or .parquet) to edit and re-simulate with --agents")
    p.add_argument("--coords", choices=("world", "pixel"), default="world",
                   help="coordinates of the CSV: world metres or pixel (col, row); recorded in its metadata")
    p.add_argument("--min-distance", type=float, default=0.2,
                   help="no two agents closer than this at any output frame (m, 0..2; 0 = off; default 0.2)")
    p.add_argument("--out", required=True,
                   help="output tracks (.csv: benchmark columns + metadata sidecar OUT.meta.json; .csv.gz "
                   "compresses; any format of crowdes.io by its suffix)")
    p.add_argument("--scene-out", default=None, help="also write the scene's calibration (scene.json)")
    p.add_argument("--model", default="default", help="checkpoint directory (default: the shipped model)")
    p.add_argument("--device", default="cpu", help="torch device (cpu, cuda)")
    p.add_argument("--threads", type=int, default=1,
                   help="torch CPU threads (default 1: the networks run on small batches, where more "
                   "threads only add overhead; 0 = torch's default)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _max_memory_flag(p)
    p.set_defaults(func=_generate)

    r: argparse.ArgumentParser = sub.add_parser(
        "render", help="render tracks over the scene map (GIF/MP4) and an occupancy heatmap",
    )
    r.add_argument("tracks", help="tracks file (benchmark CSV or any format of crowdes.io); its metadata gives "
                   "the coordinates and the frame rate")
    r.add_argument("--scene", default="campus",
                   help="built-in scene name, a semantic/walkable PNG, or a scene.json (calibration only)")
    r.add_argument("--meters-per-pixel", type=float, default=None, help="scale of a PNG scene (m/px)")
    r.add_argument("--scene-json", default=None, help="scene.json whose homography calibrates a PNG scene")
    r.add_argument("--coords", choices=("world", "pixel"), default=None,
                   help="coordinates of a file without metadata (default world); an error if it contradicts "
                   "the file's metadata")
    r.add_argument("--fps", type=float, default=None,
                   help="frame rate of a file without metadata (default 5); an error if it contradicts the "
                   "file's metadata")
    r.add_argument("--out", default=None, help="animation to write: .gif or .mp4")
    r.add_argument("--heatmap", default=None,
                   help="occupancy-density image to write (.png, .jpg, .bmp, .tif: the format follows the suffix)")
    r.add_argument("--trail", type=float, default=2.0, help="trail length in seconds (default 2)")
    r.add_argument("--speed", type=float, default=1.0, help="playback speed (default real time)")
    r.add_argument("--max-frames", type=int, default=None,
                   help="render only the first N frames (N >= 1; at most 100000, $CROWDES_MAX_RENDER_FRAMES)")
    r.add_argument("--scale", type=float, default=None,
                   help="output pixels per scene pixel (> 0; a frame at most 16.8 Mpx, $CROWDES_MAX_RENDER_PIXELS)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    _max_memory_flag(r)
    r.set_defaults(func=_render)


def _max_memory_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--max-memory", type=float, default=None, metavar="GB",
                   help="memory limit of the job in GB (default $CROWDES_MAX_MEMORY or 4); work estimated "
                   "over it is refused before it starts")


def _check_scene_flags(args: argparse.Namespace) -> None:
    from crowdes._limits import FPS_RANGE, METERS_PER_PIXEL_RANGE, check_range

    if args.meters_per_pixel is not None:
        check_range(args.meters_per_pixel, "--meters-per-pixel", *METERS_PER_PIXEL_RANGE, unit="m/px")
    if args.fps is not None:
        check_range(args.fps, "--fps", *FPS_RANGE, unit="frames per second")


def _load_scene(args: argparse.Namespace) -> Any:
    from crowdes import scenes
    from crowdes.scene import Scene
    from crowdes.scenes import resolve_scene

    h = None
    if args.scene_json:
        h = Scene.from_json(args.scene_json).homography
    if h is not None and args.meters_per_pixel is not None:
        raise ValidationError("give --meters-per-pixel or --scene-json, not both")
    name = args.scene
    if name in scenes.available() and not Path(name).exists():
        return scenes.load(name, meters_per_pixel=args.meters_per_pixel)
    if name.lower().endswith(".json"):
        return Scene.from_json(name)
    if not Path(name).exists():
        raise DataFormatError(
            f"no such scene file, and not a built-in scene ({', '.join(scenes.available())})", path=name
        )
    return resolve_scene(name, meters_per_pixel=args.meters_per_pixel, homography=h)


def _generate(args: argparse.Namespace) -> int:
    from crowdes._limits import memory_limit

    with memory_limit(args.max_memory):
        return _generate_checked(args)


# rows of output a generation run holds per agent-frame (columns, the state, the resampling)
_GEN_BYTES_PER_ROW = 64
# agents assumed in the cost estimate when the population is the model's (the built-in scenes hold fewer)
_GEN_TYPICAL_POPULATION = 100


def _check_generate_flags(args: argparse.Namespace) -> None:
    """Every generate option checked before the controls, the scene and the model are loaded."""
    from crowdes._cli_io import check_output_paths, check_tracks_name
    from crowdes._limits import MAX_MIN_DISTANCE_M, check_count, check_memory, check_range

    check_output_paths(out=args.out, scene_out=args.scene_out, params_out=args.params_out)
    check_tracks_name("--out", args.out)
    if args.scene_out and not args.scene_out.lower().endswith(".json"):
        raise ValidationError(f"--scene-out {args.scene_out}: expected a .json file name")
    for flag, v in (("--params-out", args.params_out), ("--agents", args.agents)):
        if v and Path(v).suffix.lower() not in (".json", ".parquet"):
            raise ValidationError(f"{flag} {v}: expected a .json or .parquet file name")
    if args.agents and (args.population is not None):
        raise ValidationError("give --agents (exactly those agents, no emitter) or --population, not both")
    _check_scene_flags(args)
    duration = check_range(args.duration, "--duration", 0.0, None, unit="seconds", lo_open=True)
    check_range(args.min_distance, "--min-distance", 0.0, MAX_MIN_DISTANCE_M, unit="m")
    if args.population is not None:
        if args.population < 0:
            raise ValidationError(f"--population must be >= 0 agents, got {args.population}")
        check_count(args.population, "max_population", "--population")
    if not 0 <= args.threads <= 1024:
        raise ValidationError(f"--threads must be in 0..1024, got {args.threads}")
    frames = duration * args.fps
    pop = _GEN_TYPICAL_POPULATION if args.population is None else max(args.population, 1)
    check_memory(frames * pop * _GEN_BYTES_PER_ROW,
                 f"--duration {args.duration:g} s at {args.fps:g} fps ({frames:.4g} frames x {pop} agents)")


def _read_controls(args: argparse.Namespace) -> Any:
    from crowdes._limits import check_count
    from crowdes.params import Controls

    fields: dict[str, Any] = {}
    if args.controls:
        p = Path(args.controls)
        try:
            fields = json.loads(p.read_text(encoding="utf-8"))
        except OSError as exc:
            raise DataFormatError(f"cannot read controls file: {exc.strerror}", path=p) from None
        except json.JSONDecodeError as exc:
            raise DataFormatError(f"invalid JSON: {exc.msg}", path=p, line=exc.lineno) from None
        except UnicodeDecodeError:
            raise DataFormatError("not UTF-8 text", path=p) from None
        if not isinstance(fields, dict):
            raise DataFormatError("expected a JSON object of Controls fields", path=p)
    if args.population is not None:
        fields.pop("population_schedule", None)
        fields["population"] = args.population
    if args.agents:
        fields = _with_agent_file(fields, args)
    try:
        controls = Controls(**fields)
    except Exception as exc:  # pydantic: name the field and why, one line
        errs = getattr(exc, "errors", None)
        if callable(errs):
            e = errs()[0]
            loc = ".".join(str(x) for x in e.get("loc", ()))
            raise DataFormatError(e.get("msg", str(exc)), path=args.controls, field=loc or None,
                                  value=e.get("input") if not isinstance(e.get("input"), dict) else None) from None
        raise ValidationError(str(exc)) from None
    pop = getattr(controls, "population", None)
    if pop is not None and args.population is None:
        try:
            check_count(pop, "max_population", "population")
        except ValidationError as exc:
            raise DataFormatError(str(exc), path=args.controls, field="population", value=pop) from None
    for _, n in getattr(controls, "population_schedule", None) or ():
        try:
            check_count(n, "max_population", "a population_schedule population")
        except ValidationError as exc:
            raise DataFormatError(str(exc), path=args.controls, field="population_schedule", value=n) from None
    return controls


def _with_agent_file(fields: dict[str, Any], args: argparse.Namespace) -> dict[str, Any]:
    """Controls fields simulating exactly the agents of ``--agents`` (population 0: no emitter)."""
    from crowdes.io import load_params

    clash = [k for k in ("agents", "population", "population_schedule") if fields.get(k) is not None]
    if clash:
        raise ValidationError(f"--agents {args.agents} simulates exactly its agents: drop {clash[0]!r} from "
                              f"--controls {args.controls}")
    agents = load_params(args.agents)
    if not agents:
        raise DataFormatError("no agents to simulate (the file lists none)", path=args.agents, field="agents")
    return {**fields, "population": 0, "agents": tuple(agents)}


def _write_outputs(args: argparse.Namespace, crowd: Any, scene: Any) -> Any:
    """The tracks (with their metadata), the scene.json and the agents' parameters asked for."""
    from crowdes.io import TrackMetadata, save_params, write_tracks

    out = crowd.to_pixels(scene) if args.coords == "pixel" else crowd
    meta = TrackMetadata(coords=out.coords, fps=out.fps, scene=out.scene, source="crowdes generate")
    write_tracks(out, args.out, metadata=meta)
    if args.scene_out:
        scene.replace(fps=args.fps, length=out.n_frames).to_json(args.scene_out)
    if args.params_out:
        save_params(crowd.params, args.params_out)
    return out


def _generate_checked(args: argparse.Namespace) -> int:
    _check_generate_flags(args)
    controls = _read_controls(args)
    scene = _load_scene(args)
    import torch

    from crowdes.pipeline import CrowdES

    if args.threads > 0:
        torch.set_num_threads(int(args.threads))
    model = CrowdES.from_pretrained(args.model).to(args.device)
    t0 = time.perf_counter()
    crowd = model.generate(scene, args.duration, controls, seed=args.seed, fps=args.fps, progress=not args.quiet,
                           min_distance=args.min_distance)
    dt = time.perf_counter() - t0
    _write_outputs(args, crowd, scene)
    print(f"{crowd.n_agents} agents, {crowd.n_rows} rows, {crowd.n_frames} frames at {args.fps:g} fps "
          f"({args.duration:g} s) -> {args.out} in {dt:.1f} s"
          + (f"; agents -> {args.params_out}" if args.params_out else ""))
    return 0


def _render(args: argparse.Namespace) -> int:
    from crowdes._limits import memory_limit

    with memory_limit(args.max_memory):
        return _render_checked(args)


def _render_checked(args: argparse.Namespace) -> int:
    from crowdes._cli_io import check_output_paths, read_cli_tracks
    from crowdes.render import (
        check_animation_options,
        check_heatmap_options,
        save_animation,
        save_heatmap,
    )

    if not args.out and not args.heatmap:
        raise ValidationError("give --out crowd.gif|crowd.mp4 and/or --heatmap out.png")
    check_output_paths(out=args.out, heatmap=args.heatmap)
    _check_scene_flags(args)
    try:  # every output option before the scene and the tracks are read
        if args.out:
            check_animation_options(args.out, max_frames=args.max_frames, scale=args.scale, trail_s=args.trail,
                                    speed=args.speed)
        if args.heatmap:
            check_heatmap_options(args.heatmap, scale=args.scale)
    except ValidationError as exc:
        raise ValidationError(_flag_names(str(exc))) from None
    scene = _load_scene(args)
    tracks = read_cli_tracks(args.tracks, fps=args.fps, coords=args.coords, default_fps=5.0,
                             default_fps_from="the default", default_coords="world")
    if args.out:
        save_animation(tracks, scene, args.out, trail_s=args.trail, speed=args.speed, max_frames=args.max_frames,
                       scale=args.scale, progress=not args.quiet)
        _written(args.out, "--out")
        print(f"animation written to {args.out}")
    if args.heatmap:
        save_heatmap(tracks, scene, args.heatmap, scale=args.scale)
        _written(args.heatmap, "--heatmap")
        print(f"heatmap written to {args.heatmap}")
    return 0


def _flag_names(msg: str) -> str:
    """The library's option names as the CLI spells them."""
    for lib, flag in (("max_frames", "--max-frames"), ("trail_s", "--trail"), ("speed", "--speed"),
                      ("scale", "--scale")):
        if msg.startswith(lib + " "):
            return flag + msg[len(lib):]
    return msg


def _written(path: str, flag: str) -> None:
    p = Path(path)
    if not (p.is_file() and p.stat().st_size > 0):
        raise ValidationError(f"{flag} {p}: nothing was written")
