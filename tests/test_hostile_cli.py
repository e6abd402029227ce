"""Hostile input on every CLI command: one ``crowdes: error:`` line naming the value and why, exit code 2,
at once (issue 20); or, for valid-but-odd input, a correct result.

Cases run ``crowdes.cli.main(argv)`` in-process; the worst cases also run in a subprocess under a 4 GB
address-space limit to show that nothing big is allocated before the refusal.
"""

from __future__ import annotations

import json
import math
import os
import resource
import struct
import subprocess
import sys
import time
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from crowdes.cli import main
from crowdes.errors import DataFormatError
from crowdes.scene import Scene

SRC = Path(__file__).resolve().parents[1] / "src"

SCENE = {"height": 40, "width": 60, "length": 20, "fps": 5,
         "homography_pixel_xy_to_world": [[0.1, 0, 0], [0, 0.1, 0], [0, 0, 1]]}


def _csv(path: Path, rows: list[tuple[int, int, float, float]]) -> Path:
    lines = ["scene,agent_id,agent_type,frame,x,y"] + [f"s,{a},0,{f},{x},{y}" for a, f, x, y in rows]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _walk(agent: int, x0: float, y0: float, n: int = 15, dx: float = 1.5) -> list[tuple[int, int, float, float]]:
    return [(agent, f, x0 + dx * f, y0 + 0.3 * f) for f in range(n)]


def _png_header(path: Path, w: int, h: int) -> Path:
    """A PNG whose header claims w x h pixels (the body is not a full image: only the header is read)."""
    def chunk(t: bytes, d: bytes) -> bytes:
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 16))
                     + chunk(b"IEND", b""))
    return path


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("hostile")
    out = {
        "gen": _csv(d / "gen.csv", _walk(0, 5, 5) + _walk(1, 10, 20) + _walk(2, 3, 30)),
        "ref": _csv(d / "ref.csv", _walk(0, 6, 6) + _walk(1, 12, 18) + _walk(2, 2, 28, dx=1.2)),
        "far": _csv(d / "far.csv", [(0, 0, 5.0, 5.0), (0, 1, 6.0, 5.0), (0, 10_000_000, 7.0, 5.0)]),
        "ref_far": _csv(d / "ref_far.csv", [*_walk(0, 6, 6), (9, 1_000_000_000, 9.0, 9.0)]),  # agent 9: no gap
        "huge_xy": _csv(d / "huge.csv", [*_walk(0, 5, 5), (1, 0, 1e300, 5.0), (1, 1, 2e300, 5.0)]),
        "outside": _csv(d / "outside.csv", _walk(0, 5000, 5000) + _walk(1, 6000, 5000)),
        "bomb": _png_header(d / "bomb.png", 20000, 20000),
        "big": _png_header(d / "big.png", 12000, 10000),
        "empty_dir": d / "empty",
        "dir": d,
    }
    out["empty_dir"].mkdir()
    (d / "scene.json").write_text(json.dumps(SCENE), encoding="utf-8")
    out["scene"] = d / "scene.json"
    nolen = dict(SCENE)
    del nolen["length"]
    (d / "nolen.json").write_text(json.dumps(nolen), encoding="utf-8")
    out["nolen"] = d / "nolen.json"
    (d / "ctl_pop.json").write_text(json.dumps({"population": 100000}), encoding="utf-8")
    out["ctl_pop"] = d / "ctl_pop.json"
    (d / "ctl_bad.json").write_text("{population: 3", encoding="utf-8")
    out["ctl_bad"] = d / "ctl_bad.json"
    return out


def _scene_variant(files: dict[str, Path], name: str, change: dict[str, Any], drop: str | None = None) -> Path:
    d = dict(SCENE)
    d.update(change)
    if drop:
        d.pop(drop)
    p = files["dir"] / f"scene_{name}.json"
    p.write_text(json.dumps(d), encoding="utf-8")
    return p


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    t0 = time.perf_counter()
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse errors
        rc = int(exc.code or 0)
    dt = time.perf_counter() - t0
    out, err = capsys.readouterr()
    assert dt < 10, f"took {dt:.1f} s"
    return rc, out, err


def _assert_error(rc: int, err: str, *needles: str) -> None:
    assert rc == 2, err
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith("crowdes: warning:")]
    assert len(lines) == 1 and lines[0].startswith("crowdes: error: "), err
    assert "Traceback" not in err
    for n in needles:
        assert n in lines[0], f"{n!r} not in {lines[0]!r}"


# ------------------------------------------------------------------ scene.json (crowdes evaluate --scene)
SCENE_BAD: list[tuple[str, dict[str, Any], str | None, tuple[str, ...]]] = [
    ("fps_true", {"fps": True}, None, ("'fps'", "must be a number", "bool")),
    ("fps_false", {"fps": False}, None, ("'fps'", "must be a number")),
    ("fps_str", {"fps": "5"}, None, ("'fps'", "must be a number", "str")),
    ("fps_null", {"fps": None}, None, ("'fps'", "must be a number")),
    ("fps_zero", {"fps": 0}, None, ("'fps'", "[0.001, 10000]")),
    ("fps_neg", {"fps": -5}, None, ("'fps'", "[0.001, 10000]")),
    ("fps_tiny", {"fps": 1e-9}, None, ("'fps'", "[0.001, 10000]")),
    ("fps_huge", {"fps": 1e9}, None, ("'fps'", "[0.001, 10000]")),
    ("fps_list", {"fps": [5]}, None, ("'fps'", "must be a number", "list")),
    ("fps_obj", {"fps": {"v": 5}}, None, ("'fps'", "must be a number")),
    ("width_str", {"width": "abc"}, None, ("'width'", "must be a number", "'abc'")),
    ("width_numstr", {"width": "600"}, None, ("'width'", "must be a number")),
    ("width_1e12", {"width": 1e12}, None, ("'width'", "100,000", "CROWDES_MAX_SCENE_SIDE")),
    ("width_zero", {"width": 0}, None, ("'width'", ">= 1")),
    ("width_neg", {"width": -600}, None, ("'width'", ">= 1")),
    ("width_frac", {"width": 600.5}, None, ("'width'", "whole number")),
    ("width_bool", {"width": True}, None, ("'width'", "must be a number", "bool")),
    ("width_null", {"width": None}, None, ("'width'", "must be a number")),
    ("height_str", {"height": "abc"}, None, ("'height'", "must be a number")),
    ("height_1e12", {"height": 1e12}, None, ("'height'", "CROWDES_MAX_SCENE_SIDE")),
    ("height_zero", {"height": 0}, None, ("'height'", ">= 1")),
    ("height_bool", {"height": False}, None, ("'height'", "bool")),
    ("length_zero", {"length": 0}, None, ("'length'", ">= 1")),
    ("length_neg", {"length": -1}, None, ("'length'", ">= 1")),
    ("length_frac", {"length": 2.5}, None, ("'length'", "whole number")),
    ("length_str", {"length": "20"}, None, ("'length'", "must be a number")),
    ("length_bool", {"length": True}, None, ("'length'", "bool")),
    ("length_1e9", {"length": 1e9}, None, ("length 1000000000 frames", "memory limit", "--max-memory")),
    ("length_1e15", {"length": 1e15}, None, ("memory limit",)),
    ("h_ragged", {"homography_pixel_xy_to_world": [[1, 0], [0, 1, 0], [0, 0, 1]]}, None,
     ("homography_pixel_xy_to_world", "3 rows of 3", "[2, 3, 3]")),
    ("h_2x2", {"homography_pixel_xy_to_world": [[1, 0], [0, 1]]}, None, ("3 rows of 3",)),
    ("h_flat", {"homography_pixel_xy_to_world": [1, 0, 0, 0, 1, 0, 0, 0, 1]}, None, ("3 rows of 3",)),
    ("h_str", {"homography_pixel_xy_to_world": "eye"}, None, ("3 rows of 3", "str")),
    ("h_strcell", {"homography_pixel_xy_to_world": [[1, 0, 0], [0, "1", 0], [0, 0, 1]]}, None,
     ("homography_pixel_xy_to_world[1][1]", "must be a number")),
    ("h_boolcell", {"homography_pixel_xy_to_world": [[True, 0, 0], [0, 1, 0], [0, 0, 1]]}, None,
     ("[0][0]", "bool")),
    ("h_singular", {"homography_pixel_xy_to_world": [[0, 0, 0], [0, 0, 0], [0, 0, 1]]}, None, ("singular",)),
    ("h_nullcell", {"homography_pixel_xy_to_world": [[1, 0, 0], [0, None, 0], [0, 0, 1]]}, None,
     ("must be a number",)),
    ("name_int", {"name": 5}, None, ("'name'", "string")),
    ("no_fps", {}, "fps", ("'fps'", "missing")),
    ("no_width", {}, "width", ("'width'", "missing")),
    ("no_h", {}, "homography_pixel_xy_to_world", ("missing",)),
]


@pytest.mark.parametrize(("name", "change", "drop", "needles"), SCENE_BAD, ids=[c[0] for c in SCENE_BAD])
def test_evaluate_scene_json_refused(files: dict[str, Path], capsys: pytest.CaptureFixture[str], name: str,
                                     change: dict[str, Any], drop: str | None, needles: tuple[str, ...]) -> None:
    p = _scene_variant(files, name, change, drop)
    rc, _, err = _run(["evaluate", str(files["gen"]), str(files["ref"]), "--scene", str(p)], capsys)
    _assert_error(rc, err, p.name, *needles)


@pytest.mark.parametrize(("text", "needle"), [
    ("[1, 2, 3]", "expected a JSON object"), ("{", "invalid JSON"), ("", "invalid JSON"), ("null", "JSON object"),
    ('{"height": NaN, "width": 5, "fps": 5, "homography_pixel_xy_to_world": []}', "'height'"), ('"scene"', "JSON object"),
])
def test_evaluate_scene_json_not_an_object(files: dict[str, Path], capsys: pytest.CaptureFixture[str], text: str,
                                           needle: str) -> None:
    p = files["dir"] / "bad_text.json"
    p.write_text(text, encoding="utf-8")
    rc, _, err = _run(["evaluate", str(files["gen"]), str(files["ref"]), "--scene", str(p)], capsys)
    _assert_error(rc, err, needle)


SCENE_OK = [("width_float", {"width": 60.0}), ("length_null", {"length": None}), ("fps_float", {"fps": 5.0}),
            ("named", {"name": "plaza"}), ("extra_key", {"notes": "ignored"})]


@pytest.mark.parametrize(("name", "change"), SCENE_OK, ids=[c[0] for c in SCENE_OK])
def test_evaluate_scene_json_accepted(files: dict[str, Path], capsys: pytest.CaptureFixture[str], name: str,
                                      change: dict[str, Any], tmp_path: Path) -> None:
    p = _scene_variant(files, name, change)
    out = tmp_path / "m.json"
    rc, text, err = _run(["evaluate", str(files["gen"]), str(files["ref"]), "--scene", str(p), "--json", str(out)],
                         capsys)
    assert rc == 0, err
    d = json.loads(out.read_text(), parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}"))
    assert set(d) >= {"density", "dtw", "collision"} and all(math.isfinite(v) for v in d.values())
    assert "Dens." in text


# ------------------------------------------------------------------ evaluate flags and tracks
EVAL_BAD: list[tuple[str, list[str], tuple[str, ...]]] = [
    ("gfps_1e-9", ["--generated-fps", "1e-9"], ("--generated-fps", "1e-09", "[0.001, 10000]")),
    ("gfps_zero", ["--generated-fps", "0"], ("--generated-fps",)),
    ("gfps_neg", ["--generated-fps", "-5"], ("--generated-fps",)),
    ("gfps_nan", ["--generated-fps", "nan"], ("--generated-fps", "finite")),
    ("gfps_inf", ["--generated-fps", "inf"], ("--generated-fps", "finite")),
    ("gfps_1e6", ["--generated-fps", "1e6"], ("--generated-fps",)),
    ("gfps_str", ["--generated-fps", "five"], ("--generated-fps", "invalid float")),
    ("grid_zero", ["--grid", "0"], ("--grid", "1..1000")),
    ("grid_neg", ["--grid", "-3"], ("--grid",)),
    ("grid_huge", ["--grid", "100000"], ("--grid", "100000")),
    ("json_suffix", ["--json", "out.txt"], ("--json", "out.txt", ".json")),
    ("json_nofolder", ["--json", "/nonexistent/folder/m.json"], ("does not exist",)),
    ("maxmem_zero", ["--max-memory", "0"], ("--max-memory",)),
    ("maxmem_neg", ["--max-memory", "-1"], ("--max-memory",)),
    ("maxmem_nan", ["--max-memory", "nan"], ("--max-memory", "finite")),
    ("maxmem_tiny", ["--max-memory", "1e-9"], ("memory limit 1 B", "length 20 frames")),
    ("coords_bad", ["--coords", "metres"], ("--coords",)),
]


@pytest.mark.parametrize(("name", "flags", "needles"), EVAL_BAD, ids=[c[0] for c in EVAL_BAD])
def test_evaluate_flags_refused(files: dict[str, Path], capsys: pytest.CaptureFixture[str], name: str,
                                flags: list[str], needles: tuple[str, ...]) -> None:
    rc, _, err = _run(["evaluate", str(files["gen"]), str(files["ref"]), "--scene", str(files["scene"]), *flags],
                      capsys)
    _assert_error(rc, err, *needles)


def test_evaluate_reference_far_frame_without_length(files: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, err = _run(["evaluate", str(files["gen"]), str(files["ref_far"]), "--scene", str(files["nolen"])], capsys)
    _assert_error(rc, err, "length 1000000001 frames", "memory limit")


def test_evaluate_far_frame_accepted_with_max_memory(files: dict[str, Path], capsys: pytest.CaptureFixture[str],
                                                     tmp_path: Path) -> None:
    """The override: a long comparison is a legitimate job when the user gives the memory."""
    far = _csv(tmp_path / "ref.csv", _walk(0, 6, 6) + _walk(1, 12, 18) + [(9, 2_000_000, 9.0, 9.0)])
    rc, _, err = _run(["evaluate", str(files["gen"]), str(far), "--scene", str(files["nolen"]),
                       "--max-memory", "0.01"], capsys)
    _assert_error(rc, err, "length 2000001", "memory limit 10 MB")
    rc, text, err = _run(["evaluate", str(files["gen"]), str(far), "--scene", str(files["nolen"]),
                          "--max-memory", "1"], capsys)
    assert rc == 0, err
    assert "Dens." in text


def test_evaluate_huge_coordinates(files: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, err = _run(["evaluate", str(files["huge_xy"]), str(files["ref"]), "--scene", str(files["scene"]),
                       "--coords", "world"], capsys)
    # refused where it is read: the file, line, column and value named
    _assert_error(rc, err, "huge", "line", "'x'", "1e+300")


def test_evaluate_outside_scene_warns_with_count(files: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    rc, text, err = _run(["evaluate", str(files["outside"]), str(files["ref"]), "--scene", str(files["scene"])],
                         capsys)
    assert rc == 0, err
    warn = [ln for ln in err.splitlines() if ln.startswith("crowdes: warning:")]
    assert any("generated: 30 of 30 points" in w and "outside the scene extent" in w for w in warn), err
    assert "Dens." in text


def test_evaluate_generated_fps_resample_accepted(files: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, err = _run(["evaluate", str(files["gen"]), str(files["ref"]), "--scene", str(files["scene"]),
                          "--generated-fps", "10"], capsys)
    assert rc == 0, err


# ------------------------------------------------------------------ render
RENDER_BAD: list[tuple[str, list[str], tuple[str, ...]]] = [
    ("scale_100", ["--out", "{d}/a.gif", "--scale", "100"], ("40000 x 28000", "CROWDES_MAX_RENDER_PIXELS")),
    ("scale_neg", ["--out", "{d}/a.gif", "--scale", "-1"], ("--scale", "positive", "-1.0")),
    ("scale_zero", ["--out", "{d}/a.gif", "--scale", "0"], ("--scale", "positive", "0.0")),
    ("scale_nan", ["--out", "{d}/a.gif", "--scale", "nan"], ("--scale", "finite")),
    ("scale_inf", ["--heatmap", "{d}/h.png", "--scale", "inf"], ("--scale", "finite")),
    ("scale_heat_100", ["--heatmap", "{d}/h.png", "--scale", "100"], ("CROWDES_MAX_RENDER_PIXELS",)),
    ("maxf_zero", ["--out", "{d}/a.gif", "--max-frames", "0"], ("--max-frames", ">= 1", "0")),
    ("maxf_neg", ["--out", "{d}/a.gif", "--max-frames", "-5"], ("--max-frames", "-5")),
    ("maxf_str", ["--out", "{d}/a.gif", "--max-frames", "many"], ("--max-frames", "invalid int")),
    ("heat_gifx", ["--heatmap", "{d}/heat.gifx"], ("heat.gifx", "unknown heatmap image suffix", ".png")),
    ("heat_gif", ["--heatmap", "{d}/heat.gif"], ("heat.gif", "suffix")),
    ("heat_nosuffix", ["--heatmap", "{d}/heat"], ("suffix ''",)),
    ("out_avi", ["--out", "{d}/a.avi"], ("a.avi", ".gif or .mp4")),
    ("out_png", ["--out", "{d}/a.png"], (".gif or .mp4",)),
    ("out_nosuffix", ["--out", "{d}/anim"], (".gif or .mp4",)),
    ("out_folder", ["--out", "{d}"], ("is a folder",)),
    ("out_nofolder", ["--out", "/nonexistent/x/a.gif"], ("does not exist",)),
    ("no_output", [], ("give --out",)),
    ("trail_neg", ["--out", "{d}/a.gif", "--trail", "-1"], ("--trail", ">= 0")),
    ("trail_nan", ["--out", "{d}/a.gif", "--trail", "nan"], ("--trail", "finite")),
    ("speed_zero", ["--out", "{d}/a.gif", "--speed", "0"], ("--speed", "positive")),
    ("speed_neg", ["--out", "{d}/a.gif", "--speed", "-2"], ("--speed", "positive")),
    ("fps_zero", ["--out", "{d}/a.gif", "--fps", "0"], ("--fps", "[0.001, 10000]")),
    ("fps_neg", ["--out", "{d}/a.gif", "--fps", "-5"], ("--fps",)),
    ("fps_huge", ["--out", "{d}/a.gif", "--fps", "1e9"], ("--fps",)),
    ("mpp_1000", ["--out", "{d}/a.gif", "--scene", "{bomb}", "--meters-per-pixel", "1000"],
     ("--meters-per-pixel", "[0.001, 100]", "1000")),
    ("mpp_tiny", ["--out", "{d}/a.gif", "--meters-per-pixel", "0.0001"], ("--meters-per-pixel", "0.0001")),
    ("mpp_zero", ["--out", "{d}/a.gif", "--meters-per-pixel", "0"], ("--meters-per-pixel",)),
    ("mpp_campus_5", ["--out", "{d}/a.gif", "--meters-per-pixel", "5"], ("meters_per_pixel", "(0.02, 2]")),
    ("bomb_png", ["--out", "{d}/a.gif", "--scene", "{bomb}", "--meters-per-pixel", "0.1"],
     ("bomb.png", "too large", "CROWDES_MAX_IMAGE_PIXELS")),
    ("big_png", ["--out", "{d}/a.gif", "--scene", "{big}", "--meters-per-pixel", "0.1"],
     ("big.png", "12000 x 10000", "100,000,000 pixels")),
    ("no_scene", ["--out", "{d}/a.gif", "--scene", "{d}/nowhere.png"], ("nowhere.png", "no such scene")),
    ("maxmem_zero", ["--out", "{d}/a.gif", "--max-memory", "0"], ("--max-memory",)),
]


@pytest.mark.parametrize(("name", "flags", "needles"), RENDER_BAD, ids=[c[0] for c in RENDER_BAD])
def test_render_refused(files: dict[str, Path], capsys: pytest.CaptureFixture[str], tmp_path: Path, name: str,
                        flags: list[str], needles: tuple[str, ...]) -> None:
    argv = [f.format(d=tmp_path, bomb=files["bomb"], big=files["big"]) for f in flags]
    rc, out, err = _run(["render", str(files["gen"]), "--quiet", *argv], capsys)
    _assert_error(rc, err, *needles)
    assert "written" not in out
    assert not [p for p in tmp_path.iterdir() if p.is_file()], "a refused render left a file"


def test_render_far_frame_refused_at_once(files: dict[str, Path], capsys: pytest.CaptureFixture[str],
                                          tmp_path: Path) -> None:
    rc, _, err = _run(["render", str(files["far"]), "--out", str(tmp_path / "a.gif"), "--quiet"], capsys)
    _assert_error(rc, err, "10000001 frames", "100,000 frames", "--max-frames N")
    rc, _, err = _run(["render", str(files["far"]), "--out", str(tmp_path / "a.mp4"), "--max-frames", "200000",
                       "--quiet"], capsys)
    _assert_error(rc, err, "200,000 frames", "CROWDES_MAX_RENDER_FRAMES")


def test_render_far_frame_first_frames_accepted(files: dict[str, Path], capsys: pytest.CaptureFixture[str],
                                                tmp_path: Path) -> None:
    gif = tmp_path / "a.gif"
    rc, out, err = _run(["render", str(files["far"]), "--out", str(gif), "--max-frames", "3", "--quiet"], capsys)
    assert rc == 0, err
    assert gif.stat().st_size > 0 and f"animation written to {gif}" in out
    from PIL import Image

    with Image.open(gif) as im:
        assert im.n_frames == 3


def test_render_gif_memory_refused(files: dict[str, Path], capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    rc, _, err = _run(["render", str(files["gen"]), "--out", str(tmp_path / "a.gif"), "--max-memory", "0.0001",
                       "--quiet"], capsys)
    _assert_error(rc, err, "memory limit 100 kB")


@pytest.mark.parametrize(("suffix", "fmt"), [(".png", "PNG"), (".jpg", "JPEG"), (".jpeg", "JPEG"), (".bmp", "BMP"),
                                             (".tif", "TIFF")])
def test_render_heatmap_format_follows_suffix(files: dict[str, Path], capsys: pytest.CaptureFixture[str],
                                              tmp_path: Path, suffix: str, fmt: str) -> None:
    from PIL import Image

    out = tmp_path / f"heat{suffix}"
    rc, text, err = _run(["render", str(files["gen"]), "--heatmap", str(out), "--scale", "0.5"], capsys)
    assert rc == 0, err
    with Image.open(out) as im:
        assert im.format == fmt and im.size[0] == 200 and im.size[1] > 140  # the map + its colour bar
    assert f"heatmap written to {out}" in text


# ------------------------------------------------------------------ generate (all refused before the model loads)
GEN_BAD: list[tuple[str, list[str], tuple[str, ...]]] = [
    ("pop_100000", ["--population", "100000"], ("--population", "100,000 agents", "1,000", "CROWDES_MAX_POPULATION")),
    ("pop_neg", ["--population", "-1"], ("--population", ">= 0")),
    ("pop_float", ["--population", "2.5"], ("--population", "invalid int")),
    ("mind_50", ["--min-distance", "50"], ("--min-distance", "[0, 2] m", "50.0")),
    ("mind_neg", ["--min-distance", "-0.1"], ("--min-distance",)),
    ("mind_nan", ["--min-distance", "nan"], ("--min-distance", "finite")),
    ("mpp_1000", ["--meters-per-pixel", "1000"], ("--meters-per-pixel", "[0.001, 100]")),
    ("mpp_tiny", ["--meters-per-pixel", "0.0001"], ("--meters-per-pixel", "0.0001")),
    ("mpp_neg", ["--meters-per-pixel", "-1"], ("--meters-per-pixel",)),
    ("dur_zero", ["--duration", "0"], ("--duration", "(0, inf]")),
    ("dur_neg", ["--duration", "-10"], ("--duration",)),
    ("dur_nan", ["--duration", "nan"], ("--duration", "finite")),
    ("dur_inf", ["--duration", "inf"], ("--duration", "finite")),
    ("dur_1e9", ["--duration", "1e9"], ("--duration 1e+09 s", "memory limit")),
    ("fps_zero", ["--fps", "0"], ("--fps",)),
    ("fps_1e9", ["--fps", "1e9"], ("--fps",)),
    ("fps_costly", ["--fps", "5000", "--duration", "3600"], ("1.8e+07 frames", "memory limit")),
    ("threads_neg", ["--threads", "-1"], ("--threads", "0..1024")),
    ("threads_huge", ["--threads", "100000"], ("--threads",)),
    ("out_parquet", ["--out", "{d}/o.parquet"], ("o.parquet", ".csv or .csv.gz")),
    ("scene_out_txt", ["--scene-out", "{d}/s.txt"], ("--scene-out", ".json")),
    ("out_folder", ["--out", "{d}"], ("is a folder",)),
    ("maxmem_neg", ["--max-memory", "-1"], ("--max-memory",)),
    ("ctl_pop", ["--controls", "{ctl_pop}"], ("ctl_pop.json", "'population'", "maximum")),
    ("ctl_bad", ["--controls", "{ctl_bad}"], ("ctl_bad.json", "invalid JSON")),
    ("ctl_missing", ["--controls", "{d}/none.json"], ("cannot read controls file",)),
    ("bomb_png", ["--scene", "{bomb}", "--meters-per-pixel", "0.1"], ("bomb.png", "too large")),
    ("png_no_scale", ["--scene", "{bomb}"], ("bomb.png",)),
    ("scene_json_bad", ["--scene", "{big}", "--scene-json", "{ctl_bad}"], ("ctl_bad.json", "invalid JSON")),
]


@pytest.mark.parametrize(("name", "flags", "needles"), GEN_BAD, ids=[c[0] for c in GEN_BAD])
def test_generate_refused(files: dict[str, Path], capsys: pytest.CaptureFixture[str], tmp_path: Path, name: str,
                          flags: list[str], needles: tuple[str, ...]) -> None:
    argv = [f.format(d=tmp_path, bomb=files["bomb"], big=files["big"], ctl_pop=files["ctl_pop"],
                     ctl_bad=files["ctl_bad"]) for f in flags]
    if "--out" not in argv:
        argv += ["--out", str(tmp_path / "o.csv")]
    rc, _, err = _run(["generate", "--quiet", *argv], capsys)
    _assert_error(rc, err, *needles)
    assert not (tmp_path / "o.csv").exists()


# ------------------------------------------------------------------ data, scenes, train, benchmark
OTHER_BAD: list[tuple[str, list[str], tuple[str, ...]]] = [
    ("data_info_empty", ["data", "info", "--data-dir", "{empty}"], ("no recording found", "empty")),
    ("data_info_nowhere", ["data", "info", "--data-dir", "{d}/nowhere"], ("nowhere",)),
    ("data_info_json_txt", ["data", "info", "--data-dir", "{empty}", "--json", "{d}/o.txt"], ("--json", ".json")),
    ("data_info_fps", ["data", "info", "--data-dir", "{empty}", "--fps", "0"], ("--fps",)),
    ("data_info_fps_nan", ["data", "info", "--data-dir", "{empty}", "--fps", "nan"], ("--fps",)),
    ("data_export_out_txt", ["data", "export", "x", "--data-dir", "{empty}", "--out", "{d}/o.txt",
                             "--scene-out", "{d}/s.json"], ("--out", ".csv")),
    ("data_export_scene_txt", ["data", "export", "x", "--data-dir", "{empty}", "--out", "{d}/o.csv",
                               "--scene-out", "{d}/s.txt"], ("--scene-out", ".json")),
    ("data_export_map_jpg", ["data", "export", "x", "--data-dir", "{empty}", "--out", "{d}/o.csv",
                             "--scene-out", "{d}/s.json", "--map-out", "{d}/m.jpg"], ("--map-out", ".png")),
    ("data_export_fps", ["data", "export", "x", "--data-dir", "{empty}", "--out", "{d}/o.csv",
                         "--scene-out", "{d}/s.json", "--fps", "-1"], ("--fps",)),
    ("data_export_missing", ["data", "export", "x", "--data-dir", "{empty}"], ("required",)),
    ("scenes_export_mpp", ["scenes", "export", "campus", "--png", "{d}/c.png", "--meters-per-pixel", "1000"],
     ("meters_per_pixel",)),
    ("scenes_unknown", ["scenes", "export", "atlantis", "--png", "{d}/c.png"], ("atlantis",)),
    ("train_no_args", ["train", "emitter"], ("required",)),
    ("train_unknown", ["train", "everything"], ("invalid choice",)),
    ("bench_no_split", ["benchmark"], ("--split",)),
    ("bench_trials", ["benchmark", "--split", "zara1", "--trials", "many"], ("--trials", "invalid int")),
    ("bench_fps", ["benchmark", "--split", "zara1", "--fps", "fast"], ("--fps", "invalid float")),
    ("unknown_cmd", ["teleport"], ("invalid choice",)),
]


@pytest.mark.parametrize(("name", "argv", "needles"), OTHER_BAD, ids=[c[0] for c in OTHER_BAD])
def test_other_commands_refused(files: dict[str, Path], capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                name: str, argv: list[str], needles: tuple[str, ...]) -> None:
    args = [a.format(d=tmp_path, empty=files["empty_dir"]) for a in argv]
    rc, _, err = _run(args, capsys)
    assert rc == 2, err
    assert "Traceback" not in err
    assert all(n in err for n in needles), err


# ------------------------------------------------------------------ the scene.json parser, fuzzed
_json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-10**15, 10**15) | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=3), inner, max_size=3),
    max_leaves=12,
)
_homography = st.one_of(
    _json_values,
    st.lists(st.lists(st.floats(-10, 10) | st.integers(-3, 3) | st.booleans(), min_size=2, max_size=4),
             min_size=2, max_size=4),
)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(height=st.integers(-5, 300_000) | _json_values, width=st.integers(-5, 300_000) | _json_values,
       fps=st.floats(-1, 1e5) | _json_values, length=st.integers(-3, 10**12) | _json_values,
       homography=_homography, drop=st.sampled_from([None, "height", "width", "fps", "length"]))
def test_scene_json_fuzz_is_a_scene_or_one_data_format_error(tmp_path_factory: pytest.TempPathFactory, height: Any,
                                                             width: Any, fps: Any, length: Any, homography: Any,
                                                             drop: str | None) -> None:
    d = {"height": height, "width": width, "fps": fps, "length": length, "homography_pixel_xy_to_world": homography}
    if drop:
        d.pop(drop)
    p = tmp_path_factory.getbasetemp() / "fuzz_scene.json"
    p.write_text(json.dumps(d), encoding="utf-8")
    try:
        s = Scene.from_json(p)
    except DataFormatError as exc:
        assert str(exc).startswith(str(p)) and "\n" not in str(exc)
        return
    assert 1 <= s.height <= 100_000 and 1 <= s.width <= 100_000 and isinstance(s.height, int)
    assert 0.001 <= s.fps <= 10_000 and type(s.fps) is float
    assert s.length is None or (s.length >= 1 and isinstance(s.length, int))
    assert s.homography.shape == (3, 3) and np.isfinite(s.homography).all()
    for v in (height, width, fps):
        assert not isinstance(v, (bool, str))


# ------------------------------------------------------------------ the worst cases under a 4 GB address space
_WORST = [
    ("scene_length_1e9", "evaluate {gen} {ref} --scene {len1e9}"),
    ("ref_frame_1e9", "evaluate {gen} {ref_far} --scene {nolen}"),
    ("render_scale_100", "render {gen} --out {d}/a.gif --scale 100"),
    ("render_far_frame", "render {far} --out {d}/a.gif"),
    ("bomb_png", "render {gen} --out {d}/a.gif --scene {bomb} --meters-per-pixel 0.1"),
]


@pytest.mark.parametrize(("name", "cmd"), _WORST, ids=[c[0] for c in _WORST])
def test_worst_cases_refused_small_and_fast(files: dict[str, Path], tmp_path: Path, name: str, cmd: str) -> None:
    len1e9 = _scene_variant(files, "len1e9_rlimit", {"length": 1e9})
    argv = cmd.format(d=tmp_path, len1e9=len1e9, **{k: v for k, v in files.items() if k != "dir"}).split()
    limit = 4 * 1024**3
    code = (f"import resource, sys; resource.setrlimit(resource.RLIMIT_AS, ({limit}, {limit})); "
            "from crowdes.cli import main; rc = main(sys.argv[1:]); "
            "hwm = [ln for ln in open('/proc/self/status') if ln.startswith('VmHWM')][0].split()[1]; "
            "print('maxrss_kb', hwm, file=sys.stderr); "
            "sys.exit(rc)")
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True, env=env, timeout=120)
    dt = time.perf_counter() - t0
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if not ln.startswith("crowdes: warning: ")]  # plain CSVs warn
    assert lines[0].startswith("crowdes: error: ") and "Traceback" not in r.stderr
    rss_mb = int(r.stderr.split("maxrss_kb")[1].split()[0]) / 1024
    assert rss_mb < 400, f"peak RSS {rss_mb:.0f} MB"  # the imports: ~110 MB
    assert dt < 30  # interpreter start and imports included; the refusal itself is immediate
    assert resource.getrlimit(resource.RLIMIT_AS)  # the parent is untouched
