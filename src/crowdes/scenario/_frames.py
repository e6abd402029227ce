"""``CrowdScenario.to_pandas`` / ``from_pandas`` (pandas is optional: the ``io`` extra)."""

from __future__ import annotations

import math
from typing import Any

from crowdes.errors import ScenarioError

__all__ = ["from_pandas", "to_pandas"]


def _pandas() -> Any:
    try:
        import pandas as pd
    except ImportError:
        raise ScenarioError('pandas is not installed: pip install "crowdes[io]" (or pip install pandas)') from None
    return pd


def to_pandas(sc: Any) -> Any:
    """DataFrame ``scene, agent_id, agent_type, frame, x, y`` (the CSV's columns); ``df.attrs["crowdes"]``
    holds ``fps``, ``coords`` and ``scene`` for :func:`from_pandas`. Parameters are not included
    (``pandas.DataFrame([p.model_dump() for p in sc.params.values()])`` gives them)."""
    pd = _pandas()
    df = pd.DataFrame({
        "scene": pd.Categorical([sc.scene or ""] * sc.n_rows), "agent_id": sc.agent_id.copy(),
        "agent_type": sc.agent_type.copy(), "frame": sc.frame.copy(), "x": sc.x.copy(), "y": sc.y.copy(),
    })
    df.attrs["crowdes"] = {"fps": sc.fps, "coords": sc.coords, "scene": sc.scene}
    return df


def from_pandas(cls: Any, df: Any, fps: float | None, coords: str | None, params: Any) -> Any:
    pd = _pandas()
    if not isinstance(df, pd.DataFrame):
        raise ScenarioError(f"from_pandas needs a pandas DataFrame, got {type(df).__name__}")
    attrs = df.attrs.get("crowdes") if isinstance(df.attrs.get("crowdes"), dict) else {}
    have_fps, have_coords = attrs.get("fps"), attrs.get("coords")
    if fps is None:
        if have_fps is None:
            raise ScenarioError("fps is required (the DataFrame records none in df.attrs['crowdes'])")
        fps = have_fps
    elif have_fps is not None and not math.isclose(float(fps), float(have_fps), rel_tol=1e-9):
        raise ScenarioError(f"fps={fps!r} contradicts the DataFrame's df.attrs['crowdes'] fps {have_fps!r}")
    if coords is None:
        coords = have_coords or "world"
    elif have_coords is not None and coords != have_coords:
        raise ScenarioError(f"coords={coords!r} contradicts the DataFrame's df.attrs['crowdes'] coords {have_coords!r}")
    cols = {c: df[c].to_numpy() for c in df.columns if c in ("agent_id", "agent_type", "frame", "x", "y")}
    if "scene" in df.columns:
        cols["scene"] = df["scene"].astype(str).to_numpy()
    return cls.from_columns(cols, fps=fps, coords=coords, params=params, source=None) if cols else \
        cls.from_columns(df, fps=fps, coords=coords, params=params)
