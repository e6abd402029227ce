"""The examples run (with short durations) and print what they promise."""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _run(name: str, *args: str, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> str:
    monkeypatch.setattr(sys, "argv", [name, *args])
    runpy.run_path(str(EXAMPLES / name), run_name="__main__")
    return capsys.readouterr().out


def test_quickstart(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    out = _run("quickstart.py", "--duration", "10", "--out", str(tmp_path / "c.csv"),
               monkeypatch=monkeypatch, capsys=capsys)
    assert "agents over 10 s" in out and (tmp_path / "c.csv").stat().st_size > 0


def test_controls(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    out = _run("controls.py", "--duration", "40", monkeypatch=monkeypatch, capsys=capsys)
    assert "the explicit visitor: start (1.0, 28.5) m at 5 s" in out
    types = out.split("types (pedestrian, rider, vehicle): ")[1].splitlines()[0]
    assert types.endswith(", 0]")  # the hook removed vehicles
    grouped = out.split(" agents walk in ")[0].splitlines()[-1].split(" of ")
    assert int(grouped[0]) > 0  # the group law put some agents in groups


def test_metrics_on_your_tracks(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    out = _run("metrics_on_your_tracks.py", "--duration", "20", monkeypatch=monkeypatch, capsys=capsys)
    for key in ("density", "dtw", "diversity", "collision"):
        assert f"{key:>20}:" in out


def test_streaming_loop(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    out = _run("streaming_loop.py", "--steps", "11", monkeypatch=monkeypatch, capsys=capsys)
    assert out.count("closest to robot") == 3


def test_render(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    out = _run("render.py", "--duration", "4", "--out-dir", str(tmp_path), monkeypatch=monkeypatch, capsys=capsys)
    assert "crowd.gif" in out and (tmp_path / "crowd.gif").stat().st_size > 0
    assert (tmp_path / "heatmap.png").stat().st_size > 0


def test_edit_agents(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    out = _run("edit_agents.py", "--duration", "8", "--out-dir", str(tmp_path), monkeypatch=monkeypatch, capsys=capsys)
    assert "(ids kept: True)" in out and (tmp_path / "agents.json").stat().st_size > 0
    fast, slow = (float(v) for v in out.split("mean pace ")[1].split(" m/s")[0].split(" -> "))
    assert slow == pytest.approx(fast / 2, abs=0.006)  # printed to 2 decimals
