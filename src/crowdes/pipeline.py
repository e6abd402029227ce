"""``CrowdES``: scene map in, endless controllable crowd out.

The facade alternates the learned :class:`~crowdes.emitter.Emitter` and
:class:`~crowdes.simulator.Simulator` window by window (T_w = 50 frames = 10 s
at 5 fps), as the paper's generation loop does:

1. **warm-up**: window 0 gets half the sampled population and is simulated
   but discarded, so that frame 0 of the output already shows a crowd in
   motion (paper, "a simple trick");
2. every following window: the emitter places the new agents on the
   timeline (type, pace, appearance time, start, goal; conditioned on where
   the current agents are), the user's :class:`~crowdes.params.Controls`
   edit them, and the simulator walks everyone through the window.

:meth:`CrowdES.generate` returns a finite :class:`~crowdes.scenario.CrowdScenario`;
:meth:`CrowdES.stream` an endless :class:`CrowdStream` of windows with flat
memory, into which a caller can feed external agents (a robot, a player)
that crowd agents treat as neighbours, and add or remove crowd agents.

Times: the output's frame 0 is the end of the warm-up window; every
:class:`~crowdes.params.AgentParams` (``Controls.agents``, ``add_agents``,
the result's ``params``) is in output time.
"""

from __future__ import annotations

import json
import math
import warnings
import weakref
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import torch

from crowdes._separation import separate_tracks
from crowdes._types import BoolArray, FloatArray
from crowdes.emitter import Emitter, Layout, snap_beside
from crowdes.errors import (
    CheckpointError,
    CrowdESError,
    DataFormatError,
    SceneError,
    ValidationError,
)
from crowdes.navmesh import NavMesh
from crowdes.params import AgentParams, AgentType, Controls, Region
from crowdes.scenario import CrowdScenario
from crowdes.scene import SEMANTIC_PALETTE, Scene
from crowdes.simulator import ACTIVE, DONE, PENDING, SimulationState, Simulator

__all__ = ["PIPELINE_VERSION", "CrowdES", "CrowdStream", "CrowdWindow", "Rollout", "resolve_scene"]

PIPELINE_VERSION = 1
_FORMAT = "crowdes-pipeline"
# SimulationState.status codes (crowdes.simulator): waiting, walking, gone
_PENDING, _ACTIVE, _DONE = PENDING, ACTIVE, DONE
# paces (m/s: median, spread) for types the training data never showed (ETH/UCY: pedestrians only)
_FALLBACK_PACE = {0: (1.3, 0.25), 1: (4.0, 0.8), 2: (5.5, 1.0)}


# ------------------------------------------------------------------- scene input


def resolve_scene(
    image: Any,
    *,
    meters_per_pixel: float | None = None,
    homography: Any = None,
    fps: float = 5.0,
) -> Scene:
    """Turn the facade's ``image`` argument into a :class:`~crowdes.scene.Scene` with maps.

    Args:
        image: A :class:`Scene` with maps; a built-in scene name
            (``crowdes.scenes.available()``); a path to a colour-coded
            semantic PNG (:data:`~crowdes.scene.SEMANTIC_PALETTE`) or to a
            black/white walkable-mask PNG (white = walkable); an (H, W) bool
            or 0/1 walkable mask; an (H, W) integer map of class ids 0..6; or
            an (H, W, 3) uint8 colour-coded semantic image.
        meters_per_pixel: Scale of an uncalibrated image/mask (m/px).
        homography: 3x3 pixel ``(col, row, 1)`` -> world metres instead.
        fps: Frame rate stored in a new scene.

    Raises:
        SceneError / DataFormatError / ValidationError: unreadable or
            uncalibrated input, no walkable pixel (message says which).
    """
    from crowdes import scenes

    calib = meters_per_pixel is not None or homography is not None
    if isinstance(image, Scene):
        if image.walkable is None:
            raise SceneError("the scene has no walkable/semantic map; build it with Scene.from_semantic, "
                             "from_walkable or from_image")
        if calib:
            h = homography if homography is not None else np.diag([meters_per_pixel, meters_per_pixel, 1.0])
            image = image.replace(homography=np.asarray(h, dtype=np.float64))
        scene = image
    elif isinstance(image, str) and image in scenes.available() and not Path(image).exists():
        scene = scenes.load(image, meters_per_pixel=meters_per_pixel, fps=fps)
    elif isinstance(image, (str, Path)):
        if not calib:
            raise ValidationError(
                f"{image}: an image needs its scale: give meters_per_pixel (m/px) or a homography "
                "(argument, Controls or --meters-per-pixel)"
            )
        scene = _scene_from_png(Path(image), meters_per_pixel=meters_per_pixel, homography=homography, fps=fps)
    else:
        arr = np.asarray(image)
        if not calib:
            raise ValidationError("an array map needs its scale: give meters_per_pixel (m/px) or a homography")
        kw: dict[str, Any] = {"meters_per_pixel": meters_per_pixel, "homography": homography, "fps": fps}
        if arr.ndim == 3 and arr.shape[2] in (3, 4):
            scene = _scene_from_rgb(arr[..., :3].astype(np.uint8), None, **kw)
        elif arr.ndim == 2 and (arr.dtype == np.bool_ or np.isin(arr, (0, 1)).all()):
            scene = Scene.from_walkable(arr.astype(bool), **kw)
        elif arr.ndim == 2:
            scene = Scene.from_semantic(arr, **kw)
        else:
            raise SceneError(f"cannot read a scene map from an array of shape {arr.shape}")
    if scene.walkable is None or not scene.walkable.any():
        raise SceneError(f"scene {scene.name or ''}: no walkable pixel")
    out: Scene = scene
    return out


def _scene_from_png(path: Path, **kw: Any) -> Scene:
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            rgb = np.asarray(im.convert("RGB"), dtype=np.uint8)
    except FileNotFoundError:
        raise DataFormatError("image file not found", path=path) from None
    except (OSError, UnidentifiedImageError) as exc:
        raise DataFormatError(f"cannot read image: {exc}", path=path) from None
    return _scene_from_rgb(rgb, path, **kw)


def _scene_from_rgb(rgb: np.ndarray[Any, Any], path: Path | None, **kw: Any) -> Scene:
    codes = (rgb[..., 0].astype(np.int64) << 16) | (rgb[..., 1].astype(np.int64) << 8) | rgb[..., 2]
    pal = {(r << 16) | (g << 8) | b: int(c) for c, (r, g, b) in SEMANTIC_PALETTE.items()}
    uniq = np.unique(codes)
    name = path.stem if path is not None else None
    if all(int(u) in pal for u in uniq):
        lut_keys = np.array(sorted(pal), dtype=np.int64)
        lut_vals = np.array([pal[k] for k in lut_keys.tolist()], dtype=np.uint8)
        sem = lut_vals[np.searchsorted(lut_keys, codes)]
        return Scene.from_semantic(sem, name=name, **kw)
    grey = (rgb[..., 0] == rgb[..., 1]) & (rgb[..., 1] == rgb[..., 2])
    if grey.all():  # a black/white (or grey) walkable mask: bright = walkable
        return Scene.from_walkable(rgb[..., 0] >= 128, name=name, **kw)
    bad = np.argwhere(~np.isin(codes, np.array(list(pal), dtype=np.int64)))[0]
    raise DataFormatError(
        f"pixel (row={int(bad[0])}, col={int(bad[1])}) has colour {tuple(int(v) for v in rgb[bad[0], bad[1]])}: "
        "neither a semantic class colour (see crowdes.scene.SEMANTIC_PALETTE) nor a grey walkable mask",
        path=path,
    )


# -------------------------------------------------------------------- records


@dataclass(frozen=True, eq=False)
class CrowdWindow:
    """One chunk of a :class:`CrowdStream` (output time, world metres).

    Attributes:
        index: 0-based chunk number.
        start_frame: First frame of the chunk (at ``fps``, output numbering).
        n_frames: Frames in the chunk.
        fps: Frame rate (the simulator's, 5 by default).
        tracks: Positions of the crowd agents during the chunk (raw rollout,
            not smoothed; external agents are not included).
        arrivals: Agents that entered during the chunk (``agent_id`` set).
        departures: Ids of the agents that left (or were removed) during the chunk.
        agent_ids: (N,) ids of the crowd agents walking at the chunk's last frame.
        positions: (N, 2) their positions then, metres.
    """

    index: int
    start_frame: int
    n_frames: int
    fps: float
    tracks: CrowdScenario
    arrivals: tuple[AgentParams, ...]
    departures: tuple[int, ...]
    agent_ids: np.ndarray[Any, Any]
    positions: FloatArray


# ----------------------------------------------------------------- the engine


class _Engine:
    """State of one generation run: scene, layout, rollout, controls, RNGs, ids."""

    def __init__(self, model: CrowdES, scene: Scene, controls: Controls, seed: int | None,
                 keep_params: bool) -> None:
        self.model = model
        em, sim = model.emitter, model.simulator
        self.scene = scene
        self.controls = controls
        self.w = int(em.config.window_frames)
        self.fps = float(sim.config.fps)
        self.offset_s = self.w / self.fps  # output time 0 = end of the warm-up window
        self.nav = model.navmesh(scene)
        self.layout = em.layout(scene, navmesh=self.nav)
        self._layouts: dict[int, Layout] = {}
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0):
            raise ValidationError(f"seed must be an integer >= 0 or None, got {seed!r}")
        base = controls.seed if seed is None else seed
        if base is None:
            base = int(np.random.SeedSequence().entropy) % (2**63)  # type: ignore[arg-type]
        ss = np.random.SeedSequence(int(base))
        e_seed, s_seed = (int(c.generate_state(1, np.uint64)[0] % (2**63)) for c in ss.spawn(2))
        e_seed = e_seed if controls.emitter_seed is None else int(controls.emitter_seed)
        s_seed = s_seed if controls.simulator_seed is None else int(controls.simulator_seed)
        self.g_em = torch.Generator().manual_seed(e_seed)
        self.g_sim = torch.Generator().manual_seed(s_seed)
        self.rng = np.random.default_rng(e_seed)  # controls' own draws follow the emitter seed
        self.state: SimulationState = sim.init_state(scene)
        self.keep_params = keep_params
        self.align = bool(model.align_segments)
        self.params: dict[int, AgentParams] = {}
        self.next_id = 0
        self._group_seq = 0  # run-unique group ids before the agents get theirs
        self.window = 0  # emitter windows done (0 = warm-up next)
        self._pix_comp: np.ndarray[Any, Any] | None = None
        self._regions = {
            "spawn": self._region_weights(controls.spawn_region, "spawn_region"),
            "destination": self._region_weights(controls.destination_region, "destination_region"),
        }
        if controls.agents:
            controls.validate_agents(self.nav)
            reserved = {a.agent_id for a in controls.agents if a.agent_id is not None}
            if len(reserved) != sum(a.agent_id is not None for a in controls.agents):
                raise ValidationError("Controls.agents: agent ids must be unique")
            if any(i < 0 for i in reserved):
                raise ValidationError("Controls.agents: agent ids must be >= 0")
            self.reserved = reserved
            self._add([self._to_internal(a) for a in controls.agents])
        else:
            self.reserved = set()

    # ---------------------------------------------------------------- ids, time
    def _fresh_id(self) -> int:
        while self.next_id in self.reserved:
            self.next_id += 1
        i = self.next_id
        self.next_id += 1
        return i

    def _to_internal(self, a: AgentParams) -> AgentParams:
        aid = a.agent_id if a.agent_id is not None else self._fresh_id()
        return a.model_copy(update={"start_time": a.start_time + self.offset_s, "agent_id": aid})

    def _add(self, agents: list[AgentParams]) -> None:
        if not agents:
            return
        self.model.simulator.add_agents(self.state, agents, self.nav)
        if self.keep_params:
            for a in agents:
                assert a.agent_id is not None
                self.params[a.agent_id] = a

    # ---------------------------------------------------------------- regions
    def _region_weights(self, region: Region | None, what: str) -> np.ndarray[Any, Any] | None:
        if region is None:
            return None
        sc = self.scene
        rr, cc = np.mgrid[0 : sc.height, 0 : sc.width]
        pix = np.column_stack([cc.ravel(), rr.ravel()]).astype(np.float64)
        if region.mask is not None and region.mask.shape != (sc.height, sc.width):
            raise ValidationError(
                f"Controls.{what}: mask shape {region.mask.shape} differs from the scene's (H, W) = "
                f"{(sc.height, sc.width)}"
            )
        inside = region.contains(sc.pixels_to_world(pix), world_to_pixel=sc.world_to_pixels)
        assert sc.walkable is not None
        w = (inside.reshape(sc.height, sc.width) & sc.walkable).astype(np.float64)
        if w.sum() <= 0:
            raise ValidationError(f"Controls.{what} covers no walkable pixel of the scene")
        return w

    def _confine(self, pts: FloatArray, key: str) -> FloatArray:
        """Move points outside a spawn/destination region to random walkable points inside it."""
        w = self._regions[key]
        if w is None or pts.shape[0] == 0:
            return pts
        inside = self._inside(pts, key)
        out = pts.copy()
        if (~inside).any():
            out[~inside] = self.nav.random_points(int((~inside).sum()), seed=self.rng, weights=w)
        return out

    def _point_in_island(self, comp: int, key: str) -> FloatArray:
        """A random walkable point of island ``comp`` (inside the region ``key`` if it has room)."""
        if self._pix_comp is None:
            sc = self.scene
            rr, cc = np.mgrid[0 : sc.height, 0 : sc.width]
            pix = np.column_stack([cc.ravel(), rr.ravel()]).astype(np.float64)
            self._pix_comp = self.nav.component(sc.pixels_to_world(pix)).reshape(sc.height, sc.width)
        island = (self._pix_comp == comp).astype(np.float64)
        region = self._regions[key]
        w = island * region if region is not None and (island * region).sum() > 0 else island
        if w.sum() <= 0:  # an island thinner than a pixel: stay where the start is
            w = np.ones_like(island)
        pt: FloatArray = self.nav.random_points(1, seed=self.rng, weights=w)[0]
        return pt

    # ---------------------------------------------------------------- controls
    def _population_layout(self, t_s: float) -> Layout:
        c = self.controls
        target = c.target_population(t_s)
        m = c.population_multiplier
        if target is None and m is None:
            return self.layout
        if target is None:
            assert m is not None
            k = np.arange(self.layout.population_probs.size)
            key = -1
            if key not in self._layouts:
                # k agents -> k x m, split between its two neighbouring counts so the mean is exactly
                # m x P's mean (rounding alone is off by up to 0.5 agent: 8 % for a crowd of 6)
                x = k * m
                lo = np.floor(x).astype(np.int64)
                frac = x - lo
                probs = self.layout.population_probs
                p = np.bincount(lo, weights=probs * (1.0 - frac), minlength=int(lo.max()) + 2)
                p += np.bincount(lo + 1, weights=probs * frac, minlength=p.size)
                self._layouts[key] = self.layout.with_probs(p)
            return self._layouts[key]
        n = round(target * (1.0 if m is None else m))
        if n not in self._layouts:
            onehot = np.zeros(n + 1)
            onehot[n] = 1.0
            self._layouts[n] = self.layout.with_probs(onehot)
        return self._layouts[n]

    def _pace_for(self, t: int) -> float:
        qs = self.model.emitter.stats.pace_quantiles.get(str(t), ())
        if len(qs) >= 2:
            return float(np.interp(self.rng.random(), np.linspace(0, 1, len(qs)), qs))
        mu, sd = _FALLBACK_PACE[t]
        return float(np.clip(self.rng.normal(mu, sd), 0.3 * mu, 2.0 * mu))

    # ---------------------------------------------------------------- groups
    def _unique_groups(self, agents: list[AgentParams]) -> list[AgentParams]:
        """The emitter's per-call group indices -> ids unique within this run (``_group_seq``)."""
        local = sorted({a.group_id for a in agents if a.group_id is not None})
        if not local:
            return agents
        base = self._group_seq
        self._group_seq += len(local)
        remap = {g: base + k for k, g in enumerate(local)}
        return [a if a.group_id is None else a.model_copy(update={"group_id": remap[a.group_id]}) for a in agents]

    @staticmethod
    def _groups_of(agents: list[AgentParams]) -> list[list[int]]:
        """Indices of each group of 2+ (first member first), in order of appearance."""
        by: dict[int, list[int]] = {}
        for i, a in enumerate(agents):
            if a.group_id is not None:
                by.setdefault(a.group_id, []).append(i)
        return [m for m in by.values() if len(m) > 1]

    @staticmethod
    def _leader_group_ids(agents: list[AgentParams]) -> list[AgentParams]:
        """Group ids -> the agent_id of each group's first member; a group left with one member
        (e.g. after ``on_emit``) is no group."""
        out = [a if a.group_id is None else a.model_copy(update={"group_id": None}) for a in agents]
        for m in _Engine._groups_of(agents):
            lead = agents[m[0]].agent_id
            for i in m:
                out[i] = agents[i].model_copy(update={"group_id": lead})
        return out

    def _inside(self, pts: FloatArray, key: str) -> BoolArray:
        """Which points lie inside the spawn/destination region ``key`` (all, without one)."""
        w = self._regions[key]
        if w is None:
            return np.ones(pts.shape[0], bool)
        sc = self.scene
        px = np.floor(sc.world_to_pixels(pts)).astype(np.int64)
        ok = (px[:, 0] >= 0) & (px[:, 1] >= 0) & (px[:, 0] < sc.width) & (px[:, 1] < sc.height)
        inside = np.zeros(pts.shape[0], bool)
        inside[ok] = w[px[ok, 1], px[ok, 0]] > 0
        return inside

    def _regroup(self, new: FloatArray, old: FloatArray, groups: list[list[int]], key: str) -> FloatArray:
        """Members follow their first member's confined point, at their emitted offset from it, where
        that is walkable ground inside the region on the same island; else on the first member's point."""
        out = new.copy()
        for m in groups:
            lead, rest = m[0], np.asarray(m[1:])
            home = self.nav.component(new[lead][None])[0]
            snap, ok = snap_beside(self.nav, new[lead] + (old[rest] - old[lead]), home, 0.2)
            ok &= self._inside(snap, key)
            out[rest] = np.where(ok[:, None], snap, new[lead][None])
        return out

    # ---------------------------------------------------------------- controls
    def _apply_controls(self, agents: list[AgentParams]) -> list[AgentParams]:
        c = self.controls
        if not agents:
            return agents
        groups = self._groups_of(agents)
        if c.type_mix is not None:
            types = self.rng.choice(3, size=len(agents), p=np.asarray(c.type_mix))
            agents = [
                a if int(a.agent_type) == int(t) else
                a.model_copy(update={"agent_type": AgentType(int(t)), "pace": self._pace_for(int(t))})
                for a, t in zip(agents, types.tolist(), strict=True)
            ]
            for m in groups:  # a group keeps one type and pace: its first member's
                lead = agents[m[0]]
                for i in m[1:]:
                    agents[i] = agents[i].model_copy(update={"agent_type": lead.agent_type, "pace": lead.pace})
        if c.pace_scale is not None or c.pace_by_type:
            fixed = c.pace_by_type or {}
            agents = [
                a.model_copy(update={"pace": fixed[a.agent_type]}) if a.agent_type in fixed else
                a.model_copy(update={"pace": a.pace * (c.pace_scale or 1.0)})
                for a in agents
            ]
        if self._regions["spawn"] is not None or self._regions["destination"] is not None:
            s0 = np.array([a.start for a in agents], np.float64)
            e0 = np.array([a.end for a in agents], np.float64)
            s = self._regroup(self._confine(s0, "spawn"), s0, groups, "spawn")
            e = self._regroup(self._confine(e0, "destination"), e0, groups, "destination")
            # keep each trip inside one walkable island: an end elsewhere is redrawn in the start's island
            cs, ce = self.nav.component(s), self.nav.component(e)
            for i in np.flatnonzero(cs != ce).tolist():
                e[i] = self._point_in_island(int(cs[i]), "destination")
            agents = [
                a.model_copy(update={"start": (float(p[0]), float(p[1])), "end": (float(q[0]), float(q[1]))})
                for a, p, q in zip(agents, s, e, strict=True)
            ]
        if c.on_emit is not None:
            out = c.on_emit(list(agents))
            if not isinstance(out, list) or not all(isinstance(a, AgentParams) for a in out):
                raise ValidationError("Controls.on_emit must return a list of AgentParams")
            agents = out
        return agents

    # ---------------------------------------------------------------- loop
    def emit_window(self) -> None:
        """Emit the agents of the next window and queue them in the rollout."""
        st = self.state
        em = self.model.emitter
        start = self.window * self.w  # internal frame (the warm-up window is internal 0..w-1)
        crowd = np.flatnonzero((st.status == _ACTIVE) & (st.ids >= 0))
        warm = self.window == 0
        t_out = max(start / self.fps - self.offset_s, 0.0)
        layout = self._population_layout(t_out)
        cur = st.hist[crowd, -1]
        new = em.emit(
            self.scene, layout, cur, start, self.w,
            generator=self.g_em, warmup=warm, current_goals=st.goal[crowd], current_paces=st.pace[crowd],
            group_size_probs=self.controls.group_size_probs,
        )
        new = self._unique_groups(new)
        cap = int(em.config.max_agents)
        if len(new) >= cap and self.controls.target_population(t_out) is not None:
            # a fixed/scheduled target above the emitter's per-call padding: emit the rest in
            # further calls, each conditioned on the agents already placed
            target = float(np.argmax(layout.population_probs))
            if warm:
                target = math.ceil(target / 2)
            left = int(target) - self._n_staying(cur, st.goal[crowd], st.pace[crowd]) - len(new)
            while left > 0:
                placed = np.concatenate([cur, np.array([a.start for a in new], np.float64)])
                more = em.emit(self.scene, layout, placed, start, self.w, generator=self.g_em,
                               n_agents=min(left, cap), group_size_probs=self.controls.group_size_probs)
                if not more:
                    break
                new.extend(self._unique_groups(more))
                left -= len(more)
        new = self._apply_controls(new)
        lo, hi = start / self.fps, (start + self.w - 1) / self.fps
        # ids are the facade's (always fresh); the hook may move times: keep them inside this window
        agents = [a.model_copy(update={"start_time": min(max(a.start_time, lo), hi), "agent_id": self._fresh_id()})
                  for a in new]
        agents = self._leader_group_ids(agents)
        self._add(agents)
        self.window += 1

    def _n_staying(self, pos: FloatArray, goals: FloatArray, paces: FloatArray) -> int:
        """Agents whose remaining path outlasts the window (the emitter's own staying rule)."""
        if pos.shape[0] == 0:
            return 0
        length = self.nav.path_length(pos, goals, snap=True)
        length = np.where(np.isfinite(length), length, np.linalg.norm(goals - pos, axis=1))
        return int(np.sum(length / paces > self.w / self.fps))

    def step(self, n_frames: int) -> None:
        """Simulate ``n_frames`` frames (phase-aligned replanning per ``CrowdES.align_segments``)."""
        sim = self.model.simulator
        rules = sim.rules
        if bool(rules.phase_align) != self.align:  # this run's setting, without changing the user's simulator
            sim.rules = rules.model_copy(update={"phase_align": self.align})
        try:
            sim.step(self.state, self.nav, generator=self.g_sim, n_frames=n_frames)
        finally:
            sim.rules = rules

    # ---------------------------------------------------------------- externals
    def set_external(self, positions: Any, velocities: Any) -> None:
        """External agents (robot, players): :meth:`Simulator.set_external` (neighbours only, never rows)."""
        self.model.simulator.set_external(self.state, positions, velocities)

    # ---------------------------------------------------------------- harvest
    def take_rows(self) -> list[tuple[np.ndarray[Any, Any], ...]]:
        """This run's new rows in output frames (the warm-up window dropped), handed out once."""
        out: list[tuple[np.ndarray[Any, Any], ...]] = []
        for ids, types, fr, x, y in self.state.drain_rows():
            if fr.size and fr[0] < self.w:
                continue  # warm-up window
            keep = ids >= 0  # crowd agents only (external agents emit no rows; ids < 0 are theirs)
            out.append((ids[keep], types[keep], fr[keep] - self.w, x[keep], y[keep]))
        return out

    def compact(self) -> None:
        """Drop the slots of agents that are gone (flat memory over time)."""
        self.state.compact()


# ---------------------------------------------------------------------- facade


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
        info: dict[str, Any] = {}
        cfg = d / "config.json"
        if cfg.is_file():
            try:
                meta = json.loads(cfg.read_text(encoding="utf-8"))
            except (OSError, json.JSONDecodeError) as exc:
                raise CheckpointError(f"{cfg}: unreadable pipeline config: {exc}") from None
            if not isinstance(meta, dict) or meta.get("format") != _FORMAT:
                raise CheckpointError(f"{cfg}: not a crowdes pipeline config")
            if meta.get("version") != PIPELINE_VERSION:
                raise CheckpointError(f"{cfg}: pipeline version {meta.get('version')!r} is not supported "
                                      f"(this crowdes reads {PIPELINE_VERSION})")
            info = dict(meta.get("info", {}))
        em = Emitter.from_pretrained(d / "emitter")
        sim = Simulator.from_pretrained(d / "simulator")
        model = cls(em, sim, info=info)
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
    def _scene(self, image: Any, controls: Controls, meters_per_pixel: float | None, homography: Any) -> Scene:
        mpp = meters_per_pixel if meters_per_pixel is not None else controls.meters_per_pixel
        h = homography if homography is not None else controls.homography
        if mpp is not None and h is not None:
            raise ValidationError("give meters_per_pixel or homography, not both")
        return resolve_scene(image, meters_per_pixel=mpp, homography=h, fps=self.fps)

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
        annotation: str | None = None,
        min_distance: float = 0.2,
    ) -> CrowdScenario:
        """Generate ``duration`` seconds of crowd in a scene.

        Args:
            image: Scene input (see :func:`resolve_scene`): a :class:`Scene`, a
                built-in scene name, a semantic or walkable-mask PNG, or an array.
            duration: Seconds; the result has frames ``0 .. duration x fps - 1``.
            controls: :class:`Controls` (or a dict of its fields).
            seed: Seed of all randomness (default ``controls.seed``; None = fresh).
                Same seed, machine, versions and thread count -> identical output.
            fps: Output frame rate; the model runs at 5 fps and the tracks are
                resampled linearly to ``fps``.
            progress: Show a progress bar over the windows.
            meters_per_pixel / homography: Calibration of an uncalibrated image.
            annotation: Benchmark use only: smooth the output like ground truth
                of this annotation kind (``"obsmat"``, ``"spline"``; see
                :func:`crowdes.simulator.annotation_kind`) with the sigma the
                simulator checkpoint fitted on its training recordings. It
                imitates annotation noise, it does not make walking more
                realistic. Default None: the rollout rules' smoothing.
            min_distance: No two agents are closer than this (m) at any output
                frame: pairs that pass each other between the simulator's
                5-fps frames are pushed apart at the output rate, the push
                fading in and out over 0.4 s so the tracks bend smoothly
                (navmesh projection kept); 0 = off.

        Returns:
            World-metre tracks with every agent's :class:`AgentParams` in
            ``params`` (agents present at frame 0 since the warm-up get
            ``start_time = 0`` and their frame-0 position as ``start``).
        """
        if not (isinstance(min_distance, (int, float)) and math.isfinite(min_distance) and min_distance >= 0):
            raise ValidationError(f"min_distance must be a non-negative number of metres, got {min_distance!r}")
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
        eng, rows, n_out = self._rollout(image, duration, controls, seed=seed, fps=fps, progress=progress,
                                         meters_per_pixel=meters_per_pixel, homography=homography)
        return Rollout(self, eng, rows, n_out=n_out, fps=float(fps))

    def _rollout(
        self, image: Any, duration: float, controls: Controls | dict[str, Any] | None, *, seed: int | None,
        fps: float, progress: bool, meters_per_pixel: float | None, homography: Any,
    ) -> tuple[_Engine, list[tuple[np.ndarray[Any, Any], ...]], int]:
        """The raw rollout of :meth:`generate` (engine, rows in output frames, output frame count)."""
        c = _controls(controls)
        if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
            raise ValidationError(f"duration must be a positive number of seconds, got {duration!r}")
        if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
            raise ValidationError(f"fps must be a positive number of frames per second, got {fps!r}")
        scene = self._scene(image, c, meters_per_pixel, homography)
        eng = _Engine(self, scene, c, seed, keep_params=True)
        n_out = math.ceil(duration * fps - 1e-9)  # output frames 0 .. n_out-1
        late = [i for i, a in enumerate(c.agents or ()) if a.start_time >= n_out / fps]
        if late:  # not an error (the same Controls may drive a longer run), but never silent
            warnings.warn(
                f"Controls.agents{late[:5]}{'...' if len(late) > 5 else ''}: start_time at or after the "
                f"end of the {n_out / fps:g} s scenario; {'it does' if len(late) == 1 else 'they do'} not appear",
                stacklevel=3,
            )
        n_sim = math.ceil((n_out - 1) / fps * self.fps - 1e-9) + 2 if fps != self.fps else n_out
        n_windows = 1 + math.ceil(n_sim / eng.w)
        rows: list[tuple[np.ndarray[Any, Any], ...]] = []
        from tqdm import tqdm

        with torch.inference_mode():
            for _ in tqdm(range(n_windows), desc="generate", unit="window", disable=not progress,
                          mininterval=0.5):
                eng.emit_window()  # the first window is the warm-up (half population, discarded)
                eng.step(eng.w)
                rows.extend(eng.take_rows())
                eng.compact()
        return eng, rows, n_out

    def _assemble(self, eng: _Engine, rows: list[tuple[np.ndarray[Any, Any], ...]], *, n_out: int,
                  fps: float, smoothing_s: float | None = None, min_distance: float = 0.2) -> CrowdScenario:
        st = eng.state
        smooth = float(self.simulator.rules.smoothing_s) if smoothing_s is None else float(smoothing_s)
        name = eng.scene.name
        if rows:
            cols = [np.concatenate([r[i] for r in rows]) for i in range(5)]
        else:
            cols = [np.zeros(0, np.int64)] * 3 + [np.zeros(0), np.zeros(0)]
        # reuse the simulator's smoothing / navmesh re-projection on the output frames
        tmp = SimulationState(scene=eng.scene, maps=st.maps, history=st.history, future=st.future,
                              n_states=st.n_states)
        tmp.rows = [tuple(cols)]
        sc = tmp.to_scenario(rate=self.fps, smoothing_s=smooth, navmesh=eng.nav)
        if fps != self.fps and sc.n_rows:
            sc = sc.resample(fps)
        if sc.n_rows:
            sc = sc.slice_frames(0, n_out)
        x, y = sc.x, sc.y
        if min_distance > 0 and sc.n_rows:
            x, y, _ = separate_tracks(sc.agent_id, sc.frame, sc.x, sc.y, fps=fps, min_distance=min_distance,
                                      navmesh=eng.nav)
        params: dict[int, AgentParams] = {}
        if sc.n_rows:
            starts, _ = sc.agent_bounds
            for aid, r0 in zip(sc.agent_ids.tolist(), starts.tolist(), strict=True):
                p = eng.params[aid]
                t = p.start_time - eng.offset_s
                if t < 0:  # entered during the warm-up: present at frame 0
                    p = p.model_copy(update={"start_time": 0.0, "start": (float(x[r0]), float(y[r0]))})
                else:
                    p = p.model_copy(update={"start_time": t})
                params[aid] = p
        return CrowdScenario(agent_id=sc.agent_id.copy(), agent_type=sc.agent_type.copy(), frame=sc.frame.copy(),
                             x=np.array(x), y=np.array(y), fps=fps, scene=name, coords="world", params=params)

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
            image: Scene input (see :func:`resolve_scene`).
            controls: :class:`Controls` (or a dict of its fields).
            seed: Seed of all randomness (default ``controls.seed``).
            chunk_frames: Frames per yielded chunk (default T_w = 50, i.e. 10 s at
                5 fps; must divide T_w). Smaller chunks give a tighter closed loop.
            meters_per_pixel / homography: Calibration of an uncalibrated image.

        Between chunks call :meth:`CrowdStream.set_external`,
        :meth:`CrowdStream.add_agents` and :meth:`CrowdStream.remove_agents`.
        """
        c = _controls(controls)
        scene = self._scene(image, c, meters_per_pixel, homography)
        return CrowdStream(_Engine(self, scene, c, seed, keep_params=False), chunk_frames)


class Rollout:
    """One finished generation run, not post-processed yet (:meth:`CrowdES.rollout`).

    Attributes:
        n_frames: Output frames ``0 .. n_frames - 1``.
        fps: Output frame rate (frames per second).
    """

    def __init__(self, model: CrowdES, engine: _Engine, rows: list[tuple[np.ndarray[Any, Any], ...]], *,
                 n_out: int, fps: float) -> None:
        self._model, self._eng, self._rows = model, engine, rows
        self.n_frames, self.fps = int(n_out), float(fps)

    def to_scenario(self, *, smoothing_s: float | None = None, min_distance: float = 0.2) -> CrowdScenario:
        """The output tracks: smoothed (``smoothing_s``, sigma in s; None = the simulator rules'
        default), resampled to ``fps``, cut to ``n_frames``, separated by ``min_distance`` (m)."""
        return self._model._assemble(self._eng, self._rows, n_out=self.n_frames, fps=self.fps,
                                     smoothing_s=smoothing_s, min_distance=min_distance)


class CrowdStream(Iterator[CrowdWindow]):
    """Iterator of :class:`CrowdWindow` chunks from :meth:`CrowdES.stream` (never ends by itself).

    The emitter runs at every window boundary (every T_w frames); the simulator
    advances ``chunk_frames`` frames per ``next()``. Memory stays flat: rows
    are handed out and forgotten, gone agents are dropped.
    """

    def __init__(self, engine: _Engine, chunk_frames: int | None) -> None:
        w = engine.w
        cf = w if chunk_frames is None else chunk_frames
        if isinstance(cf, bool) or int(cf) != cf or cf < 1 or w % int(cf):
            raise ValidationError(f"chunk_frames must be a positive divisor of T_w = {w}, got {chunk_frames!r}")
        self._eng = engine
        self.chunk_frames = int(cf)
        self._index = 0
        self._removed: list[int] = []
        self._pending_arrivals: dict[int, AgentParams] = {}
        # warm-up window: emitted and simulated before the first chunk, then discarded
        with torch.inference_mode():
            engine.emit_window()
            engine.step(w)
        engine.take_rows()
        engine.compact()

    @property
    def scene(self) -> Scene:
        """The scene being populated."""
        return self._eng.scene

    @property
    def navmesh(self) -> NavMesh:
        """The scene's navigation mesh (world metres)."""
        return self._eng.nav

    @property
    def frame(self) -> int:
        """Next output frame to be produced."""
        return self._eng.state.frame - self._eng.w

    @property
    def n_agents(self) -> int:
        """Crowd agents walking now."""
        st = self._eng.state
        return int(((st.status == _ACTIVE) & (st.ids >= 0)).sum())

    def __iter__(self) -> CrowdStream:
        return self

    def __next__(self) -> CrowdWindow:
        eng = self._eng
        st = eng.state
        if (st.frame % eng.w) == 0:
            with torch.inference_mode():
                eng.emit_window()
        f0 = st.frame
        before = {int(i): int(s) for i, s in zip(st.ids.tolist(), st.status.tolist(), strict=True) if i >= 0}
        with torch.inference_mode():
            eng.step(self.chunk_frames)
        rows = eng.take_rows()
        ids_now = st.ids
        crowd = ids_now >= 0
        arrivals = []
        departed = list(self._removed)
        self._removed = []
        for i, s, e in zip(ids_now[crowd].tolist(), st.status[crowd].tolist(), st.entry[crowd].tolist(), strict=True):
            was = before.get(i, _PENDING)
            if was == _PENDING and s != _PENDING and e < st.frame:
                p = st.params.get(i)
                if p is not None:
                    arrivals.append(p.model_copy(update={"start_time": max(e - eng.w, 0) / eng.fps}))
            if s == _DONE and was != _DONE:
                departed.append(i)
        act = np.flatnonzero((st.status == _ACTIVE) & crowd)
        if rows:
            cols = [np.concatenate([r[k] for r in rows]) for k in range(5)]
        else:
            cols = [np.zeros(0, np.int64)] * 3 + [np.zeros(0), np.zeros(0)]
        tracks = CrowdScenario.from_arrays(cols[0], cols[2], cols[3], cols[4], agent_type=cols[1], fps=eng.fps,
                                           scene=eng.scene.name)
        win = CrowdWindow(
            index=self._index, start_frame=f0 - eng.w, n_frames=self.chunk_frames, fps=eng.fps, tracks=tracks,
            arrivals=tuple(arrivals), departures=tuple(sorted(set(departed))),
            agent_ids=st.ids[act].copy(), positions=st.hist[act, -1].copy(),
        )
        eng.compact()
        self._index += 1
        return win

    # ---------------------------------------------------------------- closed loop
    def set_external(self, positions: Any, velocities: Any = None) -> None:
        """Place external agents (a robot, players) that the crowd avoids, for the next chunks.

        Args:
            positions: (M, 2) world metres now (M = 0 removes them all).
            velocities: Optional (M, 2) m/s; positions are extrapolated linearly
                frame by frame until the next call.
        """
        self._eng.set_external(positions, velocities)

    def add_agents(self, agents: Sequence[AgentParams]) -> list[int]:
        """Add crowd agents (output time: ``start_time`` >= the current time; earlier = now).

        Returns:
            The agent ids given to them.

        Raises:
            ValidationError: an agent whose start/end is not walkable or not connected.
        """
        eng = self._eng
        if not agents:
            return []
        if isinstance(agents, AgentParams) or not all(isinstance(a, AgentParams) for a in agents):
            raise ValidationError("add_agents takes a list of AgentParams")
        Controls(agents=tuple(agents)).validate_agents(eng.nav, label="add_agents")
        now = self.frame / eng.fps
        used = set(eng.state.ids.tolist())
        out = []
        for a in agents:
            if a.agent_id is not None and (a.agent_id in used or a.agent_id < 0):
                raise ValidationError(f"agent id {a.agent_id} is already in the stream (or negative)")
            b = a.model_copy(update={"start_time": max(a.start_time, now)})
            out.append(eng._to_internal(b))
        eng._add(out)
        return [int(a.agent_id) for a in out if a.agent_id is not None]

    def remove_agents(self, agent_ids: Sequence[int]) -> list[int]:
        """Remove crowd agents now (they appear in the next chunk's ``departures``).

        Returns:
            The ids removed; ids not in the stream (already departed, or never
            there) are left out, so a caller can tell.

        Raises:
            ValidationError: ``agent_ids`` is not a sequence of integers >= 0.
        """
        st = self._eng.state
        raw = [agent_ids] if isinstance(agent_ids, (int, np.integer)) else list(agent_ids)
        if any(isinstance(i, bool) or not isinstance(i, (int, np.integer)) or i < 0 for i in raw):
            raise ValidationError(f"remove_agents takes agent ids (integers >= 0), got {raw[:5]!r}")
        ids = np.asarray(raw, dtype=np.int64)
        sel = np.isin(st.ids, ids) & (st.ids >= 0) & (st.status != _DONE)
        gone: list[int] = st.ids[sel].tolist()
        self._removed.extend(gone)
        st.status[sel] = _DONE
        return gone


def _controls(c: Controls | dict[str, Any] | None) -> Controls:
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
