"""Hand annotation measured (`annotation_interval`) and imitated (`emulate_annotation`), and the
crowd fit / simulator / benchmark that use it for the annotation-kind comparison."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from crowdes import AgentParams, CrowdScenario
from crowdes.datasets import load
from crowdes.errors import ValidationError
from crowdes.pipeline import CrowdES
from crowdes.scenario import AnnotationEmulation, annotation_interval, emulate_annotation
from crowdes.simulator import Simulator
from crowdes.training import fit_crowd_smoothing


def _walks(n: int = 6, frames: int = 101, fps: float = 25.0) -> CrowdScenario:
    """``n`` agents on smooth curved walks at 1.2 m/s, every frame, the k-th starting k frames late."""
    ids, fr, xs, ys = [], [], [], []
    for k in range(n):
        t = np.arange(frames) / fps
        ids.append(np.full(frames, k))
        fr.append(np.arange(frames) + k)
        xs.append(1.2 * t)
        ys.append(0.3 * np.sin(t + k) + k)
    return CrowdScenario.from_arrays(np.concatenate(ids), np.concatenate(fr), np.concatenate(xs),
                                     np.concatenate(ys), fps=fps,
                                     params={0: AgentParams(start=(0.0, 0.0), end=(4.8, 0.0), pace=1.2, start_time=0.0)})


def test_emulation_keeps_keys_draws_lines_and_is_measured_back() -> None:
    walks = _walks()
    out = emulate_annotation(walks, interval_s=0.4)
    # keys at multiples of 10 frames: the positions there are the walk's own, straight lines between
    for a, b in zip(*out.agent_bounds, strict=True):
        i = int(out.agent_id[a])
        f = out.frame[a:b]
        assert f[0] % 10 == 0 and f[-1] % 10 == 0 and np.all(np.diff(f) == 1)
        rows = walks.agent_id == i
        keys = f[f % 10 == 0]
        np.testing.assert_allclose(out.x[a:b][f % 10 == 0], np.interp(keys, walks.frame[rows], walks.x[rows]))
        np.testing.assert_allclose(out.y[a:b][f % 10 == 0], np.interp(keys, walks.frame[rows], walks.y[rows]))
        d2 = np.hypot(np.diff(out.x[a:b], 2), np.diff(out.y[a:b], 2))
        inner = (f[1:-1] % 10) != 0
        assert np.all(d2[inner] < 1e-9)
    assert annotation_interval(out) == pytest.approx(0.4)
    assert annotation_interval(walks) is None  # a smooth curve: no kink above 2 % of a step
    assert set(out.params) == {0} and out.n_agents == walks.n_agents


def test_emulation_noise_has_the_asked_spread_and_follows_the_seed() -> None:
    walks = _walks(n=40, frames=201)
    clean = emulate_annotation(walks, interval_s=0.4)
    a = emulate_annotation(walks, interval_s=0.4, noise_m=0.03, seed=1)
    b = emulate_annotation(walks, interval_s=0.4, noise_m=0.03, seed=1)
    c = emulate_annotation(walks, interval_s=0.4, noise_m=0.03, seed=2)
    assert np.array_equal(a.x, b.x) and not np.array_equal(a.x, c.x)
    keys = a.frame % 10 == 0
    err = np.concatenate([(a.x - clean.x)[keys], (a.y - clean.y)[keys]])
    assert err.std() == pytest.approx(0.03, rel=0.1) and abs(err.mean()) < 0.005


def test_emulation_drops_what_no_two_keys_hold_and_splits_at_gaps() -> None:
    # agent 0: frames 3..8 (no two keys at a 5-frame period: 5 only); agent 1: 0..30 with 12..17 missing
    f1 = np.concatenate([np.arange(0, 12), np.arange(18, 31)])
    s = CrowdScenario.from_arrays(np.r_[np.zeros(6, int), np.ones(f1.size, int)], np.r_[np.arange(3, 9), f1],
                                  np.r_[np.zeros(6), f1 * 0.1], np.zeros(6 + f1.size), fps=10.0)
    out = emulate_annotation(s, interval_s=0.5)
    assert out.agent_ids.tolist() == [1]
    # 0..10 (keys 0, 5, 10) and 20..30 (keys 20, 25, 30): the stretch around the gap is not bridged
    assert out.frame.tolist() == list(range(0, 11)) + list(range(20, 31))
    empty = emulate_annotation(CrowdScenario.from_arrays([0, 0], [1, 2], [0.0, 1.0], [0.0, 0.0], fps=10.0),
                               interval_s=0.5)
    assert empty.n_rows == 0 and empty.fps == 10.0


@pytest.mark.parametrize("kw, match", [
    (dict(interval_s=0.0), "interval_s must be > 0"),
    (dict(interval_s=float("nan")), "interval_s must be a finite number"),
    (dict(interval_s=0.4, noise_m=-0.01), "noise_m must be >= 0"),
    (dict(interval_s=0.4, noise_px=-1.0), "noise_px must be >= 0"),
    (dict(interval_s=0.4, noise_px=1.0), "noise_px needs world tracks and their scene"),
    (dict(interval_s="0.4"), "interval_s must be a finite number, got '0.4'"),
    (dict(interval_s=0.4, noise_m=float("inf")), "noise_m must be a finite number"),
    (dict(interval_s=0.4, seed=-1), "seed must be a whole number >= 0, got -1"),
    (dict(interval_s=0.4, seed=1.5), "seed must be a whole number >= 0, got 1.5"),
])
def test_emulation_rejects_bad_settings(kw: dict, match: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(ValidationError, match=match):
        emulate_annotation(_walks(n=1), **kw)


def test_pixel_noise_is_metres_through_the_scale_of_the_camera() -> None:
    """The same click noise in pixels is twice the metres on a camera of twice the metres per pixel."""
    from crowdes import Scene

    walks = _walks(n=60, frames=201)
    clean = emulate_annotation(walks, interval_s=0.4)
    spread = []
    for mpp in (0.02, 0.04):
        scene = Scene.from_walkable(np.ones((400, 400), bool), meters_per_pixel=mpp, fps=25.0, length=300)
        out = emulate_annotation(walks, interval_s=0.4, noise_px=1.0, scene=scene, seed=4)
        keys = out.frame % 10 == 0
        spread.append(np.concatenate([(out.x - clean.x)[keys], (out.y - clean.y)[keys]]).std())
    assert spread[0] == pytest.approx(0.02, rel=0.1) and spread[1] == pytest.approx(0.04, rel=0.1)


def test_interval_checks_min_keys_and_a_long_interval_leaves_nothing() -> None:
    with pytest.raises(ValidationError, match="min_keys must be a whole number >= 1, got 0"):
        annotation_interval(_walks(n=1), min_keys=0)
    assert emulate_annotation(_walks(n=2), interval_s=1e9).n_rows == 0  # no track holds two keys


def test_real_annotations_have_the_documented_key_spacing(data_dir: Path) -> None:
    """ETH/HOTEL obsmat: a click every 0.4 s (6 frames at 15 fps, 10 at 25); UCY zara splines: control
    points about every 1.1-1.5 s; too few kinks -> None."""
    assert annotation_interval(load("seq_eth", data_dir).tracks) == pytest.approx(0.4)
    assert annotation_interval(load("seq_hotel", data_dir).tracks) == pytest.approx(0.4)
    assert 1.0 < annotation_interval(load("crowds_zara01", data_dir).tracks) < 1.6  # type: ignore[operator]
    # the students' camera has a perspective homography: lines stay straight but their speed drifts a
    # little every frame; only kinks above 2 % of a step count, so the control points are found again
    assert 0.9 < annotation_interval(load("students003", data_dir).tracks) < 1.3  # type: ignore[operator]
    assert annotation_interval(_walks(n=1, frames=5), min_keys=20) is None


@pytest.fixture(scope="module")
def shipped() -> CrowdES:
    return CrowdES.from_pretrained()


def test_fit_keeps_the_emulation_only_where_it_beats_every_sigma(shipped: CrowdES, data_dir: Path) -> None:
    rec = load("seq_hotel", data_dir).slice_time(0.0, 120.0)
    logs: list[str] = []
    got = fit_crowd_smoothing(shipped, [rec], seeds=(0,), max_duration_s=120.0, log=logs.append)
    fit = got["fit"]["annotation_fit"]
    assert fit["intervals_s"] == {"seq_hotel": pytest.approx(0.4)} and fit["shared_s"] == {"obsmat": 0.4}
    emulated = fit["scores"]["obsmat"]
    smoothed = got["fit"]["scores"]["obsmat"]
    assert len(emulated) == len(fit["noise_grid"]) and len(smoothed) == len(got["fit"]["grid"])
    if min(emulated) < min(smoothed):
        assert got["annotation"] == {"obsmat": {"interval_s": 0.4,
                                                "noise_px": fit["noise_grid"][int(np.argmin(emulated))]}}
        assert got["obsmat"] == 0.0
    else:
        assert "annotation" not in got
    assert any("keys every 0.4 s" in line for line in logs)
    # no noise grid: no emulation at all
    off = fit_crowd_smoothing(shipped, [rec], seeds=(0,), max_duration_s=120.0, noise_grid=())
    assert "annotation" not in off and off["fit"]["annotation_fit"]["shared_s"] == {}
    with pytest.raises(ValidationError, match="noise_grid must be noises >= 0 px"):
        fit_crowd_smoothing(shipped, [rec], noise_grid=[-0.01])
    with pytest.raises(ValidationError, match="grid and noise_grid must be numbers"):
        fit_crowd_smoothing(shipped, [rec], noise_grid=["1px"])  # type: ignore[list-item]


def test_fit_skips_kinds_whose_recordings_disagree() -> None:
    """A kind gets one annotation to imitate only where its recordings agree on the key spacing
    (within a factor 1.35, at least two frames): ZARA's 1.24-1.4 s and the students' 1.08 s do;
    0.4 s against 1.4 s, a spacing under two frames, or an unmeasured one do not."""
    from crowdes.training._crowd_smoothing import _Fitted, _shared_intervals

    def rec(name: str, kind: str, interval: float | None, fps: float = 25.0) -> _Fitted:
        return _Fitted(name, kind, fps, None, 10.0, None, interval)

    logs: list[str] = []
    got = _shared_intervals([rec("z1", "spline", 1.4), rec("z2", "spline", 1.24), rec("s3", "spline", 1.08),
                             rec("e", "obsmat", 0.4), rec("h", "obsmat", 0.4), rec("g", "other", 0.4)],
                            [0.0, 1.0], logs.append)
    assert got == {"spline": 1.24, "obsmat": 0.4}  # the median; "other" is never imitated
    assert _shared_intervals([rec("a", "spline", 0.4), rec("b", "spline", 1.4)], [1.0], logs.append) == {}
    assert _shared_intervals([rec("a", "spline", 0.04)], [1.0], logs.append) == {}
    assert _shared_intervals([rec("a", "spline", None)], [1.0], logs.append) == {}
    assert _shared_intervals([rec("a", "spline", 1.0)], [], logs.append) == {}  # no noise grid: off
    assert any("key spacings disagree" in line for line in logs) and any("no key spacing" in line for line in logs)


def test_simulator_reads_the_fitted_emulation(shipped: CrowdES, tmp_path: Path) -> None:
    shipped.simulator.save_pretrained(tmp_path / "s", extra={"crowd_smoothing": {
        "default": 0.25, "obsmat": 0.0, "spline": 0.3,
        "annotation": {"obsmat": {"interval_s": 0.4, "noise_px": 0.75}}, "fit": {}}})
    sim = Simulator.from_pretrained(tmp_path / "s")
    assert sim.annotation_for("obsmat") == AnnotationEmulation(0.4, noise_px=0.75)
    assert sim.annotation_for("spline") is None and sim.annotation_for(None) is None
    assert sim.smoothing_for("obsmat") == 0.0 and sim.crowd_smoothing == {"default": 0.25, "obsmat": 0.0,
                                                                          "spline": 0.3}
    with pytest.raises(ValidationError, match="annotation must be one of"):
        sim.annotation_for("clicks")
    meta = json.loads((tmp_path / "s" / "config.json").read_text())
    assert meta["crowd_smoothing"]["annotation"]["obsmat"]["noise_px"] == 0.75


def test_rollout_output_through_an_annotation_keeps_min_distance(shipped: CrowdES) -> None:
    """``to_scenario(annotation=...)`` annotates before the separation: keys every 0.4 s, and no two
    agents closer than ``min_distance`` at any frame even with click noise."""
    from crowdes.metrics import collision_rate

    run = shipped.rollout("campus", 60.0, None, seed=3, fps=10.0, progress=False)
    emu = AnnotationEmulation(0.4, 0.05)
    a = run.to_scenario(annotation=emu, annotation_seed=1, min_distance=0.3)
    b = run.to_scenario(annotation=emu, annotation_seed=1, min_distance=0.3)
    assert a.n_agents > 5 and np.array_equal(a.x, b.x)
    assert annotation_interval(a) == pytest.approx(0.4)
    assert collision_rate(a, threshold=0.299) == 0.0
    assert set(a.params) == set(a.agent_ids.tolist())
    with pytest.raises(ValidationError, match=r"annotation must be a crowdes\.scenario\.AnnotationEmulation"):
        run.to_scenario(annotation=(0.4, 0.05))  # type: ignore[arg-type]
    plain = run.to_scenario(min_distance=0.3)
    assert not np.array_equal(plain.x[: a.n_rows], a.x)
