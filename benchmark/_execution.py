"""Running the rows: worker processes from a fork server, timeouts, progress, Dask.

A worker that dies is replaced, and the same holds on a Dask cluster. Only the parent writes the CSV.

Part of ``jdr bench`` (:mod:`benchmark.bench`).
"""

from __future__ import annotations

import functools
import os
import signal
import time
from multiprocessing import get_context
from multiprocessing.connection import wait as wait_for

from jdr.environment import capture, environment_id
from jdr.errors import JdrInputError

from ._protocols import _WORKER, _init_worker, _run_row
from ._results import BenchSummary, _ResultFile
from ._specs import BenchConfig


def _set_parent_death_signal() -> None:
    """Linux: the kernel kills this worker when the parent dies (a SIGKILLed bench leaves no orphan)."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _worker_main(conn, init_args) -> None:
    """A worker: open the dataset, say ready, then compute each task received until told to stop."""
    _set_parent_death_signal()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    _init_worker(*init_args)
    conn.send("ready")
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        row = _run_row(task, started=lambda: conn.send("started"))
        try:
            conn.send(row)
        except (EOFError, OSError, BrokenPipeError):
            return


@functools.cache
def _worker_context():
    """Workers come from a fork server that has imported jdr, colour-demosaicing and the CIEDE2000 kernel once.

    A new (or replacement) worker starts in milliseconds instead of the 1.5 s of a fresh interpreter, and, unlike
    a plain fork of this process, without its threads and state. colour-demosaicing (about 1.3 s: it loads
    ``colour``) is what most methods' warm-ups import (the demosaickers, the joint solvers' data terms), and
    every row's score loads the compiled CIEDE2000 (``jdr._sharma2005``, 0.34 s): imported once for every worker
    of this process's bench runs, instead of once in each. Nothing there starts a thread (that kernel is serial;
    the joint solvers' parallel kernels, whose OpenMP threads a fork would not survive, load in each worker).
    """
    try:
        context = get_context("forkserver")
        context.set_forkserver_preload(["benchmark.bench", "colour_demosaicing", "jdr._sharma2005"])
    except ValueError:  # no fork server on this platform
        context = get_context("spawn")
    return context


class _Worker:
    """One worker process and the task it is computing."""

    def __init__(self, context, init_args):
        self.conn, child = context.Pipe()
        self.process = context.Process(target=_worker_main, args=(child, init_args), daemon=True)
        self.process.start()
        child.close()
        self.ready = False
        self.task = None
        self.sent = 0.0
        self.started: float | None = None

    def send(self, task: dict) -> None:
        self.task, self.sent, self.started = task, time.monotonic(), None
        self.conn.send(task)

    def deadline(self, timeout: float) -> float:
        """When the row fails: ``timeout`` after its method began, or, before that, after the row's setup allowance."""
        return self.started + timeout if self.started is not None else self.sent + _SETUP_S + timeout

    def stop(self, kill: bool = False) -> None:
        if not kill:
            try:
                self.conn.send(None)
            except (OSError, BrokenPipeError):
                pass
            self.process.join(5)
        if self.process.is_alive():
            self.process.kill()
            self.process.join()
        self.conn.close()


#: The progress line names a row still running after this many seconds (or half its timeout), with
#: its seconds so far; the line is refreshed at least every few seconds.
_WAITING_AFTER_S = 20.0
#: Seconds a row may take to read its pair and make its noise before its method begins (the ``--timeout`` is the
#: method's); past it, the row fails as timed out all the same (a dataset on a hung file system).
_SETUP_S = 60.0
_PROGRESS_EVERY_S = 5.0


def _failed(task: dict, error: str) -> dict:
    return dict(task, status="failed", psnr="", ssim="", seconds="", height="", width="", error=error)


def _execute(config: BenchConfig, todo: list[dict], results: _ResultFile, summary: BenchSummary,
             timeout: float) -> None:
    """Compute ``todo``'s rows in ``config.workers`` worker processes, appending each to ``results`` as it comes.

    A row past ``timeout`` seconds, or whose method ends its worker, is recorded as failed
    and its worker replaced.
    """
    from tqdm import tqdm

    bar = tqdm(total=len(todo), unit="row", desc="jdr bench", disable=not config.progress, dynamic_ncols=True)
    pool = _Pool(config, todo, results, summary, timeout, bar)
    try:
        while pool.left:
            pool.step()
    finally:
        pool.stop()
        bar.close()


class _Pool:
    """The worker processes of one bench run, the queue of rows, and what has come back."""

    def __init__(self, config: BenchConfig, todo: list[dict], results: _ResultFile, summary: BenchSummary,
                 timeout: float, bar):
        self.config, self.results, self.summary, self.timeout, self.bar = config, results, summary, timeout, bar
        self.context = _worker_context()
        threads = max(1, (os.cpu_count() or 1) // config.workers)
        self.init_args = (config.root, config.york, config.map_kind, threads)
        self.workers = [_Worker(self.context, self.init_args) for _ in range(min(config.workers, len(todo)))]
        self.queue = iter(todo)
        self.left = len(todo)

    def record(self, row: dict) -> None:
        """Append a finished (or failed) row."""
        self.results.append(row)
        self.summary.written += 1
        self.summary.failed += row["status"] != "ok"
        self.left -= 1
        self.bar.set_postfix_str(f"{row['scene']}/{row['frame']} s={row['sigma']} {row['method']}", refresh=False)
        self.bar.update()

    def replace(self, worker) -> None:
        """A fresh worker in ``worker``'s place; ``worker`` is killed."""
        self.workers[self.workers.index(worker)] = _Worker(self.context, self.init_args)
        worker.stop(kill=True)

    def step(self) -> None:
        """Send rows to idle workers, wait for a message or a deadline, and act on what came."""
        for worker in self.workers:
            if worker.ready and worker.task is None:
                task = next(self.queue, None)
                if task is not None:
                    worker.send(task)
        busy = [w for w in self.workers if w.task is not None]
        # wake at least every few seconds, so the progress line can say a row is waiting on the timeout
        deadline = min([w.deadline(self.timeout) for w in busy]
                       + [time.monotonic() + min(_PROGRESS_EVERY_S, self.timeout / 4)])
        self._show_waiting(busy)
        handles = {w.conn: w for w in self.workers}
        handles.update({w.process.sentinel: w for w in self.workers})
        seen = set()
        for handle in wait_for(list(handles), timeout=max(0.0, deadline - time.monotonic())):
            worker = handles[handle]
            if id(worker) not in seen:
                seen.add(id(worker))
                self._hear(worker, handle)
        self._reap_timeouts()

    def _hear(self, worker, handle) -> None:
        """Act on a worker's message, or on its end."""
        message = None
        try:
            if worker.conn.poll():
                message = worker.conn.recv()
        except (EOFError, OSError):
            message = None
        if message == "ready":
            worker.ready = True
        elif message == "started":
            worker.started = time.monotonic()
        elif isinstance(message, dict):
            worker.task = None
            self.record(message)
        elif not worker.process.is_alive() or handle is worker.process.sentinel:
            worker.process.join(1)
            if worker.task is not None:
                code = worker.process.exitcode
                self.record(_failed(worker.task, f"the method ended its worker process (exit code {code}); "
                                                 "the worker was replaced"))
            elif not worker.ready:
                raise JdrInputError(f"{self.config.root}: a bench worker failed to start (exit code "
                                    f"{worker.process.exitcode}; its error is printed above)")
            self.replace(worker)

    def _reap_timeouts(self) -> None:
        now = time.monotonic()
        for worker in list(self.workers):
            if worker.task is not None and now > worker.deadline(self.timeout):
                self.record(_failed(worker.task, f"timed out after {self.timeout:g} s (--timeout); the worker was "
                                                 "replaced"))
                self.replace(worker)

    def _show_waiting(self, busy) -> None:
        oldest = min(busy, key=lambda w: w.started or w.sent, default=None)
        running = time.monotonic() - (oldest.started or oldest.sent) if oldest is not None else 0.0
        if running >= min(_WAITING_AFTER_S, self.timeout / 2):
            task = oldest.task
            self.bar.set_postfix_str(f"{task['scene']}/{task['frame']} s={task['sigma']} {task['method']} running "
                                     f"{running:.0f} s of the {self.timeout:g} s --timeout")

    def stop(self) -> None:
        """End the workers (killed when rows are still left: an interruption)."""
        for worker in self.workers:
            worker.stop(kill=self.left > 0)


# --- on a Dask cluster ----------------------------------------------------------------------------------------

def _execute_dask(workers, config: BenchConfig, todo: list[dict], results: _ResultFile, summary: BenchSummary,
                  timeout: float) -> None:
    """Every row a task on the cluster (:func:`_dask_row`).

    Rows are written here as they finish, with the guarantees of :func:`_execute` (containment and the timeout
    hold in each task's child process).
    """
    import uuid

    from distributed import as_completed
    from distributed.scheduler import KilledWorker
    from tqdm import tqdm

    bar = tqdm(total=len(todo), unit="row", desc=f"jdr bench [dask {workers.description}]",
               disable=not config.progress, dynamic_ncols=True)
    init_args = (config.root, config.york, config.map_kind)
    client = workers.client
    futures = {client.submit(_dask_row, task, init_args, workers.task_context(), timeout, pure=False,
                             key=f"jdr-bench-{i:07d}-{uuid.uuid4().hex[:8]}"): task for i, task in enumerate(todo)}
    try:
        for future in as_completed(futures):
            task = futures[future]
            try:
                row = future.result()
            except KilledWorker:
                row = _failed(task, "the row killed every Dask worker that ran it (KilledWorker)")
            environment = row.pop("_environment", None)
            if environment is not None:
                results.record_environment(row["env_id"], environment)
            results.append(row)
            summary.written += 1
            summary.failed += row["status"] != "ok"
            bar.set_postfix_str(f"{row['scene']}/{row['frame']} s={row['sigma']} {row['method']}", refresh=False)
            bar.update()
    finally:
        bar.close()


def _dask_row(task: dict, init_args: tuple, context: dict, timeout: float) -> dict:
    """A Dask task: one row in this worker thread's persistent child (:func:`jdr.cluster.call_in_child`).

    A method that ends the child or passes ``timeout`` costs its row (``failed``) and the child, not the worker.
    """
    from jdr.cluster import ChildDied, ChildTimeout, call_in_child, task_threads

    count = task_threads(context)
    try:
        return call_in_child("benchmark._execution:_child_row", (init_args + (count,), task), threads=count,
                             timeout=timeout, setup_s=_SETUP_S)
    except ChildTimeout:
        return _failed(task, f"timed out after {timeout:g} s (--timeout); the worker was replaced")
    except ChildDied as exc:
        return _failed(task, f"the method ended its worker process (exit code {exc.code}); the worker was replaced")


def _child_row(payload) -> dict:
    """In the child: open the dataset once (per arguments), compute the row, tag it with this environment."""
    init_args, task = payload
    if _WORKER.get("init_args") != init_args:
        _init_worker(*init_args)
        environment = capture()
        _WORKER.update(init_args=init_args, environment=environment, env_id=environment_id(environment))
    from jdr.cluster import timed_part_starts

    row = _run_row(dict(task, env_id=_WORKER["env_id"]), started=timed_part_starts)  # --timeout: the method's
    if row["env_id"] != task["env_id"]:
        row["_environment"] = _WORKER["environment"]
    return row
