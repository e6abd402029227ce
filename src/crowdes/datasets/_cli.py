"""``crowdes data info`` and ``crowdes data export``."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from crowdes.datasets._registry import available, load
from crowdes.datasets._stats import recording_info
from crowdes.errors import DatasetError, ValidationError

__all__ = ["register"]


def register(sub: Any) -> None:
    """Add ``crowdes data {info,export}`` to the CLI's sub-parsers."""
    p = sub.add_parser("data", help="inspect and export the real datasets (ETH/UCY, SDD, GCS, EDIN)")
    dsub = p.add_subparsers(dest="data_command", metavar="DATA_COMMAND", parser_class=type(p))
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])

    info = dsub.add_parser("info", help="per-recording statistics")
    info.add_argument("names", nargs="*", metavar="NAME",
                      help="recordings (default: every recording present)")
    info.add_argument("--data-dir", default=None, help="dataset root (default $CROWDES_DATA)")
    info.add_argument("--json", dest="json_out", default=None, metavar="OUT.json",
                      help="also write {name: {agents, frames, ...}} here (strict JSON: a statistic that "
                      "does not exist is null)")
    info.add_argument("--fps", type=float, default=None,
                      help="compute the statistics after resampling to this rate")
    info.set_defaults(func=_run_info)

    ex = dsub.add_parser("export", help="write a recording as benchmark CSV (pixels) + scene.json")
    ex.add_argument("name", metavar="NAME", help="recording name, e.g. crowds_zara01 or hyang_8")
    ex.add_argument("--data-dir", default=None, help="dataset root (default $CROWDES_DATA)")
    ex.add_argument("--out", required=True, metavar="GT.csv",
                    help="tracks in pixel coordinates: benchmark CSV (.gz compresses) + its metadata sidecar "
                    "GT.csv.meta.json (coords, fps, scene), or any format of crowdes.io by its suffix")
    ex.add_argument("--scene-out", required=True, metavar="SCENE.json", help="scene.json path")
    ex.add_argument("--fps", type=float, default=None,
                    help="resample to this rate first (default: native)")
    ex.add_argument("--map-out", default=None, metavar="MAP.png",
                    help="also write the colour-coded semantic map")
    ex.set_defaults(func=_run_export)


def _check_fps(fps: float | None) -> None:
    if fps is not None and not (math.isfinite(fps) and fps > 0):
        raise ValidationError(f"--fps must be a positive number, got {fps!r}")


def _check_out(flag: str, path: str | None, suffixes: tuple[str, ...]) -> None:
    """An output file name: its folder exists, it is not a folder, its suffix is one of ``suffixes``."""
    if not path:
        return
    p = Path(path)
    name = p.name.lower()
    if not any(name.endswith(s) for s in suffixes):
        raise ValidationError(f"{flag} {p}: expected a {' or '.join(suffixes)} file name")
    if p.is_dir():
        raise ValidationError(f"{flag} {p}: is a folder, expected a file name")
    if not p.parent.is_dir():
        raise ValidationError(f"{flag} {p}: the folder {p.parent} does not exist")


def _check_tracks_out(path: str) -> None:
    """``--out``: a track format of crowdes.io by its suffix, in an existing folder."""
    from crowdes.io import FORMATS, format_of

    try:
        format_of(path)
    except ValidationError:
        known = tuple(s for f in FORMATS.values() for s in f.suffixes)
        _check_out("--out", path, known)  # raises, naming the suffixes
    _check_out("--out", path, (Path(path).name.lower(),))


def _strict(value: Any) -> Any:
    """``value`` with every NaN / infinite float replaced by ``None`` (strict JSON ``null``)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _strict(v) for k, v in value.items()}
    return value


def _run_info(args: argparse.Namespace) -> int:
    _check_fps(args.fps)
    _check_out("--json", args.json_out, (".json",))
    names = args.names or list(available(args.data_dir))
    if not names:
        where = args.data_dir or "$CROWDES_DATA"
        raise DatasetError(f"no recording found under {where} (see docs/datasets.md for the expected layout)")
    rows: dict[str, dict[str, Any]] = {}
    head = (f"{'recording':<16}{'agents':>7}{'frames':>8}{'fps':>5}{'duration_s':>11}"
            f"{'med_speed':>10}{'max_sim':>8}{'walkable':>9}{'trip_s':>8}{'trip_m':>8}{'open_in':>8}{'open_out':>9}"
            "  types (ped/rider/veh)")
    print(head)
    for n in names:
        rec = load(n, args.data_dir)
        if args.fps is not None:
            rec = rec.at_fps(args.fps)
        info = recording_info(rec)
        rows[n] = info
        t = info["agent_types"]
        print(f"{n:<16}{info['agents']:>7}{info['frames']:>8}{info['native_fps']:>5g}"
              f"{info['duration_s']:>11.1f}{info['median_speed_mps']:>10.3f}"
              f"{info['max_simultaneous']:>8}{info['walkable_fraction']:>9.4f}{info['median_trip_s']:>8.1f}"
              f"{info['median_trip_m']:>8.1f}{info['opening_start_share']:>8.3f}{info['opening_end_share']:>9.3f}  "
              f"{t['pedestrian']}/{t['rider']}/{t['vehicle']}", flush=True)
    if args.json_out:
        # strict JSON: a statistic that does not exist (no moving agent, no map) is null, not NaN
        Path(args.json_out).write_text(json.dumps(_strict(rows), indent=1, allow_nan=False), encoding="utf-8")
    return 0


def _run_export(args: argparse.Namespace) -> int:
    from crowdes.io import TrackMetadata, write_tracks

    _check_fps(args.fps)
    _check_tracks_out(args.out)
    _check_out("--scene-out", args.scene_out, (".json",))
    _check_out("--map-out", args.map_out, (".png",))
    rec = load(args.name, args.data_dir)
    if args.fps is not None:
        rec = rec.at_fps(args.fps)
    px = rec.tracks_to_pixels()
    write_tracks(px, args.out, metadata=TrackMetadata(coords=px.coords, fps=px.fps, scene=rec.name,
                                                      source="crowdes data export"))
    rec.scene.to_json(args.scene_out)
    if args.map_out:
        rec.scene.save_semantic_image(args.map_out)
    print(f"wrote {args.out} ({rec.tracks.n_agents} agents, {rec.tracks.n_rows} rows, "
          f"{rec.tracks.fps:g} fps, pixel coordinates) and {args.scene_out}")
    return 0
