"""``jdr bench``: the noise sweep of the thesis's Chapter 5 as a resumable CSV.

For every selected pair, noise level and method: mosaic the fisheye image
(RGGB by default), add seeded Gaussian noise (:func:`jdr.noise.awgn`, one stream
per seed, ``scene/frame`` and sigma), rectify with :func:`jdr.rectify` at the
known sigma, and score against the pinhole image over the valid mask (PSNR and
SSIM of :mod:`jdr.metrics`; ``SPEC.md`` section 5). One row per (dataset, scene,
frame, sigma, method, map kind, seed).

The CSV is the state of the run:

- rows are appended one at a time, each as a single ``write`` of a whole line
  followed by ``fsync``, by the parent process only, under an exclusive lock;
- a re-run reads the rows present and skips them, so a killed run loses at most
  the rows in flight; a torn last line (a kill mid-write) is cut off before
  anything is appended, and no key is ever written twice;
- a method that raises or returns the wrong shape gives a row with
  ``status=failed`` and the error; the run goes on. ``--retry-failed`` runs
  those rows again (the old row is replaced through a temporary file + rename).

Method specs: a registered name (``jdr methods``), ``name[key=value,...]`` to
set options (``joint[config=thesis]``; the spec, options included, is the
``method`` column), or a plugin ``module:function`` / ``file.py:function``.
"""

from __future__ import annotations

import csv
import fcntl
import functools
import hashlib
import io
import inspect
import json
import os
import subprocess
import time
import traceback
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path

import numpy as np

import jdr
from jdr.cfa import check_pattern, mosaic
from jdr.datasets import PairedDataset
from jdr.errors import JdrInputError
from jdr.methods import get_method
from jdr.metrics import psnr, ssim
from jdr.noise import awgn

__all__ = ["COLUMNS", "KEY", "BenchConfig", "MethodSpec", "parse_method_spec", "parse_frames", "run_bench",
           "read_results", "dataset_fingerprint", "noisy_mosaic", "rectify_spec", "DEFAULT_METHODS"]

#: The CSV schema, in order. ``params`` is JSON; ``status`` is ``ok`` or ``failed``.
COLUMNS = ["dataset", "dataset_id", "scene", "frame", "sigma", "method", "map_kind", "seed", "pattern", "status",
           "psnr", "ssim", "seconds", "height", "width", "params", "jdr_version", "git_rev", "error"]
#: The columns that identify a row: a re-run skips keys already present.
KEY = ["dataset", "scene", "frame", "sigma", "method", "map_kind", "seed"]
#: What ``jdr bench`` runs without ``--methods``: every built-in method, and the
#: thesis's and the guided configurations of the joint solver beside the default one.
DEFAULT_METHODS = ("bilinear", "hql", "menon2007", "opencv_ea", "nlm", "joint", "joint[config=guided]",
                   "joint[config=thesis]")


@dataclass(frozen=True)
class MethodSpec:
    """A method as the benchmark names it: ``name`` plus options."""

    spec: str
    name: str
    params: dict = field(default_factory=dict, hash=False, compare=False)


def parse_method_spec(spec: str) -> MethodSpec:
    """``name``, ``name[key=value,...]`` (values parsed as JSON when they parse) or a plugin spec."""
    spec = spec.strip()
    name, params = spec, {}
    if spec.endswith("]") and "[" in spec:
        name, _, inner = spec[:-1].partition("[")
        for item in filter(None, (s.strip() for s in inner.split(","))):
            key, sep, value = item.partition("=")
            if not sep or not key.strip():
                raise JdrInputError(f"method '{spec}': option '{item}' is not KEY=VALUE")
            try:
                params[key.strip()] = json.loads(value)
            except json.JSONDecodeError:
                params[key.strip()] = value.strip()
    method = get_method(name)
    unknown = set(params) - set(method.parameters())
    if unknown:
        raise JdrInputError(f"method '{spec}': no option {', '.join(sorted(unknown))} "
                            f"(it takes: {', '.join(method.parameters()) or 'none'})")
    return MethodSpec(spec, name, params)


_parse_cached = functools.lru_cache(maxsize=64)(parse_method_spec)


def noisy_mosaic(pair, sigma: float, seed: int, pattern: str) -> np.ndarray:
    """The benchmark's input: the fisheye image mosaicked, with the seeded noise of (seed, scene/frame, sigma)."""
    return awgn(mosaic(pair.fisheye, pattern), sigma, seed, image_id=f"{pair.scene}/{pair.frame}")


def rectify_spec(spec: str, bayer: np.ndarray, rmap, *, pattern: str, sigma: float) -> np.ndarray:
    """Run a method spec (name, ``name[options]`` or plugin) as the benchmark does."""
    method = _parse_cached(spec)
    return jdr.rectify(bayer, rmap.map_x, rmap.map_y, method=method.name, pattern=pattern, sigma=sigma,
                       **method.params)


def parse_frames(text: str | None) -> set[int] | None:
    """``"1,2,5-8"`` -> the frame numbers (matched against the numeric file stems)."""
    if not text:
        return None
    frames = set()
    for part in text.split(","):
        part = part.strip()
        try:
            if "-" in part:
                lo, hi = (int(v) for v in part.split("-", 1))
                frames.update(range(lo, hi + 1))
            else:
                frames.add(int(part))
        except ValueError:
            raise JdrInputError(f"--frames wants numbers and ranges like 1,3,5-8, got '{text}'") from None
    return frames


def dataset_fingerprint(data: PairedDataset) -> str:
    """16 hex digits identifying the dataset: its pair files (names and sizes) and the map file's bytes."""
    digest = hashlib.sha256()
    for scene in data.scenes:
        for frame in data.frames(scene):
            for path in data.paths(scene, frame):
                digest.update(f"{path.relative_to(data.root)}|{path.stat().st_size}\n".encode())
    digest.update(hashlib.sha256(data.map_path.read_bytes()).digest())
    return digest.hexdigest()[:16]


def git_revision() -> str:
    """The source tree's short git revision (``+dirty`` with local changes), or ``unknown``."""
    root = Path(__file__).resolve().parent.parent
    try:
        rev = subprocess.run(["git", "-C", str(root), "rev-parse", "--short=10", "HEAD"], capture_output=True,
                             text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return rev + ("+dirty" if dirty else "")


@dataclass
class BenchConfig:
    """Everything that selects and defines a bench run (the CLI's flags)."""

    root: str
    out: str
    york: bool = False
    name: str | None = None
    methods: tuple[str, ...] = DEFAULT_METHODS
    sigmas: tuple[float, ...] = (0, 5, 10, 15, 20)
    map_kind: str | None = None
    scenes: tuple[str, ...] | None = None
    frames: set[int] | None = None
    max_frames: int | None = None
    seed: int = 0
    pattern: str = "RGGB"
    workers: int = 1
    retry_failed: bool = False
    progress: bool = True


def _open_dataset(root: str, york: bool, map_kind: str | None) -> PairedDataset:
    if york:
        if map_kind is not None:
            raise JdrInputError(f"{root}: the York dataset has one map (the authors' .mat); drop --map")
        return PairedDataset(root)
    if not (Path(root) / "calibration.h5").is_file():
        raise JdrInputError(f"{root}: no calibration.h5 (run 'jdr calibrate {root}' first)")
    return PairedDataset(root, map_kind=map_kind or "calibrated")


def _map_label(data: PairedDataset) -> str:
    return data.map.kind if data.map.kind != "unknown" else data.map_path.stem


def _defaults(method: MethodSpec) -> dict:
    """The options a row ran with: the function's keyword defaults, overridden by the spec."""
    entry = get_method(method.name)
    function = inspect.unwrap(entry.function)
    params = {p.name: p.default for p in inspect.signature(function).parameters.values()
              if p.kind == p.KEYWORD_ONLY and p.default is not inspect.Parameter.empty
              and p.name not in ("pattern", "sigma", "trace", "reference")}
    params.update(method.params)
    return {k: v if isinstance(v, (int, float, str, bool, type(None))) else repr(v) for k, v in params.items()}


# --- one row ------------------------------------------------------------------------------------------------

_WORKER: dict = {}


def _init_worker(root: str, york: bool, map_kind: str | None, threads: int) -> None:
    """Process initialiser: share the cores among workers, open the dataset once."""
    import cv2

    cv2.setNumThreads(threads)
    try:
        import numba

        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    except ImportError:
        pass
    _WORKER.clear()
    _WORKER["data"] = _open_dataset(root, york, map_kind)


def _run_row(task: dict) -> dict:
    """Compute one row (in a worker or in the parent); never raises for a method's failure."""
    data: PairedDataset = _WORKER["data"]
    key = (task["scene"], task["frame"])
    if _WORKER.get("pair_key") != key:
        _WORKER["pair"] = data.load(*key)
        _WORKER["pair_key"] = key
        _WORKER["mask"] = _WORKER["pair"].map.mask()
        _WORKER.pop("noisy_key", None)
    pair, mask = _WORKER["pair"], _WORKER["mask"]
    sigma = float(task["sigma"])
    noisy_key = key + (sigma, task["seed"], task["pattern"])
    if _WORKER.get("noisy_key") != noisy_key:
        _WORKER["bayer"] = noisy_mosaic(pair, sigma, task["seed"], task["pattern"])
        _WORKER["noisy_key"] = noisy_key
    row = dict(task, status="ok", psnr="", ssim="", seconds="", height=pair.map.shape[0], width=pair.map.shape[1],
               error="")
    try:
        start = time.perf_counter()
        out = rectify_spec(task["method"], _WORKER["bayer"], pair.map, pattern=task["pattern"], sigma=sigma)
        row["seconds"] = f"{time.perf_counter() - start:.4f}"
        row["psnr"] = f"{psnr(pair.pinhole, out, mask):.4f}"
        row["ssim"] = f"{ssim(pair.pinhole, out, mask):.5f}"
    except Exception as exc:  # a failing method is a result, not a crash
        last = traceback.extract_tb(exc.__traceback__)[-1]
        message = f"{type(exc).__name__}: {exc} ({Path(last.filename).name}:{last.lineno})"
        row.update(status="failed", psnr="", ssim="", seconds="", error=" ".join(message.split())[:500])
    return row


# --- the CSV ------------------------------------------------------------------------------------------------

def _format_line(row: dict) -> str:
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerow([row.get(c, "") for c in COLUMNS])
    return buffer.getvalue()


def _key_of(row: dict) -> tuple:
    return (row["dataset"], row["scene"], row["frame"], f"{float(row['sigma']):g}", row["method"],
            row["map_kind"], str(row["seed"]))


def read_results(path: str | os.PathLike, *, repair: bool = False) -> list[dict]:
    """Rows of a bench CSV as dicts; checks the header against :data:`COLUMNS`.

    With ``repair``, a torn last line (no newline: a run killed mid-write) is cut
    off the file; otherwise it is ignored.
    """
    path = Path(path)
    raw = path.read_bytes()
    if raw and not raw.endswith(b"\n"):
        cut = raw.rfind(b"\n") + 1
        if repair:
            with open(path, "r+b") as handle:
                handle.truncate(cut)
        raw = raw[:cut]
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise JdrInputError(f"{path}: not a jdr bench CSV (not UTF-8 text)") from None
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    if header is None:
        if repair:
            return []
        raise JdrInputError(f"{path}: empty file, not a jdr bench CSV")
    if header != COLUMNS:
        raise JdrInputError(f"{path}: not a jdr bench CSV of this schema (columns {','.join(header[:6])}...; "
                            f"expected {','.join(COLUMNS[:6])}...)")
    rows = []
    for number, values in enumerate(reader, start=2):
        if len(values) != len(COLUMNS):
            raise JdrInputError(f"{path}: line {number} has {len(values)} fields, expected {len(COLUMNS)}")
        rows.append(dict(zip(COLUMNS, values)))
    return rows


class _ResultFile:
    """The CSV, locked for this run; appends whole lines atomically."""

    def __init__(self, path: Path):
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        if not path.exists() or path.stat().st_size == 0:
            tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
            tmp.write_text(",".join(COLUMNS) + "\n")
            os.replace(tmp, path)
        self.fd = os.open(path, os.O_RDWR | os.O_APPEND)
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(self.fd)
            raise JdrInputError(f"{path}: another 'jdr bench' is writing this file") from None
        self.rows = read_results(path, repair=True)

    def append(self, row: dict) -> None:
        os.write(self.fd, _format_line(row).encode())
        os.fsync(self.fd)

    def drop(self, keys: set) -> None:
        """Rewrite the file without the rows of ``keys`` (temporary file + rename; lock kept)."""
        keep = [r for r in self.rows if _key_of(r) not in keys]
        tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        tmp.write_text(",".join(COLUMNS) + "\n" + "".join(_format_line(r) for r in keep))
        os.replace(tmp, self.path)
        new_fd = os.open(self.path, os.O_RDWR | os.O_APPEND)
        fcntl.flock(new_fd, fcntl.LOCK_EX)
        os.close(self.fd)
        self.fd, self.rows = new_fd, keep

    def close(self) -> None:
        os.close(self.fd)


# --- the run ------------------------------------------------------------------------------------------------

@dataclass
class BenchSummary:
    path: Path
    written: int
    skipped: int
    failed: int
    seconds: float


def _plan(config: BenchConfig, data: PairedDataset, specs: list[MethodSpec], dataset: str, dataset_id: str,
          map_kind: str) -> list[dict]:
    scenes = list(config.scenes) if config.scenes else data.scenes
    unknown = [s for s in scenes if s not in data.scenes]
    if unknown:
        raise JdrInputError(f"{config.root}: no scene {', '.join(unknown)} (scenes: {', '.join(data.scenes)})")
    common = dict(dataset=dataset, dataset_id=dataset_id, map_kind=map_kind, seed=config.seed,
                  pattern=config.pattern, jdr_version=jdr.__version__, git_rev=git_revision())
    params = {spec.spec: json.dumps(_defaults(spec), sort_keys=True) for spec in specs}
    tasks = []
    for scene in scenes:
        frames = data.frames(scene)
        if config.frames is not None:
            frames = [f for f in frames if f.isdigit() and int(f) in config.frames]
        if config.max_frames is not None:
            frames = frames[:config.max_frames]
        for frame in frames:
            for sigma in config.sigmas:
                for spec in specs:
                    tasks.append(dict(common, scene=scene, frame=frame, sigma=f"{float(sigma):g}", method=spec.spec,
                                      params=params[spec.spec]))
    if not tasks:
        raise JdrInputError(f"{config.root}: the selection (scenes, frames) is empty")
    return tasks


def run_bench(config: BenchConfig) -> BenchSummary:
    """Run (or complete) a bench; see the module docstring."""
    start = time.perf_counter()
    if not config.sigmas or any(not (np.isfinite(s) and s >= 0) for s in config.sigmas):
        raise JdrInputError(f"--sigmas must be numbers >= 0, got {','.join(map(str, config.sigmas)) or 'none'}")
    if config.workers < 1:
        raise JdrInputError(f"--workers must be >= 1, got {config.workers}")
    if not config.methods:
        raise JdrInputError("--methods is empty")
    check_pattern(config.pattern)
    specs = [parse_method_spec(m) for m in config.methods]
    data = _open_dataset(config.root, config.york, config.map_kind)
    dataset = config.name or ("york" if config.york else Path(config.root).resolve().name)
    dataset_id = dataset_fingerprint(data)
    map_kind = _map_label(data)
    tasks = _plan(config, data, specs, dataset, dataset_id, map_kind)

    out = Path(config.out)
    if out.suffix.lower() != ".csv":
        raise JdrInputError(f"{out}: --out must be a .csv file")
    results = _ResultFile(out)
    try:
        foreign = {(r["dataset"], r["dataset_id"]) for r in results.rows} - {(dataset, dataset_id)}
        if foreign:
            other = ", ".join(f"{n} ({i})" for n, i in sorted(foreign))
            raise JdrInputError(f"{out}: holds results of another dataset ({other}); this run is {dataset} "
                                f"({dataset_id}); choose another --out")
        present = {_key_of(r): r["status"] for r in results.rows}
        if config.retry_failed:
            failed = {k for k, status in present.items() if status != "ok"}
            if failed:
                results.drop(failed)
                present = {k: v for k, v in present.items() if k not in failed}
        todo = [t for t in tasks if _key_of(t) not in present]
        summary = BenchSummary(out, 0, len(tasks) - len(todo), 0, 0.0)
        if todo:
            _execute(config, todo, results, summary)
    finally:
        results.close()
    summary.seconds = time.perf_counter() - start
    return summary


def _execute(config: BenchConfig, todo: list[dict], results: _ResultFile, summary: BenchSummary) -> None:
    from tqdm import tqdm

    bar = tqdm(total=len(todo), unit="row", desc="jdr bench", disable=not config.progress, dynamic_ncols=True)

    def record(row):
        results.append(row)
        summary.written += 1
        summary.failed += row["status"] != "ok"
        bar.set_postfix_str(f"{row['scene']}/{row['frame']} s={row['sigma']} {row['method']}", refresh=False)
        bar.update()

    try:
        if config.workers == 1:
            _init_worker(config.root, config.york, config.map_kind, os.cpu_count() or 1)
            for task in todo:
                record(_run_row(task))
        else:
            threads = max(1, (os.cpu_count() or 1) // config.workers)
            with ProcessPoolExecutor(config.workers, mp_context=get_context("spawn"), initializer=_init_worker,
                                     initargs=(config.root, config.york, config.map_kind, threads)) as pool:
                # Keep a short queue per worker so a kill loses little and rows stay near plan order.
                pending, queue = set(), iter(todo)
                for task in queue:
                    pending.add(pool.submit(_run_row, task))
                    if len(pending) >= 2 * config.workers:
                        break
                while pending:
                    done, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for future in done:
                        record(future.result())
                        task = next(queue, None)
                        if task is not None:
                            pending.add(pool.submit(_run_row, task))
    finally:
        bar.close()
