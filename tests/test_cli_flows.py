"""Issue 17 on the command line: self-describing tracks between ``generate`` / ``data export`` and
``evaluate`` / ``render``, the new ``evaluate`` flags, agent parameters as files. Each flow has its
bad-input twin (one ``crowdes: error:`` line naming the file or flag, exit 2).
"""

from __future__ import annotations

import json
import math
import shutil
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from crowdes import CrowdScenario, scenes
from crowdes._cli_io import check_gaps, count_gaps, fill_gaps, first_gap
from crowdes.cli import main
from crowdes.errors import DataFormatError
from crowdes.io import TrackMetadata, load_params, read_metadata, save_params, write_tracks
from crowdes.metrics import evaluate
from crowdes.scene import Scene

HEADER = "scene,agent_id,agent_type,frame,x,y"


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def _error(rc: int, err: str, *needles: str) -> str:
    assert rc == 2, err
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith("crowdes: warning: ")]
    assert len(lines) == 1 and lines[0].startswith("crowdes: error: "), err
    assert "Traceback" not in err
    for n in needles:
        assert n in lines[0], f"{n!r} not in {lines[0]!r}"
    return lines[0]


def _warnings(err: str) -> list[str]:
    return [ln for ln in err.splitlines() if ln.startswith("crowdes: warning: ")]


def _table(out: str) -> dict[str, float]:
    rows = {}
    for ln in out.splitlines():
        parts = ln.split()
        if len(parts) >= 3 and parts[-1] in ("lower", "higher"):
            rows[" ".join(parts[:-2])] = float(parts[-2])
    return rows


def _crowd(seed: int, n_agents: int = 6, frames: int = 60, fps: float = 5.0, x0: float = 10.0) -> CrowdScenario:
    rng = np.random.default_rng(seed)
    ids, fr, xs, ys = [], [], [], []
    for a in range(n_agents):
        start, n = int(rng.integers(0, frames // 3)), int(rng.integers(frames // 3, frames // 2))
        v = rng.uniform(0.8, 1.6) / fps
        f = np.arange(start, min(start + n, frames))
        ids.append(np.full(f.size, a))
        fr.append(f)
        xs.append(x0 + 3 * a + v * (f - start))
        ys.append(8.0 + 4 * a + 0.1 * v * (f - start))
    return CrowdScenario.from_arrays(agent_id=np.concatenate(ids), frame=np.concatenate(fr), x=np.concatenate(xs),
                                     y=np.concatenate(ys), fps=fps, scene="campus")


@pytest.fixture(scope="module")
def synth(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """World-metre generated tracks, pixel reference tracks + scene.json (both with metadata), plain copies."""
    d = tmp_path_factory.mktemp("flows")
    campus = scenes.load("campus")
    gen, ref = _crowd(1), _crowd(2)
    write_tracks(gen, d / "gen.csv", metadata=TrackMetadata(coords="world", fps=5, scene="campus",
                                                            source="crowdes generate"))
    write_tracks(ref.to_pixels(campus), d / "ref.csv",
                 metadata=TrackMetadata(coords="pixel", fps=5, scene="campus", source="crowdes data export"))
    campus.replace(length=60).to_json(d / "scene.json")
    shutil.copy(d / "gen.csv", d / "gen_plain.csv")
    shutil.copy(d / "ref.csv", d / "ref_plain.csv")
    write_tracks(ref, d / "ref_world.csv")
    write_tracks(gen.resample(25), d / "gen25.csv")
    keep = ~((gen.agent_id == 2) & (gen.frame >= gen.frame[gen.agent_id == 2][0] + 3)
             & (gen.frame < gen.frame[gen.agent_id == 2][0] + 6))
    gapped = CrowdScenario.from_arrays(agent_id=gen.agent_id[keep], frame=gen.frame[keep], x=gen.x[keep],
                                       y=gen.y[keep], fps=5)
    write_tracks(gapped, d / "gen_gap.csv")
    long = _crowd(1, frames=120)
    write_tracks(long, d / "gen_long.csv")
    Scene.from_json(d / "scene.json").replace(fps=25.0).to_json(d / "scene25.json")
    (d / "agents_bad.json").write_text('{"format": "crowdes-agents", "version": 1, "agents": [{"pace": -1}]}')
    return {"dir": d, **{p.stem: p for p in d.iterdir() if p.suffix == ".csv"},
            "scene": d / "scene.json", "scene25": d / "scene25.json", "agents_bad": d / "agents_bad.json"}


def _explicit(synth: dict[str, Path], **kw: Any) -> dict[str, float]:
    scene = Scene.from_json(synth["scene"])
    gen = CrowdScenario.from_csv(synth["gen"], fps=5, coords="world")
    ref = CrowdScenario.from_csv(synth["ref"], fps=5, coords="pixel")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return evaluate(gen, ref, scene=scene, **kw).to_dict()


# ------------------------------------------------------------------ evaluate: each file's own metadata
def test_evaluate_defaults_use_each_files_metadata(synth: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = _run(["evaluate", str(synth["gen"]), str(synth["ref"]), "--scene", str(synth["scene"])], capsys)
    assert rc == 0, err
    assert "no metadata" not in err
    got, want = _table(out), _explicit(synth)
    assert got["DTW"] == pytest.approx(want["dtw"], abs=1e-6)
    assert got["Div."] == pytest.approx(want["diversity"], abs=1e-6)
    assert got["Col. (%)"] == pytest.approx(want["collision"], abs=1e-6)
    assert got["DTW"] < 20  # the same frame: not the pixels-read-as-metres garbage


def test_plain_csvs_are_read_as_documented_with_one_warning_each(
        synth: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    d = synth["dir"]
    plain_g, plain_r = d / "plain_g.csv", d / "plain_r.csv"
    shutil.copy(synth["gen"], plain_g)
    shutil.copy(synth["ref"], plain_r)  # no sidecars
    rc, _out, err = _run(["evaluate", str(plain_g), str(plain_r), "--scene", str(synth["scene"])], capsys)
    assert rc == 0
    w = [x for x in _warnings(err) if "no metadata" in x]
    assert len(w) == 2 and "as image pixels" in w[0] and "--coords world" in w[0]
    # the documented default (pixel with a scene.json) reads the world-metre file as pixels: the warning says so
    rc, out2, err = _run(["evaluate", str(plain_r), str(plain_r), "--scene", str(synth["scene"])], capsys)
    assert rc == 0 and _table(out2)["DTW"] == 0.0


@pytest.mark.parametrize(("flag", "value", "needle"), [
    ("--coords", "pixel", "--coords pixel contradicts"),
    ("--coords", "world", "--coords world contradicts"),
    ("--generated-fps", "25", "--generated-fps 25 contradicts"),
    ("--fps", "2.5", "--fps 2.5 contradicts"),
])
def test_a_flag_contradicting_a_file_is_one_error_naming_it(
        synth: dict[str, Path], capsys: pytest.CaptureFixture[str], flag: str, value: str, needle: str) -> None:
    rc, _, err = _run(["evaluate", str(synth["gen"]), str(synth["ref"]), "--scene", str(synth["scene"]),
                       flag, value], capsys)
    line = _error(rc, err, needle, "metadata")
    assert "gen.csv" in line or "ref.csv" in line


def test_generated_at_another_rate_is_resampled(synth: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = _run(["evaluate", str(synth["gen25"]), str(synth["ref"]), "--scene", str(synth["scene"])], capsys)
    assert rc == 0, err
    assert _table(out)["DTW"] == pytest.approx(_explicit(synth)["dtw"], rel=0.05)


def test_scene_json_rate_must_match_the_reference(synth: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, err = _run(["evaluate", str(synth["gen"]), str(synth["ref"]), "--scene", str(synth["scene25"])], capsys)
    _error(rc, err, "ref.csv", "5 fps", "25 fps")


# ------------------------------------------------------------------ evaluate: --extent, --scene NAME, --length
def test_extent_instead_of_a_scene(synth: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = _run(["evaluate", str(synth["gen"]), str(synth["ref_world"]), "--extent", "0", "64", "0", "44.8"],
                        capsys)
    assert rc == 0, err
    gen = CrowdScenario.from_csv(synth["gen"], fps=5)
    ref = CrowdScenario.from_csv(synth["ref_world"], fps=5)
    want = evaluate(gen, ref, extent=(0, 64, 0, 44.8)).to_dict()
    got = _table(out)
    assert got["Dens."] == pytest.approx(want["density"], abs=1e-6)
    assert got["DTW"] == pytest.approx(want["dtw"], abs=1e-6)


def test_extent_refuses_pixel_files(synth: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, err = _run(["evaluate", str(synth["gen"]), str(synth["ref"]), "--extent", "0", "64", "0", "44.8"], capsys)
    _error(rc, err, "REFERENCE", "ref.csv", "image pixels", "--extent")


def test_builtin_scene_name(synth: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = _run(["evaluate", str(synth["gen"]), str(synth["ref"]), "--scene", "campus", "--length", "12"],
                        capsys)
    assert rc == 0, err
    assert _table(out)["DTW"] == pytest.approx(_explicit(synth)["dtw"], abs=1e-6)  # scene.json: 60 frames = 12 s


def test_length_in_seconds(synth: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = _run(["evaluate", str(synth["gen"]), str(synth["ref"]), "--scene", str(synth["scene"]),
                         "--length", "6"], capsys)
    assert rc == 0, err
    assert not _warnings(err)
    assert _table(out)["Dens."] == pytest.approx(_explicit(synth, length=30)["density"], abs=1e-6)


def test_a_generated_file_cut_to_the_reference_length_warns(
        synth: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, err = _run(["evaluate", str(synth["gen_long"]), str(synth["ref"]), "--scene", str(synth["scene"])], capsys)
    assert rc == 0
    w = [x for x in _warnings(err) if "cut to" in x]
    n = CrowdScenario.load(synth["gen_long"]).n_frames
    assert len(w) == 1 and "GENERATED" in w[0] and f"{n} frames ({n / 5:.1f} s) cut to 60 frames (12.0 s)" in w[0]
    rc, _, err = _run(["evaluate", str(synth["gen_long"]), str(synth["ref"]), "--scene", str(synth["scene"]),
                       "--length", "12"], capsys)
    assert rc == 0 and not [x for x in _warnings(err) if "cut to" in x]  # asked for: no warning


BAD_EVALUATE = [
    (["--extent", "0", "1", "0"], "expected 4 argument"),
    (["--extent", "1", "0", "0", "1"], "--extent must be"),
    (["--extent", "0", "1", "1", "1"], "--extent must be"),
    (["--extent", "0", "nan", "0", "1"], "--extent must be"),
    (["--extent", "0", "inf", "0", "1"], "--extent must be"),
    (["--extent", "0", "x", "0", "1"], "invalid float"),
    (["--length", "0"], "--length"),
    (["--length", "-3"], "--length"),
    (["--length", "nan"], "--length"),
    (["--length", "inf"], "--length"),
    (["--length", "abc"], "invalid float"),
    (["--length", "1e12"], "memory limit"),
    (["--fps", "0"], "--fps"),
    (["--fps", "-5"], "--fps"),
    (["--fps", "nan"], "--fps"),
    (["--generated-fps", "0"], "--generated-fps"),
    (["--generated-fps", "1e9"], "--generated-fps"),
    (["--coords", "metres"], "invalid choice"),
]


@pytest.mark.parametrize(("extra", "needle"), BAD_EVALUATE, ids=[" ".join(c[0]) for c in BAD_EVALUATE])
def test_bad_evaluate_flags(synth: dict[str, Path], capsys: pytest.CaptureFixture[str], extra: list[str],
                            needle: str) -> None:
    scene = [] if extra[0] == "--extent" else ["--scene", str(synth["scene"])]
    argv = ["evaluate", str(synth["gen"]), str(synth["ref"]), *scene, *extra]
    try:
        rc, _, err = _run(argv, capsys)
    except SystemExit as exc:  # argparse
        rc, err = int(exc.code or 0), capsys.readouterr().err
    _error(rc, err, needle)


@pytest.mark.parametrize("scene_arg", ["nope", "campus.png", "ZARA1", "", "scene"])
def test_unknown_scene_names(synth: dict[str, Path], capsys: pytest.CaptureFixture[str], scene_arg: str) -> None:
    rc, _, err = _run(["evaluate", str(synth["gen"]), str(synth["ref"]), "--scene", scene_arg], capsys)
    _error(rc, err, "not a scene.json file and not a built-in scene", "campus")


def test_scene_or_extent_is_required_and_exclusive(synth: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    for extra in ([], ["--scene", "campus", "--extent", "0", "1", "0", "1"]):
        with pytest.raises(SystemExit) as exc:
            main(["evaluate", str(synth["gen"]), str(synth["ref"]), *extra])
        assert exc.value.code == 2
        assert "--scene" in capsys.readouterr().err


def test_no_frame_rate_at_all(synth: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, err = _run(["evaluate", str(synth["gen_plain"]), str(synth["ref_plain"]), "--scene", "campus"], capsys)
    _error(rc, err, "REFERENCE", "ref_plain.csv", "no frame rate", "--fps")


# ------------------------------------------------------------------ gaps
def test_a_gap_is_an_error_naming_the_agent_and_frames(synth: dict[str, Path],
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    s = CrowdScenario.from_csv(synth["gen_gap"], fps=5)
    a, before, after = first_gap(s)  # type: ignore[misc]
    assert a == 2 and after - before == 4 and count_gaps(s) == (1, 3)
    rc, _, err = _run(["evaluate", str(synth["gen_gap"]), str(synth["ref"]), "--scene", str(synth["scene"])], capsys)
    _error(rc, err, "GENERATED", "gen_gap.csv", "agent 2", f"frames {before + 1}..{after - 1}", "--fill-gaps")
    rc, out, err = _run(["evaluate", str(synth["gen_gap"]), str(synth["ref"]), "--scene", str(synth["scene"]),
                         "--fill-gaps"], capsys)
    assert rc == 0, err
    assert _table(out)["DTW"] == pytest.approx(_explicit(synth)["dtw"], abs=1e-6)  # linear walk: filled exactly


def test_fill_gaps_interpolates_linearly_and_keeps_the_rest() -> None:
    s = CrowdScenario.from_arrays(agent_id=[0, 0, 0, 1, 1], frame=[0, 1, 5, 2, 3], x=[0.0, 1.0, 9.0, 5.0, 6.0],
                                  y=[0.0, 0.0, 4.0, 1.0, 1.0], agent_type=[1, 1, 1, 0, 0], fps=5)
    f = fill_gaps(s)
    assert f.frame.tolist() == [0, 1, 2, 3, 4, 5, 2, 3]
    assert f.x.tolist() == [0.0, 1.0, 3.0, 5.0, 7.0, 9.0, 5.0, 6.0]
    assert f.y.tolist() == [0.0, 0.0, 1.0, 2.0, 3.0, 4.0, 1.0, 1.0]
    assert f.agent_type.tolist() == [1] * 6 + [0] * 2 and first_gap(f) is None
    assert fill_gaps(f) is f and check_gaps(f, "x", fill=False) is f
    with pytest.raises(DataFormatError, match=r"x: agent 0 has no rows for frames 2\.\.4"):
        check_gaps(s, "x", fill=False)


# ------------------------------------------------------------------ data export writes metadata
def test_data_export_writes_metadata_and_the_same_columns(data_dir: Path, tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    gt = tmp_path / "gt.csv"
    rc, _, err = _run(["data", "export", "crowds_zara01", "--data-dir", str(data_dir), "--out", str(gt),
                       "--scene-out", str(tmp_path / "s.json"), "--fps", "5"], capsys)
    assert rc == 0, err
    assert gt.read_text().splitlines()[0] == HEADER
    meta = read_metadata(gt)
    assert meta is not None and (meta.coords, meta.fps, meta.scene, meta.source) == (
        "pixel", 5.0, "crowds_zara01", "crowdes data export")


@pytest.mark.parametrize("name", ["gt.txt", "gt.json", "gt", "gt.csv.bz2"])
def test_data_export_refuses_unknown_suffixes(data_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                              name: str) -> None:
    rc, _, err = _run(["data", "export", "crowds_zara01", "--data-dir", str(data_dir), "--out", str(tmp_path / name),
                       "--scene-out", str(tmp_path / "s.json")], capsys)
    _error(rc, err, "--out", name, ".csv")


# ------------------------------------------------------------------ the issue's flow, with the model
@pytest.fixture(scope="module")
def zara(data_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("zara")
    p = {"gt": d / "gt.csv", "scene": d / "scene.json", "map": d / "map.png", "crowd": d / "crowd.csv",
         "agents": d / "agents.json"}
    assert main(["data", "export", "crowds_zara01", "--data-dir", str(data_dir), "--fps", "5", "--out", str(p["gt"]),
                 "--scene-out", str(p["scene"]), "--map-out", str(p["map"])]) == 0
    assert main(["generate", "--scene", str(p["map"]), "--scene-json", str(p["scene"]), "--duration", "120",
                 "--fps", "5", "--seed", "0", "--out", str(p["crowd"]), "--params-out", str(p["agents"]),
                 "--quiet"]) == 0
    return p


def test_the_issue_flow_gives_the_right_numbers_with_no_flag(zara: dict[str, Path],
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    capsys.readouterr()
    rc, out, err = _run(["evaluate", str(zara["crowd"]), str(zara["gt"]), "--scene", str(zara["scene"]),
                         "--length", "120"], capsys)
    assert rc == 0, err
    assert not [w for w in _warnings(err) if "no metadata" in w]
    got = _table(out)
    scene = Scene.from_json(zara["scene"])
    gen = CrowdScenario.from_csv(zara["crowd"], fps=5, coords="world")
    ref = CrowdScenario.from_csv(zara["gt"], fps=5, coords="pixel")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        want = evaluate(gen, ref, scene=scene, length=600).to_dict()
    assert got["Col. (%)"] == pytest.approx(want["collision"], abs=1e-6) and got["Col. (%)"] < 50
    assert got["DTW"] == pytest.approx(want["dtw"], abs=1e-6) and got["DTW"] < 3
    assert got["Div."] == pytest.approx(want["diversity"], abs=1e-6) and got["Div."] > 0.05
    meta = read_metadata(zara["crowd"])
    assert meta is not None and (meta.coords, meta.fps, meta.source) == ("world", 5.0, "crowdes generate")
    assert zara["crowd"].read_text().splitlines()[0] == HEADER
    # its bad twin: the flag that would have made it garbage is refused, naming the file
    rc, _, err = _run(["evaluate", str(zara["crowd"]), str(zara["gt"]), "--scene", str(zara["scene"]),
                       "--coords", "pixel"], capsys)
    _error(rc, err, "crowd.csv", "--coords pixel contradicts")


def test_generate_params_out_then_agents_resimulates_those_agents(
        zara: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    agents = load_params(zara["agents"])
    assert agents and all(a.agent_id is not None for a in agents)
    edited = [a.model_copy(update={"pace": round(a.pace * 0.8, 6)}) for a in agents if a.start_time < 20][:8]
    save_params(edited, tmp_path / "edited.json")
    out = tmp_path / "again.csv"
    rc, _, err = _run(["generate", "--scene", str(zara["map"]), "--scene-json", str(zara["scene"]), "--duration", "30",
                       "--agents", str(tmp_path / "edited.json"), "--out", str(out), "--quiet"], capsys)
    assert rc == 0, err
    again = CrowdScenario.load(out)
    assert sorted(again.params) == sorted(a.agent_id for a in edited)  # exactly those agents, no emitter
    for a in edited:
        assert again.params[a.agent_id].pace == pytest.approx(a.pace)


@pytest.mark.parametrize(("extra", "needle"), [
    (["--agents", "{agents_bad}"], "agents_bad.json"),
    (["--agents", "{missing}"], "no such file"),
    (["--agents", "{dir}/a.txt"], "--agents"),
    (["--params-out", "{dir}/a.txt"], "--params-out"),
    (["--params-out", "{dir}/nowhere/a.json"], "does not exist"),
    (["--agents", "{agents_bad}", "--population", "3"], "not both"),
    (["--out", "{dir}/c.txt"], "--out"),
])
def test_generate_agent_file_flags_refused(synth: dict[str, Path], capsys: pytest.CaptureFixture[str],
                                           extra: list[str], needle: str) -> None:
    subs = {"agents_bad": synth["agents_bad"], "missing": synth["dir"] / "missing.json", "dir": synth["dir"]}
    argv = ["generate", "--duration", "5", "--out", str(synth["dir"] / "o.csv"), "--quiet",
            *[x.format(**subs) for x in extra]]
    rc, _, err = _run(argv, capsys)
    _error(rc, err, needle)


# ------------------------------------------------------------------ render reads the frame rate
def _gif_ms(path: Path) -> int:
    """Total play time of a GIF in ms (Pillow merges identical frames, adding their delays)."""
    from PIL import Image, ImageSequence

    with Image.open(path) as im:
        return sum(int(f.info["duration"]) for f in ImageSequence.Iterator(im))


def test_render_takes_the_frame_rate_from_the_file(synth: dict[str, Path], tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:

    gif = tmp_path / "a.gif"
    rc, _, err = _run(["render", str(synth["gen25"]), "--out", str(gif), "--max-frames", "5", "--quiet",
                       "--scale", "0.5"], capsys)
    assert rc == 0, err
    assert not _warnings(err)
    assert _gif_ms(gif) == 5 * 40  # 25 fps, not the old 5 fps default
    rc, _, err = _run(["render", str(synth["gen25"]), "--out", str(gif), "--fps", "5"], capsys)
    _error(rc, err, "gen25.csv", "--fps 5 contradicts", "25 fps")
    rc, _, err = _run(["render", str(synth["ref"]), "--out", str(gif), "--coords", "world"], capsys)
    _error(rc, err, "ref.csv", "--coords world contradicts")
    plain = tmp_path / "plain.csv"
    shutil.copy(synth["gen25"], plain)
    rc, _, err = _run(["render", str(plain), "--out", str(gif), "--max-frames", "3", "--quiet", "--fps", "25",
                       "--scale", "0.5"], capsys)
    assert rc == 0 and [w for w in _warnings(err) if "no metadata" in w and "world metres" in w]
    assert _gif_ms(gif) == 3 * 40


def test_metadata_sidecar_is_json_a_csv_reader_ignores(synth: dict[str, Path]) -> None:
    side = Path(str(synth["gen"]) + ".meta.json")
    doc = json.loads(side.read_text())
    assert doc["coords"] == "world" and doc["fps"] == 5 and math.isfinite(doc["fps"])
    assert synth["gen"].read_text().splitlines()[0] == HEADER
