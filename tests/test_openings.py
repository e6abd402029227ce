"""Openings (issue 16, target 3): where the walkable area meets the image border, and whether generated
agents appear and vanish there (synthetic B/W maps, the default model; real ETH/UCY recordings)."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

from crowdes import CrowdES, Region, Scene
from crowdes.datasets import load
from crowdes.emitter import EmitterConfig
from crowdes.errors import ValidationError
from crowdes.scenario import opening_shares
from crowdes.scenes import SYNTHETIC_MAPS, synthetic_map
from crowdes.simulator import RolloutRules


@pytest.fixture(scope="module")
def model() -> CrowdES:
    return CrowdES.from_pretrained("default")


def _generate(model: CrowdES, scene: Scene, duration: float, seed: int = 0, **controls: object):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return model.generate(scene, duration, controls or None, seed=seed, progress=False)


def test_synthetic_maps_have_the_openings_they_are_drawn_with() -> None:
    expect = {"corridor": ("left", "right"), "l_junction": ("bottom", "left"),
              "t_junction": ("bottom", "left", "right"), "cross": ("top", "bottom", "left", "right"),
              "plaza": ("top", "left", "right")}
    for kind in SYNTHETIC_MAPS:
        op = synthetic_map(kind).openings()
        assert op.sides == expect[kind], kind
        assert np.all(op.widths > 1.7) and np.all(op.widths < 2.6)
        # the inward normal points into the walkable area
        inside = synthetic_map(kind).is_walkable(op.midpoints + 0.3 * op.inward)
        assert inside.all(), kind


def test_opening_geometry_in_metres() -> None:
    s = synthetic_map("corridor")  # 8 m x 4 m image, a 1.8 m corridor along y = 2
    op = s.openings()
    left = op.segments[op.sides.index("left")]
    assert np.allclose(sorted(left[:, 1]), [1.1, 2.9], atol=0.06)
    assert np.allclose(left[:, 0], -0.05)  # the outer edge of the border pixels (half a pixel out)
    d, k, _ = op.nearest([[1.0, 2.0], [7.0, 2.0], [4.0, 2.0]])
    assert d[0] == pytest.approx(1.05) and d[1] == pytest.approx(0.95) and d[2] == pytest.approx(3.95)
    assert op.sides[k[0]] == "left" and op.sides[k[1]] == "right"
    assert op.near([[1.0, 2.0], [4.0, 2.0]]).tolist() == [True, False]
    with pytest.raises(ValidationError, match=r"\(N, 2\)"):
        op.distance([[np.nan, 1.0]])


def test_closed_map_and_narrow_touches_have_no_openings() -> None:
    m = np.zeros((40, 40), bool)
    m[5:35, 5:35] = True
    assert len(Scene.from_walkable(m.copy(), meters_per_pixel=0.1).openings()) == 0
    m[20, :5] = True  # a one-pixel (0.1 m) strip reaching the border is not a way in
    s = Scene.from_walkable(m, meters_per_pixel=0.1)
    assert len(s.openings()) == 0 and len(s.openings(min_width_m=0.05)) == 1
    op = s.openings()
    assert np.isinf(op.distance([[1.0, 1.0]])).all()


def test_synthetic_map_rejects_bad_arguments() -> None:
    with pytest.raises(ValidationError, match="unknown synthetic map"):
        synthetic_map("maze")
    with pytest.raises(ValidationError, match="meters_per_pixel"):
        synthetic_map("cross", meters_per_pixel=2.0)
    with pytest.raises(ValidationError, match="width_m"):
        synthetic_map("cross", width_m=0.1)


@pytest.mark.parametrize("kind", SYNTHETIC_MAPS)
def test_default_model_starts_and_ends_at_openings(model: CrowdES, kind: str) -> None:
    """>= 80 % of the agents (here: all but a rare stuck one) appear and vanish within 2 m of an opening."""
    s = synthetic_map(kind)
    sh = opening_shares(_generate(model, s, 120.0, seed=1), s)
    assert sh.n_start >= 30 and sh.n_end >= 30
    assert sh.start >= 0.95 and sh.end >= 0.9, sh
    assert sh.far_start == 0, sh  # every start is placed at an opening (members of a group too)
    assert sh.far_end <= max(1, sh.n_end // 50), sh  # the lifetime cap may remove one stuck at a corner


def test_corridor_trips_cross_it(model: CrowdES) -> None:
    """On the open-ended corridor the agents walk it end to end (a real corridor: all of them)."""
    s = synthetic_map("corridor")
    sc = _generate(model, s, 120.0, seed=2)
    first, last = sc.agent_bounds
    inner = (sc.frame[first] > 0) & (sc.frame[last - 1] < sc.frame.max())
    x0, x1 = sc.x[first][inner], sc.x[last - 1][inner]
    crossed = ((x0 < 2) & (x1 > 6)) | ((x0 > 6) & (x1 < 2))
    assert inner.sum() >= 30 and crossed.mean() >= 0.8, crossed.mean()


def test_opening_snap_zero_is_the_previous_path(model: CrowdES) -> None:
    """``opening_snap = 0`` with the old exit rule reproduces the models' previous behaviour: mid-corridor
    starts and ends (measured on main: 62 % / 61 % within 2 m on this corridor)."""
    em, sim = model.emitter, model.simulator
    cfg, rules = em.config, sim.rules
    try:
        em.config = cfg.model_copy(update={"opening_snap": 0.0})
        sim.rules = rules.model_copy(update={"exit_through_openings": False})
        s = synthetic_map("corridor")
        sh = opening_shares(_generate(model, s, 120.0, seed=0), s)
        assert sh.far_start > 5 and sh.far_end > 5, sh
    finally:
        em.config, sim.rules = cfg, rules


def test_spawn_region_overrides_the_openings(model: CrowdES) -> None:
    """A user's spawn region in the middle of the corridor is where agents appear."""
    s = synthetic_map("corridor")
    box = Region(polygons=[[(3.5, 1.2), (4.5, 1.2), (4.5, 2.8), (3.5, 2.8)]])
    sc = _generate(model, s, 60.0, spawn_region=box)
    first, _ = sc.agent_bounds
    inner = sc.frame[first] > 0
    x0 = sc.x[first][inner]
    assert inner.sum() >= 10 and np.mean((x0 > 3.2) & (x0 < 4.8)) >= 0.9


def test_config_fields_validate() -> None:
    assert EmitterConfig().opening_snap == 0.0 and EmitterConfig().opening_radius_m == 1.0  # the paper's path
    assert CrowdES.from_pretrained("default").emitter.config.opening_snap == 1.0  # the shipped model: on
    assert RolloutRules().exit_through_openings is True
    with pytest.raises(ValueError):
        EmitterConfig(opening_snap=1.5)


def test_snap_moves_only_far_points_and_keeps_islands(model: CrowdES) -> None:
    from crowdes.emitter._features import world_to_uv
    from crowdes.emitter._openings import snap_to_openings

    s = synthetic_map("cross")
    lay = model.emitter.layout(s, navmesh=model.navmesh(s))
    pts = np.array([[7.0, 7.0], [7.0, 0.5], [6.5, 6.0], [13.5, 7.0]])  # centre, at the top, centre, at the right
    raw = np.zeros((2, 7))
    raw[:, 3:5] = world_to_uv(s, pts[[0, 1]])
    raw[:, 5:7] = world_to_uv(s, pts[[2, 3]])
    g = torch.Generator().manual_seed(0)
    out = snap_to_openings(s, lay, raw, g, prob=1.0, radius_m=1.0)
    op = s.openings()
    assert np.allclose(out[1, 3:5], raw[1, 3:5]) and np.allclose(out[1, 5:7], raw[1, 5:7])  # near: kept
    from crowdes.emitter._features import uv_to_world

    start, end = uv_to_world(s, out[:1, 3:5]), uv_to_world(s, out[:1, 5:7])
    d_s, k_s, _ = op.nearest(start)
    d_e, k_e, _ = op.nearest(end)
    assert d_s[0] <= 0.6 and d_e[0] <= 0.6 and k_s[0] != k_e[0]  # a trip across the cross
    assert snap_to_openings(s, lay, raw, g, prob=0.0, radius_m=1.0) is raw


def test_leaves_image_only_through_openings() -> None:
    from crowdes.simulator._simulator import leaves_image

    s = synthetic_map("corridor")  # 80 x 40 px; walkable rows 11-28
    px = np.array([[-3.0, 20.0], [-3.0, 5.0], [40.0, -2.0], [40.0, 20.0]])
    assert leaves_image(s, px, through_openings=True).tolist() == [True, False, False, False]
    assert leaves_image(s, px, through_openings=False).tolist() == [True, True, True, False]


def test_real_zara_agents_appear_at_openings(data_dir: Path) -> None:
    rec = load("crowds_zara01", data_dir)
    sh = opening_shares(rec.tracks, rec.scene)
    assert sh.start >= 0.95 and sh.end >= 0.95
    eth = opening_shares(load("seq_eth", data_dir).tracks, load("seq_eth", data_dir).scene)
    assert eth.start < 0.5  # ETH's agents appear at a building door and where the annotation begins


# ------------------------------------------------------------------ opening_fraction (a share to aim at)
def test_snap_probs_reach_the_target_share_in_expectation() -> None:
    from crowdes.emitter._openings import snap_probs

    near = np.array([True] * 3 + [False] * 7)
    p = snap_probs(near, 0.6)
    assert 0.3 + 0.7 * p == pytest.approx(0.6)
    assert snap_probs(near, 0.2) == 0.0  # the model already puts more there: nothing moves
    assert snap_probs(np.ones(4, bool), 0.9) == 0.0 and snap_probs(np.zeros(4, bool), 1.0) == 1.0
    assert snap_probs(np.zeros(0, bool), 0.5) == 0.5


def test_opening_fraction_sets_the_share_of_starts_and_ends_at_openings(model: CrowdES) -> None:
    """On the corridor the emitter alone puts ~0.6 of its starts near an end; aiming at 1 moves every far
    one (as ``opening_snap = 1``), aiming below the model's own share moves none (as ``opening_snap = 0``),
    and a share in between is met on average over many windows."""
    from crowdes.emitter import CurrentCrowd

    em = model.emitter
    s = synthetic_map("corridor")
    lay = em.layout(s, navmesh=model.navmesh(s))
    op = s.openings()
    cfg = em.config

    def shares(**upd: object) -> tuple[float, float]:
        em.config = cfg.model_copy(update=upd)
        try:
            g = torch.Generator().manual_seed(0)
            ags = [a for w in range(100)
                   for a in em.emit(s, lay, CurrentCrowd(np.zeros((0, 2))), w * 50, generator=g, n_agents=5)]
        finally:
            em.config = cfg
        st = np.array([a.start for a in ags])
        en = np.array([a.end for a in ags])
        r = cfg.opening_radius_m
        return float(np.mean(op.distance(st) <= r)), float(np.mean(op.distance(en) <= r))

    off = shares(opening_snap=0.0)
    assert off[0] < 0.8 and off[1] < 0.8
    assert shares(opening_snap=0.0, opening_fraction=(1.0, 1.0)) == (1.0, 1.0)
    low = shares(opening_snap=1.0, opening_fraction=(0.0, 0.0))  # the target overrides opening_snap: none moved
    assert low[0] < 0.8 and low[1] < 0.8, low  # (other random draws than `off`: compared exactly below)
    mid = (off[0] + 1.0) / 2, (off[1] + 1.0) / 2
    got = shares(opening_snap=0.0, opening_fraction=mid)
    # a floor per batch: batches below the target reach it in expectation, those above keep their share
    assert mid[0] - 0.05 < got[0] < 1.0 and mid[1] - 0.05 < got[1] < 1.0, (got, mid)


def test_a_batch_below_the_target_reaches_it_in_expectation(model: CrowdES) -> None:
    """The same raw batch snapped with 300 generator seeds: the mean share of starts (ends) near an
    opening is the target, for a batch whose own share is below it."""
    from crowdes.emitter._features import uv_to_world
    from crowdes.emitter._openings import snap_to_openings

    s = synthetic_map("corridor")
    lay = model.emitter.layout(s, navmesh=model.navmesh(s))
    op = s.openings()
    rng = np.random.default_rng(1)
    n = 20
    raw = np.column_stack([np.zeros(n), rng.random(n), np.ones(n), rng.uniform(0.05, 0.95, (n, 2)),
                           rng.uniform(0.05, 0.95, (n, 2))])

    def near(r: np.ndarray, cols: slice) -> np.ndarray:
        return op.distance(model.navmesh(s).nearest_walkable(uv_to_world(s, r[:, cols]))) <= 1.0

    f0 = near(raw, slice(3, 5)).mean(), near(raw, slice(5, 7)).mean()
    target = (0.5 * (f0[0] + 1.0), 0.5 * (f0[1] + 1.0))
    got = np.array([[near(o, slice(3, 5)).mean(), near(o, slice(5, 7)).mean()]
                    for o in (snap_to_openings(s, lay, raw, torch.Generator().manual_seed(k), prob=0.0, radius_m=1.0,
                                               fraction=target) for k in range(300))])
    assert f0[0] < 0.9 and f0[1] < 0.9
    assert np.allclose(got.mean(axis=0), target, atol=0.02), (got.mean(axis=0), target)


def test_a_zero_target_moves_no_point(model: CrowdES) -> None:
    from crowdes.emitter._openings import snap_to_openings

    s = synthetic_map("corridor")
    lay = model.emitter.layout(s, navmesh=model.navmesh(s))
    rng = np.random.default_rng(0)
    raw = np.column_stack([np.zeros(50), rng.random(50), np.ones(50), rng.uniform(0.1, 0.9, (50, 2)),
                           rng.uniform(0.1, 0.9, (50, 2))])
    out = snap_to_openings(s, lay, raw, torch.Generator().manual_seed(0), prob=1.0, radius_m=1.0,
                           fraction=(0.0, 0.0))
    assert np.array_equal(out, raw)
    moved = snap_to_openings(s, lay, raw, torch.Generator().manual_seed(0), prob=0.0, radius_m=1.0,
                             fraction=(1.0, 1.0))
    assert not np.array_equal(moved[:, 3:7], raw[:, 3:7]) and np.array_equal(moved[:, :3], raw[:, :3])


def test_fit_opening_fraction_on_recordings() -> None:
    """Shares over the agents that enter (leave) during each recording, recordings weighed alike; None
    without a scene that has an opening."""
    from types import SimpleNamespace

    from crowdes.emitter import fit_opening_fraction
    from crowdes.scenario import CrowdScenario

    s = synthetic_map("corridor")  # openings at x = 0 and x = 8 (y in 1.1 .. 2.9)
    # agent 0 is there from frame 0 (its start does not count); 1 enters at the left end and leaves at the right;
    # 2 appears and vanishes mid-corridor; 3 enters at the right end and is still there at the last frame
    rows = [(0, 0, 4.0), (0, 1, 4.5), (1, 1, 0.3), (1, 2, 7.7), (2, 1, 3.0), (2, 2, 4.0), (3, 2, 7.8), (3, 3, 7.0)]
    a, f, x = (np.array(c) for c in zip(*rows, strict=True))
    tr = CrowdScenario.from_arrays(a, f, x.astype(float), np.full(len(rows), 2.0), fps=5.0)
    rec = SimpleNamespace(scene=s, tracks=tr)
    st, en = fit_opening_fraction([rec], radius_m=1.0)
    assert st == pytest.approx(2 / 3)  # agents 1, 2, 3 appear; 1 and 3 at an end
    assert en == pytest.approx(1 / 3)  # agents 0, 1, 2 leave; only 1 at an end
    closed = np.zeros((40, 40), bool)
    closed[5:35, 5:35] = True
    box = SimpleNamespace(scene=Scene.from_walkable(closed, meters_per_pixel=0.1), tracks=tr)
    assert fit_opening_fraction([box]) is None
    assert fit_opening_fraction([rec, box]) == (st, en)


def test_opening_fraction_validates() -> None:
    assert EmitterConfig().opening_fraction is None
    for bad in ((1.2, 0.5), (-0.1, 0.5)):
        with pytest.raises(ValueError, match="opening_fraction"):
            EmitterConfig(opening_fraction=bad)


def test_a_one_door_room_gets_trips_into_it(model: CrowdES) -> None:
    """A 5 m x 5 m room whose only opening is a 1 m door: an end is not snapped onto the door its agent came
    in by (that trip left at once: ~0.9 s agents, 959 in 300 s, the crowd a third under P)."""
    m = np.zeros((60, 60), bool)
    m[5:55, 5:55] = True
    m[25:35, :5] = True
    s = Scene.from_walkable(m, meters_per_pixel=0.1, name="room")
    assert len(s.openings()) == 1
    sc = _generate(model, s, 120.0, seed=0)
    first, last = sc.agent_bounds
    inner = (sc.frame[first] > 0) & (sc.frame[last - 1] < sc.frame.max())
    life = (sc.frame[last - 1] - sc.frame[first])[inner] / sc.fps
    assert inner.sum() >= 10 and np.median(life) > 3.0, np.median(life)
    sh = opening_shares(sc, s)
    assert sh.start >= 0.95 and sh.far_start == 0, sh  # they still come in by the door
