"""Layout network, its labels and augmentations."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from crowdes.emitter import cell_areas, positions_map, scene_input_maps
from crowdes.errors import SceneError
from crowdes.models.layout import LayoutNet, LayoutNetConfig, population_logits
from crowdes.scenario import CrowdScenario
from crowdes.scene import Scene, SemanticClass
from crowdes.training._emit_data import (
    agent_windows,
    crop_recording,
    dihedral_maps,
    dihedral_points,
    layout_labels,
    relabel_semantics,
)


def _scene() -> Scene:
    walk = np.zeros((40, 80), dtype=bool)
    walk[15:25, :] = True
    return Scene.from_walkable(walk, meters_per_pixel=0.25, fps=5.0, name="corridor")


def _tracks() -> CrowdScenario:
    # agent 0 present at frame 0 (excluded from M_A starts), agent 1 enters and leaves,
    # agent 2 still present at the last frame (its end is excluded)
    ids, fr, xs, ys = [], [], [], []
    for aid, (f0, f1, x0, x1) in enumerate([(0, 10, 2.0, 6.0), (5, 20, 19.0, 1.0), (12, 29, 1.0, 10.0)]):
        for f in range(f0, f1 + 1):
            a = (f - f0) / max(f1 - f0, 1)
            ids.append(aid)
            fr.append(f)
            xs.append(x0 + a * (x1 - x0))
            ys.append(5.0)
    return CrowdScenario.from_arrays(ids, fr, xs, ys, fps=5.0)


def test_population_logits_is_a_distribution_with_the_right_mean() -> None:
    lp = population_logits(torch.log(torch.tensor([3.0, 20.0])), torch.tensor([2.0, 3.0]), 128)
    p = lp.exp()
    assert torch.allclose(p.sum(1), torch.ones(2, dtype=p.dtype), atol=1e-6)
    mean = (p * torch.arange(128)).sum(1)
    assert torch.allclose(mean, torch.tensor([3.0, 20.0], dtype=mean.dtype), rtol=1e-3)


def test_layout_net_shapes_and_population_scales_with_area() -> None:
    cfg = LayoutNetConfig(resolution=32, base_channels=8, max_population=64)
    with torch.random.fork_rng():
        torch.manual_seed(0)
        net = LayoutNet(cfg).eval()
    x = torch.rand(2, 9, 32, 32)
    small = LayoutNet.scene_scalars(50.0, 100.0)
    big = LayoutNet.scene_scalars(400.0, 800.0)
    with torch.no_grad():
        maps, logp = net(x, torch.stack([small, big]))
    assert maps.shape == (2, 2, 32, 32) and logp.shape == (2, 64)
    p = logp.exp()
    assert torch.allclose(p.sum(1), torch.ones(2, dtype=p.dtype), atol=1e-5)
    k = torch.arange(64, dtype=p.dtype)
    assert (p[1] * k).sum() > (p[0] * k).sum()  # density x walkable area


def test_scene_input_maps_binary_and_semantic() -> None:
    sc = _scene()
    m = scene_input_maps(sc, 16)
    assert m.shape == (9, 16, 16)
    assert np.all(m[1:8] == 0) and np.all(m[8] == 0)
    assert math.isclose(m[0].mean(), sc.walkable.mean(), rel_tol=1e-6)
    sem = np.full((40, 80), SemanticClass.BUILDING, dtype=np.uint8)
    sem[15:25] = SemanticClass.ROAD
    sem[15:25, :10] = SemanticClass.GRASS
    s2 = Scene.from_semantic(sem, meters_per_pixel=0.25)
    m2 = scene_input_maps(s2, 16)
    assert np.allclose(m2[1:8].sum(0), 1.0) and np.all(m2[8] == 1)
    assert np.allclose(m2[0], m[0])
    with pytest.raises(SceneError):
        scene_input_maps(Scene(height=4, width=4), 16)


def test_cell_areas_sum_to_image_area() -> None:
    sc = _scene()
    assert math.isclose(cell_areas(sc, 8).sum(), 40 * 80 * 0.25**2, rel_tol=1e-9)


def test_layout_labels_follow_the_paper() -> None:
    sc, tr = _scene(), _tracks()
    r = 32
    m_a, m_p, hist = layout_labels(tr, sc, resolution=r, max_population=8, blur_cells=0.0)
    uv = lambda x, y: (int(x / 0.25 / 80 * r), int(y / 0.25 / 40 * r))  # noqa: E731
    marked = {tuple(v) for v in np.argwhere(m_a > 0).tolist()}
    # (row, col) cells: agent 1 start + end, agent 2 start, agent 0 end; not agent 0 start / agent 2 end
    want = {uv(19.0, 5.0)[::-1], uv(1.0, 5.0)[::-1], uv(6.0, 5.0)[::-1]}
    assert marked == want
    assert m_p.max() == 1.0 and m_p.min() == 0.0
    counts = np.bincount(tr.frame, minlength=30)
    assert np.allclose(hist, np.bincount(counts, minlength=8) / 30)
    # blurred labels stay normalised
    m_a2, m_p2, _ = layout_labels(tr, sc, resolution=r, max_population=8, blur_cells=1.0)
    assert math.isclose(m_a2.max(), 1.0) and math.isclose(m_p2.max(), 1.0)


def test_agent_windows_exclude_initial_and_truncated_agents() -> None:
    sc, tr = _scene(), _tracks()
    wins, allv = agent_windows(tr, sc, window_frames=10, stride=1)
    # agent 1 (frames 5..20) is the only fully observed appearing agent
    assert allv.shape == (1, 7)
    assert math.isclose(allv[0, 2], 18.0 / (15 / 5.0), rel_tol=1e-9)  # pace m/s
    assert all(w.agents.shape[0] == 1 for w in wins)
    # windows with the truncated agent 2 (appears at 12) are skipped
    starts = sorted(round(5 - float(w.agents[0, 1]) * 10 + 0.5) for w in wins)
    assert starts == list(range(1, 3))
    assert all(0.0 < w.agents[0, 1] < 1.0 for w in wins)


@pytest.mark.parametrize("k", range(8))
def test_dihedral_maps_and_points_agree(k: int) -> None:
    r = 16
    pts = np.array([[0.1, 0.7], [0.55, 0.2], [0.9, 0.95]])
    m = positions_map(pts, r)
    assert np.array_equal(dihedral_maps(m, k), positions_map(dihedral_points(pts, k), r))


def test_relabel_semantics_keeps_walkability() -> None:
    sc = _scene()
    m = scene_input_maps(sc, 32)
    rel = relabel_semantics(m, np.random.default_rng(0))
    assert np.array_equal(rel[0], m[0]) and np.all(rel[8] == 1)
    assert np.allclose(rel[1:8].sum(0), 1.0)
    walk_idx = [1 + int(c) for c in (SemanticClass.SIDEWALK, SemanticClass.ROAD, SemanticClass.GRASS,
                                     SemanticClass.TREE)]
    assert np.allclose(rel[walk_idx].sum(0), m[0])
    assert not np.array_equal(rel, relabel_semantics(m, np.random.default_rng(1)))


def test_labels_on_real_recording(data_dir) -> None:  # type: ignore[no-untyped-def]
    from crowdes.datasets import load

    rec = load("crowds_zara01", data_dir=data_dir).at_fps(5)
    m_a, m_p, hist = layout_labels(rec.tracks, rec.scene, resolution=64, max_population=128)
    walk = scene_input_maps(rec.scene, 64)[0]
    # people appear mostly at the image border of zara (left/right side walk ends)
    border = np.zeros((64, 64), dtype=bool)
    border[:, :6] = border[:, -6:] = True
    assert m_a[border].mean() > 3 * m_a[~border].mean()
    # occupancy lies on walkable ground
    assert (m_p * walk).sum() > 0.8 * m_p.sum()
    mean = float((hist * np.arange(128)).sum())
    assert 3.0 < mean < 15.0


def test_crop_recording_cuts_tracks_at_the_crop_border() -> None:
    sc = _scene()
    # one agent walks right along the corridor, leaves the right half and comes back
    xs = np.concatenate([np.linspace(1.0, 19.0, 19), np.linspace(19.0, 1.0, 19)])
    tr = CrowdScenario.from_arrays(np.zeros(38, dtype=int), np.arange(38), xs, np.full(38, 5.0), fps=5.0)
    rng = np.random.default_rng(0)
    for _ in range(5):
        sub, cut = crop_recording(sc, tr, rng, min_fraction=0.5)
        assert 20 <= sub.height <= 40 and 40 <= sub.width <= 80
        # same world frame: the crop's pixel (0, 0) is the original pixel of its offset
        px = sc.world_to_pixels(cut.xy)
        spx = sub.world_to_pixels(cut.xy)
        off = px - spx
        assert np.allclose(off, off[0]) and np.all(spx >= 0) and np.all(spx[:, 0] < sub.width)
        assert np.array_equal(sub.walkable, sc.walkable[int(off[0, 1]):int(off[0, 1]) + sub.height,
                                                        int(off[0, 0]):int(off[0, 0]) + sub.width])
        # each visit of the crop is one agent with consecutive frames
        for a in cut.agents():
            assert np.all(np.diff(a.frames) == 1)
        inside = (px[:, 0] >= off[0, 0]) & (px[:, 0] < off[0, 0] + sub.width)
        assert inside.all() and cut.n_rows <= tr.n_rows


def test_population_head_relative_to_the_training_median() -> None:
    """``training_median`` scale: the head's correction is added to the stored log median count,
    so an untrained (zero) correction predicts the median whatever the scene's area."""
    net = LayoutNet(LayoutNetConfig(resolution=32, base_channels=8, max_population=64)).eval()
    net.set_population_scale(math.log(7.0))
    assert net.config.population_scale == "training_median"
    last = net.pop_head[-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.copy_(torch.tensor([0.0, 3.0]))
    x = torch.rand(1, 9, 32, 32)
    means = []
    for area in (50.0, 500.0):
        with torch.no_grad():
            _, lp = net(x, LayoutNet.scene_scalars(area, 2 * area)[None])
        means.append(float((lp.exp() * torch.arange(64)).sum()))
    assert means == pytest.approx([7.0, 7.0], abs=0.05)
    twin = LayoutNet(net.config)
    twin.load_state_dict(net.state_dict())  # the offset is a saved buffer
    assert float(twin.pop_offset) == pytest.approx(math.log(7.0))


def test_population_template_is_the_weighted_w1_median() -> None:
    """The template minimises the map-weighted relative count EMD to the training histograms,
    is a distribution, returns a lone recording unchanged, and does not move when a map gets
    more recordings of the same crowd."""
    from crowdes.training._emit_data import population_template

    k = 40
    rng = np.random.default_rng(0)

    def hist(mean: float, n: int = 3000) -> np.ndarray:
        return np.bincount(np.minimum(rng.poisson(mean, n), k - 1), minlength=k) / n

    quiet, mid, packed = hist(3.0), hist(6.0), hist(30.0)
    assert np.allclose(population_template(quiet[None], np.array([0])), quiet, atol=1e-12)

    hs = np.stack([quiet, mid, packed])
    t = population_template(hs, np.array([0, 1, 2]))
    assert t.min() >= 0 and t.sum() == pytest.approx(1.0)

    def cost(p: np.ndarray) -> float:
        mu = hs @ np.arange(k)
        return float(sum(np.abs(np.cumsum(p) - np.cumsum(h)).sum() / m for h, m in zip(hs, mu, strict=True)))

    mixture = hs.mean(axis=0)
    assert cost(t) < cost(mixture)
    for p in hs:  # no training histogram does better either
        assert cost(t) <= cost(p) + 1e-9
    # a typical (quiet-to-mid) crowd, not the blend with the packed one
    assert 2.5 < float(t @ np.arange(k)) < 6.5 < float(mixture @ np.arange(k))
    # two recordings of the packed map weigh as much as one
    t2 = population_template(np.stack([quiet, mid, packed, packed]), np.array([0, 1, 2, 2]))
    assert np.allclose(t2, t)
    with pytest.raises(ValueError, match="histograms"):
        population_template(hs, np.array([0, 1]))


def test_population_template_mode_ignores_the_map_and_round_trips() -> None:
    net = LayoutNet(LayoutNetConfig(resolution=32, base_channels=8, max_population=16)).eval()
    net.set_population_scale(math.log(4.0))
    tmpl = np.zeros(16)
    tmpl[[0, 3, 5]] = [0.2, 0.5, 0.3]
    net.set_population_template(tmpl)
    assert net.config.population_scale == "training_template"
    for seed in (0, 1):
        x = torch.rand(2, 9, 32, 32, generator=torch.Generator().manual_seed(seed))
        with torch.no_grad():
            _, lp = net(x, LayoutNet.scene_scalars(100.0 * (seed + 1), 400.0)[None].expand(2, -1))
        assert torch.allclose(lp.exp(), torch.tensor(tmpl, dtype=torch.float32).expand(2, -1), atol=1e-6)
    twin = LayoutNet(net.config)
    twin.load_state_dict(net.state_dict())
    assert torch.equal(twin.pop_template, net.pop_template)
    with pytest.raises(ValueError, match="16 finite non-negative"):
        net.set_population_template(np.ones(5))
    with pytest.raises(ValueError, match="non-negative"):
        net.set_population_template(-tmpl)
