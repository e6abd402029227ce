"""``CrowdES``: scene map in, endless controllable crowd out (the facade)."""

from __future__ import annotations

import json
import math
import warnings
import weakref
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import torch

from crowdes.emitter import Emitter
from crowdes.errors import CheckpointError, CrowdESError, ValidationError
from crowdes.navmesh import NavMesh
from crowdes.params import METERS_PER_PIXEL_RANGE, Controls
from crowdes.pipeline._rollout import Rollout
from crowdes.pipeline._run import GenerationRun, TrackRows
from crowdes.pipeline._stream import CrowdStream
from crowdes.scenario import CrowdScenario
from crowdes.scene import Scene
from crowdes.scenes import available, resolve_scene
from crowdes.simulator import RolloutRules, Simulator

__all__ = ["PIPELINE_VERSION", "CrowdES"]

PIPELINE_VERSION = 1
_FORMAT = "crowdes-pipeline"


class CrowdES:
    """The CrowdES generator: a crowd emitter and a crowd simulator.

    Args:
        emitter: A trained :class:`~crowdes.emitter.Emitter`.
        simulator: A trained :class:`~crowdes.simulator.Simulator` (same fps).
        info: Free-form metadata (training data, versions) kept in ``config.json``.

    Example (the default model ships with the package)::

        from crowdes import CrowdES
        model = CrowdES.from_pretrained()          # "default"
        crowd = model.generate("campus", duration=60, seed=0)   # 1 minute, 5 fps
        crowd.to_csv("crowd.csv")
    """

    def __init__(self, emitter: Emitter, simulator: Simulator, *, info: dict[str, Any] | None = None) -> None:
        if abs(emitter.config.fps - simulator.config.fps) > 1e-9:
            raise CheckpointError(
                f"emitter ({emitter.config.fps:g} fps) and simulator ({simulator.config.fps:g} fps) "
                "must run at the same frame rate"
            )
        self.emitter = emitter
        self.simulator = simulator
        self.info = dict(info or {})
        self._navmeshes: weakref.WeakKeyDictionary[Scene, NavMesh] = weakref.WeakKeyDictionary()
        self.align_segments = True
        """Replan all agents together every T_f frames (``RolloutRules.phase_align`` for this model's runs): ~2x faster."""

    max_duration_s: float = 86400.0
    """Longest ``generate``/``rollout`` duration (s, 24 h); ``stream`` has no end. Raise it on the instance."""
    max_output_frames: int = 2_160_000
    """Most output frames (``duration x fps``) of one ``generate``/``rollout`` (24 h at 25 fps)."""
    max_min_distance: float = 2.0
    """Largest ``generate(min_distance=)`` in metres (a wider spacing is not feasible in a crowd)."""

    def __getstate__(self) -> dict[str, Any]:
        # picklable (to send a loaded model to worker processes): the navmesh cache is weak, a copy starts empty
        state = self.__dict__.copy()
        state["_navmeshes"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._navmeshes = weakref.WeakKeyDictionary()

    def navmesh(self, scene: Scene) -> NavMesh:
        """The walkable navmesh of ``scene`` (built once per scene object, then cached)."""
        nav = self._navmeshes.get(scene)
        if nav is None:
            nav = NavMesh.from_scene(scene)
            self._navmeshes[scene] = nav
        return nav

    # ---------------------------------------------------------------- checkpoints
    @staticmethod
    def default_path() -> Path:
        """Directory of the checkpoint shipped with the package."""
        return Path(str(resources.files("crowdes") / "assets" / "default"))

    @classmethod
    def from_pretrained(cls, path_or_name: str | Path = "default", *, device: str | torch.device | None = None) -> CrowdES:
        """Load a pipeline checkpoint: ``DIR/emitter/`` + ``DIR/simulator/`` (+ ``DIR/config.json``).

        Args:
            path_or_name: ``"default"`` (the model shipped with the package) or a directory.
            device: Torch device to move the networks to.

        Raises:
            CheckpointError: missing or inconsistent checkpoint.
        """
        d = cls.default_path() if str(path_or_name) == "default" else Path(path_or_name)
        if not (d / "emitter").is_dir() or not (d / "simulator").is_dir():
            raise CheckpointError(f"{d}: not a CrowdES checkpoint (need emitter/ and simulator/ subdirectories)")
        info = _read_pipeline_config(d / "config.json")
        model = cls(Emitter.from_pretrained(d / "emitter"), Simulator.from_pretrained(d / "simulator"), info=info)
        return model.to(device) if device is not None else model

    def save_pretrained(self, path: str | Path) -> None:
        """Write ``config.json``, ``emitter/`` and ``simulator/`` into directory ``path``."""
        d = Path(path)
        d.mkdir(parents=True, exist_ok=True)
        self.emitter.save_pretrained(d / "emitter")
        self.simulator.save_pretrained(d / "simulator")
        meta = {"format": _FORMAT, "version": PIPELINE_VERSION, "info": self.info}
        (d / "config.json").write_text(json.dumps(meta, indent=1, sort_keys=True), encoding="utf-8")

    def to(self, device: str | torch.device) -> CrowdES:
        """Move both networks to ``device``; returns self."""
        dev = torch.device(device)
        if dev.type == "cuda" and not torch.cuda.is_available():
            raise ValidationError(f"device {device!r} requested but CUDA is not available")
        self.emitter.to(dev)
        self.simulator.to(dev)
        return self

    @property
    def device(self) -> torch.device:
        """Device of the networks."""
        return self.simulator.device

    @property
    def window_frames(self) -> int:
        """T_w, frames per emitter window."""
        return int(self.emitter.config.window_frames)

    @property
    def fps(self) -> float:
        """The simulation rate (frames per second)."""
        return float(self.simulator.config.fps)

    # ---------------------------------------------------------------- generation
    def generate(
        self,
        image: Any,
        duration: float,
        controls: Controls | dict[str, Any] | None = None,
        *,
        seed: int | None = None,
        fps: float = 5,
        progress: bool = True,
        meters_per_pixel: float | None = None,
        homography: Any = None,
        min_distance: float = 0.2,
        annotation: str | None = None,
    ) -> CrowdScenario:
        """Generate ``duration`` seconds of crowd in a scene.

        Args:
            image: Scene input (see :func:`crowdes.scenes.resolve_scene`): a :class:`Scene`, a
                built-in scene name, a semantic or walkable-mask PNG, or an array.
            duration: Seconds; the result has frames ``0 .. duration x fps - 1``.
            controls: :class:`Controls` (or a dict of its fields).
            seed: Seed of all randomness (default ``controls.seed``; None = fresh).
                Same seed, machine, versions and thread count -> identical output.
            fps: Output frame rate; the model runs at 5 fps and the tracks are
                resampled linearly to ``fps``.
            progress: Show a progress bar over the windows.
            meters_per_pixel / homography: Calibration of an uncalibrated image.
            min_distance: No two agents are closer than this (m) at any output
                frame: pairs that pass each other between the simulator's
                5-fps frames are pushed apart at the output rate, the push
                fading in and out over 0.4 s so the tracks bend smoothly
                (navmesh projection kept); 0 = off.
            annotation: Deprecated (benchmark use): use :meth:`rollout` and
                ``to_scenario(smoothing_s=model.simulator.smoothing_for(kind))``.

        Returns:
            World-metre tracks with every agent's :class:`AgentParams` in
            ``params`` (agents present at frame 0 since the warm-up get
            ``start_time = 0`` and their frame-0 position as ``start``).
        """
        min_distance = _number_arg("min_distance", min_distance, "metres", lo=0.0, hi=self.max_min_distance)
        smoothing = None
        if annotation is not None:
            warnings.warn("generate(annotation=...) is deprecated: use rollout(...).to_scenario(smoothing_s="
                          "model.simulator.smoothing_for(kind))", DeprecationWarning, stacklevel=2)
            smoothing = self.simulator.smoothing_for(annotation)
        run = self.rollout(image, duration, controls, seed=seed, fps=fps, progress=progress,
                           meters_per_pixel=meters_per_pixel, homography=homography)
        return run.to_scenario(smoothing_s=smoothing, min_distance=min_distance)

    def rollout(
        self,
        image: Any,
        duration: float,
        controls: Controls | dict[str, Any] | None = None,
        *,
        seed: int | None = None,
        fps: float = 5,
        progress: bool = False,
        meters_per_pixel: float | None = None,
        homography: Any = None,
    ) -> Rollout:
        """The raw rollout of :meth:`generate`, before its post-processing.

        Arguments as :meth:`generate`. The returned :class:`Rollout` turns into
        tracks with an explicit output smoothing (:meth:`Rollout.to_scenario`),
        as often as wanted: the benchmark smooths one rollout two ways.
        """
        c = as_controls(controls)
        duration = _number_arg("duration", duration, "seconds", lo=0.0, hi=self.max_duration_s, lo_open=True)
        fps = _number_arg("fps", fps, "frames per second", lo=0.0, hi=math.inf, lo_open=True)
        if duration * fps > self.max_output_frames:
            raise ValidationError(
                f"duration {duration:g} s x fps {fps:g} = {duration * fps:.4g} output frames is above the limit of "
                f"{self.max_output_frames} (CrowdES.max_output_frames; use stream() for longer runs)"
            )
        seed = _seed_arg(seed)
        run = self._run(self._scene(image, c, meters_per_pixel, homography), c, seed, keep_params=True)
        n_out = math.ceil(duration * fps - 1e-9)  # output frames 0 .. n_out-1
        _warn_late_agents(c, n_out / fps)
        n_sim = math.ceil((n_out - 1) / fps * self.fps - 1e-9) + 2 if fps != self.fps else n_out
        n_windows = 1 + math.ceil(n_sim / run.w)
        rows: list[TrackRows] = []
        from tqdm import tqdm

        with torch.inference_mode():
            for _ in tqdm(range(n_windows), desc="generate", unit="window", disable=not progress,
                          mininterval=0.5):
                run.emit_window()  # the first window is the warm-up (half population, discarded)
                run.step(run.w)
                rows.extend(run.take_rows())
                run.compact()
        return Rollout(run, rows, n_frames=n_out, fps=float(fps))

    def stream(
        self,
        image: Any,
        controls: Controls | dict[str, Any] | None = None,
        *,
        seed: int | None = None,
        chunk_frames: int | None = None,
        meters_per_pixel: float | None = None,
        homography: Any = None,
    ) -> CrowdStream:
        """An endless crowd: an iterator of :class:`CrowdWindow` chunks with flat memory.

        Args:
            image: Scene input (see :func:`crowdes.scenes.resolve_scene`).
            controls: :class:`Controls` (or a dict of its fields).
            seed: Seed of all randomness (default ``controls.seed``).
            chunk_frames: Frames per yielded chunk (default T_w = 50, i.e. 10 s at
                5 fps; must divide T_w). Smaller chunks give a tighter closed loop.
            meters_per_pixel / homography: Calibration of an uncalibrated image.

        Between chunks call :meth:`CrowdStream.set_external`,
        :meth:`CrowdStream.add_agents` and :meth:`CrowdStream.remove_agents`.
        """
        c = as_controls(controls)
        seed = _seed_arg(seed)
        scene = self._scene(image, c, meters_per_pixel, homography)
        return CrowdStream(self._run(scene, c, seed, keep_params=False), chunk_frames)

    # ---------------------------------------------------------------- internals
    def _rules(self) -> RolloutRules:
        """This model's rollout rules (the simulator's, with this model's ``align_segments``)."""
        rules = self.simulator.rules
        if bool(rules.phase_align) != bool(self.align_segments):
            rules = rules.model_copy(update={"phase_align": bool(self.align_segments)})
        return rules

    def _run(self, scene: Scene, controls: Controls, seed: int | None, *, keep_params: bool) -> GenerationRun:
        return GenerationRun(self.emitter, self.simulator, scene, self.navmesh(scene), controls, seed=seed,
                             keep_params=keep_params, rules=self._rules())

    def _scene(self, image: Any, controls: Controls, meters_per_pixel: float | None, homography: Any) -> Scene:
        if meters_per_pixel is not None:
            meters_per_pixel = _number_arg("meters_per_pixel", meters_per_pixel, "m/px",
                                           lo=METERS_PER_PIXEL_RANGE[0], hi=METERS_PER_PIXEL_RANGE[1])
        given = {"meters_per_pixel": meters_per_pixel, "homography": homography}
        alias = [k for k, v in given.items() if v is None and getattr(controls, k) is not None]
        if alias and _is_calibrated(image):
            raise ValidationError(
                f"Controls.{alias[0]} (deprecated) would rescale the calibrated scene "
                f"{image.name if isinstance(image, Scene) else image!r}; it only calibrates an image or "
                f"mask input (to rescale this scene on purpose, pass {alias[0]}= to the call)"
            )
        mpp = meters_per_pixel if meters_per_pixel is not None else controls.meters_per_pixel
        h = homography if homography is not None else controls.homography
        if mpp is not None and h is not None:
            raise ValidationError("give meters_per_pixel or homography, not both")
        scene = resolve_scene(image, meters_per_pixel=mpp, homography=h, fps=self.fps)
        walking = self.emitter.walking_scene(scene)  # the semantic classes people walk on (learned)
        if walking is not scene:
            why = _placed_off_preference(scene, walking, controls)
            if why is not None:
                # the user's own placements win over the learned preference: the whole map stays walkable
                warnings.warn(f"{why} lies on ground this model's crowd avoids (EmitterConfig.class_walk_ratio); "
                              "this run walks on every walkable class of the scene", UserWarning, stacklevel=4)
                return scene
        return walking


def _placed_off_preference(scene: Scene, walking: Scene, controls: Controls) -> str | None:
    """What the user placed on ground the learned preference drops (walkable in ``scene``, not in
    ``walking``): a ``Controls.agents`` start or end, or a spawn / destination region with no preferred
    walkable pixel. None when every placement is on preferred ground."""
    assert scene.walkable is not None and walking.walkable is not None
    dropped = scene.walkable & ~walking.walkable
    h, w = dropped.shape
    for i, a in enumerate(controls.agents or ()):
        for what, p in (("start", a.start), ("end", a.end)):
            col, row = np.rint(scene.world_to_pixels(np.asarray([p], np.float64))[0]).astype(np.int64)
            if 0 <= col < w and 0 <= row < h and dropped[row, col]:
                return f"Controls.agents[{i}].{what} {tuple(p)} (m)"
    rows, cols = np.nonzero(scene.walkable)
    pts = scene.pixels_to_world(np.column_stack([cols, rows]).astype(np.float64))
    for name in ("spawn_region", "destination_region"):
        region = getattr(controls, name)
        if region is None:
            continue
        inside = region.contains(pts, world_to_pixel=scene.world_to_pixels)
        if inside.any() and not walking.walkable[rows[inside], cols[inside]].any():
            return f"Controls.{name}"
    return None


def _is_calibrated(image: Any) -> bool:
    """A :class:`Scene` (it has its homography) or a built-in scene name (not a file)."""
    if isinstance(image, Scene):
        return True
    return isinstance(image, str) and image in available() and not Path(image).exists()


def _number_arg(name: str, v: Any, unit: str, *, lo: float, hi: float, lo_open: bool = False) -> float:
    """A call argument as a float: numbers and numpy scalars accepted, bool and strings refused, in range."""
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise ValidationError(f"{name} must be a number of {unit}, got {v!r} ({type(v).__name__})")
    f = float(v)
    if not math.isfinite(f) or f < lo or (lo_open and f <= lo) or f > hi:
        rng = f"{'>' if lo_open else '>='} {lo:g}" + (f" and <= {hi:g}" if math.isfinite(hi) else "")
        raise ValidationError(f"{name} must be a finite number of {unit} {rng}, got {v!r}")
    return f


def _seed_arg(seed: Any) -> int | None:
    """``None`` or an int >= 0 (numpy integers accepted; bool, floats and strings refused)."""
    if seed is None:
        return None
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValidationError(f"seed must be an integer >= 0 or None, got {seed!r} ({type(seed).__name__})")
    return int(seed)


def as_controls(c: Controls | dict[str, Any] | None) -> Controls:
    """``None`` / a dict of fields / a :class:`Controls` -> a :class:`Controls`."""
    if c is None:
        return Controls()
    if isinstance(c, Controls):
        return c
    if isinstance(c, dict):
        try:
            return Controls(**c)
        except CrowdESError:
            raise
        except Exception as exc:  # pydantic -> one clear line
            raise ValidationError(f"invalid controls: {exc}".replace("\n", " ")) from None
    raise ValidationError(f"controls must be a Controls or a dict, got {type(c).__name__}")


def _warn_late_agents(c: Controls, end_s: float) -> None:
    late = [i for i, a in enumerate(c.agents or ()) if a.start_time >= end_s]
    if late:  # not an error (the same Controls may drive a longer run), but never silent
        warnings.warn(
            f"Controls.agents{late[:5]}{'...' if len(late) > 5 else ''}: start_time at or after the "
            f"end of the {end_s:g} s scenario; {'it does' if len(late) == 1 else 'they do'} not appear",
            stacklevel=4,
        )


def _read_pipeline_config(cfg: Path) -> dict[str, Any]:
    if not cfg.is_file():
        return {}
    try:
        meta = json.loads(cfg.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"{cfg}: unreadable pipeline config: {exc}") from None
    if not isinstance(meta, dict) or meta.get("format") != _FORMAT:
        raise CheckpointError(f"{cfg}: not a crowdes pipeline config")
    if meta.get("version") != PIPELINE_VERSION:
        raise CheckpointError(f"{cfg}: pipeline version {meta.get('version')!r} is not supported "
                              f"(this crowdes reads {PIPELINE_VERSION})")
    return dict(meta.get("info", {}))
