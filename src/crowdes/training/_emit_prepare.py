"""Data preparation of the emitter training: recordings -> per-recording maps, labels and windows."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from crowdes.emitter import EmitterConfig
from crowdes.models.layout import LayoutNetConfig
from crowdes.scenario import CrowdScenario
from crowdes.training._emit_data import RecordingData, crop_recording, prepare_recording
from crowdes.training._emit_settings import TrainSettings

__all__ = ["PreparedData", "prepare_recordings"]


@dataclass
class PreparedData:
    """The training recordings prepared for both stages.

    Attributes:
        data: One :class:`RecordingData` per recording, each followed by its random crops.
        is_crop: Whether each entry of ``data`` is a crop.
        counts: Per full recording, the number of agents present per frame (n_frames,) int
            at the emitter's fps.
        full_tracks: Per full recording, its tracks at the emitter's fps.
    """

    data: list[RecordingData] = field(default_factory=list)
    is_crop: list[bool] = field(default_factory=list)
    counts: list[np.ndarray[Any, Any]] = field(default_factory=list)
    full_tracks: list[CrowdScenario] = field(default_factory=list)

    def full(self) -> list[RecordingData]:
        """The prepared full recordings (no crops), in order."""
        return [d for d, c in zip(self.data, self.is_crop, strict=True) if not c]


def prepare_recordings(
    recordings: Sequence[Any], st: TrainSettings, ecfg: EmitterConfig, lcfg: LayoutNetConfig, *, seed: int,
) -> PreparedData:
    """Resample every recording to the emitter's fps, prepare it and its random crops.

    Args:
        recordings: Objects with ``name``, ``scene`` and ``tracks`` (world metres, any fps).
        st: Hyper-parameters (``window_stride``, ``n_crops``, ``crop_min_fraction``).
        ecfg: Emitter configuration (fps, window length, map blur).
        lcfg: Layout net configuration (resolution, K).
        seed: Base seed (``seed + 2`` seeds the crops).

    Returns:
        The prepared recordings, crops and per-frame counts.
    """
    out = PreparedData()
    crop_rng = np.random.default_rng(seed + 2)
    for rec in recordings:
        tracks = rec.tracks if rec.tracks.fps == ecfg.fps else rec.tracks.resample(ecfg.fps)
        n_frames = None
        if rec.scene.length is not None:
            n_frames = math.floor((rec.scene.length - 1) * ecfg.fps / rec.tracks.fps + 1e-9) + 1
            n_frames = max(n_frames, tracks.n_frames)
        out.counts.append(np.bincount(tracks.frame, minlength=n_frames or 0))
        out.full_tracks.append(tracks)
        kw = dict(resolution=lcfg.resolution, max_population=lcfg.max_population,
                  window_frames=ecfg.window_frames, stride=st.window_stride, blur_cells=ecfg.map_blur_cells,
                  n_frames=n_frames)
        out.data.append(prepare_recording(rec.name, tracks, rec.scene, **kw))  # type: ignore[arg-type]
        out.is_crop.append(False)
        for _ in range(st.n_crops):
            sub, cut = crop_recording(rec.scene, tracks, crop_rng, min_fraction=st.crop_min_fraction)
            if cut.n_agents == 0 or not sub.walkable.any():  # type: ignore[union-attr]
                continue
            out.data.append(prepare_recording(f"{rec.name}/{sub.name}", cut, sub, **kw))  # type: ignore[arg-type]
            out.is_crop.append(True)
    return out
