"""Checks the CLI makes before long work, so a bad output path fails at once, not after it."""

from __future__ import annotations

from pathlib import Path

from crowdes.errors import ValidationError

__all__ = ["check_output_paths"]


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
