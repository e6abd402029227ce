"""The semantic classes people walk on (issue 16, target 4): a per-class preference learned from
recordings, applied to scenes with known semantics."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from crowdes import CrowdES, CrowdScenario, Scene
from crowdes.datasets import benchmark_split
from crowdes.emitter import fit_class_walk_ratio, walking_classes, walking_scene
from crowdes.errors import ValidationError
from crowdes.scene import SemanticClass
from crowdes.scenes import load


class _Rec:
    def __init__(self, scene: Scene, tracks: CrowdScenario) -> None:
        self.scene, self.tracks = scene, tracks


def _half_lawn() -> Scene:
    sem = np.full((40, 80), int(SemanticClass.SIDEWALK), np.uint8)
    sem[:, 40:] = int(SemanticClass.GRASS)
    return Scene.from_semantic(sem, meters_per_pixel=0.1)


def _class_shares(tracks: CrowdScenario, scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    assert scene.semantic is not None
    px = scene.world_to_pixels(np.column_stack([tracks.x, tracks.y]))
    c = np.clip(np.rint(px[:, 0]).astype(int), 0, scene.width - 1)
    r = np.clip(np.rint(px[:, 1]).astype(int), 0, scene.height - 1)
    lab = scene.semantic[r, c]
    first, _ = tracks.agent_bounds
    inner = tracks.frame[first] > 0
    return np.bincount(lab, minlength=7) / lab.size, np.bincount(lab[first[inner]], minlength=7) / inner.sum()


def test_fit_ratio_is_walking_share_over_area_share() -> None:
    s = _half_lawn()
    x = np.linspace(0.2, 3.8, 50)  # all on the sidewalk half
    tr = CrowdScenario.from_arrays(agent_id=np.zeros(50, int), frame=np.arange(50), x=x, y=np.full(50, 2.0), fps=5)
    ratio = fit_class_walk_ratio([_Rec(s, tr)])
    assert ratio is not None
    assert ratio[SemanticClass.SIDEWALK] == pytest.approx(2.0) and ratio[SemanticClass.GRASS] == 0.0
    bare = Scene.from_walkable(np.ones((10, 10), bool), meters_per_pixel=0.1)
    assert fit_class_walk_ratio([_Rec(bare, tr)]) is None  # no known semantics: nothing learned


def test_walking_scene_drops_disliked_classes_with_guards() -> None:
    s = _half_lawn()
    ratio = (0.0, 0.0, 0.0, 0.1, 0.2, 1.7, 1.7)
    out = walking_scene(s, ratio, 0.5)
    assert tuple(out.walkable_classes) == (SemanticClass.SIDEWALK, SemanticClass.ROAD)
    assert out.walkable is not None and out.walkable[:, :40].all() and not out.walkable[:, 40:].any()
    assert walking_scene(s, ratio, 0.0) is s and walking_scene(s, None, 0.5) is s
    sem = np.full((40, 80), int(SemanticClass.GRASS), np.uint8)
    sem[:, :10] = int(SemanticClass.SIDEWALK)  # 12.5 % sidewalk: dropping the lawn would leave too little
    assert walking_classes(Scene.from_semantic(sem, meters_per_pixel=0.1), ratio, 0.5) is None
    bare = Scene.from_walkable(np.ones((10, 10), bool), meters_per_pixel=0.1)
    assert walking_scene(bare, ratio, 0.5) is bare
    with pytest.raises(ValidationError, match="7 values"):
        walking_classes(s, (1.0, 2.0), 0.5)


def test_campus_keeps_to_the_paths() -> None:
    """The default model on the campus: almost no walking on grass or under trees, no start there; with
    the preference off (``class_min_ratio = 0``, the paper) a third of the walking was on the lawns."""
    model = CrowdES.from_pretrained("default")
    sc = load("campus")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        g = model.generate("campus", 120, seed=0, progress=False)
        walk, start = _class_shares(g, sc)
        assert walk[SemanticClass.GRASS] + walk[SemanticClass.TREE] < 0.05, walk
        assert start[SemanticClass.GRASS] + start[SemanticClass.TREE] == 0.0, start
        em = model.emitter
        em.config = em.config.model_copy(update={"class_min_ratio": 0.0})
        off = model.generate("campus", 120, seed=0, progress=False)
    walk_off, _ = _class_shares(off, sc)
    assert walk_off[SemanticClass.GRASS] > 0.15, walk_off


def test_sdd_training_videos_prefer_paths(data_dir: Path) -> None:
    ratio = fit_class_walk_ratio(benchmark_split("sdd", data_dir=data_dir).train)
    assert ratio is not None
    assert ratio[SemanticClass.GRASS] < 0.5 and ratio[SemanticClass.TREE] < 0.5
    assert ratio[SemanticClass.SIDEWALK] > 1.0 and ratio[SemanticClass.ROAD] > 1.0
    shipped = CrowdES.from_pretrained("default").emitter.config.class_walk_ratio
    assert shipped is not None and np.allclose(shipped, ratio)  # the default model's values: this fit


def test_user_agent_on_dropped_ground_gets_a_specific_error() -> None:
    from crowdes import AgentParams

    model = CrowdES.from_pretrained("default")
    s = model.stream("campus", seed=0, chunk_frames=10)
    next(s)
    lawn = AgentParams(pace=1.3, start_time=0.0, start=(20.0, 20.0), end=(40.0, 22.0))
    with pytest.raises(ValidationError, match=r"add_agents\[0\]: start \(20.0, 20.0\) \(m\) is on grass, which "
                       r"this model's crowd does not walk on .*class_min_ratio = 0"):
        s.add_agents([lawn])



def test_user_placements_on_avoided_ground_keep_the_whole_map() -> None:
    """A user's own agent or region on grass wins over the learned preference: the run walks on every
    walkable class (with a warning naming the placement) instead of refusing it."""
    from crowdes import AgentParams, Controls, Region

    model = CrowdES.from_pretrained("default")
    lawn = AgentParams(pace=1.3, start_time=0.0, start=(20.0, 20.0), end=(40.0, 22.0), agent_id=7)
    with pytest.warns(UserWarning, match=r"Controls.agents\[0\].start \(20.0, 20.0\) \(m\) lies on ground"):
        out = model.generate("campus", 10.0, Controls(agents=[lawn], population=0), seed=0, progress=False)
    rows = np.flatnonzero(out.agent_id == 7)
    assert rows.size > 0
    i = rows[np.argmin(out.frame[rows])]
    assert np.hypot(out.x[i] - 20.0, out.y[i] - 20.0) < 0.5  # it starts where the user put it
    scene = load("campus")
    grass = np.argwhere(scene.semantic == int(SemanticClass.GRASS))
    r, c = grass[len(grass) // 2]
    x, y = scene.pixels_to_world(np.asarray([[c, r]], np.float64))[0]
    patch = Region(polygons=[[(x - 0.3, y - 0.3), (x + 0.3, y - 0.3), (x + 0.3, y + 0.3), (x - 0.3, y + 0.3)]])
    with pytest.warns(UserWarning, match=r"Controls.spawn_region lies on ground"):
        model.generate("campus", 10.0, Controls(spawn_region=patch), seed=0, progress=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # on the paths: no warning, the preference holds
        model.generate("campus", 5.0, Controls(population=2), seed=0, progress=False)
