"""Where frames run: this process, a pool of threads or of worker processes, or Dask.

Frames are independent (the ocean at time t is closed-form and foam depends only
on t), so a sequence is a map of one picklable task over frame numbers. Each
backend yields results as frames finish; outputs do not depend on the backend or
the worker count, because every frame is computed the same way wherever it runs.

- serial: in this process (within-frame threads still use every core);
- threads: `workers` threads of this process, each with `threads` threads per item
  (Warp launches release the GIL); each pool thread is a worker of its own, with its
  own `worker_cache`. On an error or an interrupt no new item starts and the running
  ones finish, so what they write is whole;
- processes: `workers` spawned processes, each with `threads` threads per frame;
  a worker that dies takes its frame with it, and the frame is retried in a new
  pool (at most `retries` times);
- dask: tasks on a Dask distributed cluster, either an existing scheduler
  (`tcp://HOST:PORT`) or a local cluster started for the run; the scheduler
  retries tasks whose worker died. An existing scheduler is checked first, within
  `connect_timeout` seconds: the port must accept (refused is said at once), answer
  Dask's handshake and say it is a scheduler; anything else is one `SchedulerError`.

A task may come in two stages (`Staged`): ``produce(item)``, the computation, and
``finish(produced)``, its tail (writing the frame's files). The serial backend then
runs ``finish`` of item i on one writer thread while this thread produces item i + 1,
so the write and encode of a frame overlap the next frame's render; at most `depth`
produced items wait for the writer (memory stays bounded), results come in item
order, and on an error or an interrupt the writer finishes the item it holds (whole
files) and takes no other. Other backends call the task whole (``task(item)``).

`observe(callback)` reports, for every item that finishes, ``callback(item, seconds)``
with the seconds the task took where it ran (a per-frame timing for reports; for a
staged task, produce plus finish).
"""

from __future__ import annotations

import contextvars
import os
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from oceanwarp.util import interrupts

DEFAULT_CONNECT_TIMEOUT = 10.0
"""Seconds to reach an existing Dask scheduler and check that it is one [s]."""


class SchedulerError(RuntimeError):
    pass


@dataclass(frozen=True)
class Plan:
    workers: int = 1  # processes or threads (or local Dask workers)
    threads: int | None = None  # threads per frame inside each worker; None = share cores
    scheduler: str | None = None  # tcp://HOST:PORT of an existing Dask scheduler
    cluster: int | None = None  # start a local Dask cluster with this many workers
    retries: int = 3
    executor: str = "process"  # what `workers` > 1 are: "process" or "thread"
    connect_timeout: float = DEFAULT_CONNECT_TIMEOUT  # seconds to reach `scheduler`

    @property
    def backend(self) -> str:
        if self.scheduler or self.cluster:
            return "dask"
        if self.workers <= 1:
            return "serial"
        return "threads" if self.executor == "thread" else "processes"

    def threads_per_worker(self) -> int:
        if self.threads:
            return self.threads
        n = self.cluster or self.workers
        return max(1, (os.cpu_count() or 1) // max(1, n))


_WORKER_CACHE: dict[str, tuple] = {}
_THREAD = threading.local()  # .cache: the worker cache of a threads-backend pool thread


def worker_cache(slot: str, key, make: Callable):
    """The object a task keeps in this worker between frames (an ocean, a renderer):
    ``make()`` when ``key`` changed since the last call for ``slot``. One object per slot,
    so a worker that moves to another config frees the old one. A worker is a process,
    or a pool thread of the threads backend (which keeps its own objects)."""
    cache = getattr(_THREAD, "cache", None)
    if cache is None:
        cache = _WORKER_CACHE
    held = cache.get(slot)
    if held is None or held[0] != key:
        cache.pop(slot, None)  # free the old one before building the new one
        held = cache[slot] = (key, make())
    return held[1]


def default_plan(frames: int, workers: int | None = None, threads: int | None = None,
                 scheduler: str | None = None, cluster: str | None = None,
                 connect_timeout: float = DEFAULT_CONNECT_TIMEOUT) -> Plan:
    """Every core by default: one frame per core for sequences, threads for a still."""
    import math

    if not (isinstance(connect_timeout, (int, float)) and math.isfinite(connect_timeout)
            and connect_timeout > 0):
        raise SchedulerError(f"--connect-timeout: expected a positive number of seconds, "
                             f"got {connect_timeout!r}")
    cores = os.cpu_count() or 1
    n_cluster = None
    if cluster is not None:
        kind, _, n = cluster.partition(":")
        if kind != "local" or not n.isdigit() or int(n) < 1:
            raise SchedulerError(f"--cluster: expected local:N, got {cluster!r}")
        n_cluster = int(n)
    if scheduler is not None and not scheduler.startswith(("tcp://", "tls://", "inproc://",
                                                            "ws://", "wss://")):
        raise SchedulerError(f"--scheduler: expected tcp://HOST:PORT, got {scheduler!r}")
    if workers is None:
        workers = 1 if frames <= 1 else min(cores, frames)
    if workers < 1:
        raise SchedulerError(f"--workers must be >= 1, got {workers}")
    return Plan(workers=workers, threads=threads, scheduler=scheduler, cluster=n_cluster,
                connect_timeout=float(connect_timeout))


# --------------------------------------------------------------------------- timings


_OBSERVER: contextvars.ContextVar = contextvars.ContextVar("oceanwarp_observer",
                                                           default=None)


@contextmanager
def observe(callback: Callable[[object, float], None]):
    """Within the block, `run` calls ``callback(item, seconds)`` as each item finishes
    (in the thread that consumes `run`), with the seconds its task took where it ran."""
    token = _OBSERVER.set(callback)
    try:
        yield
    finally:
        _OBSERVER.reset(token)


@dataclass(frozen=True)
class _Timed:
    """`task`, returning (item, seconds, result): picklable, for workers and Dask."""

    task: Callable

    def __call__(self, item):
        t0 = time.perf_counter()
        result = self.task(item)
        return item, time.perf_counter() - t0, result


@runtime_checkable
class Staged(Protocol):
    """A task in two stages: ``task(item) == task.finish(task.produce(item))``."""

    def produce(self, item): ...

    def finish(self, produced): ...

    def __call__(self, item): ...


@dataclass(frozen=True)
class _TimedStaged:
    """`_Timed` of a `Staged` task, keeping its stages: (item, seconds, result), the
    seconds of produce plus finish."""

    task: Staged

    def produce(self, item):
        t0 = time.perf_counter()
        produced = self.task.produce(item)
        return item, time.perf_counter() - t0, produced

    def finish(self, produced):
        item, seconds, p = produced
        t0 = time.perf_counter()
        result = self.task.finish(p)
        return item, seconds + time.perf_counter() - t0, result

    def __call__(self, item):
        return self.finish(self.produce(item))


def run(task: Callable, items: Iterable, plan: Plan) -> Iterator:
    """Apply `task` to every item, yielding results in completion order."""
    observer = _OBSERVER.get()
    if observer is None:
        yield from _run(task, items, plan)
        return
    timed = _TimedStaged(task) if isinstance(task, Staged) else _Timed(task)
    for item, seconds, result in _run(timed, items, plan):
        observer(item, seconds)
        yield result


def _run(task: Callable, items: Iterable, plan: Plan) -> Iterator:
    items = list(items)
    if not items:
        return
    if plan.backend == "serial":
        if isinstance(task, Staged) and len(items) > 1 and STAGED_DEPTH > 0:
            yield from _run_staged(task, items, STAGED_DEPTH)
        else:
            for it in items:
                interrupts.check()  # one that something swallowed stops the run here
                yield task(it)
    elif plan.backend == "threads":
        yield from _run_threads(task, items, plan)
    elif plan.backend == "processes":
        yield from _run_processes(task, items, plan)
    else:
        yield from _run_dask(task, items, plan)


STAGED_DEPTH = 1
"""Produced items that may wait for the writer thread of `_run_staged` [items]: with
one, a frame is written while the next renders, and a third waits for neither; 0
turns the writer thread off (each item whole in turn, for comparisons)."""


def _run_staged(task: Staged, items: list, depth: int = 1) -> Iterator:
    """`task.produce` of each item in this thread, `task.finish` on one writer thread,
    results in item order. An error in either stage, an interrupt or a consumer that
    stops early: nothing new is produced, the writer finishes the item it holds and
    takes no other, and the error is raised here."""
    import queue

    todo: queue.Queue = queue.Queue(maxsize=depth)
    done: queue.Queue = queue.Queue()
    stop = threading.Event()
    _END = object()

    def writer() -> None:
        while True:
            produced = todo.get()
            if produced is _END:
                return
            if stop.is_set():
                continue  # drain without finishing: the run is ending
            try:
                done.put((True, task.finish(produced)))
            except BaseException as e:  # noqa: BLE001 - raised in the consuming thread
                stop.set()
                done.put((False, e))

    def take(block: bool):
        ok, value = done.get(block=block)
        if not ok:
            raise value
        return value

    thread = threading.Thread(target=writer, name="oceanwarp-writer", daemon=True)
    thread.start()
    pending = 0  # produced, not yet yielded
    try:
        for it in items:
            interrupts.check()
            produced = task.produce(it)
            while True:  # hand it over, yielding what the writer finished meanwhile
                try:
                    todo.put(produced, timeout=0.05)
                    break
                except queue.Full:
                    while not done.empty():
                        pending -= 1
                        yield take(False)
            pending += 1
            while not done.empty():
                pending -= 1
                yield take(False)
        while pending:
            pending -= 1
            yield take(True)
    except BaseException:
        stop.set()
        raise
    finally:
        todo.put(_END)  # the writer ends after the item it holds (whole files)
        thread.join()


def _own_cache() -> None:
    _THREAD.cache = {}


def _run_threads(task, items, plan: Plan):
    from concurrent.futures import ThreadPoolExecutor, as_completed

    pool = ThreadPoolExecutor(max_workers=min(plan.workers, len(items)),
                              thread_name_prefix="oceanwarp-worker", initializer=_own_cache)
    try:
        futures = [pool.submit(task, it) for it in items]
        for fut in as_completed(futures):
            yield fut.result()
    finally:
        # normally a no-op; after an error, an interrupt or a consumer that stopped
        # early: start no other item, and wait for the running ones (whole files)
        pool.shutdown(wait=True, cancel_futures=True)


def _run_processes(task, items, plan: Plan):
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    pending = list(items)
    attempts = 0
    ctx = mp.get_context("spawn")  # never fork a process that holds Warp state
    while pending:
        broken = []
        with ProcessPoolExecutor(max_workers=min(plan.workers, len(pending)),
                                 mp_context=ctx) as pool:
            futures = {pool.submit(task, it): it for it in pending}
            try:
                for fut in as_completed(futures):
                    try:
                        result = fut.result()
                    except BrokenProcessPool:
                        broken.append(futures[fut])
                        continue
                    yield result
            except BaseException:
                for f in futures:
                    f.cancel()
                raise
        if broken:
            attempts += 1
            if attempts > plan.retries:
                raise SchedulerError(f"worker processes died {attempts} times; giving up on "
                                     f"items {sorted(broken)}")
        pending = broken


def _run_dask(task, items, plan: Plan):
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError as e:
        raise SchedulerError("Dask is not installed: pip install 'oceanwarp[dask]'") from e
    cluster = None
    if plan.scheduler:
        client = connect(plan.scheduler, plan.connect_timeout)
    else:
        cluster = LocalCluster(n_workers=plan.cluster, threads_per_worker=1, processes=True,
                               dashboard_address=None, host="127.0.0.1")
        client = Client(cluster)
    try:
        futures = client.map(task, items, pure=False, retries=plan.retries)
        for fut in as_completed(futures):
            yield fut.result()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


# --------------------------------------------------------------------------- connecting


def _one_line(e: BaseException) -> str:
    text = " ".join(str(e).split()) or type(e).__name__
    return text if len(text) <= 200 else text[:197] + "..."


def probe_scheduler(address: str, timeout: float = DEFAULT_CONNECT_TIMEOUT) -> dict:
    """Check that `address` is a Dask scheduler, within `timeout` seconds in all; returns
    its identity (``n_workers`` ...) or raises a one-line `SchedulerError`.

    1. a TCP connection (for tcp://, tls://, ws://, wss://): "connection refused" at once,
       an unknown host or an unreachable network as the system says it;
    2. for tcp://, Dask's handshake and an ``identity`` request, under one deadline: a
       port that accepts and stays silent, or answers something else (an HTTP server),
       is "not a Dask scheduler", never a hang or a traceback.
    """
    import socket

    from distributed.comm.addressing import parse_address, parse_host_port

    where = f"--scheduler {address}"
    deadline = time.monotonic() + timeout
    try:
        scheme, loc = parse_address(address, strict=True)
        host, port = parse_host_port(loc) if scheme != "inproc" else (None, None)
    except (ValueError, TypeError) as e:
        raise SchedulerError(f"{where}: expected tcp://HOST:PORT ({_one_line(e)})") from None
    if host is not None:
        if port is None:
            raise SchedulerError(f"{where}: no port; expected tcp://HOST:PORT")
        try:
            with socket.create_connection((host, int(port)), timeout=timeout):
                pass
        except ConnectionRefusedError:
            raise SchedulerError(f"{where}: connection refused (nothing listens on "
                                 f"{host}:{port})") from None
        except socket.gaierror as e:
            raise SchedulerError(f"{where}: unknown host {host!r} ({e.strerror})") from None
        except TimeoutError:
            raise SchedulerError(f"{where}: no answer from {host}:{port} within "
                                 f"{timeout:g} s (--connect-timeout)") from None
        except OSError as e:
            raise SchedulerError(f"{where}: cannot connect: "
                                 f"{e.strerror or _one_line(e)}") from None
    if scheme != "tcp":
        return {}
    left = max(0.1, deadline - time.monotonic())
    outcome: dict = {}

    async def handshake():
        from distributed.comm import connect as dask_connect

        comm = await dask_connect(address, timeout=left)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    def work():
        import asyncio

        try:
            outcome["identity"] = asyncio.run(asyncio.wait_for(handshake(), left))
        except BaseException as e:  # noqa: BLE001 - every failure becomes one line
            outcome["error"] = e

    # its own thread and event loop: works under a running loop too, and a probe that
    # somehow outlives its deadline is left behind instead of hanging the run
    t = threading.Thread(target=work, name="oceanwarp-probe", daemon=True)
    t.start()
    t.join(left + 2.0)
    if t.is_alive() or isinstance(outcome.get("error"), TimeoutError):
        raise SchedulerError(f"{where}: not a Dask scheduler: the port accepts but gave no "
                             f"Dask handshake within {timeout:g} s (--connect-timeout)")
    if "error" in outcome:
        e = outcome["error"]
        if isinstance(e, ConnectionRefusedError):
            raise SchedulerError(f"{where}: connection refused") from None
        if isinstance(e, OSError):  # distributed's CommClosedError too
            why = f"it closed the connection during the handshake ({_one_line(e)})"
        else:  # bytes read as Dask frames: absurd lengths (MemoryError), bad msgpack
            why = f"its answer is not Dask's protocol ({type(e).__name__})"
        raise SchedulerError(f"{where}: not a Dask scheduler: {why}") from None
    ident = outcome.get("identity")
    if not isinstance(ident, dict) or ident.get("type") != "Scheduler":
        kind = ident.get("type") if isinstance(ident, dict) else type(ident).__name__
        raise SchedulerError(f"{where}: not a Dask scheduler (it says it is a {kind}); "
                             f"give the scheduler's address")
    return ident


def connect(address: str, timeout: float = DEFAULT_CONNECT_TIMEOUT):
    """A `distributed.Client` of the scheduler at `address`, checked by `probe_scheduler`
    first; every failure is one `SchedulerError` line."""
    import sys

    ident = probe_scheduler(address, timeout)
    try:
        from distributed import Client

        client = Client(address, timeout=f"{timeout}s")
    except Exception as e:  # noqa: BLE001 - every failure becomes one line
        raise SchedulerError(f"--scheduler {address}: cannot connect: "
                             f"{type(e).__name__}: {_one_line(e)}") from None
    if ident.get("n_workers") == 0:
        print(f"oceanwarp: warning: --scheduler {address} has no workers yet; frames wait "
              "until one joins", file=sys.stderr, flush=True)
    return client
