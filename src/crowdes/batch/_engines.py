"""The three engines: a local process pool, Ray tasks, Dask futures; the same contract for each.

``run(fn, items, ...)`` calls ``fn(item)`` (a picklable module-level callable returning a record
dict; it catches the item's own errors) once per item, at most ``workers`` at a time, and hands
each result to ``on_done(index, record)`` in the driver as it arrives. A task lost with its
worker (killed, out of memory, crashed) is retried where the engine can tell it apart (Ray's
``max_retries`` on worker death, Dask's allowed failures, the local pool's isolated rerun) and
is otherwise reported through ``fail(item, why)``; the other tasks go on.
"""

from __future__ import annotations

import collections
import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from crowdes.batch._task import init_worker
from crowdes.errors import ValidationError

__all__ = ["ENGINES", "check_engine", "run"]

ENGINES = ("local", "ray", "dask")
OnDone = Callable[[int, dict[str, Any]], None]
Fail = Callable[[Any, str], dict[str, Any]]
_DIED = ("the worker process died while running this task (killed, out of memory or crashed){}; the other "
         "tasks went on")
# Ray's object store for a cluster crowdes starts: outputs are written by the workers, results are small
_RAY_OBJECT_STORE_BYTES = 200 * 2**20
# times Ray reruns a task whose worker died (not an exception of the task: that is its record)
_RAY_RETRIES = 2


def run(engine: str, fn: Callable[[Any], dict[str, Any]], items: Sequence[Any], *, workers: int | None,
        on_done: OnDone, fail: Fail, address: str | None = None, client: Any = None) -> None:
    """Run ``fn`` over ``items`` on ``engine`` (see the module doc); returns when every item is reported."""
    check_engine(engine, workers=workers, address=address, client=client)
    if not items:
        return
    if engine == "local":
        _run_local(fn, items, workers or os.cpu_count() or 1, on_done, fail)
    elif engine == "ray":
        _run_ray(fn, items, workers, on_done, fail, address)
    else:
        _run_dask(fn, items, workers, on_done, fail, address, client)


def check_engine(engine: str, *, workers: int | None, address: str | None, client: Any) -> None:
    """ValidationError for an unknown engine, a bad worker count, or an address / client the engine cannot use."""
    if engine not in ENGINES:
        raise ValidationError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValidationError(f"workers must be a whole number >= 1, got {workers!r}")
    if engine == "local" and (address is not None or client is not None):
        raise ValidationError("address= and client= are for the ray and dask engines, not 'local'")
    if client is not None and engine != "dask":
        raise ValidationError("client= is a dask.distributed Client (engine='dask')")
    if engine != "local":
        import importlib.util

        if importlib.util.find_spec({"ray": "ray", "dask": "distributed"}[engine]) is None:
            raise ValidationError(f"engine {engine!r} needs the {engine} extra: pip install \"crowdes[{engine}]\"")


def _import(extra: str, module: str) -> Any:
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise ValidationError(f"engine {extra!r} needs the {extra} extra: pip install \"crowdes[{extra}]\"") from None


# --------------------------------------------------------------------------- local pool
# what the forkserver imports once, so that each worker it forks starts with them loaded (~0.1 s, not seconds)
_PRELOAD = ["crowdes.batch._task", "torch", "crowdes.pipeline", "crowdes.io"]


def _context() -> Any:
    """forkserver where there is one (Linux, macOS): workers are forked from a clean server process that
    has imported torch and crowdes but never run a thread pool; spawn elsewhere (a fresh interpreter)."""
    if "forkserver" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(_PRELOAD)
        return ctx
    return multiprocessing.get_context("spawn")  # pragma: no cover - Windows


def _pool(workers: int) -> ProcessPoolExecutor:
    return ProcessPoolExecutor(max_workers=workers, mp_context=_context(), initializer=init_worker)


def _run_local(fn: Callable[[Any], dict[str, Any]], items: Sequence[Any], workers: int, on_done: OnDone,
               fail: Fail) -> None:
    """A process pool with ``workers`` tasks in flight; when a worker dies, the pool breaks and every task
    in flight is suspect: each is rerun alone (a one-worker pool), so only the one that kills its worker
    fails, the others finish."""
    queue = collections.deque(range(len(items)))
    suspects: list[int] = []
    while queue:
        pool = _pool(min(workers, len(queue)))
        try:
            inflight: dict[Future[dict[str, Any]], int] = {}
            broken = False
            while (queue or inflight) and not broken:
                while queue and len(inflight) < workers:
                    i = queue.popleft()
                    try:
                        inflight[pool.submit(fn, items[i])] = i
                    except BrokenProcessPool:  # a worker died since the last wait: this task never ran
                        queue.appendleft(i)
                        broken = True
                        break
                if broken:
                    break
                done, _ = wait(inflight, return_when=FIRST_COMPLETED)
                for f in done:
                    i = inflight.pop(f)
                    try:
                        rec = f.result()
                    except BrokenProcessPool:
                        suspects.append(i)
                        broken = True
                    except Exception as exc:  # e.g. an item that cannot be pickled
                        on_done(i, fail(items[i], f"{type(exc).__name__}: {exc}"))
                    else:
                        on_done(i, rec)
            suspects.extend(inflight.values())
        finally:  # Ctrl-C: queued tasks are dropped, not run
            pool.shutdown(wait=True, cancel_futures=True)
        _run_alone(fn, items, sorted(suspects), on_done, fail)
        suspects = []


def _run_alone(fn: Callable[[Any], dict[str, Any]], items: Sequence[Any], idx: Sequence[int], on_done: OnDone,
               fail: Fail) -> None:
    """Rerun the suspects of a broken pool one at a time; one that kills its worker alone has failed."""
    pool: ProcessPoolExecutor | None = None
    try:
        for i in idx:
            pool = pool or _pool(1)
            try:
                on_done(i, pool.submit(fn, items[i]).result())
            except BrokenProcessPool:
                on_done(i, fail(items[i], _DIED.format(", also when run alone")))
                pool.shutdown(wait=True)
                pool = None
            except Exception as exc:
                on_done(i, fail(items[i], f"{type(exc).__name__}: {exc}"))
    finally:
        if pool is not None:
            pool.shutdown(wait=True)


def _lost(exc: BaseException, tries: str) -> str:
    """The record's error for a task the engine gave up on: a dead worker said so, anything else named."""
    name = type(exc).__name__
    if name in ("WorkerCrashedError", "KilledWorker", "NodeDiedError", "ActorDiedError"):
        return _DIED.format(f" ({name}, {tries})")
    text = " ".join(str(exc).split())[:500]
    return f"{name}: {text}"


# --------------------------------------------------------------------------- ray
def _call(fn: Callable[[Any], dict[str, Any]], item: Any) -> dict[str, Any]:
    return fn(item)


def _run_ray(fn: Callable[[Any], dict[str, Any]], items: Sequence[Any], workers: int | None, on_done: OnDone,
             fail: Fail, address: str | None) -> None:
    """Ray tasks (one CPU each); a cluster is started (and shut down) only without ``address`` and when
    none is connected; ``workers`` caps the tasks in flight (default: the cluster's CPUs)."""
    ray = _import("ray", "ray")
    own = False
    if address is not None:
        if not ray.is_initialized():
            ray.init(address=address, log_to_driver=False)
            own = True  # our connection (not the cluster): disconnect at the end
    elif not ray.is_initialized():
        ray.init(num_cpus=workers or os.cpu_count() or 1, include_dashboard=False, log_to_driver=False,
                 object_store_memory=_RAY_OBJECT_STORE_BYTES)
        own = True
    try:
        task = ray.remote(num_cpus=1, max_retries=_RAY_RETRIES, retry_exceptions=False)(_call)
        cap = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        fn_ref = ray.put(fn)
        queue = collections.deque(range(len(items)))
        inflight: dict[Any, int] = {}
        while queue or inflight:
            while queue and len(inflight) < cap:
                i = queue.popleft()
                inflight[task.remote(fn_ref, items[i])] = i
            ready, _ = ray.wait(list(inflight), num_returns=1)
            for ref in ready:
                i = inflight.pop(ref)
                try:
                    rec = ray.get(ref)
                except ray.exceptions.RayError as exc:  # e.g. the worker died on every try
                    rec = fail(items[i], _lost(exc, f"{_RAY_RETRIES + 1} tries"))
                on_done(i, rec)
    finally:
        if own:
            ray.shutdown()


# --------------------------------------------------------------------------- dask
def _run_dask(fn: Callable[[Any], dict[str, Any]], items: Sequence[Any], workers: int | None, on_done: OnDone,
              fail: Fail, address: str | None, client: Any) -> None:
    """Dask futures on ``client``, else a ``Client(address)``, else a ``LocalCluster`` of ``workers``
    one-thread worker processes that is closed at the end; ``workers`` caps the tasks in flight."""
    distributed = _import("dask", "dask.distributed")
    cluster = None
    own_client = client is None
    if client is None:
        if address is not None:
            client = distributed.Client(address)
        else:
            cluster = distributed.LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                                               processes=True, dashboard_address=None)
            client = distributed.Client(cluster)
    try:
        cap = workers or max(1, sum(client.nthreads().values()))
        queue = collections.deque(range(len(items)))
        keys: dict[str, int] = {}
        done_iter = distributed.as_completed()

        def submit() -> None:
            i = queue.popleft()
            f = client.submit(fn, items[i], pure=False)
            keys[f.key] = i
            done_iter.add(f)

        for _ in range(min(cap, len(queue))):
            submit()
        for f in done_iter:
            i = keys.pop(f.key)
            try:
                rec = f.result()
            except Exception as exc:  # KilledWorker: its worker died on every allowed try
                rec = fail(items[i], _lost(exc, "every allowed try"))
            f.release()
            on_done(i, rec)
            if queue:
                submit()
    finally:
        if own_client:
            client.close()
        if cluster is not None:
            cluster.close()
