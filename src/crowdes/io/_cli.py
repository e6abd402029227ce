"""``crowdes convert IN OUT``: track files from one format to another (crowdes.io's formats)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    from crowdes.io import FORMATS

    names = ", ".join(f"{n} ({'/'.join(f.suffixes)})" for n, f in FORMATS.items())
    p = sub.add_parser(
        "convert", help="convert track files between formats (CSV, Parquet, JuPedSim SQLite, PedPy, ETH/UCY)",
        description=f"Convert a track file; formats by suffix or --from/--to: {names}. The file's own "
        "metadata (frame rate, coordinates) is used; a flag that contradicts it is an error.",
    )
    p.add_argument("input", type=Path, metavar="IN", help="track file to read")
    p.add_argument("output", type=Path, metavar="OUT", help="track file to write")
    p.add_argument("--fps", type=float, default=None, help="frame rate of IN, if it records none")
    p.add_argument("--coords", choices=("world", "pixel"), default=None,
                   help="coordinates of IN if it records none (default world, with a warning)")
    p.add_argument("--scene", default=None, metavar="SCENE",
                   help="scene.json or a built-in scene name: converts pixel tracks to world metres for "
                   "formats that hold metres, and gives JuPedSim files their walkable area")
    p.add_argument("--from", dest="fmt_in", choices=sorted(FORMATS), default=None, help="format of IN")
    p.add_argument("--to", dest="fmt_out", choices=sorted(FORMATS), default=None, help="format of OUT")
    p.set_defaults(func=_convert)


def _scene(arg: str | None) -> Any:
    if arg is None:
        return None
    if arg.endswith(".json"):
        from crowdes.scene import Scene

        return Scene.from_json(arg)
    from crowdes.scenes import resolve_scene

    return resolve_scene(arg)


def _convert(args: argparse.Namespace) -> int:
    import sys

    from crowdes._cli_io import check_output_paths
    from crowdes.errors import ValidationError
    from crowdes.io import TrackMetadata, format_of, read_tracks, write_tracks

    out_fmt = format_of(args.output, args.fmt_out)
    check_output_paths(output=args.output)
    if args.input.resolve() == args.output.resolve():
        raise ValidationError(f"IN and OUT are the same file ({args.input})")
    sc = read_tracks(args.input, fmt=args.fmt_in, fps=args.fps, coords=args.coords)
    scene = _scene(args.scene)
    if sc.coords == "pixel" and out_fmt.name in ("jupedsim", "pedpy", "ethucy"):
        if scene is None:
            raise ValidationError(f"{args.input} holds pixel tracks and {out_fmt.name} files hold world metres: "
                                  "give --scene (its homography converts them)")
        sc = sc.to_world(scene)
    kw: dict[str, Any] = {}
    if out_fmt.name == "jupedsim" and scene is not None and getattr(scene, "walkable", None) is not None:
        kw["walkable"] = scene
    meta = TrackMetadata(coords=sc.coords, fps=sc.fps, scene=sc.scene, source="crowdes convert")
    write_tracks(sc, args.output, fmt=out_fmt.name, metadata=meta, **kw)
    print(f"{sc.n_agents} agents, {sc.n_rows} rows at {sc.fps:g} fps ({sc.coords}) -> {args.output} "
          f"({out_fmt.name})", file=sys.stderr)
    return 0
