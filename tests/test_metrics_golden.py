"""The published evaluation's values on the golden cases, to 1e-9 relative."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from crowdes import CrowdScenario, Scene
from crowdes.metrics import MetricReport, evaluate

# expected.json key -> MetricReport key (the published code spells "Kineamtics")
KEYS = {
    "Density": "density",
    "Frequency": "frequency",
    "Coverage": "coverage",
    "Population": "population",
    "Kineamtics": "kinematics",
    "DTW": "dtw",
    "Diversity": "diversity",
    "Collision": "collision",
    "Travel Velocity": "travel_velocity",
    "Travel Acceleration": "travel_acceleration",
    "Travel Distance": "travel_distance",
    "Travel Time": "travel_time",
}
CASES = ["zara01_vs_zara03", "synthetic_types_5fps"]


def _load(case_dir: Path) -> tuple[CrowdScenario, CrowdScenario, Scene, dict[str, float]]:
    scene = Scene.from_json(case_dir / "scene.json")
    gen = CrowdScenario.from_csv(case_dir / "generated.csv.gz", fps=scene.fps, coords="pixel")
    ref = CrowdScenario.from_csv(case_dir / "reference.csv.gz", fps=scene.fps, coords="pixel")
    expected = json.loads((case_dir / "expected.json").read_text())["metrics"]
    return gen, ref, scene, expected


@pytest.fixture(scope="module", params=CASES)
def case(request: pytest.FixtureRequest, golden_dir: Path):  # type: ignore[no-untyped-def]
    gen, ref, scene, expected = _load(golden_dir / request.param)
    return gen, ref, scene, expected, evaluate(gen, ref, scene=scene)


def test_every_golden_case_is_tested(golden_dir: Path) -> None:
    assert sorted(p.name for p in golden_dir.iterdir() if p.is_dir()) == sorted(CASES)


@pytest.mark.parametrize("key", list(KEYS))
def test_golden_parity(case, key: str) -> None:  # type: ignore[no-untyped-def]
    _, _, _, expected, report = case
    want = expected[key] * (100.0 if key == "Collision" else 1.0)
    got = report.to_dict()[KEYS[key]]
    assert got == pytest.approx(want, rel=1e-9, abs=1e-15)


def test_world_input_gives_the_same_report(case) -> None:  # type: ignore[no-untyped-def]
    gen, ref, scene, _, report = case
    gw, rw = gen.to_world(scene), ref.to_world(scene)
    again = evaluate(gw, rw, scene=scene).to_dict()
    # Quadrats bin by floor division, so a point exactly on a cell border (integer pixel
    # coordinates often are) may move by one cell after the float round trip to metres and
    # back: the scene-level values are those of the round-tripped pixels, the rest the same.
    trip = evaluate(gw.to_pixels(scene), rw.to_pixels(scene), scene=scene).to_dict()
    for k, v in report.to_dict().items():
        want = trip[k] if k in ("frequency", "coverage") else v
        assert again[k] == pytest.approx(want, rel=1e-9, abs=1e-12), k
        assert again[k] == pytest.approx(v, rel=5e-3, abs=1e-12), k


def test_report_is_frozen_and_prints(case) -> None:  # type: ignore[no-untyped-def]
    report: MetricReport = case[4]
    with pytest.raises(AttributeError):
        report.dtw = 0.0  # type: ignore[misc]
    text = str(report)
    for title in ("Dens.", "Freq.", "Cov.", "Pop.", "Kinem.", "DTW", "Div.", "Col. (%)"):
        assert title in text
    assert list(report.to_dict()) == [
        "density", "frequency", "coverage", "population", "kinematics", "dtw", "diversity",
        "collision", "travel_velocity", "travel_acceleration", "travel_distance", "travel_time",
    ]
