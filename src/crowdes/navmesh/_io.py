"""The ``.npz`` file format of :class:`NavMesh` (private).

A compressed ``.npz`` with ``vertices`` (V, 2) float64, ``triangles`` (F, 3)
int64 and ``meta``, a JSON string: ``format`` (``"crowdes.navmesh"``),
``version`` (1), ``agent_radius``, ``homography`` (3x3 list or null),
``mask_shape`` ([H, W] or null). The search structures are rebuilt on load.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from crowdes._types import FloatArray, IntArray
from crowdes.errors import NavMeshError

__all__: list[str] = []

_FORMAT = "crowdes.navmesh"
_VERSION = 1


def write(
    path: str | Path, vertices: FloatArray, triangles: IntArray, *, agent_radius: float,
    homography: FloatArray | None, mask_shape: tuple[int, int] | None,
) -> None:
    """Write a mesh's arrays and metadata to ``path``."""
    meta = {
        "format": _FORMAT,
        "version": _VERSION,
        "agent_radius": agent_radius,
        "homography": None if homography is None else homography.tolist(),
        "mask_shape": None if mask_shape is None else list(mask_shape),
    }
    with open(Path(path), "wb") as fh:
        np.savez_compressed(fh, vertices=vertices, triangles=triangles, meta=np.array(json.dumps(meta)))


def read(path: str | Path) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """``(vertices, triangles, keyword arguments of NavMesh)`` read from ``path``.

    Raises:
        NavMeshError: missing file, not a crowdes navmesh, or unknown version.
    """
    p = Path(path)
    try:
        with np.load(p, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            V = np.asarray(z["vertices"])
            T = np.asarray(z["triangles"])
    except FileNotFoundError:
        raise NavMeshError(f"{p}: no such navmesh file") from None
    except (OSError, KeyError, ValueError) as exc:
        raise NavMeshError(f"{p}: not a crowdes navmesh file ({exc})") from None
    if meta.get("format") != _FORMAT or meta.get("version") != _VERSION:
        raise NavMeshError(
            f"{p}: unsupported navmesh format {meta.get('format')!r} version {meta.get('version')!r} "
            f"(expected {_FORMAT!r} version {_VERSION})"
        )
    h = meta.get("homography")
    shape = meta.get("mask_shape")
    kwargs = {
        "agent_radius": float(meta.get("agent_radius", 0.0)),
        "homography": None if h is None else np.asarray(h, float),
        "mask_shape": None if shape is None else (int(shape[0]), int(shape[1])),
    }
    return V, T, kwargs
