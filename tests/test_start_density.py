"""A trained camera's own start density (``EmitterConfig.seen_starts``, ``fit_start_density``) and its fit."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from crowdes import CrowdES
from crowdes.datasets import load
from crowdes.emitter import DENSITY_CELLS, EmitterConfig, fit_start_density
from crowdes.emitter._density import decode_density, encode_density
from crowdes.emitter._features import world_to_uv
from crowdes.errors import ValidationError
from crowdes.training import fit_appearance_power


@pytest.fixture(scope="module")
def recs(data_dir: Path) -> dict[str, object]:
    names = ("crowds_zara01", "crowds_zara03", "seq_eth")
    return {n: load(n, data_dir) for n in names}


def _starts_uv(rec: object) -> np.ndarray:
    """Normalised first points of the agents that appear during the recording."""
    tr = rec.tracks  # type: ignore[attr-defined]
    first, _ = tr.agent_bounds
    inner = tr.frame[first] > tr.frame.min()
    xy = np.column_stack([tr.x, tr.y])[first[inner]]
    return world_to_uv(rec.scene, xy)  # type: ignore[attr-defined]


def test_encoding_round_trips_and_rejects_junk() -> None:
    rng = np.random.default_rng(0)
    d = rng.random((DENSITY_CELLS, DENSITY_CELLS)) ** 3
    back = decode_density(encode_density(d))
    assert back.shape == d.shape and back.max() == 1.0
    np.testing.assert_allclose(back, d / d.max(), atol=0.01)  # 256 levels of the square root
    for bad in (np.zeros((DENSITY_CELLS, DENSITY_CELLS)), np.ones((4, 4)), np.full((32, 32), np.nan)):
        with pytest.raises(ValidationError, match="start density"):
            encode_density(bad)
    for text in ("ab", "zz" * DENSITY_CELLS**2, "00" * DENSITY_CELLS**2):
        with pytest.raises(ValidationError, match="stored start density"):
            decode_density(text)
    with pytest.raises(ValueError, match="seen_starts"):
        EmitterConfig(seen_starts=(("cam", "zz" * DENSITY_CELLS**2),))
    assert EmitterConfig().seen_starts == ()


def test_the_density_is_where_real_people_appear(recs: dict[str, object]) -> None:
    """On ZARA the densest cells hold the real starts: the cells above a tenth of the peak cover a
    small part of the image but most of the starts (and nothing where no one starts or ends)."""
    rec = recs["crowds_zara01"]
    d = fit_start_density([rec], blur_cells=0.0)
    assert d is not None and d.shape == (DENSITY_CELLS, DENSITY_CELLS) and d.max() == 1.0
    uv = _starts_uv(rec)
    ij = np.clip((uv * DENSITY_CELLS).astype(int), 0, DENSITY_CELLS - 1)
    at = d[ij[:, 1], ij[:, 0]]
    assert (at > 0).all()  # every start counted where it is
    hot = d > 0.1
    assert hot.mean() < 0.2 and (d[ij[:, 1], ij[:, 0]] > 0.1).mean() > 0.6
    # two recordings weigh the same whatever their sizes; the blur spreads but keeps the peak at 1
    both = fit_start_density([rec, recs["crowds_zara03"]])
    assert both is not None and both.max() == 1.0 and (both > 0).sum() > (d > 0).sum()
    # nobody appears or leaves inside a one-frame recording
    empty = SimpleNamespace(scene=rec.scene, tracks=rec.tracks.slice_frames(0, 1))  # type: ignore[attr-defined]
    assert fit_start_density([empty]) is None
    with pytest.raises(ValidationError, match="blur_cells"):
        fit_start_density([rec], blur_cells=-1.0)
    with pytest.raises(ValidationError, match=r"recording 1 .* no scene and tracks"):
        fit_start_density([rec, "not a recording"])


def test_a_camera_density_moves_the_generated_starts_there(recs: dict[str, object]) -> None:
    """A density on the left third of ZARA's picture: most generated starts go there; other cameras'
    scenes keep M_A."""
    rec = recs["crowds_zara01"]
    model = CrowdES.from_pretrained()
    em = model.emitter
    em.config = em.config.model_copy(update={"opening_snap": 0.0, "seen_openings": (), "seen_starts": ()})

    def left_share() -> float:
        sc = model.rollout(rec.scene, 90.0, None, seed=2, fps=2.5).to_scenario()  # type: ignore[attr-defined]
        return float((_starts_uv(SimpleNamespace(scene=rec.scene, tracks=sc))[:, 0] < 1 / 3).mean())  # type: ignore[attr-defined]

    before = left_share()
    d = np.full((DENSITY_CELLS, DENSITY_CELLS), 1e-4)
    d[:, : DENSITY_CELLS // 3] = 1.0
    sig = em.layout(em.walking_scene(rec.scene)).fingerprint  # type: ignore[attr-defined]
    em.config = em.config.model_copy(update={"seen_starts": ((sig, encode_density(d)),)})
    assert em.layout(rec.scene).start_density is not None  # type: ignore[attr-defined]
    assert em.layout(recs["seq_eth"].scene).start_density is None  # type: ignore[attr-defined]
    after = left_share()
    assert after >= 0.6 and after >= before + 0.2, (before, after)


def test_fit_keeps_a_density_only_where_it_scored_lower(recs: dict[str, object]) -> None:
    """The density step: the ZARA camera (two recordings) leave one out, ETH's (one) by its two halves in
    time; each camera keeps its density where its rows score lower, from all its recordings."""
    model = CrowdES.from_pretrained()
    chosen = [recs["crowds_zara01"], recs["crowds_zara03"], recs["seq_eth"]]
    lines: list[str] = []
    out = fit_appearance_power(model, chosen, grid=(1.0, 3.0), seeds=(0,), max_duration_s=40.0, log=lines.append)
    fit = out["fit"]
    assert sum("start density" in ln for ln in lines) == 4  # zara01, zara03, ETH's two halves
    assert any(ln.startswith("seq_eth half 2") for ln in lines)
    scores = fit["starts_scores"]
    assert set(scores) == {"crowds_zara01", "seq_eth"} and scores["seq_eth"][0] == 2.0
    kept = {n for n, (a, b) in scores.items() if b < a}
    em = model.emitter
    layouts = {n: em.layout(em.walking_scene(r.scene)) for n, r in zip(("z1", "z3", "eth"), chosen, strict=True)}  # type: ignore[attr-defined]
    assert (layouts["z1"].start_density is not None) == ("crowds_zara01" in kept)
    assert (layouts["eth"].start_density is not None) == ("seq_eth" in kept)
    assert bool(out["seen_starts"]) == bool(kept) and len(em.config.seen_starts) == len(out["seen_starts"])
    if "crowds_zara01" in kept:
        want = fit_start_density([recs["crowds_zara01"], recs["crowds_zara03"]])
        np.testing.assert_allclose(layouts["z3"].start_density, want, atol=0.01)
    assert layouts["eth"].proposal_power == 1.0  # a lone camera's power is not fitted
    # a second fit starts from no densities (the rows are measured without the old ones)
    again = fit_appearance_power(model, chosen, grid=(1.0, 3.0), seeds=(0,), max_duration_s=40.0)
    assert again["fit"]["starts_scores"] == scores
