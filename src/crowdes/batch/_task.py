"""What one worker runs for one spec or one pair: threads pinned, the model cached per process, an atomic write."""

from __future__ import annotations

import os
import socket
import sys
import time
from pathlib import Path
from typing import Any

from crowdes.batch._pairs import EvaluationPair, read_pair_tracks
from crowdes.batch._spec import GenerationSpec

__all__ = ["failed_record", "pin_threads", "run_evaluation", "run_generation", "worker_model"]

_THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS",
                "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")
# the models this worker process loaded, by model id ("default" or the checkpoint's resolved path)
_MODELS: dict[str, Any] = {}


def pin_threads() -> None:
    """One thread for torch, numba and BLAS in this process (a task owns one core).

    Environment variables first (for libraries not yet loaded), then torch and numba directly if loaded
    (called again once the model is loaded).
    Results depend on the thread count in their last bits; pinning makes a spec's bytes the same on
    every engine and worker, and the same as ``CrowdES.generate`` under ``torch.set_num_threads(1)``.
    """
    for var in _THREAD_VARS:
        os.environ[var] = "1"
    torch = sys.modules.get("torch")
    if torch is not None and torch.get_num_threads() != 1:
        torch.set_num_threads(1)
    numba = sys.modules.get("numba")
    if numba is not None:
        try:
            if numba.get_num_threads() != 1:
                numba.set_num_threads(1)
        except (AttributeError, ValueError):  # pragma: no cover - a numba without a threading layer
            pass


def init_worker() -> None:
    """Initializer of a local pool's worker process: threads pinned before anything heavy is imported."""
    for var in _THREAD_VARS:
        os.environ[var] = "1"


def _model_id(model: str) -> str:
    return "default" if model == "default" else str(Path(model).resolve())


def worker_model(model: str) -> Any:
    """The loaded ``CrowdES`` of ``model`` ("default" or a checkpoint directory), loaded once per process."""
    key = _model_id(model)
    m = _MODELS.get(key)
    if m is None:
        from crowdes.pipeline import CrowdES

        m = CrowdES.from_pretrained(key)
        _MODELS[key] = m
    return m


def _worker() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or "(no message)"
    return f"{type(exc).__name__}: {text}"[:2000]


def failed_record(spec: GenerationSpec | EvaluationPair, error: str, *, seconds: float = 0.0) -> dict[str, Any]:
    """The record of a task that did not finish (``error``: one line, why)."""
    if isinstance(spec, GenerationSpec):
        return {"name": spec.name, "spec": spec.to_json_dict(), "output": spec.output_name, "status": "failed",
                "agents": None, "rows": None, "error": error, "seconds": seconds, "worker": None}
    return {"name": spec.name, "pair": spec.to_json_dict(), "status": "failed", "error": error,
            "seconds": seconds, "worker": None, "metrics": {}}


def run_generation(spec: GenerationSpec, out_dir: str) -> dict[str, Any]:
    """Generate one spec and write ``out_dir/scene=S/seed=N/NAME.parquet`` (a temp name renamed at the end).

    Any error of the spec (a bad image, bad controls, a failed write) is caught and returned as a
    failed record: one bad spec never stops a batch.

    Returns:
        The manifest record (``name, spec, output, status, agents, rows, error, seconds, cpu_seconds,
        worker``).
    """
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        pin_threads()
        from crowdes.io import write_tracks

        model = worker_model(spec.model)
        pin_threads()  # torch is loaded now
        crowd = model.generate(spec.scene, spec.duration, spec.controls, seed=spec.seed, fps=spec.fps,
                               progress=False, meters_per_pixel=spec.meters_per_pixel)
        out = Path(out_dir) / spec.output_name
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}")
        try:
            write_tracks(crowd, tmp, fmt="parquet", metadata=batch_metadata(crowd))
            os.replace(tmp, out)  # atomic: a killed task never leaves a complete-looking file
        finally:
            tmp.unlink(missing_ok=True)
    except Exception as exc:  # the spec's failure is its record, not the batch's
        return {**failed_record(spec, _one_line(exc), seconds=time.perf_counter() - t0), "worker": _worker()}
    return {"name": spec.name, "spec": spec.to_json_dict(), "output": spec.output_name, "status": "ok",
            "agents": int(crowd.n_agents), "rows": int(crowd.n_rows), "error": None,
            "seconds": time.perf_counter() - t0, "cpu_seconds": time.process_time() - c0, "worker": _worker()}


def batch_metadata(crowd: Any) -> Any:
    """The ``TrackMetadata`` a batch output records (world metres, the output rate, scene, ``crowdes batch``)."""
    from crowdes.io import TrackMetadata

    return TrackMetadata(coords=crowd.coords, fps=crowd.fps, scene=crowd.scene, source="crowdes batch")


def run_evaluation(pair: EvaluationPair) -> dict[str, Any]:
    """The eight metrics of one (generated, reference) pair; an error is returned as a failed record."""
    t0 = time.perf_counter()
    try:
        pin_threads()
        from crowdes.metrics import evaluate

        gen, ref, scene, length = read_pair_tracks(pair)
        report = evaluate(gen, ref, scene=scene, extent=pair.extent, length=length, grid=pair.grid)
    except Exception as exc:
        return {**failed_record(pair, _one_line(exc), seconds=time.perf_counter() - t0), "worker": _worker()}
    return {"name": pair.name, "pair": pair.to_json_dict(), "status": "ok", "error": None,
            "seconds": time.perf_counter() - t0, "worker": _worker(), "metrics": report.to_dict()}
