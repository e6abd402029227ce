"""crowdes.batch without an engine: GenerationSpec / EvaluationPair validation, spec files, the grid,
pickling of the pipeline's parts, and order independence of a spec's tracks (the determinism contract)."""

from __future__ import annotations

import json
import pickle
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from crowdes.batch import (
    EvaluationPair,
    GenerationSpec,
    read_pairs,
    read_specs,
    specs_from_grid,
    write_specs,
)
from crowdes.errors import CrowdESError, DataFormatError, FieldValidationError, ValidationError
from crowdes.params import Controls

SRC = Path(__file__).resolve().parents[1] / "src"


# ------------------------------------------------------------------ GenerationSpec
def test_spec_defaults_and_name() -> None:
    s = GenerationSpec(scene="campus", duration=12, seed=4)
    assert (s.fps, s.model, s.controls, s.name) == (5.0, "default", None, "campus_seed4")
    assert s.output_name == "scene=campus/seed=4/campus_seed4.parquet"
    c = GenerationSpec(scene="campus", duration=12, seed=4, controls='{"population": 7}')
    assert isinstance(c.controls, Controls) and c.controls.population == 7
    assert c.name.startswith("campus_seed4_c") and c.name != s.name
    # the same controls given as a dict or a Controls: the same name, the same JSON
    d = GenerationSpec(scene="campus", duration=12, seed=4, controls=Controls(population=7))
    assert d.name == c.name and d.to_json_dict() == c.to_json_dict()


@pytest.mark.parametrize(("fields", "field", "words"), [
    ({"scene": "no/such/map.png", "duration": 5}, "scene", "no such scene file"),
    ({"duration": -1}, "duration", "greater than 0"),
    ({"duration": float("nan")}, "duration", ""),
    ({"duration": 5, "fps": 0}, "fps", "greater than or equal"),
    ({"duration": 5, "seed": -3}, "seed", "greater than or equal to 0"),
    ({"duration": 5, "population": 3}, "population", "Extra inputs"),
    ({"duration": 5, "controls": {"population": -2}}, "controls.population", ""),
    ({"duration": 5, "controls": "{not json"}, "controls", "not valid JSON"),
    ({"duration": 5, "name": "../escape"}, "", "letters, digits"),
    ({"duration": 5, "meters_per_pixel": 0}, "meters_per_pixel", ""),
    ({"duration": 5, "model": "no/such/checkpoint"}, "model", "no such checkpoint directory"),
])
def test_spec_errors_name_the_field(fields: dict, field: str, words: str) -> None:
    with pytest.raises(FieldValidationError) as ei:
        GenerationSpec(**fields)
    msg = str(ei.value)
    assert "GenerationSpec" in msg and words in msg
    if field:
        assert repr(field) in msg or field in msg


def test_spec_is_frozen_and_pickles() -> None:
    s = GenerationSpec(scene="campus", duration=5, controls={"population": 3})
    with pytest.raises(CrowdESError):
        s.seed = 2  # type: ignore[misc]
    assert pickle.loads(pickle.dumps(s)) == s


def test_specs_from_grid_is_the_product_with_distinct_names() -> None:
    specs = specs_from_grid(scenes=["campus"], seeds=range(3), controls=[None, {"population": 5}], duration=9)
    assert len(specs) == 6
    assert len({s.output_name for s in specs}) == 6
    assert [s.seed for s in specs] == [0, 0, 1, 1, 2, 2]
    assert all(s.duration == 9 for s in specs)
    with pytest.raises(ValidationError, match="at least one"):
        specs_from_grid(seeds=[])


def test_spec_file_round_trip_and_relative_paths(tmp_path: Path) -> None:
    from PIL import Image

    (tmp_path / "maps").mkdir()
    Image.fromarray(np.full((40, 60), 255, np.uint8)).save(tmp_path / "maps" / "plaza.png")
    f = tmp_path / "specs.jsonl"
    f.write_text('# a comment\n{"scene": "maps/plaza.png", "meters_per_pixel": 0.2, "duration": 4, "seed": 1}\n\n'
                 '{"scene": "campus", "duration": 4, "controls": {"population": 2}}\n', encoding="utf-8")
    specs = read_specs(f)
    assert specs[0].scene == str(tmp_path / "maps" / "plaza.png")
    assert specs[0].output_name == "scene=plaza/seed=1/plaza_seed1.parquet"
    again = read_specs(write_specs(specs, tmp_path / "again.jsonl"))
    assert again == specs


@pytest.mark.parametrize(("line", "words"), [
    ('{"duration": 5, "colour": 1}', "field 'colour', value '1': unknown key (the keys are: scene, duration"),
    ('{"duration": 5,', "invalid JSON"),
    ('[1, 2]', "expected a JSON object"),
    ('{"duration": -5}', "field 'duration'"),
    ('{"scene": "nowhere.png", "duration": 5}', "no such scene file"),
])
def test_a_bad_spec_line_names_the_file_and_line(tmp_path: Path, line: str, words: str) -> None:
    f = tmp_path / "specs.jsonl"
    f.write_text('{"duration": 5}\n' + line + "\n", encoding="utf-8")
    with pytest.raises(DataFormatError) as ei:
        read_specs(f)
    assert ei.value.path == str(f) and ei.value.line == 2
    assert f"{f}, line 2" in str(ei.value) and words in str(ei.value)


def test_two_specs_with_one_output_are_refused(tmp_path: Path) -> None:
    f = tmp_path / "specs.jsonl"
    f.write_text('{"duration": 5, "seed": 1}\n{"duration": 9, "seed": 1}\n', encoding="utf-8")
    with pytest.raises(ValidationError, match=r"specs 1 and 2 both write scene=campus/seed=1/campus_seed1\.parquet"):
        read_specs(f)
    with pytest.raises(DataFormatError, match="no such spec file"):
        read_specs(tmp_path / "missing.jsonl")


# ------------------------------------------------------------------ EvaluationPair
def test_pair_validation(tmp_path: Path) -> None:
    g = tmp_path / "gen.csv"
    g.write_text("x\n", encoding="utf-8")
    assert EvaluationPair(generated=str(g), reference=str(g), scene="campus").name == "gen"
    with pytest.raises(FieldValidationError, match="exactly one of 'reference'"):
        EvaluationPair(generated=str(g), scene="campus")
    with pytest.raises(FieldValidationError, match="'scene' or 'extent', not both"):
        EvaluationPair(generated=str(g), reference=str(g), scene="campus", extent=(0, 1, 0, 1))
    with pytest.raises(FieldValidationError, match="xmax > xmin"):
        EvaluationPair(generated=str(g), reference=str(g), extent=(1, 0, 0, 1))
    with pytest.raises(FieldValidationError, match="no such track file"):
        EvaluationPair(generated=str(tmp_path / "nope.csv"), reference=str(g), scene="campus")
    f = tmp_path / "pairs.jsonl"
    f.write_text('{"generated": "gen.csv", "reference": "gen.csv"}\n{"generated": "gen.csv", "grid": 0}\n',
                 encoding="utf-8")
    with pytest.raises(DataFormatError) as ei:
        read_pairs(f, defaults={"scene": "campus"})
    assert ei.value.line == 2
    f.write_text('{"generated": "gen.csv", "reference": "gen.csv", "name": "a"}\n', encoding="utf-8")
    (p,) = read_pairs(f, defaults={"extent": [0, 5, 0, 5], "grid": 4})
    assert p.generated == str(g) and p.extent == (0, 5, 0, 5) and p.grid == 4


# ------------------------------------------------------------------ pickling and determinism
@pytest.fixture(scope="module")
def model():  # type: ignore[no-untyped-def]
    from crowdes import CrowdES

    return CrowdES.from_pretrained()


def _tracks(sc) -> tuple:  # type: ignore[no-untyped-def]
    return tuple(np.asarray(getattr(sc, k)).tobytes() for k in ("agent_id", "agent_type", "frame", "x", "y"))


def test_navmesh_and_simulator_pickle_to_equivalent_objects(model) -> None:  # type: ignore[no-untyped-def]
    from crowdes import CrowdES, scenes

    scene = scenes.load("campus")
    model.generate(scene, 8, seed=5, progress=False)  # the caches are full when pickled
    nav = model.navmesh(scene)
    nav2 = pickle.loads(pickle.dumps(nav))
    for k in ("vertices", "triangles", "neighbors"):
        assert np.array_equal(getattr(nav, k), getattr(nav2, k)), k
    rng = np.random.default_rng(0)
    pts = nav.random_points(20, rng)
    goals = nav.random_points(20, rng)
    assert np.array_equal(nav.path_length(pts, goals), nav2.path_length(pts, goals))
    assert np.array_equal(nav.locate(pts), nav2.locate(pts))
    sim2 = pickle.loads(pickle.dumps(model.simulator))
    em2 = pickle.loads(pickle.dumps(model.emitter))
    a = model.generate(scene, 12, controls={"population": 12}, seed=6, progress=False)
    b = CrowdES(em2, sim2).generate(scene, 12, controls={"population": 12}, seed=6, progress=False)
    assert a.n_rows > 0 and _tracks(a) == _tracks(b)


_FRESH = textwrap.dedent("""
    import sys, torch, numpy as np
    torch.set_num_threads(1)
    from crowdes import CrowdES
    c = CrowdES.from_pretrained().generate("campus", 15, {"population": 14}, seed=8, progress=False)
    sys.stdout.write("".join(np.asarray(getattr(c, k)).tobytes().hex() for k in ("agent_id", "frame", "x", "y")))
""")


def test_a_spec_after_others_gives_the_bytes_of_a_fresh_process(model) -> None:  # type: ignore[no-untyped-def]
    """B after A (navmesh, layout and goal caches full) == B alone in a fresh interpreter (1 thread)."""
    import torch

    assert torch.get_num_threads() == 1  # the session fixture of conftest.py
    for s in (1, 2):  # A: other specs, with other controls, in this process first
        model.generate("campus", 15, {"population": 20 + s}, seed=s, progress=False)
    b = model.generate("campus", 15, {"population": 14}, seed=8, progress=False)
    mine = "".join(np.asarray(getattr(b, k)).tobytes().hex() for k in ("agent_id", "frame", "x", "y"))
    env = {"PYTHONPATH": str(SRC), "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1",
           "PATH": "/usr/bin:/bin"}
    fresh = subprocess.run([sys.executable, "-c", _FRESH], capture_output=True, text=True, env=env, timeout=300,
                           check=True).stdout
    assert b.n_rows > 0 and fresh == mine


def test_spec_json_is_stable() -> None:
    s = GenerationSpec(scene="campus", duration=5, seed=3, controls={"population": 4})
    assert json.loads(json.dumps(s.to_json_dict())) == s.to_json_dict()
    assert GenerationSpec(**s.to_json_dict()) == s


def test_cli_bad_spec_file_is_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from crowdes.cli import main

    f = tmp_path / "specs.jsonl"
    f.write_text('{"duration": 5}\n{"duration": 5, "sede": 3}\n', encoding="utf-8")
    assert main(["batch", "generate", str(f), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"crowdes: error: {f}, line 2, field 'sede'") and err.count("\n") == 1
    assert not (tmp_path / "out").exists()
    with pytest.raises(SystemExit) as ei:
        main(["batch", "generate", str(f), "--out", str(tmp_path / "out"), "--engine", "spark"])
    assert ei.value.code == 2
    assert "invalid choice: 'spark'" in capsys.readouterr().err
    f.write_text('{"duration": 5}\n', encoding="utf-8")
    assert main(["batch", "generate", str(f), "--out", str(tmp_path / "out"), "--workers", "0"]) == 2
    assert "workers must be a whole number >= 1, got 0" in capsys.readouterr().err
    assert main(["batch", "evaluate", str(f), "--out", str(tmp_path / "t.txt")]) == 2
    assert "expected a .csv file name" in capsys.readouterr().err


def test_a_missing_engine_extra_is_named(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib.util

    from crowdes.batch import generate_many

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "ray" else real(name, *a))
    with pytest.raises(ValidationError, match=r'needs the ray extra: pip install "crowdes\[ray\]"'):
        generate_many([GenerationSpec(duration=5)], tmp_path, engine="ray", progress=False)
    assert not any(tmp_path.iterdir())
