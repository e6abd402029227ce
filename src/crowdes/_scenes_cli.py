"""``crowdes scenes list`` / ``crowdes scenes export``: the built-in scenes."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

__all__ = ["register"]


def register(sub: Any) -> None:
    """Add ``crowdes scenes``."""
    p: argparse.ArgumentParser = sub.add_parser("scenes", help="built-in scenes (list, export)")
    ssub = p.add_subparsers(dest="scenes_command", metavar="ACTION", parser_class=type(p))
    lp = ssub.add_parser("list", help="list the built-in scenes")
    lp.add_argument("--json", action="store_true", help="print JSON instead of a table")
    lp.set_defaults(func=_list)
    ep = ssub.add_parser("export", help="write a built-in scene's semantic PNG and scene.json")
    ep.add_argument("name", help="scene name (see `crowdes scenes list`)")
    ep.add_argument("--png", default=None, help="colour-coded semantic map to write (PNG)")
    ep.add_argument("--json", dest="json_out", default=None, help="scene.json (calibration) to write")
    ep.add_argument("--regions", default=None, help="named regions (polygons, metres) as JSON")
    ep.add_argument("--meters-per-pixel", type=float, default=None, help="raster scale (m/px)")
    ep.set_defaults(func=_export)
    p.set_defaults(func=_list, json=False)


def _list(args: argparse.Namespace) -> int:
    from crowdes import scenes

    rows: list[dict[str, Any]] = []
    for name in scenes.available():
        inf = scenes.info(name)
        s = scenes.load(name)
        rows.append({
            "name": name, "width_m": inf.size_m[0], "height_m": inf.size_m[1],
            "meters_per_pixel": inf.meters_per_pixel, "pixels": [s.width, s.height],
            "walkable_fraction": round(float(s.walkable_fraction or 0.0), 4),
            "regions": sorted(scenes.regions(name)), "description": inf.description,
        })
    if getattr(args, "json", False):
        print(json.dumps(rows, indent=1))
        return 0
    for r in rows:
        print(f"{r['name']:<10} {r['width_m']:g} x {r['height_m']:g} m, {r['meters_per_pixel']:g} m/px "
              f"({r['pixels'][0]} x {r['pixels'][1]} px), walkable {100 * r['walkable_fraction']:.0f} %: "
              f"{r['description']}")
        print(f"{'':<10} regions: {', '.join(r['regions'])}")
    return 0


def _export(args: argparse.Namespace) -> int:
    from crowdes import scenes
    from crowdes.errors import ValidationError

    if not (args.png or args.json_out or args.regions):
        raise ValidationError("give at least one of --png, --json, --regions")
    s = scenes.load(args.name, meters_per_pixel=args.meters_per_pixel)
    if args.png:
        s.save_semantic_image(args.png)
    if args.json_out:
        s.to_json(args.json_out)
    if args.regions:
        Path(args.regions).write_text(json.dumps(scenes.regions(args.name), indent=1), encoding="utf-8")
    print(f"scene {args.name!r} ({s.width} x {s.height} px) written: "
          + ", ".join(p for p in (args.png, args.json_out, args.regions) if p))
    return 0
