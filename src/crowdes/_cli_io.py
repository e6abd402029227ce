"""What the CLI commands share about files: output paths checked before long work, track files read
with the metadata they record (flags only as overrides of plain files or checks), gaps in tracks."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np

from crowdes.errors import DataFormatError, ValidationError
from crowdes.scenario import CrowdScenario

__all__ = ["check_gaps", "check_output_paths", "check_tracks_name", "count_gaps", "fill_gaps", "first_gap", "read_cli_tracks"]


def check_output_paths(**paths: str | Path | None) -> None:
    """Raise if an output file cannot be created: its folder is missing or it is a folder.

    Args:
        **paths: Flag name (``out``, ``scene_out``...) -> path (``None`` = not asked for).

    Raises:
        ValidationError: naming the flag, the path and why.
    """
    for flag, value in paths.items():
        if value is None or value == "":
            continue
        p = Path(value)
        name = "--" + flag.replace("_", "-")
        if p.is_dir():
            raise ValidationError(f"{name} {p}: is a folder, expected a file name")
        if not p.parent.is_dir():
            raise ValidationError(f"{name} {p}: the folder {p.parent} does not exist")


def check_tracks_name(flag: str, path: str | Path) -> None:
    """Raise unless ``path``'s suffix names a track format of :mod:`crowdes.io` (``.csv``, ``.csv.gz``...)."""
    from crowdes.io import FORMATS, format_of

    try:
        format_of(path)
    except ValidationError:
        known = " or ".join(s for f in FORMATS.values() for s in f.suffixes)
        raise ValidationError(f"{flag} {path}: expected a {known} file name") from None


_COORDS_WORDS = {"world": "world metres", "pixel": "image pixels (col, row)"}


def read_cli_tracks(
    path: str | Path,
    *,
    what: str = "",
    fps: float | None = None,
    coords: str | None = None,
    default_fps: float | None = None,
    default_fps_from: str = "",
    default_coords: str = "world",
    fps_flag: str = "--fps",
    coords_flag: str = "--coords",
) -> CrowdScenario:
    """Read a track file for a CLI command, using the coordinates and frame rate the file records.

    A file with metadata (a CSV's ``PATH.meta.json`` sidecar, written by every crowdes writer) is read
    as it says; a flag that contradicts it is a ``DataFormatError`` naming the file, the flag and both
    values. A file without metadata (a plain CSV) is read with the flags, else ``default_fps`` and
    ``default_coords``, with one ``UserWarning`` line saying which defaults were taken.

    Args:
        path: The track file.
        what: How messages name it (``"GENERATED"``, ``"REFERENCE"``; empty: the path alone).
        fps: The frame-rate flag's value (``None`` = not given).
        coords: The coordinates flag's value (``None`` = not given).
        default_fps: Frame rate of a file without metadata when ``fps`` is not given (``None``:
            the flag is then required).
        default_fps_from: Where ``default_fps`` comes from, for the warning (``"scene.json"``).
        default_coords: Coordinates of a file without metadata when ``coords`` is not given.
        fps_flag: The flag's name in messages.
        coords_flag: The flag's name in messages.

    Raises:
        DataFormatError: a flag contradicting the file's metadata, no frame rate at all, or a
            malformed file (each names the file).
    """
    from crowdes.io import read_metadata, read_tracks, sidecar_path

    p = Path(path)
    label = f"{what} {p}" if what else str(p)
    meta = read_metadata(p)
    if meta is not None:
        side = sidecar_path(p).name
        if fps is not None and not math.isclose(float(fps), meta.fps, rel_tol=1e-9):
            raise _named(DataFormatError(f"{label}: {fps_flag} {fps:g} contradicts the file's metadata ({side} "
                                         f"says {meta.fps:g} fps); drop the flag or fix the file"), p, "fps", fps)
        if coords is not None and coords != meta.coords:
            raise _named(DataFormatError(f"{label}: {coords_flag} {coords} contradicts the file's metadata ({side} "
                                         f"says coords {meta.coords!r}, {_COORDS_WORDS[meta.coords]}); drop the "
                                         "flag or fix the file"), p, "coords", coords)
        return read_tracks(p)
    use_fps = fps if fps is not None else default_fps
    if use_fps is None:
        raise DataFormatError(f"{label}: the file records no frame rate (no metadata): give {fps_flag} N")
    use_coords = coords or default_coords
    guessed = []
    if coords is None:
        guessed.append(f"x, y as {_COORDS_WORDS[use_coords]}")
    if fps is None:
        guessed.append(f"{use_fps:g} fps" + (f" ({default_fps_from})" if default_fps_from else ""))
    sc = read_tracks(p, fps=use_fps, coords=use_coords)  # a malformed file: its error alone, no warning
    if guessed:
        other = "pixel" if use_coords == "world" else "world"
        hint = f"{coords_flag} {other}" if coords is None else f"{fps_flag} N"
        warnings.warn(f"{label}: no metadata (a plain CSV); reading {' at '.join(guessed)} (give {hint} "
                      "if not)", UserWarning, stacklevel=2)
    return sc


def _named(exc: DataFormatError, path: Path, key: str, value: object) -> DataFormatError:
    """``exc`` (whose message already names the file) with its ``path``, ``column`` and ``value`` set."""
    exc.path, exc.column, exc.value = str(path), key, str(value)
    return exc


def first_gap(tracks: CrowdScenario) -> tuple[int, int, int] | None:
    """The first missing-frame run inside an agent's track: ``(agent_id, last frame before, next frame)``."""
    if tracks.n_rows < 2:
        return None
    same = tracks.agent_id[1:] == tracks.agent_id[:-1]
    jump = same & (tracks.frame[1:] > tracks.frame[:-1] + 1)
    if not jump.any():
        return None
    i = int(np.argmax(jump))
    return int(tracks.agent_id[i]), int(tracks.frame[i]), int(tracks.frame[i + 1])


def count_gaps(tracks: CrowdScenario) -> tuple[int, int]:
    """(agents with a gap, missing frames in all) of ``tracks``."""
    if tracks.n_rows < 2:
        return 0, 0
    same = tracks.agent_id[1:] == tracks.agent_id[:-1]
    step = tracks.frame[1:] - tracks.frame[:-1]
    jump = same & (step > 1)
    return int(np.unique(tracks.agent_id[1:][jump]).size), int((step[jump] - 1).sum())


# bytes per row of a gap-filled scenario (the five columns, sorting and validation copies)
_FILL_BYTES_PER_ROW = 160


def fill_gaps(tracks: CrowdScenario) -> CrowdScenario:
    """``tracks`` with every missing frame inside an agent's track filled by linear interpolation.

    Agents keep their first and last frame, their type and their parameters; agents without a gap
    are unchanged.
    """
    if first_gap(tracks) is None:
        return tracks
    from crowdes._limits import check_memory

    starts, ends = tracks.agent_bounds
    f0 = tracks.frame[starts]
    n = tracks.frame[ends - 1] - f0 + 1
    check_memory(float(n.sum()) * _FILL_BYTES_PER_ROW, f"filling the gaps ({float(n.sum()):.4g} rows after)")
    agent = np.repeat(tracks.agent_id[starts], n)
    kind = np.repeat(tracks.agent_type[starts], n)
    frame = np.repeat(f0 - np.cumsum(n) + n, n) + np.arange(int(n.sum()))
    x = np.empty(frame.size)
    y = np.empty(frame.size)
    at = 0
    for a, b, k in zip(starts.tolist(), ends.tolist(), n.tolist(), strict=True):
        fr = frame[at:at + k]
        x[at:at + k] = np.interp(fr, tracks.frame[a:b], tracks.x[a:b])
        y[at:at + k] = np.interp(fr, tracks.frame[a:b], tracks.y[a:b])
        at += k
    return CrowdScenario.from_arrays(agent_id=agent, frame=frame, x=x, y=y, agent_type=kind, fps=tracks.fps,
                                     scene=tracks.scene, coords=tracks.coords, params=dict(tracks.params))


def check_gaps(tracks: CrowdScenario, label: str, *, fill: bool) -> CrowdScenario:
    """Refuse (or, with ``fill``, interpolate) missing frames inside an agent's track.

    Raises:
        DataFormatError: naming the file (``label``), the agent, the first gap and the totals.
    """
    gap = first_gap(tracks)
    if gap is None:
        return tracks
    if fill:
        return fill_gaps(tracks)
    agents, missing = count_gaps(tracks)
    a, before, after = gap
    raise DataFormatError(
        f"{label}: agent {a} has no rows for frames {before + 1}..{after - 1} inside its track (first of "
        f"{missing} missing frame(s) in {agents} agent(s)); a gap would count as one step: give --fill-gaps "
        "to interpolate linearly, or give the two pieces different agent ids"
    )
