"""One executor for the sweeps (robustness Monte Carlo, OCP problem sweeps, identification bootstrap):
serial, local processes (the default) or a Dask distributed cluster.

    with Executor(scheduler=None, workers=None) as ex:     # local processes, one per core
        rows = ex.map(run_one, items)                       # ordered like items
        rows = ex.map(run_one, items, common=plan)          # run_one(plan, item); plan sent once per chunk

``workers`` = 1 runs in this process (``kind`` "serial"); ``scheduler`` = a Dask address
(``tcp://host:8786``) runs on that cluster (``kind`` "dask", needs ``pip install -e '.[cluster]'``).
What goes to a worker is pickled: ``fn`` must be a module-level function and its arguments plain data
(arrays, numbers, dataclasses, a model's name and root); never a CasADi function, a built OCP or a
MuJoCo object: a worker rebuilds those itself (and may keep them per process, see :func:`worker_cache`).
Each item carries its own seed, so a result does not depend on the executor, the worker or the order.

Errors are named, never a hang: :class:`SchedulerError` (a scheduler that cannot be reached within
``timeout`` s, or Dask not installed), :class:`TaskError` (an item whose function raised: its index,
the item and the error; the other items are cancelled), :class:`WorkerDied` (a worker process was
killed or crashed, e.g. out of memory or a fault in C code).
"""
from __future__ import annotations

import concurrent.futures as cf
import math
import multiprocessing as mp
import os
import re
import signal
import socket
import sys
import threading
import traceback
from dataclasses import dataclass, replace

__all__ = ["Executor", "ExecutorError", "SchedulerError", "TaskError", "WorkerDied", "default_workers",
           "max_local_workers", "check_workers", "worker_cache", "worker_problem"]

#: BLAS / OpenMP pools of a worker: one thread each (the workers already use the cores)
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


class ExecutorError(RuntimeError):
    """A sweep that could not run to its end (the message says which item or which scheduler)."""


_ADDRESS = re.compile(r"^(?:(tcp|tls)://)?(\[[0-9a-fA-F:]+\]|[A-Za-z0-9_.-]+):(\d{1,5})/?$")


def _address(address: str) -> tuple[str, int]:
    """(host, port) of a scheduler address ``[tcp://]host:port`` (``tls://`` too; an IPv6 host in
    brackets); SchedulerError naming it otherwise, before anything connects."""
    m = _ADDRESS.match(str(address).strip())
    if not m or not (0 < int(m.group(3)) < 65536):
        raise SchedulerError(f"--scheduler {address!r}: not a scheduler address; use tcp://HOST:PORT (e.g. "
                             "tcp://10.0.0.5:8786)")
    return m.group(2).strip("[]"), int(m.group(3))


def _quiet_failed_clients() -> None:
    """A Dask Client whose construction failed complains from its __del__ when collected (an 'Exception
    ignored in Client.__del__' traceback after our own error message): drop exactly those."""
    previous = sys.unraisablehook
    if getattr(previous, "_standup", False):
        return

    def hook(u):
        if "Client.__del__" in repr(getattr(u, "object", "")) or "Client.__del__" in str(getattr(u, "err_msg", "")):
            return
        previous(u)
    hook._standup = True
    sys.unraisablehook = hook


class SchedulerError(ExecutorError):
    """The Dask scheduler cannot be reached (or Dask is not installed)."""


class TaskError(ExecutorError):
    """An item's function raised: ``index``, ``item`` (its text), ``error_type``, ``error`` and the
    worker's ``remote_traceback``."""

    def __init__(self, index, item_text, error_type, error, remote_traceback=""):
        self.index, self.item, self.error_type, self.error = index, item_text, error_type, error
        self.remote_traceback = remote_traceback
        super().__init__(f"item {index} ({item_text}) failed: {error_type}: {error}")


class WorkerDied(ExecutorError):
    """A worker process ended while running items (killed, out of memory, a crash in C code)."""


def default_workers() -> int:
    """The cores this process may use (``os.sched_getaffinity``, else ``os.cpu_count``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:          # pragma: no cover  (not Linux)
        return max(1, os.cpu_count() or 1)


#: local processes per core at most: the sweeps are CPU-bound, so more processes than cores only cost
#: memory (a MuJoCo or OCP worker holds 100-200 MB) and start-up time; more machines: a Dask scheduler
MAX_WORKERS_PER_CORE = 4


def max_local_workers() -> int:
    """The most local worker processes an :class:`Executor` starts: :data:`MAX_WORKERS_PER_CORE` per core
    this process may use."""
    return MAX_WORKERS_PER_CORE * default_workers()


def check_workers(workers, name: str = "workers =") -> int:
    """``workers`` (local processes: an integer >= 0, 0 or None: one per core) as an int, or ValueError
    starting with ``name`` (e.g. ``--workers``): not an integer, negative, or above :func:`max_local_workers`."""
    if workers is None:
        return 0
    if not (isinstance(workers, int) and not isinstance(workers, bool) and workers >= 0):
        raise ValueError(f"{name} {workers!r}: an integer >= 0 (0: one per core)")
    if workers > max_local_workers():
        cores = default_workers()
        raise ValueError(f"{name} {workers}: more local worker processes than this machine can use (at most "
                         f"{max_local_workers()}: {MAX_WORKERS_PER_CORE} per core, {cores} core{'s' * (cores != 1)} "
                         "here; 0: one per core); for more, run the sweeps on a Dask cluster (--scheduler)")
    return workers


_CACHE: dict = {}


def worker_cache(key, build):
    """``build()`` once per process for ``key`` (a built OCP, a compiled library): what a worker
    rebuilds from plain data and keeps for the next items it runs."""
    if key not in _CACHE:
        _CACHE[key] = build()
    return _CACHE[key]


def worker_problem(problem):
    """A :class:`ocp.problem.StandupProblem` received by a worker, with its model loaded there by name and
    root (:meth:`derive.Model.load`: generated code checked, not stale) and refused (:class:`ValueError`)
    if the worker's generated model is not the one the problem was made with."""
    from derive import Model
    model = Model.load(problem.model.name, problem.model.root)
    if model.hash != problem.model.hash:
        raise ValueError(f"model {model.name!r}: this worker's generated code in {model.root} has hash "
                         f"{model.hash[:16]}, the problem was made with {problem.model.hash[:16]}: install the "
                         "same version of the project on every worker")
    return problem if model is problem.model else replace(problem, model=model)


# what runs on a worker ---------------------------------------------------------------------------------
@dataclass
class _Failure:
    index: int
    error_type: str
    error: str
    tb: str


def _init_worker():
    signal.signal(signal.SIGINT, signal.SIG_IGN)     # Ctrl-C is the parent's: it ends the workers
    for var in THREAD_VARIABLES:
        os.environ.setdefault(var, "1")


def _run_chunk(fn, has_common, common, chunk):
    """fn over ``chunk`` [(index, item)]: (results, None) or (results so far, _Failure)."""
    out = []
    for i, item in chunk:
        try:
            out.append(fn(common, item) if has_common else fn(item))
        except Exception as exc:            # noqa: BLE001  reported to the caller with the item
            return out, _Failure(i, type(exc).__name__, str(exc), traceback.format_exc())
    return out, None


def _text(item, limit=200) -> str:
    try:
        s = repr(item)
    except Exception:                        # noqa: BLE001
        s = f"<{type(item).__name__}>"
    return s if len(s) <= limit else s[:limit] + "..."


class Executor:
    """``map(fn, items)`` in order, serially, on local processes or on a Dask cluster (see the module).

    scheduler : a Dask scheduler address (``tcp://host:port``); None or "" runs locally.
    workers : local processes; None or 0: one per core (:func:`default_workers`); 1: in this process;
        at most :func:`max_local_workers` (ValueError above it); a map starts no more processes than it
        has items.  With a scheduler, the cluster's workers are used (``workers`` is ignored).
    timeout : [s] to reach the scheduler (default :attr:`CONNECT_TIMEOUT_S`).
    chunks_per_worker : items are sent in about this many chunks per worker, of at most
        :attr:`MAX_CHUNK` items (``common`` goes once per chunk, not once per item; more chunks balance
        uneven items better).
    """

    #: [s] to reach a scheduler when no ``timeout`` is given
    CONNECT_TIMEOUT_S = 10.0
    #: at most this many items a chunk: the last chunks do not leave workers idle, progress is frequent
    MAX_CHUNK = 8

    def __init__(self, scheduler: str | None = None, workers: int | None = None, timeout: float | None = None,
                 chunks_per_worker: int = 4):
        if not (scheduler or "").strip():
            check_workers(workers)
        elif workers is not None and not (isinstance(workers, int) and not isinstance(workers, bool) and workers >= 0):
            raise ValueError(f"workers = {workers!r}: an integer >= 0 (0: one per core)")
        timeout = self.CONNECT_TIMEOUT_S if timeout is None else timeout
        if not (timeout > 0):
            raise ValueError(f"timeout = {timeout!r}: must be > 0 s")
        self.scheduler = (scheduler or "").strip() or None
        self.timeout = float(timeout)
        self.chunks_per_worker = max(1, int(chunks_per_worker))
        self._client = None
        self._pool = None
        if self.scheduler:
            self.kind = "dask"
            self._connect()
            self.workers = max(1, sum(self._client.nthreads().values()))
        else:
            self.workers = workers or default_workers()
            self.kind = "serial" if self.workers == 1 else "processes"

    @classmethod
    def from_config(cls, cfg: dict, scheduler: str | None = None, workers: int | None = None) -> "Executor":
        """The executor of a configuration's ``[compute]`` table (scheduler, workers), the arguments
        given here taking precedence (the command line's ``--scheduler``, ``--workers``)."""
        c = cfg.get("compute", {})
        return cls(scheduler or c.get("scheduler") or None, workers or c.get("workers") or None)

    def __repr__(self):
        where = f" at {self.scheduler}" if self.scheduler else ""
        return f"Executor({self.kind}{where}, {self.workers} worker{'s' * (self.workers != 1)})"

    def describe(self, tasks: int | None = None) -> str:
        """``serial``, ``2 local processes`` or ``Dask at ADDRESS (W workers)``; with ``tasks``, the
        local processes a map of that many items starts (no more than its items)."""
        if self.kind == "dask":
            return f"Dask at {self.scheduler} ({self.workers} worker threads)"
        if self.kind == "serial":
            return "serial (this process)"
        n = self.workers if tasks is None else max(1, min(self.workers, int(tasks)))
        return f"{n} local process{'es' * (n != 1)}" + (f" (one per task; {self.workers} allowed)" if n < self.workers else "")

    # lifetime ---------------------------------------------------------------------------------------
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        if self._client is not None:
            try:
                self._client.close(timeout=self.timeout)
            except Exception:                # noqa: BLE001  the scheduler already gone
                pass
            self._client = None

    def _connect(self):
        host, port = _address(self.scheduler)
        try:
            from distributed import Client
        except ImportError:
            raise SchedulerError(f"--scheduler {self.scheduler}: the Dask client is not installed "
                                 "(pip install -e '.[cluster]')") from None
        try:    # nothing listening: say so at once, not after the client's own timeout
            socket.create_connection((host, port), timeout=min(self.timeout, 5.0)).close()
        except OSError as exc:
            raise SchedulerError(f"--scheduler {self.scheduler}: nothing answers at {host}:{port} "
                                 f"({exc.strerror or type(exc).__name__})") from None
        _quiet_failed_clients()
        # something listens: the Dask handshake, in a thread with a deadline (a listener that is not a
        # Dask scheduler may accept and never answer, or answer garbage the client chokes on)
        box: dict = {}

        def attempt():
            try:
                box["client"] = Client(self.scheduler, timeout=self.timeout, set_as_default=False)
            except BaseException as exc:      # noqa: BLE001  reported below, whatever it is
                box["error"] = exc
        th = threading.Thread(target=attempt, name="dask-connect", daemon=True)
        th.start()
        th.join(self.timeout + 5.0)
        if "client" in box:
            self._client = box["client"]
            return
        exc = box.get("error")
        why = (f"{type(exc).__name__}: {str(exc)[:200]}" if exc is not None
               else f"no answer within {self.timeout + 5.0:g} s")
        raise SchedulerError(f"--scheduler {self.scheduler}: {host}:{port} accepts connections but is not a "
                             f"Dask scheduler that answers ({why})") from None

    def _processes(self):
        """The pool of up to ``workers`` processes; with the forkserver / spawn start methods it starts a
        process only when a submitted chunk finds none idle, so a map of n chunks starts at most n."""
        if self._pool is None:
            method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
            self._pool = cf.ProcessPoolExecutor(self.workers, mp_context=mp.get_context(method),
                                                initializer=_init_worker)
        return self._pool

    def _kill(self):
        """End the pool's processes now (an error or an interrupt: running items are not waited for)."""
        pool, self._pool = self._pool, None
        if pool is None:
            return
        for p in list((getattr(pool, "_processes", None) or {}).values()):
            if p.is_alive():
                p.terminate()
        pool.shutdown(wait=True, cancel_futures=True)

    # the one operation --------------------------------------------------------------------------------
    def map(self, fn, items, common=None, progress=None) -> list:
        """``[fn(item) for item in items]`` (``fn(common, item)`` when ``common`` is given), in order.

        ``progress(done, total)`` is called as items complete.  Raises :class:`TaskError` for the first
        item whose function raised (the others are cancelled), :class:`WorkerDied` when a worker ends."""
        items = list(items)
        has_common = common is not None
        if not items:
            return []
        if self.kind == "serial":
            out = []
            for i, item in enumerate(items):
                res, fail = _run_chunk(fn, has_common, common, [(i, item)])
                if fail is not None:
                    raise self._error(fail, items)
                out += res
                if progress:
                    progress(i + 1, len(items))
            return out
        size = max(1, min(self.MAX_CHUNK, math.ceil(len(items) / (self.workers * self.chunks_per_worker))))
        chunks = [list(enumerate(items))[k:k + size] for k in range(0, len(items), size)]
        if self.kind == "dask":
            return self._map_dask(fn, has_common, common, chunks, items, progress)
        return self._map_processes(fn, has_common, common, chunks, items, progress)

    def _error(self, fail: _Failure, items) -> TaskError:
        return TaskError(fail.index, _text(items[fail.index]), fail.error_type, fail.error, fail.tb)

    def _collect(self, k, value, chunks, results, items):
        res, fail = value
        if fail is not None:
            raise self._error(fail, items)
        results[k] = res
        return len(res)

    def _map_processes(self, fn, has_common, common, chunks, items, progress):
        from concurrent.futures.process import BrokenProcessPool
        pool = self._processes()
        results = [None] * len(chunks)
        futs = {}
        try:
            try:
                for k, ch in enumerate(chunks):
                    futs[pool.submit(_run_chunk, fn, has_common, common, ch)] = k
                done = 0
                for f in cf.as_completed(futs):
                    k = futs[f]
                    done += self._collect(k, f.result(), chunks, results, items)
                    if progress:
                        progress(done, len(items))
            except BrokenProcessPool:
                # a dead worker breaks the whole pool (seen by a chunk's result, or by the submission of a
                # later chunk when it died early): every unfinished chunk fails, in any order, so which item
                # killed it is not known; name the items that had not finished
                left = [ch for j, ch in enumerate(chunks) if results[j] is None]
                spans = ", ".join(f"{ch[0][0]}" if len(ch) == 1 else f"{ch[0][0]}-{ch[-1][0]}" for ch in left[:8])
                more = f" and {len(left) - 8} more chunks" if len(left) > 8 else ""
                first = left[0][0][0]
                raise WorkerDied(f"a worker process died (killed, out of memory or a crash in C code) while "
                                 f"running one of the unfinished items {spans}{more} (first: "
                                 f"{_text(items[first])})") from None
        except BaseException:
            self._kill()
            raise
        return [r for res in results for r in res]

    def _map_dask(self, fn, has_common, common, chunks, items, progress):
        from distributed import as_completed
        client = self._client
        results = [None] * len(chunks)
        try:
            shared = client.scatter(common, broadcast=True, hash=False) if has_common else None
            futs = [client.submit(_run_chunk, fn, has_common, shared, ch, pure=False) for ch in chunks]
        except (OSError, TimeoutError) as exc:
            raise SchedulerError(f"--scheduler {self.scheduler}: lost the Dask scheduler ({type(exc).__name__}: "
                                 f"{exc})") from None
        index = {f.key: k for k, f in enumerate(futs)}
        try:
            done = 0
            for f in as_completed(futs, loop=client.loop):
                k = index[f.key]
                try:
                    value = f.result()
                except Exception as exc:     # noqa: BLE001  KilledWorker, a lost scheduler, unpicklable input
                    first = chunks[k][0][0]
                    what = type(exc).__name__
                    if what == "KilledWorker":
                        # the first chunk Dask gives up on need not be the one that kills its workers (a worker
                        # holds several; each it held fails): name every unfinished chunk, this one first
                        left = [chunks[k]] + [ch for j, ch in enumerate(chunks)
                                              if results[j] is None and j != k and futs[j].status != "finished"]
                        spans = ", ".join(f"{ch[0][0]}-{ch[-1][0]}" for ch in left[:8])
                        more = f" and {len(left) - 8} more chunks" if len(left) > 8 else ""
                        raise WorkerDied(f"Dask workers died running one of the unfinished items {spans}{more} "
                                         f"(first: {_text(items[first])}): {exc}") from None
                    raise ExecutorError(f"items {first}-{chunks[k][-1][0]} (first: {_text(items[first])}) could not "
                                        f"run on the Dask cluster at {self.scheduler}: {what}: {exc}") from None
                done += self._collect(k, value, chunks, results, items)
                if progress:
                    progress(done, len(items))
        except BaseException:
            client.cancel(futs)
            raise
        return [r for res in results for r in res]
