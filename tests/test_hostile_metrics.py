"""``evaluate`` on arbitrary tracks: a finite report, or one CrowdESError — never another exception,
never inf/NaN."""

from __future__ import annotations

import math
import warnings

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from crowdes import CrowdScenario
from crowdes.errors import CrowdESError
from crowdes.metrics import evaluate

_coord = st.one_of(
    st.floats(min_value=-20.0, max_value=40.0, allow_nan=False),
    st.sampled_from([0.0, 10.0, -1e6, 5e7, 9.9e7]),
)


@st.composite
def _tracks(draw: st.DrawFn) -> tuple[list[int], list[int], list[float], list[float], list[int]]:
    n = draw(st.integers(min_value=0, max_value=12))
    ids = draw(st.lists(st.integers(0, 3), min_size=n, max_size=n))
    frames = draw(st.lists(st.integers(0, 40), min_size=n, max_size=n))
    xs = draw(st.lists(_coord, min_size=n, max_size=n))
    ys = draw(st.lists(_coord, min_size=n, max_size=n))
    types = draw(st.lists(st.integers(0, 2), min_size=n, max_size=n))
    return ids, frames, xs, ys, types


def _scenario(t: tuple[list[int], list[int], list[float], list[float], list[int]]) -> CrowdScenario:
    ids, frames, xs, ys, types = t
    return CrowdScenario.from_arrays(ids, frames, xs, ys, agent_type=types, fps=5)


@settings(max_examples=150, deadline=None, derandomize=True)
@given(gen=_tracks(), ref=_tracks(), resample=st.sampled_from([None, 2.5, 10.0]))
def test_evaluate_gives_a_finite_report_or_one_clear_error(gen, ref, resample) -> None:  # type: ignore[no-untyped-def]
    try:
        g, r = _scenario(gen), _scenario(ref)
    except CrowdESError:
        return  # refused where it is built (duplicate rows, ...): a clear error
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # points outside the extent are announced, not an error
        try:
            report = evaluate(g, r, extent=(0.0, 20.0, 0.0, 20.0), resample_fps=resample)
        except CrowdESError as exc:
            assert str(exc) and "\n" not in str(exc)
            return
    values = report.to_dict()
    assert all(isinstance(v, float) and math.isfinite(v) for v in values.values()), values
    assert 0.0 <= values["collision"] <= 100.0


def test_evaluate_of_a_scenario_with_itself_is_zero_on_the_scene_metrics() -> None:
    ids = np.repeat(np.arange(4), 20)
    f = np.tile(np.arange(20), 4)
    s = CrowdScenario.from_arrays(ids, f, f * 0.5 + 0.01 * f**2 + ids, ids * 3.0 + 1.0, fps=5)  # accelerating
    rep = evaluate(s, s, extent=(0.0, 20.0, 0.0, 20.0)).to_dict()
    assert rep["density"] == rep["frequency"] == rep["coverage"] == rep["population"] == 0.0
