"""Shared dataset machinery: densification, map-from-tracks rule, time slicing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from crowdes.datasets import load
from crowdes.datasets._common import densify, densify_pieces
from crowdes.datasets._maps import walkable_from_tracks
from crowdes.errors import DatasetError


@pytest.mark.parametrize("seed", range(5))
def test_densify_pieces_matches_per_piece_densify(seed: int) -> None:
    rng = np.random.default_rng(seed)
    frames, xys, starts, ends = [], [], [], []
    pos = 0
    for _ in range(int(rng.integers(1, 30))):
        k = int(rng.integers(1, 8))
        f = np.cumsum(rng.integers(1, 25, size=k)) + int(rng.integers(0, 100))
        frames.append(f)
        xys.append(rng.normal(size=(k, 2)))
        starts.append(pos)
        pos += k
        ends.append(pos)
    fr, xy = np.concatenate(frames), np.concatenate(xys)
    piece, dfr, dxy = densify_pieces(fr, xy, np.asarray(starts), np.asarray(ends))
    ref = [densify(f.astype(float), p)[0] for f, p in zip(frames, xys, strict=True)]
    np.testing.assert_array_equal(dfr, np.concatenate([r[0] for r in ref]))
    np.testing.assert_allclose(dxy, np.concatenate([r[1] for r in ref]), atol=1e-12)
    np.testing.assert_array_equal(piece, np.repeat(np.arange(len(ref)), [r[0].size for r in ref]))


def test_densify_splits_at_long_gaps() -> None:
    parts = densify(np.array([0.0, 1.0, 2.0, 20.0, 21.0]), np.zeros((5, 2)), max_gap=10)
    assert [p[0].tolist() for p in parts] == [[0, 1, 2], [20, 21]]


def test_walkable_from_tracks_rule() -> None:
    # a ring of positions around a 60x60 block, plus a small gap inside a path
    t = np.linspace(0, 2 * np.pi, 2000)
    ring = np.stack([100 + 50 * np.cos(t), 100 + 50 * np.sin(t)], axis=1)
    line = np.stack([np.r_[np.linspace(10, 80, 200), np.linspace(84, 190, 200)], np.full(400, 20.0)], axis=1)
    m = walkable_from_tracks(np.r_[ring, line], (200, 200), radius=3)
    assert m[100 + 50, 100] and m[20, 82]  # on the ring; the 4 px gap on the path is closed
    assert not m[100, 100]  # the big hole inside the ring stays an obstacle
    assert not m[5, 5] and not m[150, 190]


def test_slice_frames_renumbers_and_keeps_scene(data_dir: Path) -> None:
    rec = load("crowds_zara01", data_dir)
    part = rec.slice_frames(1000, 2000, name="z_mid")
    assert part.name == "z_mid" and part.scene.length == 1000
    assert part.tracks.frame.min() >= 0 and part.tracks.frame.max() < 1000
    assert part.frame_offset == rec.frame_offset + 1000
    sel = (rec.tracks.frame >= 1000) & (rec.tracks.frame < 2000)
    np.testing.assert_allclose(part.tracks.xy, rec.tracks.xy[sel])
    assert part.scene.walkable is rec.scene.walkable
    same = rec.slice_time(40.0, 80.0)
    assert same.scene.length == 1000 and same.tracks.n_rows == part.tracks.n_rows


def test_data_dir_from_environment(data_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CROWDES_DATA", str(data_dir))
    assert load("seq_hotel").tracks.n_agents == 390
    monkeypatch.delenv("CROWDES_DATA")
    with pytest.raises(DatasetError, match="CROWDES_DATA"):
        load("seq_hotel")
