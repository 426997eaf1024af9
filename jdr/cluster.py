"""Work spread over a Dask cluster: ``--dask ADDRESS|local:N`` of ``jdr render`` and ``jdr bench``.

The client (the ``jdr`` process) plans the work, submits one task per view or
row to a :mod:`dask.distributed` scheduler and alone writes the manifest or
CSV, as the results come back: a killed client loses at most the tasks in
flight, and a re-run resumes as it does without Dask. A worker that dies has its
tasks run again elsewhere by the scheduler (up to its ``distributed.scheduler.allowed-failures``,
3 by default, then ``KilledWorker``).

A task does not compute in the Dask worker's thread: Blender segfaults when a
render runs outside a process's main thread, and a method that kills its process
or hangs must cost a row, not the worker. Each Dask worker thread keeps one
persistent child process (``python -m jdr.cluster``) that runs the task's
function in its main thread and keeps its state across tasks (the Blender scene
of the last view, the opened dataset of the last row); a child that dies or
passes its timeout is replaced.

At connect time every worker is asked for its jdr version and source digest
(:func:`source_digest`), the Python packages a task needs, and whether it sees the
dataset folder (a probe file the client writes there); any mismatch is one
:class:`~jdr.errors.JdrInputError` before anything is submitted.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import importlib.util
import logging
import os
import pickle
import socket
import subprocess
import sys
import threading
import uuid
from multiprocessing.connection import Connection
from pathlib import Path

from ._orphans import end_with_parent
from .errors import JdrInputError

__all__ = ["DASK_GRAMMAR", "parse_dask", "connect", "source_digest", "call_in_child", "ChildDied", "ChildTimeout",
           "Workers", "task_threads"]

DASK_GRAMMAR = "ADDRESS (a running Dask scheduler, e.g. tcp://10.0.0.5:8786) or local:N (N worker processes here)"
#: The packages whose source makes a worker's numbers: all must be the client's, byte for byte.
_SOURCE_PACKAGES = ("jdr", "datagen", "benchmark", "blender_scenes")


def parse_dask(text: str) -> tuple[str, int | str]:
    """``"local:N"`` -> ``("local", N)``; a scheduler address -> ``("address", address)``."""
    text = (text or "").strip()
    if text.lower().startswith("local"):
        _, _, count = text.partition(":")
        try:
            n = int(count)
        except ValueError:
            raise JdrInputError(f"--dask local:N needs a number of worker processes, got '{text}'") from None
        if n < 1:
            raise JdrInputError(f"--dask local:N needs N >= 1 worker processes, got '{text}'")
        return "local", n
    if not text or any(c.isspace() for c in text):
        raise JdrInputError(f"--dask wants {DASK_GRAMMAR}, got '{text}'")
    address = text if "://" in text else f"tcp://{text}"
    scheme, _, rest = address.partition("://")
    host, colon, port = rest.rstrip("/").rpartition(":")
    if scheme in ("tcp", "tls", "ws", "wss") and not (colon and host and port.isdigit() and 0 < int(port) < 65536):
        raise JdrInputError(f"--dask {text}: a scheduler address needs a host and a port (1-65535), e.g. "
                            "tcp://10.0.0.5:8786")
    return "address", address


def source_digest(*, exclude: tuple[str, ...] = ()) -> str:
    """A 16-hex-digit hash of the source files of jdr, datagen, benchmark and blender_scenes.

    These are the packages this process imports, so two installations can tell they compute the same.

    ``exclude``: files left out, as ``package/relative/path.py`` (the release leaves out its own
    driver, which runs commands but computes no number).
    """
    digest = hashlib.sha256()
    for name in _SOURCE_PACKAGES:
        spec = importlib.util.find_spec(name)
        if spec is None or not spec.submodule_search_locations:
            digest.update(f"{name}:absent\n".encode())
            continue
        folder = Path(next(iter(spec.submodule_search_locations)))
        for path in sorted(folder.rglob("*.py")):
            label = f"{name}/{path.relative_to(folder).as_posix()}"
            if label in exclude:
                continue
            digest.update(f"{label}\n".encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def _worker_facts(root: str, probe: str, needs: tuple[str, ...]) -> dict:
    """Run on every worker at connect time (see :func:`connect`)."""
    import jdr

    probe_path = Path(root) / probe
    try:
        sees = probe_path.read_text() == probe
    except OSError:
        sees = False
    writable = False
    if sees:
        mine = probe_path.with_name(f"{probe}.{os.getpid()}")
        try:
            mine.write_text("w")
            mine.unlink()
            writable = True
        except OSError:
            pass
    return dict(jdr=jdr.__version__, source=source_digest(), python=sys.version.split()[0],
                host=socket.gethostname(), cpus=os.cpu_count() or 1, sees=sees, writable=writable,
                missing=[m for m in needs if importlib.util.find_spec(m) is None])


class _QuietShutdown:
    """Silence distributed's loggers while the client and a local cluster close.

    A worker's connection closing first is logged as a ``CommClosedError`` traceback after a good run; the
    loggers get their levels back afterwards.
    """

    NAMES = ("distributed", "tornado", "asyncio")

    def __init__(self):
        self.levels = {name: logging.getLogger(name).level for name in self.NAMES}

    def silence(self) -> None:
        for name in self.NAMES:
            logging.getLogger(name).setLevel(logging.CRITICAL + 1)

    def restore(self) -> None:
        for name, level in self.levels.items():
            logging.getLogger(name).setLevel(level)


class Workers:
    """The connected cluster: its client and, per worker, the CPU threads one task may use."""

    def __init__(self, client, threads: dict[str, int], description: str, source: str):
        self.client = client
        self.threads = threads
        self.description = description
        self.source = source

    def task_context(self) -> dict:
        """What each task gets to run as checked.

        Per-worker threads, and the client's source digest (a worker that joins after the connect-time check
        is checked by its first task).
        """
        return {"threads": self.threads, "source": self.source}

    def __len__(self) -> int:
        return len(self.threads)


def _connect_seconds() -> float:
    """``JDR_DASK_CONNECT_S``: how long a scheduler's address is tried (seconds, default 5)."""
    text = os.environ.get("JDR_DASK_CONNECT_S", "5")
    try:
        seconds = float(text)
    except ValueError:
        seconds = float("nan")
    if not 0 < seconds < float("inf"):
        raise JdrInputError(f"JDR_DASK_CONNECT_S={text!r}: want seconds > 0")
    return seconds


@contextlib.contextmanager
def connect(spec: str, *, root: str | os.PathLike, write: bool = False, needs: tuple[str, ...] = (),
            wait_s: float = 30.0):
    """Start (``local:N``) or reach (an address) a Dask cluster and check its workers; yield :class:`Workers`.

    ``root`` is the dataset folder the workers must see (and, with ``write``,
    write into); ``needs`` the modules a task imports (``("bpy",)`` to render).
    An address that answers within ``JDR_DASK_CONNECT_S`` seconds (default 5) is
    reached; Dask retries until then.

    Raises
    ------
    JdrInputError
        No dask.distributed here, an unreachable scheduler, no worker within
        ``wait_s``, or a worker with another jdr, without a needed module, or
        blind to the dataset folder.
    """
    kind, value = parse_dask(spec)
    try:
        import distributed
    except ImportError:
        raise JdrInputError("--dask needs dask.distributed: pip install -e '.[dask]'") from None

    root = Path(root).resolve()
    with contextlib.ExitStack() as stack:
        quiet = _QuietShutdown()
        stack.callback(quiet.restore)  # runs last, after the cluster has closed
        if kind == "local":
            # ":0": the scheduler's HTTP server on a free port (its default 8787 may be taken: a warning)
            cluster = distributed.LocalCluster(n_workers=value, threads_per_worker=1, processes=True,
                                               dashboard_address=":0", silence_logs=logging.ERROR)
            stack.callback(cluster.close)
            client = distributed.Client(cluster)
            # Its workers are this process's children: they must not outlive a killed client.
            from ._cluster_plugin import EndWithParent

            client.register_plugin(EndWithParent(), name="jdr-end-with-parent")
            description = f"local:{value}"
        else:
            try:
                client = distributed.Client(value, timeout=f"{_connect_seconds()}s")
            except (OSError, TimeoutError, ValueError) as exc:
                raise JdrInputError(f"--dask {spec}: no Dask scheduler answers at {value} "
                                    f"({' '.join(str(exc).split())[:200]})") from None
            description = value
        stack.callback(client.close)
        stack.callback(quiet.silence)  # runs first: the stack unwinds last-in, first-out
        try:
            client.wait_for_workers(1, timeout=wait_s)
        except TimeoutError:
            raise JdrInputError(f"--dask {spec}: the scheduler has no workers (waited {wait_s:g} s); start some "
                                f"with 'dask worker {value}'") from None
        probe = f".jdr-probe-{uuid.uuid4().hex}"
        probe_path = root / probe
        probe_path.write_text(probe)
        try:
            facts = client.run(_worker_facts, str(root), probe, tuple(needs))
        finally:
            probe_path.unlink(missing_ok=True)
        _check_workers(spec, facts, root, write=write)
        nthreads = client.nthreads()
        per_host: dict[str, int] = {}
        for address, fact in facts.items():
            per_host[fact["host"]] = per_host.get(fact["host"], 0) + nthreads.get(address, 1)
        threads = {a: max(1, f["cpus"] // per_host[f["host"]]) for a, f in facts.items()}
        yield Workers(client, threads, description, source_digest())


def _check_workers(spec: str, facts: dict[str, dict], root: Path, *, write: bool) -> None:
    """Refuse a cluster whose workers compute with other code, lack a module, or do not see ``root``."""
    import jdr

    mine = dict(jdr=jdr.__version__, source=source_digest())
    for address, fact in sorted(facts.items()):
        where = f"--dask {spec}: worker {address} ({fact['host']})"
        if (fact["jdr"], fact["source"]) != (mine["jdr"], mine["source"]):
            raise JdrInputError(f"{where} runs jdr {fact['jdr']} (source {fact['source']}), this client jdr "
                                f"{mine['jdr']} (source {mine['source']}); install the same jdr on every worker")
        if fact["missing"]:
            raise JdrInputError(f"{where} has no {', '.join(fact['missing'])} (pip install -e '.[render]')")
        if not fact["sees"]:
            raise JdrInputError(f"{where} cannot see {root}; the dataset folder must be shared (the same path "
                                "on every machine)")
        if write and not fact["writable"]:
            raise JdrInputError(f"{where} cannot write into {root}")


# --- the persistent child of a Dask worker thread -------------------------------------------------------------

_CHECKED: set[str] = set()


def task_threads(context: dict) -> int:
    """In a task on a Dask worker: this worker's share of threads, once its code is checked against the client's."""
    from distributed import get_worker

    worker = get_worker()
    if context["source"] not in _CHECKED:
        mine = source_digest()
        if mine != context["source"]:
            raise JdrInputError(f"worker {worker.address} ({socket.gethostname()}) runs jdr source {mine}, the "
                                f"client {context['source']}; install the same jdr on every worker")
        _CHECKED.add(mine)
    return context["threads"].get(worker.address, max(1, (os.cpu_count() or 1) // max(1, worker.state.nthreads)))


class ChildDied(RuntimeError):
    """The child process ended while running a task (its exit code is ``code``)."""

    def __init__(self, code):
        super().__init__(f"the task's process ended (exit code {code})")
        self.code = code


class ChildTimeout(RuntimeError):
    """The task ran past its timeout; its child was killed."""


class _Child:
    def __init__(self, threads: int):
        parent, child = socket.socketpair()
        env = dict(os.environ, OMP_NUM_THREADS=str(threads), NUMBA_NUM_THREADS=str(threads),
                   OPENBLAS_NUM_THREADS=str(threads), OPENCV_FOR_THREADS_NUM=str(threads),
                   JDR_CHILD_THREADS=str(threads))
        self.process = subprocess.Popen([sys.executable, "-m", "jdr.cluster", str(child.fileno())],
                                        pass_fds=(child.fileno(),), env=env, stdin=subprocess.DEVNULL)
        child.close()
        self.socket = parent
        self.conn = Connection(os.dup(parent.fileno()))
        self.threads = threads

    def kill(self) -> None:
        with contextlib.suppress(OSError):
            self.process.kill()
        self.process.wait()
        self.conn.close()
        self.socket.close()


_CHILDREN: dict[int, _Child] = {}
_LOCK = threading.Lock()


def call_in_child(target: str, payload, *, threads: int, timeout: float | None = None, setup_s: float = 0.0):
    """Run ``module:function(payload)`` in this thread's persistent child process; return its result.

    ``timeout`` counts from the function's start (its import is not timed), or, where the function calls
    :func:`timed_part_starts`, from that call, with ``setup_s`` more allowed before it (a row's reading and
    warm-up are not its method's time).

    Raises
    ------
    ChildDied
        The child ended while running it (it is replaced at the next call).
    ChildTimeout
        It took more than ``timeout`` seconds (the child was killed).
    Exception
        Whatever the function raised (re-raised here).
    """
    ident = threading.get_ident()
    with _LOCK:
        child = _CHILDREN.get(ident)
    if child is None or child.process.poll() is not None or child.threads != threads:
        if child is not None:
            child.kill()
        child = _Child(threads)
        with _LOCK:
            _CHILDREN[ident] = child
    try:
        child.conn.send((target, payload))
        status, value = child.conn.recv()  # "ready" once the function is imported: imports are not timed
        while status in ("ready", "started"):  # "started": the function's timed part begins (timed_part_starts)
            wait = None if timeout is None else timeout + (setup_s if status == "ready" else 0.0)
            if not child.conn.poll(wait):
                raise ChildTimeout(f"timed out after {timeout:g} s")
            status, value = child.conn.recv()
    except ChildTimeout:
        _drop(ident, child)
        raise
    except (EOFError, OSError):
        code = child.process.wait()
        _drop(ident, child)
        raise ChildDied(code) from None
    if status == "error":
        raise value
    return value


def _drop(ident: int, child: _Child) -> None:
    with _LOCK:
        if _CHILDREN.get(ident) is child:
            del _CHILDREN[ident]
    child.kill()


_CHILD_CONNECTION: list = []


def timed_part_starts() -> None:
    """In a function run by :func:`call_in_child`: its ``timeout`` counts from now. Nothing elsewhere."""
    if _CHILD_CONNECTION:
        _CHILD_CONNECTION[0].send(("started", None))


def _child_main(fd: int) -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the client's to handle
    conn = Connection(fd)
    _CHILD_CONNECTION.append(conn)
    end_with_parent()
    while True:
        try:
            target, payload = conn.recv()
        except (EOFError, OSError):
            return
        module, _, name = target.partition(":")
        try:
            function = getattr(importlib.import_module(module), name)
            conn.send(("ready", None))
            result = ("ok", function(payload))
        except BaseException as exc:  # noqa: BLE001 - the caller decides what a failure means
            try:
                pickle.dumps(exc)
                result = ("error", exc)
            except Exception:  # noqa: BLE001
                result = ("error", RuntimeError(f"{type(exc).__name__}: {exc}"))
        try:
            conn.send(result)
        except (EOFError, OSError):
            return


if __name__ == "__main__":
    # Through the imported module, not this __main__ copy: timed_part_starts (imported by the task's
    # code from jdr.cluster) must find the connection this child registers.
    from jdr.cluster import _child_main as _importable_child_main

    _importable_child_main(int(sys.argv[1]))
