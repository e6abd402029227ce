"""The power of M_A on the training cameras (``EmitterConfig.appearance_power*``, ``crowdes train appearance``)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from crowdes import CrowdES
from crowdes.cli import main
from crowdes.datasets import load
from crowdes.emitter import (
    Emitter,
    EmitterConfig,
    fit_opening_fraction,
    same_scene,
    scene_fingerprint,
)
from crowdes.errors import ValidationError
from crowdes.scenario import opening_shares
from crowdes.training import fit_appearance_power


@pytest.fixture(scope="module")
def shipped() -> CrowdES:
    return CrowdES.from_pretrained()


@pytest.fixture(scope="module")
def recs(data_dir: Path) -> dict[str, object]:
    names = ("crowds_zara01", "crowds_zara02", "crowds_zara03", "students001", "seq_eth", "seq_hotel")
    return {n: load(n, data_dir) for n in names}


def _sig(em: Emitter, rec: object) -> str:
    return em.layout(em.walking_scene(rec.scene)).fingerprint  # type: ignore[attr-defined]


def test_signatures_tell_cameras_apart(shipped: CrowdES, recs: dict[str, object]) -> None:
    """One camera's recordings match (zara02's mask differs from zara01's in 513 pixels: parked cars);
    other cameras, and the same mask at another scale, do not."""
    em = shipped.emitter
    sig = {n: _sig(em, r) for n, r in recs.items()}
    assert same_scene(sig["crowds_zara01"], sig["crowds_zara02"]) and same_scene(sig["crowds_zara01"],
                                                                               sig["crowds_zara03"])
    for a, b in (("crowds_zara01", "students001"), ("seq_eth", "seq_hotel"), ("seq_eth", "crowds_zara01")):
        assert not same_scene(sig[a], sig[b])
    lay = em.layout(recs["crowds_zara01"].scene)  # type: ignore[attr-defined]
    w, h = lay.extent_m
    assert not same_scene(sig["crowds_zara01"], scene_fingerprint(lay.scene_maps, (1.5 * w, 1.5 * h)))
    # a hostile or foreign string is no match, not an error
    for junk in ("", "abc", "1x2:zz", sig["crowds_zara01"][:-3], "nanxnan:" + "0" * 256):
        assert not same_scene(sig["crowds_zara01"], junk)


def test_the_power_applies_on_seen_cameras_only(shipped: CrowdES, recs: dict[str, object]) -> None:
    em = Emitter.from_pretrained(CrowdES.default_path() / "emitter")
    em.config = em.config.model_copy(update={"appearance_power_seen": None, "seen_scenes": (), "seen_starts": ()})
    zara = recs["crowds_zara02"].scene  # type: ignore[attr-defined]
    eth = recs["seq_eth"].scene  # type: ignore[attr-defined]
    before = em.layout(zara)
    assert before.proposal_power == 1.0
    np.testing.assert_allclose(before.proposal_map, before.appearance * (before.scene_maps[0] > 0))
    em.config = em.config.model_copy(update={"appearance_power_seen": 4.0,
                                             "seen_scenes": (_sig(em, recs["crowds_zara01"]),)})
    lay = em.layout(zara)
    assert lay is not before and lay.proposal_power == 4.0  # new settings: the cached layout is dropped
    np.testing.assert_allclose(lay.proposal_map, lay.appearance ** 4 * (lay.scene_maps[0] > 0))
    np.testing.assert_array_equal(lay.appearance, before.appearance)  # the denoiser's condition is untouched
    assert em.layout(eth).proposal_power == 1.0  # another camera: appearance_power
    em.config = em.config.model_copy(update={"appearance_power": 2.0})
    assert em.layout(eth).proposal_power == 2.0 and em.layout(zara).proposal_power == 4.0


def test_a_higher_power_moves_starts_to_where_people_appear(recs: dict[str, object]) -> None:
    """On ZARA (96 % of real starts within 1 m of the image border), the power pulls the generated
    starts there: the share near an opening rises by at least 0.2."""
    rec = recs["crowds_zara01"]
    shares = {}
    for p in (1.0, 8.0):
        model = CrowdES.from_pretrained()
        em = model.emitter
        em.config = em.config.model_copy(update={"opening_snap": 0.0, "appearance_power_seen": p,
                                                 "seen_scenes": (_sig(em, rec),), "seen_openings": (),
                                                 "seen_starts": ()})
        sc = model.rollout(rec.scene, 120.0, None, seed=3, fps=2.5).to_scenario()  # type: ignore[attr-defined]
        shares[p] = opening_shares(sc, rec.scene, radius_m=1.0).start  # type: ignore[attr-defined]
    assert shares[8.0] >= shares[1.0] + 0.2, shares


def test_a_camera_opening_target_moves_its_starts_and_ends_there(recs: dict[str, object]) -> None:
    """``seen_openings`` on a camera: its scenes aim at those shares (as ``opening_fraction``), others do not."""
    rec, other = recs["crowds_zara01"], recs["seq_hotel"]
    model = CrowdES.from_pretrained()
    em = model.emitter
    em.config = em.config.model_copy(update={"opening_snap": 0.0, "appearance_power_seen": None, "seen_openings": (),
                                             "seen_starts": ()})
    before = opening_shares(model.rollout(rec.scene, 120.0, None, seed=1, fps=2.5).to_scenario(),  # type: ignore[attr-defined]
                            rec.scene, radius_m=1.0)  # type: ignore[attr-defined]
    em.config = em.config.model_copy(update={"seen_openings": ((_sig(em, rec), 0.97, 0.97),)})
    assert em.layout(rec.scene).opening_target == (0.97, 0.97)  # type: ignore[attr-defined]
    assert em.layout(other.scene).opening_target is None  # type: ignore[attr-defined]
    after = opening_shares(model.rollout(rec.scene, 120.0, None, seed=1, fps=2.5).to_scenario(),  # type: ignore[attr-defined]
                           rec.scene, radius_m=1.0)  # type: ignore[attr-defined]
    assert before.start < 0.9 and after.start >= 0.9 and after.end >= before.end + 0.1, (before, after)
    with pytest.raises(ValueError, match="shares must be in"):
        EmitterConfig(seen_openings=(("x", 1.5, 0.2),))


def test_fit_scores_shared_cameras_and_keeps_the_best(recs: dict[str, object]) -> None:
    model = CrowdES.from_pretrained()
    chosen = [recs["crowds_zara01"], recs["crowds_zara03"], recs["seq_eth"]]
    lines: list[str] = []
    out = fit_appearance_power(model, chosen, grid=(1.0, 4.0), seeds=(0,), max_duration_s=40.0, log=lines.append)
    fit = out["fit"]
    assert fit["recordings"] == ["crowds_zara01", "crowds_zara03"]  # ETH's camera has no sibling
    # relative to the first power; then the openings rows, the density rows (ETH's: its two halves in time)
    assert len(lines) == 8 and fit["scores"][0] == 2.0
    assert lines[2].startswith("crowds_zara01") and "opening shares 0.9" in lines[2]  # zara03's (leave one out)
    without, with_op = fit["openings_scores"]["crowds_zara01"]  # one camera
    if with_op < without:  # kept: the camera's shares over both recordings
        ((_sig_kept, fs, fe),) = out["seen_openings"]
        assert (fs, fe) == pytest.approx(fit_opening_fraction([recs["crowds_zara01"], recs["crowds_zara03"]]))
    else:
        assert out["seen_openings"] == []
    assert [list(o) for o in model.emitter.config.seen_openings] == out["seen_openings"]
    assert out["power_seen"] == fit["grid"][int(np.argmin(fit["scores"]))]
    assert len(out["seen_scenes"]) == 1  # the camera seen twice; ETH's, seen once, keeps the power 1
    cfg = model.emitter.config
    assert cfg.appearance_power_seen == out["power_seen"] and list(cfg.seen_scenes) == out["seen_scenes"]
    assert cfg.appearance_power == 1.0  # unseen maps keep M_A as it is
    # nothing to score: the first power, no rollout
    lone = fit_appearance_power(CrowdES.from_pretrained(), [recs["seq_eth"]], grid=(2.0, 4.0), seeds=(0,))
    assert lone["power_seen"] == 2.0 and lone["fit"]["recordings"] == [] and lone["seen_scenes"] == []
    assert lone["fit"]["scores"] == []  # nothing scored


@pytest.mark.parametrize(("kw", "match"), [
    ({"grid": ()}, "grid must hold powers"),
    ({"grid": (1.0, 0.1)}, "grid must hold powers"),
    ({"grid": ("a",)}, "grid must be numbers"),
    ({"seeds": ()}, "no seeds"),
    ({"max_duration_s": 0.0}, "max_duration_s must be a positive number of seconds"),
    ({"max_duration_s": float("nan")}, "max_duration_s"),
    ({"eval_fps": -1.0}, "eval_fps must be a positive number of frames per second"),
])
def test_fit_rejects_bad_settings(shipped: CrowdES, recs: dict[str, object], kw: dict[str, object],
                                  match: str) -> None:
    with pytest.raises(ValidationError, match=match):
        fit_appearance_power(shipped, [recs["seq_eth"]], **kw)  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="no recordings"):
        fit_appearance_power(shipped, [])


def test_config_bounds_and_old_checkpoints() -> None:
    for bad in ({"appearance_power": 0.0}, {"appearance_power_seen": 100.0}, {"seen_scenes": "abc"}):
        with pytest.raises(ValueError):
            EmitterConfig(**bad)  # type: ignore[arg-type]
    cfg = EmitterConfig()
    assert (cfg.appearance_power, cfg.appearance_power_seen, cfg.seen_scenes) == (1.0, None, ())


def test_cli_fits_and_stores_without_touching_the_weights(data_dir: Path, tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    d = tmp_path / "model"
    shutil.copytree(CrowdES.default_path(), d)
    before = Emitter.from_pretrained(d / "emitter")
    rc = main(["train", "appearance", "--model", str(d), "--recordings", "crowds_zara01,crowds_zara03",
               "--data-dir", str(data_dir), "--seeds", "1", "--max-duration", "30", "--quiet", "--threads", "1"])
    assert rc == 0
    assert "M_A power of" in capsys.readouterr().out
    cfg = json.loads((d / "emitter" / "config.json").read_text())
    fit = cfg["training"]["appearance_fit"]
    assert fit["recordings"] == ["crowds_zara01", "crowds_zara03"] and fit["max_duration_s"] == 30.0
    assert cfg["emitter"]["appearance_power_seen"] in fit["grid"] and len(cfg["emitter"]["seen_scenes"]) == 1
    after = Emitter.from_pretrained(d / "emitter")
    for a, b in zip(before.denoiser.state_dict().values(), after.denoiser.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    # one recording: no camera seen twice, said so; the power is the grid's first and applies nowhere
    assert main(["train", "appearance", "--model", str(d), "--recordings", "seq_eth", "--data-dir", str(data_dir),
                 "--quiet"]) == 0
    assert "no camera with two or more training recordings" in capsys.readouterr().out
    assert Emitter.from_pretrained(d / "emitter").config.seen_scenes == ()
    with pytest.raises(SystemExit):
        main(["train", "appearance"])  # --model is required


def test_the_shipped_power_is_the_fit_of_the_training_command(shipped: CrowdES, recs: dict[str, object]) -> None:
    """``crowdes train all`` (docs/model_card.md, 0.10.0) fitted the shipped power on its 8 recordings: the
    ZARA and UCY-campus cameras (three recordings each) are seen, ETH and HOTEL (one each) are not."""
    em = shipped.emitter
    fit = em.training_info["appearance_fit"]
    assert em.config.appearance_power_seen == fit["grid"][int(np.argmin(fit["scores"]))]
    assert em.config.appearance_power == 1.0 and len(fit["recordings"]) == 6
    power = {n: em.layout(em.walking_scene(r.scene)).proposal_power for n, r in recs.items()}  # type: ignore[attr-defined]
    assert power["crowds_zara02"] == power["students001"] == em.config.appearance_power_seen
    assert power["seq_eth"] == power["seq_hotel"] == 1.0
    # the cameras whose own opening shares scored better keep them (the fit's per-camera rows say which)
    kept = {n for n, (a, b) in fit["openings_scores"].items() if b < a}
    target = {n: em.layout(em.walking_scene(r.scene)).opening_target for n, r in recs.items()}  # type: ignore[attr-defined]
    assert (target["crowds_zara02"] is not None) == ("crowds_zara01" in kept)
    assert target["seq_eth"] is None and target["seq_hotel"] is None
    # 0.11.0: the cameras whose own start density scored lower keep it (ETH and HOTEL by their halves)
    dense = {n for n, (a, b) in fit["starts_scores"].items() if b < a}
    has = {n: em.layout(em.walking_scene(r.scene)).start_density is not None for n, r in recs.items()}  # type: ignore[attr-defined]
    assert has["crowds_zara02"] == has["crowds_zara03"] == ("crowds_zara01" in dense)
    assert has["seq_eth"] == ("seq_eth" in dense) and has["seq_hotel"] == ("seq_hotel" in dense)
    assert has["students001"] == ("students001" in dense)
    assert set(fit["starts_scores"]) == {"crowds_zara01", "students001", "seq_eth", "seq_hotel"}


def test_a_moved_end_keeps_the_trips_direction() -> None:
    """On a seen camera (``_ray_exit``): the end goes on along start -> end to the opening it meets first,
    the start back along it; a trip that meets no allowed opening keeps the nearest-opening choice."""
    from crowdes.emitter._openings import _ray_exit
    from crowdes.scene import Openings

    # a 10 m square: left edge x = 0 (y 2..8), right edge x = 10 (y 0..10), bottom y = 0 (x 0..10)
    seg = np.array([[[0.0, 2.0], [0.0, 8.0]], [[10.0, 0.0], [10.0, 10.0]], [[0.0, 0.0], [10.0, 0.0]]])
    op = Openings(segments=seg, widths=np.array([6.0, 10.0, 10.0]), sides=("left", "right", "bottom"),
                  inward=np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0]]))
    s = np.array([[1.0, 5.0], [2.0, 5.0], [5.0, 5.0]])
    e = np.array([[5.0, 6.0], [4.0, 5.0], [5.0, 5.0]])  # the last trip has no direction
    allowed = np.ones((3, 3), dtype=bool)
    k, q = _ray_exit(op, s, e, allowed, np.full(3, 2), np.full((3, 2), -1.0))
    assert k.tolist() == [1, 1, 2]
    np.testing.assert_allclose(q[:2], [[10.0, 7.25], [10.0, 5.0]])
    np.testing.assert_allclose(q[2], [-1.0, -1.0])  # the fallback's point
    back, qb = _ray_exit(op, e, s, allowed, np.full(3, 2), np.full((3, 2), -1.0))  # a start: backwards
    assert back[:2].tolist() == [0, 0]
    np.testing.assert_allclose(qb[1], [0.0, 5.0])
    only_bottom = np.array([[False, False, True]] * 3)
    assert _ray_exit(op, s, e, only_bottom, np.full(3, 2), np.zeros((3, 2)))[0].tolist() == [2, 2, 2]
