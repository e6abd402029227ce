"""The user's :class:`~crowdes.params.Controls` applied to one run, by one object.

:class:`ControlPolicy` holds everything a run derives from its controls: the
spawn / destination region rasters, the population law at time t and the edits
made to every window's emitted agents (type mix, paces, regions, groups kept
together, the ``on_emit`` hook). The generation run calls it; nothing else
reads the controls' fields.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from crowdes._types import BoolArray, FloatArray
from crowdes.emitter import Layout, snap_beside
from crowdes.errors import ValidationError
from crowdes.navmesh import NavMesh
from crowdes.params import MAX_PACE, AgentParams, AgentType, Controls, Region
from crowdes.scene import Scene

__all__ = ["FALLBACK_PACE", "ControlPolicy", "group_members"]

#: Paces (m/s: median, spread) for types the training data never showed (ETH/UCY: pedestrians only).
FALLBACK_PACE = {0: (1.3, 0.25), 1: (4.0, 0.8), 2: (5.5, 1.0)}


def group_members(agents: list[AgentParams]) -> list[list[int]]:
    """Indices of each group of 2+ agents (first member first), in order of appearance."""
    by: dict[int, list[int]] = {}
    for i, a in enumerate(agents):
        if a.group_id is not None:
            by.setdefault(a.group_id, []).append(i)
    return [m for m in by.values() if len(m) > 1]


class ControlPolicy:
    """One run's controls: population law at time t, and the edits of each window's agents.

    Args:
        controls: The user's controls.
        scene: The scene (pixel rasters of the regions).
        navmesh: Its navmesh (random points, islands).
        layout: The emitter's layout of the scene (P, before any population control).
        pace_quantiles: Training pace quantiles per agent type (``EmitterStats.pace_quantiles``),
            used when ``type_mix`` changes an agent's type.
        rng: The run's generator for the controls' own draws.
    """

    def __init__(self, controls: Controls, *, scene: Scene, navmesh: NavMesh, layout: Layout,
                 pace_quantiles: dict[str, Any], rng: np.random.Generator) -> None:
        self.controls = controls
        self._scene, self._nav, self._layout = scene, navmesh, layout
        self._pace_quantiles = pace_quantiles
        self._rng = rng
        self._layouts: dict[int, Layout] = {}
        self._pix_comp: np.ndarray[Any, Any] | None = None
        self._regions = {
            "spawn": self._region_weights(controls.spawn_region, "spawn_region"),
            "destination": self._region_weights(controls.destination_region, "destination_region"),
        }

    # ---------------------------------------------------------------- population
    def fixed_target(self, t_s: float) -> bool:
        """Whether the population at output time ``t_s`` (s) is a fixed / scheduled count."""
        return self.controls.target_population(t_s) is not None

    def population_layout(self, t_s: float) -> Layout:
        """The layout whose P the emitter samples at output time ``t_s`` (s)."""
        c = self.controls
        target = c.target_population(t_s)
        m = c.population_multiplier
        if target is None and m is None:
            return self._layout
        if target is None:
            assert m is not None
            return self._scaled_layout(m)
        n = round(target * (1.0 if m is None else m))
        if n not in self._layouts:
            onehot = np.zeros(n + 1)
            onehot[n] = 1.0
            self._layouts[n] = self._layout.with_probs(onehot)
        return self._layouts[n]

    def _scaled_layout(self, m: float) -> Layout:
        key = -1
        if key not in self._layouts:
            # k agents -> k x m, split between its two neighbouring counts so the mean is exactly
            # m x P's mean (rounding alone is off by up to 0.5 agent: 8 % for a crowd of 6)
            probs = self._layout.population_probs
            x = np.arange(probs.size) * m
            lo = np.floor(x).astype(np.int64)
            frac = x - lo
            p = np.bincount(lo, weights=probs * (1.0 - frac), minlength=int(lo.max()) + 2)
            p += np.bincount(lo + 1, weights=probs * frac, minlength=p.size)
            self._layouts[key] = self._layout.with_probs(p)
        return self._layouts[key]

    # ---------------------------------------------------------------- agents
    def apply(self, agents: list[AgentParams]) -> list[AgentParams]:
        """One window's emitted agents with the controls applied (groups kept together)."""
        c = self.controls
        if not agents:
            return agents
        groups = group_members(agents)
        if c.type_mix is not None:
            agents = self._mix_types(agents, groups)
        if c.pace_scale is not None or c.pace_by_type:
            agents = self._scale_paces(agents)
        if self._regions["spawn"] is not None or self._regions["destination"] is not None:
            agents = self._move_to_regions(agents, groups)
        if c.on_emit is not None:
            out = c.on_emit(list(agents))
            if not isinstance(out, list) or not all(isinstance(a, AgentParams) for a in out):
                raise ValidationError("Controls.on_emit must return a list of AgentParams")
            agents = out
        return agents

    def _scale_paces(self, agents: list[AgentParams]) -> list[AgentParams]:
        """``pace_by_type`` / ``pace_scale`` applied; a scaled pace never exceeds its type's
        ``MAX_PACE`` (a checkpoint with wide pace ranges could otherwise produce one)."""
        c = self.controls
        fixed = c.pace_by_type or {}
        out, capped = [], 0
        for a in agents:
            if a.agent_type in fixed:
                out.append(a.model_copy(update={"pace": fixed[a.agent_type]}))
                continue
            pace = a.pace * (c.pace_scale or 1.0)
            top = float(MAX_PACE[a.agent_type])
            if pace > top:
                pace, capped = top, capped + 1
            out.append(a.model_copy(update={"pace": pace}))
        if capped:
            warnings.warn(f"Controls.pace_scale: {capped} scaled pace(s) above the type's maximum were capped "
                          "(crowdes.params.MAX_PACE)", stacklevel=2)
        return out

    def _mix_types(self, agents: list[AgentParams], groups: list[list[int]]) -> list[AgentParams]:
        assert self.controls.type_mix is not None
        types = self._rng.choice(3, size=len(agents), p=np.asarray(self.controls.type_mix))
        agents = [
            a if int(a.agent_type) == int(t) else
            a.model_copy(update={"agent_type": AgentType(int(t)), "pace": self._pace_for(int(t))})
            for a, t in zip(agents, types.tolist(), strict=True)
        ]
        for m in groups:  # a group keeps one type and pace: its first member's
            lead = agents[m[0]]
            for i in m[1:]:
                agents[i] = agents[i].model_copy(update={"agent_type": lead.agent_type, "pace": lead.pace})
        return agents

    def _pace_for(self, t: int) -> float:
        qs = self._pace_quantiles.get(str(t), ())
        if len(qs) >= 2:
            return float(np.interp(self._rng.random(), np.linspace(0, 1, len(qs)), qs))
        mu, sd = FALLBACK_PACE[t]
        return float(np.clip(self._rng.normal(mu, sd), 0.3 * mu, 2.0 * mu))

    def _move_to_regions(self, agents: list[AgentParams], groups: list[list[int]]) -> list[AgentParams]:
        s0 = np.array([a.start for a in agents], np.float64)
        e0 = np.array([a.end for a in agents], np.float64)
        s = self._regroup(self._confine(s0, "spawn"), s0, groups, "spawn")
        e = self._regroup(self._confine(e0, "destination"), e0, groups, "destination")
        # keep each trip inside one walkable island: an end elsewhere is redrawn in the start's island
        cs, ce = self._nav.component(s), self._nav.component(e)
        for i in np.flatnonzero(cs != ce).tolist():
            e[i] = self._point_in_island(int(cs[i]), "destination")
        return [
            a.model_copy(update={"start": (float(p[0]), float(p[1])), "end": (float(q[0]), float(q[1]))})
            for a, p, q in zip(agents, s, e, strict=True)
        ]

    # ---------------------------------------------------------------- regions
    def _pixel_centres(self) -> FloatArray:
        sc = self._scene
        rr, cc = np.mgrid[0 : sc.height, 0 : sc.width]
        return np.column_stack([cc.ravel(), rr.ravel()]).astype(np.float64)

    def _region_weights(self, region: Region | None, what: str) -> np.ndarray[Any, Any] | None:
        if region is None:
            return None
        sc = self._scene
        pix = self._pixel_centres()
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

    def _inside(self, pts: FloatArray, key: str) -> BoolArray:
        """Which points lie inside the spawn/destination region ``key`` (all, without one)."""
        w = self._regions[key]
        if w is None:
            return np.ones(pts.shape[0], bool)
        sc = self._scene
        px = np.floor(sc.world_to_pixels(pts)).astype(np.int64)
        ok = (px[:, 0] >= 0) & (px[:, 1] >= 0) & (px[:, 0] < sc.width) & (px[:, 1] < sc.height)
        inside = np.zeros(pts.shape[0], bool)
        inside[ok] = w[px[ok, 1], px[ok, 0]] > 0
        region = self.controls.spawn_region if key == "spawn" else self.controls.destination_region
        if region is not None and inside.any():  # and inside the region itself (not a pixel's edge beyond it)
            inside[inside] = region.contains(pts[inside], world_to_pixel=sc.world_to_pixels)
        return inside

    def _confine(self, pts: FloatArray, key: str) -> FloatArray:
        """Move points outside a spawn/destination region to random walkable points inside it."""
        w = self._regions[key]
        if w is None or pts.shape[0] == 0:
            return pts
        inside = self._inside(pts, key)
        out = pts.copy()
        if (~inside).any():
            pts_in = self._nav.random_points(int((~inside).sum()), seed=self._rng, weights=w)
            # a point drawn in a pixel whose centre is inside may lie just outside the region's
            # polygon (a few cm): take that pixel's centre instead
            region = self.controls.spawn_region if key == "spawn" else self.controls.destination_region
            sc = self._scene
            if region is not None:  # (the pixel centres of w are inside it)
                off = ~region.contains(pts_in, world_to_pixel=sc.world_to_pixels)
                if off.any():
                    pts_in[off] = sc.pixels_to_world(np.rint(sc.world_to_pixels(pts_in[off])))
            out[~inside] = pts_in
        return out

    def _regroup(self, new: FloatArray, old: FloatArray, groups: list[list[int]], key: str) -> FloatArray:
        """Members follow their first member's confined point, at their emitted offset from it, where
        that is walkable ground inside the region on the same island; else on the first member's point."""
        out = new.copy()
        for m in groups:
            lead, rest = m[0], np.asarray(m[1:])
            home = self._nav.component(new[lead][None])[0]
            snap, ok = snap_beside(self._nav, new[lead] + (old[rest] - old[lead]), home, 0.2)
            ok &= self._inside(snap, key)
            out[rest] = np.where(ok[:, None], snap, new[lead][None])
        return out

    def _point_in_island(self, comp: int, key: str) -> FloatArray:
        """A random walkable point of island ``comp`` (inside the region ``key`` if it has room)."""
        if self._pix_comp is None:
            sc = self._scene
            pix = self._pixel_centres()
            self._pix_comp = self._nav.component(sc.pixels_to_world(pix)).reshape(sc.height, sc.width)
        island = (self._pix_comp == comp).astype(np.float64)
        region = self._regions[key]
        w = island * region if region is not None and (island * region).sum() > 0 else island
        if w.sum() <= 0:  # an island thinner than a pixel: stay where the start is
            w = np.ones_like(island)
        pt: FloatArray = self._nav.random_points(1, seed=self._rng, weights=w)[0]
        return pt
