"""Quadrat binning of Freq./Cov. follows the published evaluation: floor *division* by the
cell size, both indices clipped, no point dropped.

The expected values here are written out from that definition (a per-second loop over pixel
rows with Python's ``//``), independently of ``crowdes.metrics``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import wasserstein_distance

from crowdes import CrowdScenario, Scene
from crowdes.datasets import load
from crowdes.metrics import coverage, density, frequency
from crowdes.metrics._scene_level import quadrat_series

Q = 10


def _published_series(s: CrowdScenario, *, width: int, height: int, length: int, step: int):
    """(frequency, coverage) per sampled second, from the published formula:
    ``qx = clip(x // (W / Q), 0, Q - 1)``, ``qy = clip(y // (H / Q), 0, Q - 1)``."""
    cw, ch = width / Q, height / Q
    n_t = math.ceil(length / step)
    cells: list[set[tuple[int, int]]] = [set() for _ in range(n_t)]
    typed: list[set[tuple[int, int, int]]] = [set() for _ in range(n_t)]
    for f, x, y, t in zip(s.frame.tolist(), s.x.tolist(), s.y.tolist(), s.agent_type.tolist(), strict=True):
        if f < 0 or f >= length or f % step:
            continue
        qx = min(max(int(x // cw), 0), Q - 1)
        qy = min(max(int(y // ch), 0), Q - 1)
        cells[f // step].add((qx, qy))
        typed[f // step].add((qx, qy, int(t)))
    q2 = float(Q * Q)
    return (np.array([len(c) / q2 for c in typed]), np.array([len(c) / q2 for c in cells]))


def _scenario(rows: list[tuple[int, int, int, float, float]], fps: float) -> CrowdScenario:
    a = np.array(rows, dtype=np.float64)
    return CrowdScenario.from_columns(
        {"agent_id": a[:, 0].astype(int), "agent_type": a[:, 1].astype(int),
         "frame": a[:, 2].astype(int), "x": a[:, 3], "y": a[:, 4]},
        fps=fps, coords="pixel",
    )


def _scene(width: int, height: int, fps: float, length: int) -> Scene:
    return Scene(height=height, width=width, homography=np.diag([0.05, 0.05, 1.0]), fps=fps,
                 length=length)


def test_exact_cell_multiples_use_floor_division() -> None:
    # H / Q = 57.6 has no exact binary form: 288 // 57.6 == 4.0 but floor(288 / 57.6) == 5.0.
    assert 288 // 57.6 == 4.0 and math.floor(288 / 57.6) == 5.0
    ys = np.array([k * 57.6 for k in range(11)] + [288.0, 576.0, -8.0, 584.0])
    xs = np.full(ys.shape, 100.0)
    s = quadrat_series(np.zeros(ys.size, dtype=np.int64), xs, ys, np.zeros(ys.size, dtype=np.int64),
                       length=1, step=1, bounds=(0.0, 720.0, 0.0, 576.0), grid=Q)
    want = {min(max(int(y // 57.6), 0), Q - 1) for y in ys.tolist()}
    assert s.coverage[0] == pytest.approx(len(want) / Q**2, abs=0)


def test_points_outside_the_image_count_in_the_border_quadrats() -> None:
    # One point per side, 8 px outside the image, each alone in its own second.
    pts = [(-8.0, 300.0), (728.0, 300.0), (300.0, -8.0), (300.0, 584.0), (-8.0, -8.0)]
    fr = np.arange(len(pts), dtype=np.int64)
    s = quadrat_series(fr, np.array([p[0] for p in pts]), np.array([p[1] for p in pts]),
                       np.zeros(len(pts), dtype=np.int64), length=len(pts), step=1,
                       bounds=(0.0, 720.0, 0.0, 576.0), grid=Q)
    assert s.coverage.tolist() == [0.01] * len(pts)  # none dropped
    assert s.frequency.tolist() == [0.01] * len(pts)


def test_synthetic_pair_matches_the_published_formula() -> None:
    # Integer pixel coordinates on exact row/column cell multiples and outside on every side.
    rng = np.random.default_rng(7)
    fps, width, height, length = 25.0, 720, 576, 500
    rows_g, rows_r = [], []
    for aid in range(60):
        t = int(rng.integers(0, 2))
        f0 = int(rng.integers(0, length - 100))
        xs = rng.choice(np.r_[np.arange(0, 721, 72), [-8, 728, 5, 333]], size=100)
        ys = rng.choice(np.r_[np.round(np.arange(0, 577, 57.6)), [288, 576, -8, 584]], size=100)
        for k in range(100):
            (rows_g if aid % 2 else rows_r).append((aid, t, f0 + k, float(xs[k]), float(ys[k])))
    gen, ref = _scenario(rows_g, fps), _scenario(rows_r, fps)
    scene = _scene(width, height, fps, length)
    step = round(fps)
    fg, cg = _published_series(gen, width=width, height=height, length=length, step=step)
    fr, cr = _published_series(ref, width=width, height=height, length=length, step=step)
    assert frequency(gen, ref, scene=scene) == pytest.approx(wasserstein_distance(fg, fr), rel=1e-12)
    assert coverage(gen, ref, scene=scene) == pytest.approx(wasserstein_distance(cg, cr), rel=1e-12)


@pytest.fixture(scope="module")
def univ_pair(data_dir: Path) -> tuple[CrowdScenario, CrowdScenario, Scene]:
    """students003 against students001 in integer pixel coordinates (as the published UNIV
    evaluation reads them), on the 720 x 576 students frame."""
    gen_rec, ref_rec = load("students003", data_dir), load("students001", data_dir)
    scene = ref_rec.scene
    gen, ref = gen_rec.tracks.to_pixels(scene), ref_rec.tracks.to_pixels(scene)

    def rounded(s: CrowdScenario) -> CrowdScenario:
        return CrowdScenario.from_columns(
            {"agent_id": s.agent_id, "agent_type": s.agent_type, "frame": s.frame,
             "x": np.round(s.x), "y": np.round(s.y)}, fps=s.fps, coords="pixel")

    return rounded(gen), rounded(ref), scene


def test_real_univ_pair_matches_the_published_formula(univ_pair) -> None:  # type: ignore[no-untyped-def]
    gen, ref, scene = univ_pair
    length = min(int(ref.frame.max()) + 1, 9000)
    step = round(scene.fps)
    # The recordings do put integer points on the exact multiples of H / Q = 57.6 (288, 576).
    assert np.isin(ref.y, [288.0, 576.0]).any() or np.isin(gen.y, [288.0, 576.0]).any()
    fg, cg = _published_series(gen, width=scene.width, height=scene.height, length=length, step=step)
    fr, cr = _published_series(ref, width=scene.width, height=scene.height, length=length, step=step)
    kw = {"scene": scene, "length": length}
    assert frequency(gen, ref, **kw) == pytest.approx(wasserstein_distance(fg, fr), rel=1e-12)
    assert coverage(gen, ref, **kw) == pytest.approx(wasserstein_distance(cg, cr), rel=1e-12)
    assert density(gen, ref, **kw) >= 0.0
