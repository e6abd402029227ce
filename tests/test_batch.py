"""crowdes.batch on its engines: the same 6 specs on the local pool, Ray and Dask (2 workers each) give
byte-identical Parquet files equal to sequential ``CrowdES.generate``; a bad spec is reported while the
others finish; a worker killed mid-run loses no other result; a rerun resumes; the CLI; evaluate_many."""

from __future__ import annotations

import csv
import json
import os
import signal
import threading
from pathlib import Path

import numpy as np
import pytest

from crowdes.batch import (
    MANIFEST_NAME,
    BatchResult,
    GenerationSpec,
    TaskRecord,
    batch_metadata,
    evaluate_many,
    generate_many,
    read_manifest,
    specs_from_grid,
    write_specs,
)
from crowdes.cli import main
from crowdes.errors import ValidationError

# six specs of ~0.3-1 s each (a worker's first also loads the model): long enough to be killed mid-task
SPECS = specs_from_grid(scenes="campus", seeds=[11, 12, 13],
                        controls=[{"population": 25}, {"population": 40, "pace_scale": 1.1}], duration=25)


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    """Each spec generated in this process, one after another (one torch thread: conftest.py), and
    written as a batch writes it."""
    import torch

    from crowdes import CrowdES
    from crowdes.io import write_tracks

    assert torch.get_num_threads() == 1
    model = CrowdES.from_pretrained()
    d = tmp_path_factory.mktemp("reference")
    out = {}
    for s in SPECS:
        crowd = model.generate(s.scene, s.duration, s.controls, seed=s.seed, fps=s.fps, progress=False)
        assert crowd.n_agents > 5
        p = d / s.output_name
        p.parent.mkdir(parents=True, exist_ok=True)
        write_tracks(crowd, p, metadata=batch_metadata(crowd))
        out[s.output_name] = p.read_bytes()
    return out


@pytest.fixture(scope="module")
def bad_spec(tmp_path_factory: pytest.TempPathFactory) -> GenerationSpec:
    png = tmp_path_factory.mktemp("bad") / "broken.png"
    png.write_bytes(b"\x89PNG\r\n\x1a\n this is not an image")
    return GenerationSpec(scene=str(png), meters_per_pixel=0.1, duration=5, name="broken")


class _Killer:
    """``on_result`` hook: 0.2 s after the first result, SIGKILL the worker process that sent it (by then
    running its next spec)."""

    def __init__(self) -> None:
        self.pid: int | None = None
        self.delivered = threading.Event()
        self.timer: threading.Timer | None = None

    def __call__(self, rec: TaskRecord) -> None:
        if self.pid is None and rec.status == "ok" and rec.worker:
            self.pid = int(rec.worker.rsplit(":", 1)[1])
            assert self.pid != os.getpid()
            self.timer = threading.Timer(0.2, self._kill)
            self.timer.start()

    def _kill(self) -> None:
        assert self.pid is not None
        try:
            os.kill(self.pid, signal.SIGKILL)
            self.delivered.set()
        except ProcessLookupError:  # pragma: no cover - it exited on its own
            pass


def _check(res: BatchResult, out: Path, reference: dict[str, bytes], killer: _Killer | None = None) -> None:
    by_name = {r.name: r for r in res.records}
    bad = by_name.pop("broken")
    assert bad.status == "failed" and "broken.png" in (bad.error or ""), bad
    assert res.n_failed == 1 and res.n_ok == len(SPECS)
    for s in SPECS:
        r = by_name[str(s.name)]
        assert r.status == "ok" and r.error is None and r.agents and r.agents > 5, r
        assert (out / r.output).read_bytes() == reference[s.output_name], s.name
    assert not list(out.rglob(".*.tmp-*")), "a temp file was left"
    manifest = read_manifest(out / MANIFEST_NAME)
    assert set(manifest) == {r.name for r in res.records}
    lines = (out / MANIFEST_NAME).read_text(encoding="utf-8").splitlines()
    assert len(lines) == len(SPECS) + 1  # one line per spec
    if killer is not None:
        if killer.timer is not None:
            killer.timer.join()
        assert killer.delivered.is_set(), "no worker was killed"


def test_local_pool_same_bytes_bad_spec_killed_worker_resume_and_cli(reference: dict[str, bytes],
                                                                     bad_spec: GenerationSpec, tmp_path: Path,
                                                                     capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    killer = _Killer()
    res = generate_many([*SPECS, bad_spec], out, engine="local", workers=2, progress=False, on_result=killer)
    _check(res, out, reference, killer)
    workers = {r.worker for r in res.records if r.status == "ok"}
    assert len(workers) >= 3  # the killed worker was replaced, no result lost

    # resume: a deleted output is regenerated, a stray temp file and a torn manifest line are ignored
    gone = out / SPECS[2].output_name
    gone.unlink()
    (gone.parent / f".{gone.name}.tmp-99").write_bytes(b"partial")
    with (out / MANIFEST_NAME).open("a", encoding="utf-8") as f:
        f.write('{"name": "campus_seed11", "status": "o')
    specs_file = write_specs([*SPECS, bad_spec], tmp_path / "specs.jsonl")
    capsys.readouterr()
    rc = main(["batch", "generate", str(specs_file), "--out", str(out), "--workers", "1", "--quiet"])
    text = capsys.readouterr()
    assert rc == 1
    assert "1 generated, 5 already done, 1 failed" in text.out
    assert "1 of 7 specs failed" in text.err and "failed: broken:" in text.err
    assert gone.read_bytes() == reference[SPECS[2].output_name]
    assert not list(out.rglob(".*.tmp-*"))  # the stray temp file was removed
    again = generate_many(SPECS, out, workers=2, progress=False)
    assert again.n_skipped == len(SPECS) and again.n_ok == 0


def test_ray_same_bytes_bad_spec_and_killed_worker(reference: dict[str, bytes], bad_spec: GenerationSpec,
                                                   tmp_path: Path) -> None:
    ray = pytest.importorskip("ray")
    assert not ray.is_initialized()
    killer = _Killer()
    # crowdes starts a 2-CPU local Ray cluster (no dashboard, a 200 MB object store) and stops it
    res = generate_many([*SPECS, bad_spec], tmp_path, engine="ray", workers=2, progress=False, on_result=killer)
    assert not ray.is_initialized()
    _check(res, tmp_path, reference, killer)


def test_dask_same_bytes_bad_spec_and_killed_worker(reference: dict[str, bytes], bad_spec: GenerationSpec,
                                                    tmp_path: Path) -> None:
    distributed = pytest.importorskip("dask.distributed")
    killer = _Killer()
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        res = generate_many([*SPECS, bad_spec], tmp_path, engine="dask", client=client, progress=False,
                            on_result=killer)
        assert client.status == "running"  # the user's client is left open
    _check(res, tmp_path, reference, killer)


def test_engine_arguments_are_checked(tmp_path: Path) -> None:
    with pytest.raises(ValidationError, match="engine must be one of local, ray, dask"):
        generate_many(SPECS[:1], tmp_path, engine="spark", progress=False)
    with pytest.raises(ValidationError, match="workers must be a whole number >= 1"):
        generate_many(SPECS[:1], tmp_path, workers=0, progress=False)
    with pytest.raises(ValidationError, match="not 'local'"):
        generate_many(SPECS[:1], tmp_path, address="tcp://localhost:1", progress=False)
    with pytest.raises(ValidationError, match="both write"):
        generate_many([SPECS[0], SPECS[0]], tmp_path, progress=False)
    assert not (tmp_path / MANIFEST_NAME).exists()


def test_evaluate_many_matches_evaluate_and_reports_a_bad_pair(reference: dict[str, bytes], tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    from crowdes import scenes
    from crowdes.io import read_tracks
    from crowdes.metrics import METRIC_KEYS, evaluate

    paths = []
    for k in (0, 1, 3):
        p = tmp_path / f"s{k}.parquet"
        p.write_bytes(reference[SPECS[k].output_name])
        paths.append(str(p))
    junk = tmp_path / "junk.csv"
    junk.write_text("scene,agent_id\nnot,numbers\n", encoding="utf-8")
    pairs = tmp_path / "pairs.jsonl"
    pairs.write_text("\n".join(json.dumps(d) for d in (
        {"generated": "s0.parquet", "reference": "s3.parquet", "name": "a"},
        {"generated": "s1.parquet", "reference": "s3.parquet", "name": "b", "grid": 5},
        {"generated": "s1.parquet", "reference": "junk.csv", "name": "bad", "fps": 5},
        {"generated": "s0.parquet", "reference": "s3.parquet", "name": "box", "extent": [0, 64, 0, 44.8]},
    )) + "\n", encoding="utf-8")
    table = tmp_path / "table.csv"
    capsys.readouterr()
    rc = main(["batch", "evaluate", str(pairs), "--out", str(table), "--scene", "campus", "--workers", "2", "--quiet"])
    text = capsys.readouterr()
    assert rc == 1 and "1 of 4 pairs failed" in text.err
    rows = list(csv.DictReader(table.open(encoding="utf-8")))
    assert [r["name"] for r in rows] == ["a", "b", "bad", "box"]
    assert [r["status"] for r in rows] == ["ok", "ok", "failed", "ok"] and "junk.csv" in rows[2]["error"]
    ref = read_tracks(paths[2])
    scene = scenes.load("campus", fps=ref.fps)
    for row, gen, kw in ((rows[0], paths[0], {"scene": scene}), (rows[1], paths[1], {"scene": scene, "grid": 5}),
                         (rows[3], paths[0], {"extent": (0, 64, 0, 44.8)})):
        want = evaluate(read_tracks(gen), ref, **kw).to_dict()  # type: ignore[arg-type]
        assert np.allclose([float(row[k]) for k in METRIC_KEYS], [want[k] for k in METRIC_KEYS], rtol=1e-12, atol=0)
    assert rows[2]["density"] == ""
    with pytest.raises(ValidationError, match=r"the table is written as \.csv"):
        evaluate_many([], tmp_path / "table.txt")


def test_a_pool_that_breaks_between_submits_loses_no_task(monkeypatch: pytest.MonkeyPatch) -> None:
    """A worker that dies after one wait and before the next submit breaks ``submit`` itself: that task
    never ran and goes back to the queue, the ones in flight are rerun alone; each runs exactly once."""
    from concurrent.futures import Future
    from concurrent.futures.process import BrokenProcessPool

    import crowdes.batch._engines as eng

    class FakePool:
        made = 0

        def __init__(self) -> None:
            FakePool.made += 1
            self.first = FakePool.made == 1
            self.calls = 0

        def submit(self, fn, item):  # type: ignore[no-untyped-def]
            self.calls += 1
            if self.first and self.calls == 3:  # the first pool breaks at its third submit
                raise BrokenProcessPool("a child process terminated abruptly")
            f: Future[dict[str, int]] = Future()
            f.set_result(fn(item))
            return f

        def shutdown(self, wait: bool = True, cancel_futures: bool = False) -> None:
            pass

    monkeypatch.setattr(eng, "_pool", lambda workers: FakePool())
    runs: list[int] = []
    done: dict[int, dict[str, int]] = {}

    def fn(x: int) -> dict[str, int]:
        runs.append(x)
        return {"x": x}

    eng._run_local(fn, list(range(6)), 2, lambda i, rec: done.__setitem__(i, rec), lambda item, msg: {"err": 1})
    assert done == {i: {"x": i} for i in range(6)}
    assert sorted(runs) == list(range(6))  # none run twice, none lost
    assert FakePool.made >= 2
