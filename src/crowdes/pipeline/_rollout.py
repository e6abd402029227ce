"""A finished generation run and its post-processing into output tracks."""

from __future__ import annotations

import warnings

import numpy as np

from crowdes.errors import SeparationWarning, ValidationError
from crowdes.params import AgentParams
from crowdes.pipeline._run import GenerationRun, TrackRows
from crowdes.pipeline._stream import concat_rows
from crowdes.scenario import (
    AnnotationEmulation,
    CrowdScenario,
    emulate_annotation,
    separate_tracks,
    smooth_tracks,
)

__all__ = ["Rollout"]


class Rollout:
    """One finished generation run, not post-processed yet (:meth:`CrowdES.rollout`).

    Args:
        run: The run that produced the rows.
        rows: Its rows in output frames (the warm-up window dropped), at the simulation rate.
        n_frames: Output frames ``0 .. n_frames - 1``.
        fps: Output frame rate (frames per second).

    Attributes:
        n_frames: Output frames ``0 .. n_frames - 1``.
        fps: Output frame rate (frames per second).
    """

    def __init__(self, run: GenerationRun, rows: list[TrackRows], *, n_frames: int, fps: float) -> None:
        self._run, self._rows = run, rows
        self.n_frames, self.fps = int(n_frames), float(fps)

    def to_scenario(self, *, smoothing_s: float | None = None, min_distance: float = 0.2,
                    annotation: AnnotationEmulation | None = None, annotation_seed: int = 0) -> CrowdScenario:
        """The output tracks (world metres, every agent's :class:`AgentParams` in ``params``).

        Args:
            smoothing_s: Gaussian smoothing of each track (sigma, s; None = the run's rules'
                ``smoothing_s``), navmesh re-projection of smoothed points kept.
            min_distance: No two agents closer than this (m) at any output frame (0 = off);
                see :func:`crowdes.scenario.separate_tracks`.
            annotation: Pass the tracks through this hand-annotation process after the
                smoothing and before the separation (:func:`crowdes.scenario.emulate_annotation`;
                for comparisons with annotated ground truth, see
                :meth:`crowdes.simulator.Simulator.annotation_for`); None = off.
            annotation_seed: Seed of the annotation's click noise.

        Agents present at frame 0 since the warm-up get ``start_time = 0`` and their
        frame-0 position as ``start``.
        """
        run = self._run
        if annotation is not None and not isinstance(annotation, AnnotationEmulation):
            raise ValidationError("to_scenario: annotation must be a crowdes.scenario.AnnotationEmulation or None, "
                                  f"got {type(annotation).__name__}")
        smooth = float(run.rules.smoothing_s) if smoothing_s is None else float(smoothing_s)
        ids, types, frames, x, y = concat_rows(self._rows)
        sc = CrowdScenario.from_arrays(ids, frames, x, y, agent_type=types, fps=run.fps, scene=run.scene.name)
        if smooth > 0 and sc.n_rows:
            sc = smooth_tracks(sc, smooth, navmesh=run.nav)
        if self.fps != run.fps and sc.n_rows:
            sc = sc.resample(self.fps)
        if sc.n_rows:
            sc = sc.slice_frames(0, self.n_frames)
        if annotation is not None and sc.n_rows:
            sc = emulate_annotation(sc, interval_s=annotation.interval_s, noise_m=annotation.noise_m,
                                    noise_px=annotation.noise_px, scene=run.scene, seed=annotation_seed)
        xs, ys = sc.x, sc.y
        if min_distance > 0 and sc.n_rows:
            xs, ys, n_close = separate_tracks(sc.agent_id, sc.frame, sc.x, sc.y, fps=self.fps,
                                              min_distance=min_distance, navmesh=run.nav)
            if n_close:
                _warn_close(sc.frame, xs, ys, n_close, min_distance)
        return CrowdScenario(agent_id=sc.agent_id.copy(), agent_type=sc.agent_type.copy(), frame=sc.frame.copy(),
                             x=np.array(xs), y=np.array(ys), fps=self.fps, scene=run.scene.name, coords="world",
                             params=self._output_params(sc, xs, ys))

    def _output_params(self, sc: CrowdScenario, xs: np.ndarray, ys: np.ndarray) -> dict[int, AgentParams]:
        run = self._run
        params: dict[int, AgentParams] = {}
        if not sc.n_rows:
            return params
        starts, _ = sc.agent_bounds
        for aid, r0 in zip(sc.agent_ids.tolist(), starts.tolist(), strict=True):
            p = run.params[aid]
            t = p.start_time - run.offset_s
            if t < 0:  # entered during the warm-up: present at frame 0
                p = p.model_copy(update={"start_time": 0.0, "start": (float(xs[r0]), float(ys[r0]))})
            else:
                p = p.model_copy(update={"start_time": t})
            params[aid] = p
        return params


def _warn_close(frame: np.ndarray, x: np.ndarray, y: np.ndarray, n_close: int, min_distance: float) -> None:
    """Say that ``n_close`` rows are still closer than ``min_distance`` (at which frames, how close)."""
    from scipy.spatial import cKDTree

    bad, closest = [], np.inf
    for f in np.unique(frame):
        r = np.flatnonzero(frame == f)
        if r.size < 2:
            continue
        d, _ = cKDTree(np.column_stack([x[r], y[r]])).query(np.column_stack([x[r], y[r]]), k=2)
        if d[:, 1].min() < min_distance:
            bad.append(int(f))
            closest = min(closest, float(d[:, 1].min()))
    warnings.warn(
        f"min_distance {min_distance:g} m could not be kept: {n_close} rows at {len(bad)} output frame(s) "
        f"(first {bad[:5]}) stay closer, the closest {closest:.3f} m -- too many agents for the walkable area "
        "there; lower the population or min_distance", SeparationWarning, stacklevel=3)
