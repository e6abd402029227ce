"""``generate_many`` and ``evaluate_many``: many specs or pairs on one engine, results as they arrive."""

from __future__ import annotations

import csv
import functools
import os
import sys
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

from crowdes.batch._engines import check_engine, run
from crowdes.batch._manifest import (
    MANIFEST_NAME,
    BatchResult,
    TaskRecord,
    append_record,
    read_manifest,
    write_manifest,
)
from crowdes.batch._pairs import EvaluationPair
from crowdes.batch._spec import GenerationSpec, check_unique
from crowdes.batch._task import failed_record, run_evaluation, run_generation
from crowdes.errors import ValidationError

__all__ = ["EVALUATION_COLUMNS", "evaluate_many", "generate_many"]


def _as_specs(specs: Iterable[GenerationSpec | Mapping[str, Any]]) -> list[GenerationSpec]:
    out = []
    for k, s in enumerate(specs):
        if isinstance(s, GenerationSpec):
            out.append(s)
        elif isinstance(s, Mapping):
            out.append(GenerationSpec(**s))
        else:
            raise ValidationError(f"specs[{k}]: expected a GenerationSpec or a dict of its fields, "
                                  f"got {type(s).__name__}")
    return out


def _bar(total: int, initial: int, desc: str, enabled: bool) -> Any:
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, desc=desc, unit="spec", file=sys.stderr, dynamic_ncols=True)


def _resumable(spec: GenerationSpec, prev: TaskRecord | None, out: Path) -> bool:
    """An earlier run generated this very spec and its output file is there (written atomically: complete)."""
    return (prev is not None and prev.status == "ok" and prev.spec == spec.to_json_dict()
            and prev.output == spec.output_name and (out / spec.output_name).is_file())


def generate_many(
    specs: Iterable[GenerationSpec | Mapping[str, Any]],
    out_dir: str | Path,
    *,
    engine: str = "local",
    workers: int | None = None,
    address: str | None = None,
    client: Any = None,
    resume: bool = True,
    progress: bool = True,
    on_result: Callable[[TaskRecord], object] | None = None,
) -> BatchResult:
    """Generate every spec, one task each, and write one Parquet file per spec plus a manifest.

    Each task runs on one thread (torch, numba and BLAS pinned inside it) in a worker process that
    loads each model once; it writes ``OUT/scene=S/seed=N/NAME.parquet`` (tracks, agent parameters and
    the track metadata, under a temp name renamed when complete) and its record is appended to
    ``OUT/manifest.jsonl`` as it arrives (docs/scale.md). A spec's bytes do not depend on the engine,
    the worker count or the order: they equal ``CrowdES.generate`` with the same arguments under
    ``torch.set_num_threads(1)``, written with ``crowdes.io.write_tracks``.

    Args:
        specs: :class:`GenerationSpec` s (or dicts of their fields).
        out_dir: The batch folder (created).
        engine: ``"local"`` (a process pool, no extra), ``"ray"`` (Ray tasks, ``crowdes[ray]``) or
            ``"dask"`` (``dask.distributed``, ``crowdes[dask]``).
        workers: Tasks at a time (default: the CPUs: this machine's, or the cluster's). A cluster
            crowdes starts gets this many one-thread workers.
        address: An existing Ray or Dask cluster to use (``ray://...`` / ``tcp://...``); never started
            or stopped by crowdes.
        client: A ``dask.distributed.Client`` to use (``engine="dask"``); left open.
        resume: Skip the specs an earlier run in ``out_dir`` completed (same spec, output present).
        progress: A progress bar over the specs on stderr, with the failure count.
        on_result: Called in this process with each finished task's record.

    Returns:
        The :class:`BatchResult`; failed specs are records with their error, never an exception.

    Raises:
        ValidationError: an unknown engine, bad ``workers``, two specs with the same output, a missing extra.
    """
    check_engine(engine, workers=workers, address=address, client=client)
    todo_specs = _as_specs(specs)
    check_unique(todo_specs)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    manifest = out / MANIFEST_NAME
    previous = read_manifest(manifest)
    records: dict[int, TaskRecord] = {}
    todo: list[int] = []
    for k, s in enumerate(todo_specs):
        prev = previous.get(str(s.name))
        if resume and prev is not None and _resumable(s, prev, out):
            records[k] = prev.model_copy(update={"status": "skipped"})
        else:
            todo.append(k)
    bar = _bar(len(todo_specs), len(records), f"batch generate ({engine})", progress)
    n_failed = 0

    def done(j: int, raw: dict[str, Any]) -> None:
        nonlocal n_failed
        rec = TaskRecord(**raw)
        records[todo[j]] = rec
        append_record(manifest, rec)
        previous[rec.name] = rec
        n_failed += rec.status == "failed"
        if bar is not None:
            bar.update(1)
            bar.set_postfix(failed=n_failed, refresh=False)
        if on_result is not None:
            on_result(rec)

    try:
        run(engine, functools.partial(run_generation, out_dir=str(out.resolve())), [todo_specs[k] for k in todo],
            workers=workers, address=address, client=client, on_done=done, fail=failed_record)
    finally:
        if bar is not None:
            bar.close()
        write_manifest(manifest, previous)  # one line per name, the latest
        _remove_temp_files(out, [todo_specs[k] for k in todo])
    return BatchResult(out_dir=str(out), manifest=str(manifest),
                       records=tuple(records[k] for k in range(len(todo_specs))))


def _remove_temp_files(out: Path, specs: list[GenerationSpec]) -> None:
    """The temp files of these specs' tasks whose worker was killed while writing (never complete-looking)."""
    for s in specs:
        target = out / s.output_name
        if target.parent.is_dir():
            for tmp in target.parent.glob(f".{target.name}.tmp-*"):
                tmp.unlink(missing_ok=True)


EVALUATION_COLUMNS: tuple[str, ...] = ("name", "status", "error", "seconds", "generated", "reference", "recording")
"""The first columns of :func:`evaluate_many`'s table; the metric keys (``MetricReport.to_dict``) follow."""


def evaluate_many(
    pairs: Iterable[EvaluationPair | Mapping[str, Any]],
    out: str | Path | None = None,
    *,
    engine: str = "local",
    workers: int | None = None,
    address: str | None = None,
    client: Any = None,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """The eight metrics of many (generated, reference) pairs on an engine, as one table.

    Each pair is read as ``crowdes evaluate`` reads its two files (their metadata gives coordinates and
    frame rates) and compared with :func:`crowdes.metrics.evaluate`; a pair that fails is a row with
    its error and empty metrics.

    Args:
        pairs: :class:`EvaluationPair` s (or dicts of their fields).
        out: Also write the table as CSV here (``None``: only return it).
        engine / workers / address / client: As for :func:`generate_many`.
        progress: A progress bar over the pairs.

    Returns:
        One row per pair, in order: :data:`EVALUATION_COLUMNS` then the metric keys.
    """
    from crowdes.metrics import METRIC_KEYS

    check_engine(engine, workers=workers, address=address, client=client)
    if out is not None and Path(out).suffix.lower() != ".csv":
        raise ValidationError(f"{out}: the table is written as .csv")
    items = [p if isinstance(p, EvaluationPair) else EvaluationPair(**p) for p in pairs]
    names = [p.name for p in items]
    dup = next((n for n in names if names.count(n) > 1), None)
    if dup is not None:
        raise ValidationError(f"two pairs are named {dup!r}; give them distinct 'name's")
    rows: dict[int, dict[str, Any]] = {}
    bar = _bar(len(items), 0, f"batch evaluate ({engine})", progress)
    n_failed = 0

    def done(i: int, raw: dict[str, Any]) -> None:
        nonlocal n_failed
        pair = items[i]
        rows[i] = {"name": raw["name"], "status": raw["status"], "error": raw["error"],
                   "seconds": round(float(raw["seconds"]), 4), "generated": pair.generated,
                   "reference": pair.reference, "recording": pair.recording,
                   **{k: raw.get("metrics", {}).get(k) for k in METRIC_KEYS}}
        n_failed += raw["status"] == "failed"
        if bar is not None:
            bar.update(1)
            bar.set_postfix(failed=n_failed, refresh=False)

    try:
        run(engine, run_evaluation, items, workers=workers, address=address, client=client, on_done=done,
            fail=failed_record)
    finally:
        if bar is not None:
            bar.close()
    table = [rows[i] for i in range(len(items))]
    if out is not None:
        _write_table(Path(out), table, [*EVALUATION_COLUMNS, *METRIC_KEYS])
    return table


def _write_table(path: Path, rows: list[dict[str, Any]], columns: list[str]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with tmp.open("w", encoding="utf-8", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r[k]) for k in columns})
    os.replace(tmp, path)
