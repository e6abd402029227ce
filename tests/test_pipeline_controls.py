"""Each :class:`Controls` field changes the generated crowd the way it says."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pydantic
import pytest

from crowdes import AgentParams, AgentType, Controls, CrowdES, CrowdScenario, Region, scenes
from crowdes.errors import ValidationError

DUR = 30.0  # seconds per generated clip


@pytest.fixture(scope="module")
def model() -> Iterator[CrowdES]:
    yield CrowdES.from_pretrained()


def _gen(model: CrowdES, seed: int = 0, duration: float = DUR, **kw: object) -> CrowdScenario:
    return model.generate("campus", duration, Controls(**kw), seed=seed, progress=False)


def _count(sc: CrowdScenario, lo: int = 0, hi: int | None = None) -> float:
    c = np.bincount(sc.frame, minlength=sc.n_frames)[lo:hi]
    return float(c.mean())


def _emitted(sc: CrowdScenario) -> list[AgentParams]:
    """Agents that entered after frame 0 (not the warm-up ones, whose start is their frame-0 position)."""
    return [p for p in sc.params.values() if p.start_time > 0]


def test_population_fixes_the_number_in_the_scene(model: CrowdES) -> None:
    # the target holds at every window's end; newcomers appear spread over the window,
    # so the per-frame mean runs somewhat below it
    few, many = _gen(model, population=4), _gen(model, population=24)
    assert 1.5 <= _count(few, 50) <= 6
    assert 13 <= _count(many, 50) <= 30


def test_population_multiplier_scales_the_learned_population(model: CrowdES) -> None:
    from crowdes.pipeline import ControlPolicy

    scene = scenes.load("campus")
    nav = model.navmesh(scene)
    layout = model.emitter.layout(scene, navmesh=nav)

    def policy(c: Controls) -> ControlPolicy:
        return ControlPolicy(c, scene=scene, navmesh=nav, layout=layout,
                             pace_quantiles=model.emitter.stats.pace_quantiles, rng=np.random.default_rng(0))

    mean = lambda lay: float(np.dot(np.arange(lay.population_probs.size), lay.population_probs))  # noqa: E731
    learned = mean(policy(Controls()).population_layout(0.0))
    for m in (0.3, 1.5):
        scaled = mean(policy(Controls(population_multiplier=m)).population_layout(0.0))
        assert scaled == pytest.approx(m * learned, rel=1e-9)  # the mean is kept exactly
    lo = _count(_gen(model, seed=1, population_multiplier=0.3))
    hi = _count(_gen(model, seed=1, population_multiplier=1.5))
    assert hi > 3 * lo
    # it also scales a fixed target
    assert _count(_gen(model, population=10, population_multiplier=2.0)) > 1.4 * _count(_gen(model, population=10))


def test_population_schedule_follows_time(model: CrowdES) -> None:
    sc = _gen(model, duration=60.0, population_schedule=[(0, 3), (30, 3), (40, 25)])
    early, late = _count(sc, 0, 150), _count(sc, 250, 300)
    assert early < 7 and late > 14


def test_spawn_and_destination_regions(model: CrowdES) -> None:
    reg = scenes.regions("campus")
    scene = scenes.load("campus")
    sc = _gen(model, population=12, spawn_region=reg["entrances"], destination_region=reg["gates"])
    spawn, dest = Region.of(reg["entrances"]), Region.of(reg["gates"])
    em = _emitted(sc)
    assert len(em) >= 5
    assert spawn.contains([p.start for p in em]).all()
    assert dest.contains([p.end for p in sc.params.values()]).all()
    first = {tr.agent_id: tr.xy[0] for tr in sc.agents()}
    near = [np.linalg.norm(first[p.agent_id] - np.asarray(p.start)) < 0.5 for p in em]
    assert np.mean(near) > 0.9  # tracks really start there
    # a pixel-mask region works the same way (the plaza, rasterised)
    rr, cc = np.mgrid[0 : scene.height, 0 : scene.width]
    w = scene.pixels_to_world(np.column_stack([cc.ravel(), rr.ravel()]).astype(float))
    mask = Region.of(reg["plaza"]).contains(w).reshape(scene.height, scene.width)
    sc2 = _gen(model, population=8, destination_region=mask)
    assert Region.of(reg["plaza"]).contains([p.end for p in sc2.params.values()]).all()


def test_region_without_walkable_pixels_is_an_error(model: CrowdES) -> None:
    inside_library = [(4.0, 2.0), (10.0, 2.0), (10.0, 8.0), (4.0, 8.0)]
    with pytest.raises(ValidationError, match="spawn_region covers no walkable"):
        _gen(model, spawn_region=inside_library)


def test_type_mix_redraws_types(model: CrowdES) -> None:
    sc = _gen(model, population=10, type_mix={"rider": 1.0})
    assert set(sc.agent_type.tolist()) == {int(AgentType.RIDER)}
    mixed = _gen(model, population=20, type_mix=(0.5, 0.0, 0.5))
    types = np.array([int(p.agent_type) for p in mixed.params.values()])
    assert set(types.tolist()) <= {0, 2} and 0.2 < (types == 2).mean() < 0.8
    ped = np.mean([p.pace for p in mixed.params.values() if p.agent_type == AgentType.PEDESTRIAN])
    veh = np.mean([p.pace for p in mixed.params.values() if p.agent_type == AgentType.VEHICLE])
    assert veh > 2 * ped


def _recorder(store: list[list[AgentParams]]):  # type: ignore[no-untyped-def]
    def hook(agents: list[AgentParams]) -> list[AgentParams]:
        store.append(agents)
        return agents
    return hook


def test_pace_scale_and_fixed_pace(model: CrowdES) -> None:
    rb: list[list[AgentParams]] = []
    rf: list[list[AgentParams]] = []
    base = _gen(model, seed=2, population=8, on_emit=_recorder(rb))
    fast = _gen(model, seed=2, population=8, pace_scale=1.5, on_emit=_recorder(rf))
    # the warm-up window's agents come from the same emitter draws in both runs
    assert len(rb[0]) >= 2
    assert [a.pace for a in rf[0]] == pytest.approx([1.5 * a.pace for a in rb[0]])

    def speed(sc: CrowdScenario) -> float:
        v = [np.median(np.linalg.norm(np.diff(t.xy, axis=0), axis=1)) * sc.fps for t in sc.agents() if len(t.frames) > 10]
        return float(np.median(v))

    assert speed(fast) > 1.1 * speed(base)
    fixed = _gen(model, population=8, pace_by_type={"pedestrian": 0.7})
    assert {round(p.pace, 9) for p in _emitted(fixed)} == {0.7}
    assert speed(fixed) < 0.9


def test_explicit_agents_walk_their_trip(model: CrowdES) -> None:
    trip = AgentParams(pace=1.2, start_time=4.0, start=(4.0, 28.5), end=(62.0, 37.0), agent_id=1000)
    sc = _gen(model, population=5, agents=[trip])
    tr = next(t for t in sc.agents() if t.agent_id == 1000)
    assert tr.frames[0] == 20  # enters at its start_time (4 s at 5 fps)
    assert np.linalg.norm(tr.xy[0] - np.array([4.0, 28.5])) < 0.5
    assert sc.params[1000].end == (62.0, 37.0)
    for seed in range(3):  # alone in the scene, it walks its trip east
        alone = _gen(model, seed=seed, population=0, agents=[trip])
        assert alone.agent_ids.tolist() == [1000]
        assert alone.x[-1] > 20
    with pytest.raises(ValidationError, match=r"Controls.agents\[0\] \(agent_id 7\): end"):
        _gen(model, agents=[trip.model_copy(update={"end": (10.0, 5.0), "agent_id": 7})])  # inside the library
    late = trip.model_copy(update={"start_time": DUR + 5.0, "agent_id": 8})
    with pytest.warns(UserWarning, match=r"Controls.agents\[1\]: start_time at or after the end of the 30 s"):
        sc = _gen(model, population=0, agents=[trip, late])
    assert sc.agent_ids.tolist() == [1000]  # the late one is announced, not silently lost


def test_on_emit_hook_edits_agents(model: CrowdES) -> None:
    seen: list[int] = []

    def hook(agents: list[AgentParams]) -> list[AgentParams]:
        seen.append(len(agents))
        return [a.model_copy(update={"end": (32.0, 35.0)}) for a in agents[:2]]

    sc = _gen(model, population=10, on_emit=hook)
    assert len(seen) >= 3  # warm-up + every window
    assert all(p.end == (32.0, 35.0) for p in sc.params.values())
    assert len(_emitted(sc)) <= 2 * (len(seen) - 1)
    with pytest.raises(ValidationError, match="on_emit must return a list of AgentParams"):
        _gen(model, on_emit=lambda a: None)


def test_seeds_split_emitter_and_simulator(model: CrowdES) -> None:
    ra: list[list[AgentParams]] = []
    rb: list[list[AgentParams]] = []
    a = _gen(model, population=6, emitter_seed=11, simulator_seed=1, on_emit=_recorder(ra))
    b = _gen(model, population=6, emitter_seed=11, simulator_seed=2, on_emit=_recorder(rb))
    # same emitter randomness: the same agents are emitted into the same (empty) scene...
    assert ra[0] == rb[0] and len(ra[0]) > 0
    # ...and the simulator's own seed walks them differently
    assert a.n_rows != b.n_rows or not np.array_equal(a.x, b.x)
    c = model.generate("campus", 10, Controls(population=6, seed=9), progress=False)
    d = model.generate("campus", 10, Controls(population=6, seed=9), progress=False)
    assert np.array_equal(c.x, d.x)  # Controls.seed is the default seed


@pytest.mark.parametrize("seed", ["a", -1, 1.5, True])
def test_bad_seed_is_a_clear_error(model: CrowdES, seed: object) -> None:
    with pytest.raises(ValidationError, match="seed must be an integer >= 0"):
        model.generate("campus", 5, seed=seed, progress=False)  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="seed must be an integer >= 0"):
        model.stream("campus", seed=seed)  # type: ignore[arg-type]
    with pytest.raises(pydantic.ValidationError, match="greater than or equal to 0"):
        Controls(emitter_seed=-1)


def _partnered(agents: list[AgentParams]) -> float:
    """Fraction of agents with another that appears within 1 s, starts within 1.2 m, ends within 2.5 m."""
    t = np.array([a.start_time for a in agents])
    s = np.array([a.start for a in agents])
    e = np.array([a.end for a in agents])
    has = [
        bool(np.any((np.abs(t - t[i]) < 1.0) & (np.hypot(*(s - s[i]).T) < 1.2) & (np.hypot(*(e - e[i]).T) < 2.5)
                    & (np.arange(t.size) != i)))
        for i in range(t.size)
    ]
    return float(np.mean(has))


def test_group_size_probs_sets_who_walks_together(model: CrowdES) -> None:
    alone = _emitted(_gen(model, duration=120, population=12, group_size_probs=(1.0,)))
    pairs = _emitted(_gen(model, duration=120, population=12, group_size_probs=(0.0, 1.0)))
    default = _emitted(_gen(model, duration=120, population=12))
    assert _partnered(alone) < 0.1
    assert _partnered(pairs) > 0.8
    assert _partnered(alone) < _partnered(default) < _partnered(pairs)
    with pytest.raises(ValueError, match="group_size_probs"):
        Controls(group_size_probs=(1.0, -0.5))


def _groups(agents: list[AgentParams]) -> dict[int, list[AgentParams]]:
    by: dict[int, list[AgentParams]] = {}
    for a in agents:
        if a.group_id is not None:
            by.setdefault(a.group_id, []).append(a)
    return by


def test_groups_are_labelled_and_survive_the_controls(model: CrowdES) -> None:
    """Members share ``group_id`` = their first member's agent_id; ``type_mix`` gives a group one type
    and pace; ``spawn_region`` moves a group together (members stay beside their first member)."""
    sc = _gen(model, duration=120, population=12, group_size_probs=(0.0, 1.0))
    groups = _groups(list(sc.params.values()))
    # (a member can be missing from the output: the warm-up window's agents that left before frame 0)
    whole = [m for m in groups.values() if len(m) >= 2]
    assert len(groups) >= 10 and len(whole) >= 0.8 * len(groups)
    assert all(m[0].agent_id == g for g, m in groups.items() if len(m) >= 2)
    mixed = _gen(model, duration=120, population=12, group_size_probs=(0.0, 1.0),
                 type_mix={"pedestrian": 0.5, "rider": 0.5})
    for m in _groups(list(mixed.params.values())).values():
        assert len({(a.agent_type, a.pace) for a in m}) == 1
    door = scenes.regions("campus")["library_door"]
    confined = _emitted(_gen(model, duration=120, population=12, group_size_probs=(0.0, 1.0), spawn_region=door))
    gaps = [np.hypot(*np.subtract(a.start, m[0].start)) for m in _groups(confined).values() for a in m[1:]]
    assert len(gaps) >= 5 and float(np.median(gaps)) < 1.5
