"""``jdr bench``: the noise sweep of the thesis's Chapter 5 as a resumable CSV.

For every selected pair, noise level and method: mosaic the fisheye image
(RGGB by default), add seeded Gaussian noise (:func:`jdr.noise.awgn`, one stream
per seed, ``scene/frame`` and sigma), rectify with :func:`jdr.rectify` at the
known sigma, and score against the pinhole image over the valid mask (PSNR and
SSIM of :mod:`jdr.metrics`; ``SPEC.md`` section 5). One row per (dataset, scene,
frame, sigma, method, map kind, seed) — the thesis's protocol, ``srgb``.

``--protocol raw --noise PROFILE`` (on a dataset with linear renders) is a
camera's protocol instead: the linear fisheye goes into the camera's raw RGB
(:meth:`jdr.isp.CameraColour.unprocess`: colour matrix, white balance
inverted), is mosaicked, gets seeded Poisson-Gaussian noise and 12-bit
quantisation (:func:`jdr.noise.poisson_gaussian`); each method gets the raw
mosaic, the noise description (methods that declare ``noise``) and the
Gaussian sigma of the same mean variance (the row's ``sigma``); one shared ISP
(:meth:`jdr.isp.CameraColour.process`) turns its output, and the linear pinhole
truth through the same camera (clipped at the sensor's white), into sRGB, where
it is scored. One row per (dataset, scene, frame, noise, method, map kind, seed).

Invariants (each has a test in ``tests/benchmark``):

- **Nothing is touched before everything is checked.** Arguments, method options
  (types and values, :meth:`jdr.methods.Method.validate_options`), every selected
  pair (readable, RGB, even-sized, fitting the map, a non-empty valid mask) and
  an existing CSV (schema, dataset, unique keys) are checked first; any problem
  is one :class:`~jdr.errors.JdrInputError` and the file stays byte-for-byte as
  it was. Only a file that is provably this schema and this dataset is repaired,
  and only a last line that is provably torn is cut (a complete row that only
  lacks its newline gets the newline).
- **The CSV is the state of the run.** Only the parent writes: each row one
  whole-line ``write`` + ``fsync`` under an exclusive lock, so a killed run loses
  at most the rows in flight, and a re-run skips the keys present. No key is
  ever written twice.
- **Methods are contained.** Every row runs in a worker process (``--workers N``
  of them, one by default). A method gets its own read-only copies of the mosaic
  and the map; one that raises, calls ``sys.exit``, returns the wrong shape or a
  non-finite or out-of-range image gives a ``failed`` row with the reason; one
  that ends its process or passes ``--timeout`` gives a ``failed`` row and the
  worker is replaced. The run goes on.
- **No wrong number is ``ok``.** An ``ok`` row has finite PSNR and SSIM; readers
  count an ``ok`` row without them (from an older file) as failed, and
  ``--retry-failed`` runs those rows again (the old row is replaced through a
  temporary file + rename).
- **One method name, one method.** Each row's ``params`` records the options it
  ran with and, for a method whose options name a configuration (``joint``'s
  ``config``), a digest of what they resolve to
  (:func:`jdr.methods.lan2020.describe_joint`). A run whose methods would record
  other ``params`` than the file's rows of the same name is refused, file
  untouched, so a changed default never mixes with the old one under one name;
  ``--redo-changed`` recomputes those rows instead (the old ones are replaced
  through a temporary file + rename) when they are all in the run's selection.

Method specs: a registered name (``jdr methods``), ``name[key=value,...]`` to
set options (``joint[config=thesis]``; the spec, options included, is the
``method`` column), or a plugin ``module:function`` / ``file.py:function``.
"""

from __future__ import annotations

import contextlib
import csv
import fcntl
import functools
import hashlib
import io
import inspect
import json
import math
import os
import signal
import subprocess
import threading
import time
import traceback
from dataclasses import dataclass, field
from multiprocessing import get_context
from multiprocessing.connection import wait as wait_for
from pathlib import Path

import numpy as np

import jdr
from jdr._io import atomic_path, check_output_file
from jdr.cfa import check_pattern, mosaic
from jdr.datasets import PairedDataset, dataset_fingerprint
from jdr.environment import ENV_FORMAT, capture, environment_id
from jdr.errors import JdrInputError
from jdr.maps import check_map
from jdr.methods import default_timeout, get_method
from jdr.methods._registry import split_method_spec
from jdr.metrics import ciede2000, psnr, ring_psnr, ssim
from jdr.isp import DEFAULT_CAMERA
from jdr.noise import awgn, parse_noise, poisson_gaussian

__all__ = ["COLUMNS", "KEY", "BenchConfig", "MethodSpec", "parse_method_spec", "parse_frames", "run_bench",
           "read_results", "inspect_results", "row_is_ok", "dataset_fingerprint", "noisy_mosaic", "rectify_spec",
           "DEFAULT_METHODS", "YORK_DATASET_ID", "COLUMNS_V1", "COLUMNS_V2", "METRIC_COLUMNS", "SCHEMA",
           "environment_path", "read_environments", "raw_mosaic", "raw_truth", "PROTOCOLS", "COLUMNS_V3"]

#: The CSV schema, in order. ``params`` is JSON; ``status`` is ``ok`` or ``failed``.
COLUMNS_V1 = ["dataset", "dataset_id", "scene", "frame", "sigma", "method", "map_kind", "seed", "pattern", "status",
              "psnr", "ssim", "seconds", "height", "width", "params", "jdr_version", "git_rev", "error"]
#: Schema 2 adds ``env_id``: the :func:`jdr.environment.environment_id` of the packages that
#: computed the row, spelled out in the sidecar ``NAME.env.json``. Schema-1 files (jdr 0.1.0)
#: still read, their rows without environment (``env_id`` empty).
COLUMNS_V2 = COLUMNS_V1 + ["env_id"]
#: Schema 3 adds the mean CIEDE2000 colour error and the PSNR of the centre, middle and
#: periphery rings of the valid mask (:mod:`jdr.metrics`); older rows leave them empty.
METRIC_COLUMNS = ["ciede2000", "psnr_centre", "psnr_middle", "psnr_periphery"]
COLUMNS_V3 = COLUMNS_V2 + METRIC_COLUMNS
#: Schema 4 adds the protocol (``srgb``: the thesis's, Gaussian noise on the 8-bit image; ``raw``:
#: Poisson-Gaussian noise on the linear raw mosaic) and the raw noise profile. Rows of older schemas
#: read as protocol ``srgb``.
COLUMNS = COLUMNS_V3 + ["protocol", "noise"]
PROTOCOLS = ("srgb", "raw")
#: The columns that identify a row: a re-run skips keys already present. A raw row's key holds its
#: noise instead of its sigma (the sigma it was told depends on the image).
KEY = ["dataset", "scene", "frame", "sigma", "method", "map_kind", "seed", "protocol", "noise"]
#: What ``jdr bench`` runs without ``--methods``: every built-in method, and the
#: thesis's and the guided configurations of the joint solver beside the default one.
DEFAULT_METHODS = ("bilinear", "hql", "menon2007", "opencv_ea", "nlm", "nlm_bayer", "joint",
                   "joint[config=guided]", "joint[config=local]", "joint[config=thesis]")
#: :func:`dataset_fingerprint` of the thesis authors' public York release (70 pairs and
#: ``fov160to16mm512px.mat``): how the leaderboard recognises York by content, not by name.
YORK_DATASET_ID = "320408ff29c4143c"


@dataclass(frozen=True)
class MethodSpec:
    """A method as the benchmark names it: ``name`` plus options."""

    spec: str
    name: str
    params: dict = field(default_factory=dict, hash=False, compare=False)


def parse_method_spec(spec: str) -> MethodSpec:
    """``name``, ``name[key=value,...]`` (values parsed as JSON when they parse) or a plugin spec."""
    spec = spec.strip()
    name, params = split_method_spec(spec)
    method = get_method(name)
    method.validate_options(params, command_line=True, label=spec)
    return MethodSpec(spec, name, params)


_parse_cached = functools.lru_cache(maxsize=64)(parse_method_spec)


def noisy_mosaic(pair, sigma: float, seed: int, pattern: str) -> np.ndarray:
    """The benchmark's input: the fisheye image mosaicked, with the seeded noise of (seed, scene/frame, sigma)."""
    return awgn(mosaic(pair.fisheye, pattern), sigma, seed, image_id=f"{pair.scene}/{pair.frame}")


def raw_mosaic(pair, noise, seed: int, pattern: str, camera=DEFAULT_CAMERA) -> np.ndarray:
    """The raw protocol's input: the linear fisheye in the camera's raw RGB, mosaicked, with the seeded
    Poisson-Gaussian noise of (seed, scene/frame, noise), clipped and quantised."""
    linear = camera.unprocess(pair.fisheye_linear)
    return poisson_gaussian(mosaic(linear, pattern), parse_noise(noise), seed, image_id=f"{pair.scene}/{pair.frame}")


def raw_truth(pair, camera=DEFAULT_CAMERA) -> np.ndarray:
    """The raw protocol's ground truth: the linear pinhole through the same camera, clipped at black and
    white as the sensor would, then the shared ISP."""
    return camera.process(np.clip(camera.unprocess(pair.pinhole_linear), 0.0, 1.0))


def rectify_spec(spec: str, bayer: np.ndarray, rmap, *, pattern: str, sigma: float, noise=None) -> np.ndarray:
    """Run a method spec (name, ``name[options]`` or plugin) as the benchmark does.

    The method gets its own copies of the mosaic and the map (read-only views of
    them, through :func:`jdr.rectify`), so nothing it does reaches another call.
    """
    method = _parse_cached(spec)
    return jdr.rectify(bayer.copy(), rmap.map_x.copy(), rmap.map_y.copy(), method=method.name, pattern=pattern,
                       sigma=sigma, noise=noise, **method.params)


def parse_frames(text: str | None) -> set[int] | None:
    """``"1,2,5-8"`` -> the frame numbers (matched against the numeric file stems)."""
    if not text:
        return None
    frames = set()
    for part in text.split(","):
        if part.strip().startswith("-"):
            raise JdrInputError(f"--frames wants numbers >= 0 and ranges like 1,3,5-8, got '{text}'")
        part = part.strip()
        try:
            if "-" in part:
                lo, hi = (int(v) for v in part.split("-", 1))
                frames.update(range(lo, hi + 1))
            else:
                frames.add(int(part))
        except ValueError:
            raise JdrInputError(f"--frames wants numbers and ranges like 1,3,5-8, got '{text}'") from None
        if "-" in part and lo > hi:
            raise JdrInputError(f"--frames range '{part}' is empty (start > end)")
    return frames


#: The parts of the source tree that compute a row's numbers.
_CODE_PATHS = ("jdr", "datagen", "benchmark", "blender_scenes", "pyproject.toml")


def git_revision() -> str:
    """The source tree's short git revision (``+dirty`` with uncommitted changes to the code that
    computes results: :data:`_CODE_PATHS`), or ``unknown``."""
    root = Path(__file__).resolve().parent.parent
    try:
        rev = subprocess.run(["git", "-C", str(root), "rev-parse", "--short=10", "HEAD"], capture_output=True,
                             text=True, timeout=10, check=True).stdout.strip()
        # Only the code counts: results/, README and tests may change without changing a number.
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no", "--",
                                *_CODE_PATHS], capture_output=True, text=True, timeout=10).stdout.strip()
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
    #: recompute the rows whose recorded ``params`` differ from this run's (else: refuse)
    redo_changed: bool = False
    progress: bool = True
    #: seconds one row may take; None: :func:`jdr.methods.default_timeout` of the map's size
    timeout: float | None = None
    #: ``srgb`` (the thesis's) or ``raw`` (needs ``noises`` and linear renders)
    protocol: str = "srgb"
    #: raw noise profiles or ``pg:a=...,b=...`` specs (:func:`jdr.noise.parse_noise`)
    noises: tuple[str, ...] = ()
    #: a Dask scheduler's address or ``local:N`` (:mod:`jdr._cluster`); None: ``workers`` processes here
    dask: str | None = None


def _open_dataset(root: str, york: bool, map_kind: str | None) -> PairedDataset:
    if not Path(root).is_dir():
        raise JdrInputError(f"{root}: {'is not a folder' if Path(root).exists() else 'no such dataset folder'}")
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
              and p.name not in ("pattern", "sigma", "noise", "trace", "reference")}
    params.update(method.params)
    if entry.describe is not None:
        params.update(entry.describe(params))
    return {k: v if isinstance(v, (int, float, str, bool, type(None))) else repr(v) for k, v in params.items()}


def _changed_rows(rows: list[dict], tasks: list[dict], path: Path, *, redo: bool) -> set:
    """The keys of ``rows`` whose method this run plans with other ``params``.

    Without ``redo`` any such row is refused; with it, rows outside this run's
    selection are (they could not be recomputed)."""
    planned = {t["method"]: t["params"] for t in tasks}
    selected = {_key_of(t) for t in tasks}
    changed = [r for r in rows if r["method"] in planned and r["params"] != planned[r["method"]]]
    if not changed:
        return set()
    first = changed[0]
    old, new = json.loads(first["params"] or "{}"), json.loads(planned[first["method"]])
    differ = sorted(k for k in old.keys() | new.keys() if old.get(k) != new.get(k))
    what = (f"{len(changed)} row(s) of '{first['method']}'" if len({r['method'] for r in changed}) == 1
            else f"{len(changed)} rows of {', '.join(sorted({r['method'] for r in changed}))}")
    if not redo:
        raise JdrInputError(f"{path}: {what} ran with other options ({', '.join(differ)} differ; first: "
                            f"{first['scene']}/{first['frame']}, git_rev {first['git_rev'] or '?'}); this jdr would "
                            "record a different method under the same name: use another --out, or --redo-changed")
    outside = [r for r in changed if _key_of(r) not in selected]
    if outside:
        r = outside[0]
        raise JdrInputError(f"{path}: --redo-changed cannot recompute {len(outside)} changed row(s) outside this "
                            f"selection (first: '{r['method']}' {r['scene']}/{r['frame']}); widen --scenes/--frames/"
                            "--sigmas or use another --out")
    return {_key_of(r) for r in changed}


# --- one row (in a worker process) --------------------------------------------------------------------------

_WORKER: dict = {}


def _init_worker(root: str, york: bool, map_kind: str | None, threads: int) -> None:
    """Process initialiser: share the cores among workers, open the dataset once."""
    import cv2

    cv2.setNumThreads(threads)
    from jdr.methods import _torch

    _torch.set_threads(threads)  # applied when a learned method runs (importing torch here would cost seconds)
    try:
        import numba
        import numba.np.ufunc.parallel as numba_parallel

        # Numba guards its thread-pool start with a named semaphore when the start method's name holds
        # "fork" (ours is forkserver); a worker killed on a timeout would leave it behind, and the
        # resource tracker would warn about it at exit. A worker is a leaf process: a thread lock will do.
        if not getattr(numba_parallel, "_backend_init_process_lock", True):
            numba_parallel._backend_init_process_lock = threading.RLock()
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    except ImportError:
        pass
    _WORKER.clear()
    _WORKER["data"] = _open_dataset(root, york, map_kind)


def _describe_failure(exc: BaseException) -> str:
    if isinstance(exc, SystemExit):
        return f"the method called sys.exit({exc.code!r})"
    frames = traceback.extract_tb(exc.__traceback__)
    where = f" ({Path(frames[-1].filename).name}:{frames[-1].lineno})" if frames else ""
    return f"{type(exc).__name__}: {exc}{where}"


def _run_row(task: dict) -> dict:
    """Compute one row; never raises for a method's failure (an exception, ``sys.exit``, a bad result)."""
    row = dict(task, status="ok", psnr="", ssim="", seconds="", height="", width="", error="")
    try:
        data: PairedDataset = _WORKER["data"]
        raw = task.get("protocol") == "raw"
        key = (task["scene"], task["frame"], raw)
        if _WORKER.get("pair_key") != key:
            _WORKER.pop("pair_key", None)
            pair = _WORKER["pair"] = data.load(*key[:2], linear=raw)
            _WORKER["mask"] = pair.map.mask()
            _WORKER["truth"] = raw_truth(pair) if raw else pair.pinhole
            _WORKER["pair_key"] = key
            _WORKER.pop("noisy_key", None)
        pair, mask, truth = _WORKER["pair"], _WORKER["mask"], _WORKER["truth"]
        if _WORKER.get("lab_key") != key:
            from skimage.color import rgb2lab

            _WORKER["truth_lab"] = rgb2lab(np.clip(truth, 0, 1))
            _WORKER["lab_key"] = key
        row.update(height=pair.map.shape[0], width=pair.map.shape[1])
        noise = parse_noise(task["noise"]) if raw else None
        noisy_key = key + (task["noise"] if raw else float(task["sigma"]), task["seed"], task["pattern"])
        if _WORKER.get("noisy_key") != noisy_key:
            _WORKER.pop("noisy_key", None)
            if raw:
                _WORKER["bayer"] = raw_mosaic(pair, noise, task["seed"], task["pattern"])
                _WORKER["sigma"] = noise.equivalent_sigma(_WORKER["bayer"])
            else:
                _WORKER["sigma"] = float(task["sigma"])
                _WORKER["bayer"] = noisy_mosaic(pair, _WORKER["sigma"], task["seed"], task["pattern"])
            _WORKER["noisy_key"] = noisy_key
        sigma = _WORKER["sigma"]
        if raw:
            row["sigma"] = f"{sigma:.4f}"
        start = time.perf_counter()
        out = rectify_spec(task["method"], _WORKER["bayer"], pair.map, pattern=task["pattern"], sigma=sigma,
                           noise=noise)
        seconds = time.perf_counter() - start
        if raw:  # the shared ISP: the method's raw RGB to sRGB, as the truth
            out = DEFAULT_CAMERA.process(out)
        scores = psnr(truth, out, mask), ssim(truth, out, mask)
        if not all(math.isfinite(v) for v in scores):
            raise ValueError(f"the scores are not finite (PSNR {scores[0]}, SSIM {scores[1]}): an output identical "
                             "to the truth or an empty mask cannot be ranked")
        colour = ciede2000(truth, out, mask, ref_lab=_WORKER["truth_lab"])
        rings = ring_psnr(truth, out, mask)
        row.update(seconds=f"{seconds:.4f}", psnr=f"{scores[0]:.4f}", ssim=f"{scores[1]:.5f}",
                   ciede2000=f"{colour:.4f}", **{c: _number(v) for c, v in zip(METRIC_COLUMNS[1:], rings)})
    except KeyboardInterrupt:
        raise
    except BaseException as exc:  # a failing method is a result, not a crash
        row.update(status="failed", psnr="", ssim="", seconds="", error=" ".join(_describe_failure(exc).split())[:500])
    return row


def _number(value: float) -> str:
    return f"{value:.4f}" if math.isfinite(value) else ""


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
        row = _run_row(task)
        try:
            conn.send(row)
        except (EOFError, OSError, BrokenPipeError):
            return


# --- the CSV ------------------------------------------------------------------------------------------------

def _format_line(row: dict) -> str:
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerow([row.get(c, "") for c in COLUMNS])
    return buffer.getvalue()


def _key_of(row: dict) -> tuple:
    protocol = row.get("protocol") or "srgb"
    level = "" if protocol == "raw" else f"{float(row['sigma']):g}"
    return (row["dataset"], row["scene"], row["frame"], level, row["method"], row["map_kind"], str(row["seed"]),
            protocol, row.get("noise") or "")


def row_is_ok(row: dict) -> bool:
    """An ``ok`` row with finite PSNR and SSIM: the only rows a leaderboard may average."""
    if row.get("status") != "ok":
        return False
    try:
        return math.isfinite(float(row["psnr"])) and math.isfinite(float(row["ssim"]))
    except (TypeError, ValueError):
        return False


_HEADER = ",".join(COLUMNS) + "\n"
_SCHEMA_COLUMNS = {4: COLUMNS, 3: COLUMNS_V3, 2: COLUMNS_V2, 1: COLUMNS_V1}
_HEADERS = {n: ",".join(columns) + "\n" for n, columns in _SCHEMA_COLUMNS.items()}
SCHEMA = 4


def _as_row(values: list[str], schema: int) -> dict:
    row = dict(zip(_SCHEMA_COLUMNS[schema], values))
    for column in COLUMNS[len(values):]:
        row[column] = ""
    row["protocol"] = row["protocol"] or "srgb"  # every older row is of the thesis's protocol
    return row


def _row_problem(values: list[str], schema: int) -> str | None:
    """Why a parsed line is not a row of this schema (None when it is one)."""
    columns = _SCHEMA_COLUMNS[schema]
    if len(values) != len(columns):
        return f"has {len(values)} fields, expected {len(columns)}"
    row = dict(zip(columns, values))
    if row["status"] not in ("ok", "failed"):
        return f"has status '{row['status']}' (expected ok or failed)"
    protocol = row.get("protocol") or "srgb"
    if protocol not in PROTOCOLS:
        return f"has protocol '{protocol}' (expected {' or '.join(PROTOCOLS)})"
    if protocol == "raw" and not row.get("noise"):
        return "is a raw-protocol row without its noise profile"
    try:
        sigma = float(row["sigma"]) if row["sigma"] or protocol != "raw" else 0.0
        int(row["seed"])
    except ValueError:
        return f"has sigma '{row['sigma']}' and seed '{row['seed']}', not numbers"
    if not (math.isfinite(sigma) and sigma >= 0):
        return f"has sigma {row['sigma']}"
    for column in _NUMBER_COLUMNS:  # blank or a number (nan too: an ok row with it reads as failed)
        text = row.get(column, "")
        if text:
            try:
                float(text)
            except ValueError:
                return f"has {column} '{text[:20]}', not a number"
    return None


#: The score and size columns: each one blank or a number, in every row.
_NUMBER_COLUMNS = ("psnr", "ssim", "seconds", "height", "width", *METRIC_COLUMNS)


@dataclass
class Inspection:
    """What :func:`inspect_results` found in a bench CSV (nothing is changed)."""

    rows: list[dict]
    #: ``""`` (the file ends with a newline or is empty), ``"torn"`` (a cut-off row: cut it)
    #: or ``"unterminated"`` (a complete row without its newline: add it).
    tail: str = ""
    #: byte offset of the tail
    tail_at: int = 0
    #: 4 (this schema), 3 (no protocol: the thesis's), 2 (no colour or ring metrics either),
    #: 1 (jdr 0.1.0: no environment either), or 0 for an empty file
    schema: int = 0


def inspect_results(path: str | os.PathLike, *, dataset: str | None = None,
                    dataset_id: str | None = None) -> Inspection:
    """Read and check a bench CSV without changing it.

    Checks the header against :data:`COLUMNS`, every line's fields, unique keys
    and, when ``dataset``/``dataset_id`` are given, that every row is of that
    dataset. A last line without its newline is classified: a complete valid row
    (``"unterminated"``; included in ``rows``), or a prefix of a row of this
    dataset cut by a kill mid-write (``"torn"``; not included). Anything else is
    refused.

    Raises
    ------
    JdrInputError
        The file is not a bench CSV of this schema (and dataset), naming the problem.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except IsADirectoryError:
        raise JdrInputError(f"{path}: is a folder, not a CSV file") from None
    except OSError as exc:
        raise JdrInputError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if not raw:
        return Inspection([])
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise JdrInputError(f"{path}: not a jdr bench CSV (not UTF-8 text)") from None
    if "\x00" in text:
        raise JdrInputError(f"{path}: not a jdr bench CSV (binary data)")
    schema = next((n for n, header in _HEADERS.items() if text.startswith(header)), 0)
    if not schema:
        first = text.split("\n", 1)[0]
        if "\n" not in text and _HEADER.startswith(first):
            raise JdrInputError(f"{path}: holds only the start of a jdr bench header ('{first[:40]}') and no "
                                "rows: remove it or choose another --out")
        columns = next(csv.reader([first]), [])
        raise JdrInputError(f"{path}: not a jdr bench CSV of this schema (columns {','.join(columns[:6])}...; "
                            f"expected {','.join(COLUMNS[:6])}...)")
    cut = text.rfind("\n") + 1
    body, tail = text[len(_HEADERS[schema]):cut], text[cut:]
    rows, seen = [], {}
    for number, values in enumerate(csv.reader(io.StringIO(body)), start=2):
        problem = _row_problem(values, schema)
        if problem:
            raise JdrInputError(f"{path}: line {number} {problem}: not a jdr bench CSV of this schema")
        rows.append(_as_row(values, schema))
    found = Inspection(rows, "", len(raw), schema)
    _check_rows(path, rows, seen, dataset, dataset_id)
    if tail:
        found.tail_at = len(raw) - len(tail.encode("utf-8"))
        try:
            records = list(csv.reader(io.StringIO(tail)))
        except csv.Error:
            records = None
        if records is not None and len(records) == 1 and _row_problem(records[0], schema) is None:
            found.tail = "unterminated"
            rows.append(_as_row(records[0], schema))
            _check_rows(path, rows[-1:], seen, dataset, dataset_id, first=len(rows) + 1)
        elif dataset is None or _is_torn_row(tail, records, dataset, dataset_id, len(_SCHEMA_COLUMNS[schema])):
            found.tail = "torn"
        else:
            raise JdrInputError(f"{path}: the last line is neither a whole row nor a torn row of this dataset "
                                f"('{tail[:40]}'): not a file this run can complete")
    return found


def _check_rows(path, rows, seen: dict, dataset, dataset_id, first: int = 2) -> None:
    """Unique keys, and (when ``dataset`` is given) rows of this dataset only."""
    for number, row in enumerate(rows, start=first):
        key = _key_of(row)
        if key in seen:
            raise JdrInputError(f"{path}: line {number} repeats the row of line {seen[key]} ({'/'.join(key[1:5])})")
        seen[key] = number
    if dataset is not None:
        foreign = {(r["dataset"], r["dataset_id"]) for r in rows} - {(dataset, dataset_id)}
        if foreign:
            other = ", ".join(f"{n} ({i})" for n, i in sorted(foreign))
            raise JdrInputError(f"{path}: holds results of another dataset ({other}); this run is {dataset} "
                                f"({dataset_id}); choose another --out")


def _is_torn_row(tail: str, records, dataset: str, dataset_id: str, fields: int) -> bool:
    """A prefix of a row of this dataset, cut before its last field ends."""
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="").writerow([dataset, dataset_id, ""])
    prefix = buffer.getvalue()  # "dataset,dataset_id," as the CSV writer quotes them
    if not (prefix.startswith(tail) or tail.startswith(prefix)):
        return False
    return records is None or len(records) != 1 or len(records[0]) < fields


def read_results(path: str | os.PathLike) -> list[dict]:
    """Rows of a bench CSV as dicts (schema-checked; never changes the file).

    A torn last line (a run killed mid-write) is left out.
    """
    return inspect_results(path).rows


def environment_path(csv_path: str | os.PathLike) -> Path:
    """The environment sidecar of a bench CSV: ``NAME.env.json`` beside ``NAME.csv``."""
    path = Path(csv_path)
    return path.with_name(path.stem + ".env.json")


def read_environments(csv_path: str | os.PathLike) -> dict[str, dict]:
    """The environments of a bench CSV's sidecar, by id; ``{}`` when there is no sidecar.

    Raises
    ------
    JdrInputError
        A sidecar that is not an environment file of this format.
    """
    path = environment_path(csv_path)
    if not path.exists():
        return {}
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise JdrInputError(f"{path}: unreadable environment file ({type(exc).__name__})") from None
    if not (isinstance(data, dict) and data.get("format") == ENV_FORMAT and isinstance(data.get("environments"),
                                                                                         dict)):
        raise JdrInputError(f"{path}: not a jdr environment file (no \"format\": \"{ENV_FORMAT}\")")
    return data["environments"]


class _ResultFile:
    """The run's CSV: locked, checked, then (only then) repaired; appends whole lines atomically.

    Its environment sidecar (:func:`environment_path`) is checked with it and
    gains this run's environment, atomically, before the first row that names it.
    """

    def __init__(self, path: Path, dataset: str, dataset_id: str):
        self.path, self.dataset, self.dataset_id = path, dataset, dataset_id
        self.fd = None
        self.found = Inspection([])
        self.upgraded = 0
        if path.exists():
            try:
                self.fd = os.open(path, os.O_RDWR | os.O_APPEND)
            except OSError as exc:
                raise JdrInputError(f"{path}: cannot open for writing ({exc.strerror or exc})") from None
            self._lock(self.fd)
            try:
                self.found = inspect_results(path, dataset=dataset, dataset_id=dataset_id)
            except BaseException:
                self.close()
                raise
        try:
            self.environments = read_environments(path)
        except BaseException:
            self.close()
            raise
        self.rows = self.found.rows
        self.keys = {_key_of(r) for r in self.rows}

    def record_environment(self, env_id: str, environment: dict) -> None:
        """Add ``environment`` to the sidecar (temporary file + rename) unless it is there."""
        if self.environments.get(env_id) == environment:
            return
        self.environments = dict(self.environments, **{env_id: environment})
        with atomic_path(environment_path(self.path)) as tmp:
            tmp.write_text(json.dumps({"format": ENV_FORMAT, "csv": self.path.name,
                                       "environments": self.environments}, indent=1, sort_keys=True) + "\n")

    def _lock(self, fd) -> None:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            self.fd = None
            raise JdrInputError(f"{self.path}: another 'jdr bench' is writing this file") from None

    def commit(self) -> None:
        """Make the file ready for appending: create it with its header, or repair its last line."""
        if self.fd is None:
            self._create()
        if 0 < self.found.schema < SCHEMA:  # an older schema: rewrite it with the new columns (empty)
            self.upgraded = len(self.rows)
            self._rewrite(self.rows)
        elif os.fstat(self.fd).st_size == 0:  # an empty file given as --out: ours now, under the lock
            os.write(self.fd, _HEADER.encode())
            os.fsync(self.fd)
        elif self.found.tail == "torn":
            os.ftruncate(self.fd, self.found.tail_at)
            os.fsync(self.fd)
        elif self.found.tail == "unterminated":
            os.write(self.fd, b"\n")
            os.fsync(self.fd)
        self.found.tail = ""

    def _create(self) -> None:
        """A new file, created whole and locked before anyone else can open it."""
        tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)  # as rectify and leaderboard do
            tmp.write_text(_HEADER)
            fd = os.open(tmp, os.O_RDWR | os.O_APPEND)
            fcntl.flock(fd, fcntl.LOCK_EX)
            try:
                os.link(tmp, self.path)  # fails if the path appeared since: never replaces a file
            except FileExistsError:
                os.close(fd)
                fd = None
        except OSError as exc:
            raise JdrInputError(f"{self.path}: cannot write ({exc.strerror or exc})") from None
        finally:
            tmp.unlink(missing_ok=True)
        if fd is None:
            raise JdrInputError(f"{self.path}: another 'jdr bench' created this file while this run started; "
                                "run again to complete it")
        self.fd = fd

    def append(self, row: dict) -> None:
        key = _key_of(row)
        if key in self.keys:  # the last line of defence of "no key twice"
            raise RuntimeError(f"{self.path}: refusing to write the row {key} a second time")
        os.write(self.fd, _format_line(row).encode())
        os.fsync(self.fd)
        self.keys.add(key)

    def drop(self, keys: set) -> None:
        """Rewrite the file without the rows of ``keys`` (temporary file + rename; lock kept)."""
        self._rewrite([r for r in self.rows if _key_of(r) not in keys])

    def _rewrite(self, keep: list[dict]) -> None:
        tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        tmp.write_text(_HEADER + "".join(_format_line(r) for r in keep))
        new_fd = os.open(tmp, os.O_RDWR | os.O_APPEND)
        fcntl.flock(new_fd, fcntl.LOCK_EX)  # locked before it takes the name: no other run slips in
        os.fsync(new_fd)
        os.replace(tmp, self.path)
        os.close(self.fd)
        self.fd, self.rows = new_fd, keep
        self.keys = {_key_of(r) for r in keep}

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


# --- the run ------------------------------------------------------------------------------------------------

@dataclass
class BenchSummary:
    path: Path
    written: int
    skipped: int
    failed: int
    seconds: float
    #: rows of an older-schema file rewritten with the new columns (left empty)
    upgraded: int = 0


def _no_repeats(values, flag: str, normalise=lambda v: v) -> None:
    """Refuse a list that names one row twice (``--sigmas 0,0.0``, ``--methods a,a``)."""
    seen = set()
    for value in values:
        key = normalise(value)
        if key in seen:
            shown = f"{key:g}" if isinstance(key, float) else str(key)
            raise JdrInputError(f"{flag} lists {shown} twice: each row is computed once")
        seen.add(key)


def _plan(config: BenchConfig, data: PairedDataset, specs: list[MethodSpec], dataset: str, dataset_id: str,
          map_kind: str, env_id: str) -> list[dict]:
    scenes = list(config.scenes) if config.scenes else data.scenes
    unknown = [s for s in scenes if s not in data.scenes]
    if unknown:
        raise JdrInputError(f"{config.root}: no scene {', '.join(unknown)} (scenes: {', '.join(data.scenes)})")
    _no_repeats(scenes, "--scenes")
    common = dict(dataset=dataset, dataset_id=dataset_id, map_kind=map_kind, seed=config.seed,
                  pattern=config.pattern, jdr_version=jdr.__version__, git_rev=git_revision(),
                  env_id=env_id, protocol=config.protocol)
    if config.protocol == "raw":
        levels = [dict(sigma="", noise=parse_noise(n).spec) for n in config.noises]
    else:
        levels = [dict(sigma=f"{float(s):g}", noise="") for s in config.sigmas]
    params = {spec.spec: json.dumps(_defaults(spec), sort_keys=True) for spec in specs}
    tasks = []
    for scene in scenes:
        frames = data.frames(scene)
        if config.frames is not None:
            frames = [f for f in frames if f.isdigit() and int(f) in config.frames]
        if config.max_frames is not None:
            frames = frames[:config.max_frames]
        lonely = [f"{scene}/{kind}/{path.name}" for kind, path in data.unpaired(scene)
                  if config.frames is None or (path.stem.isdigit() and int(path.stem) in config.frames)]
        if lonely:
            raise JdrInputError(f"{config.root}: {lonely[0]} has no partner in the other folder"
                                + (f" (and {len(lonely) - 1} more)" if len(lonely) > 1 else "")
                                + "; remove it, add its partner, or leave it out with --frames")
        for frame in frames:
            for level in levels:
                for spec in specs:
                    tasks.append(dict(common, scene=scene, frame=frame, method=spec.spec, params=params[spec.spec],
                                      **level))
    if not tasks:
        raise JdrInputError(f"{config.root}: the selection (scenes, frames) is empty")
    return tasks


def _check_pairs(data: PairedDataset, pairs, *, linear: bool = False) -> None:
    """Every pair that rows will be computed for can be scored (before the first row); with ``linear``
    (the raw protocol) its linear renders too."""
    for scene, frame in pairs:
        pair = data.load(scene, frame, linear=linear)
        fish_path = data.paths(scene, frame)[0]
        h, w = pair.fisheye.shape[:2]
        if h % 2 or w % 2:
            raise JdrInputError(f"{fish_path}: fisheye image is {w} x {h}; a Bayer mosaic needs even sides")
        check_map(pair.map.map_x, pair.map.map_y, (h, w), source=f"{data.map_path} (for {fish_path.name}, {w} x {h})")
        if not pair.map.mask((h, w)).any():
            raise JdrInputError(f"{data.map_path}: no pixel of the map lands in the image circle of {fish_path}")


def _check_config(config: BenchConfig) -> list[MethodSpec]:
    if not config.sigmas or any(not (np.isfinite(s) and s >= 0) for s in config.sigmas):
        raise JdrInputError(f"--sigmas must be numbers >= 0, got {','.join(map(str, config.sigmas)) or 'none'}")
    _no_repeats(config.sigmas, "--sigmas", lambda s: float(s))
    if config.workers < 1:
        raise JdrInputError(f"--workers must be >= 1, got {config.workers}")
    if config.dask is not None:
        from jdr._cluster import parse_dask

        parse_dask(config.dask)
        if config.workers != 1:
            raise JdrInputError("--workers and --dask both say where rows run; give one of them")
    if config.max_frames is not None and config.max_frames < 1:
        raise JdrInputError(f"--max-frames must be >= 1, got {config.max_frames}")
    if config.seed < 0:
        raise JdrInputError(f"--seed must be >= 0, got {config.seed}")
    if config.timeout is not None and not (np.isfinite(config.timeout) and config.timeout > 0):
        raise JdrInputError(f"--timeout must be a number of seconds > 0, got {config.timeout:g}")
    if not config.methods:
        raise JdrInputError("--methods is empty")
    _no_repeats(config.methods, "--methods")
    check_pattern(config.pattern)
    if config.protocol not in PROTOCOLS:
        raise JdrInputError(f"--protocol must be {' or '.join(PROTOCOLS)}, got '{config.protocol}'")
    if config.protocol == "raw":
        if config.york:
            raise JdrInputError(f"{config.root}: the York dataset holds 8-bit sRGB images only; the raw protocol "
                                "needs linear renders (a dataset made by 'jdr render')")
        if not config.noises:
            raise JdrInputError("--protocol raw needs at least one --noise PROFILE (e.g. --noise dim)")
        _no_repeats([parse_noise(n).spec for n in config.noises], "--noise")
    elif config.noises:
        raise JdrInputError("--noise is for --protocol raw; the srgb protocol takes --sigmas")
    return [parse_method_spec(m) for m in config.methods]


def run_bench(config: BenchConfig) -> BenchSummary:
    """Run (or complete) a bench; see the module docstring."""
    start = time.perf_counter()
    specs = _check_config(config)
    out = check_output_file(config.out, suffixes=(".csv",))
    data = _open_dataset(config.root, config.york, config.map_kind)
    dataset = config.name or ("york" if config.york else Path(config.root).resolve().name)
    dataset_id = dataset_fingerprint(data)
    map_kind = _map_label(data)
    environment = capture()
    tasks = _plan(config, data, specs, dataset, dataset_id, map_kind, environment_id(environment))

    results = _ResultFile(out, dataset, dataset_id)
    try:
        present = {_key_of(r): row_is_ok(r) for r in results.rows}
        retry = {k for k, ok in present.items() if not ok} if config.retry_failed else set()
        retry |= _changed_rows(results.rows, tasks, out, redo=config.redo_changed)
        todo = [t for t in tasks if _key_of(t) not in present or _key_of(t) in retry]
        _check_pairs(data, dict.fromkeys((t["scene"], t["frame"]) for t in todo), linear=config.protocol == "raw")
        with contextlib.ExitStack() as stack:
            workers = None
            if todo and config.dask is not None:  # the cluster answers, and its workers fit, before the file is touched
                from jdr._cluster import connect

                workers = stack.enter_context(connect(config.dask, root=config.root))
            if todo:
                # Everything is checked: only now is the file created, repaired or upgraded.
                results.commit()
                if retry:
                    results.drop(retry)
                results.record_environment(environment_id(environment), environment)
            summary = BenchSummary(out, 0, len(tasks) - len(todo), 0, 0.0, results.upgraded)
            if todo:
                timeout = config.timeout or default_timeout(data.map.shape)
                if workers is None:
                    _execute(config, todo, results, summary, timeout)
                else:
                    _execute_dask(workers, config, todo, results, summary, timeout)
    finally:
        results.close()
    summary.seconds = time.perf_counter() - start
    return summary


@functools.cache
def _worker_context():
    """Workers come from a fork server that has imported jdr once: a new (or replacement) worker
    starts in milliseconds instead of the 1.5 s of a fresh interpreter, and, unlike a plain fork
    of this process, without its threads and state."""
    try:
        context = get_context("forkserver")
        context.set_forkserver_preload(["benchmark.bench"])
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

    def send(self, task: dict) -> None:
        self.task, self.sent = task, time.monotonic()
        self.conn.send(task)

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
_PROGRESS_EVERY_S = 5.0


def _failed(task: dict, error: str) -> dict:
    return dict(task, status="failed", psnr="", ssim="", seconds="", height="", width="", error=error)


def _execute(config: BenchConfig, todo: list[dict], results: _ResultFile, summary: BenchSummary,
             timeout: float) -> None:
    from tqdm import tqdm

    bar = tqdm(total=len(todo), unit="row", desc="jdr bench", disable=not config.progress, dynamic_ncols=True)

    def record(row):
        results.append(row)
        summary.written += 1
        summary.failed += row["status"] != "ok"
        bar.set_postfix_str(f"{row['scene']}/{row['frame']} s={row['sigma']} {row['method']}", refresh=False)
        bar.update()

    def show_waiting(busy):
        oldest = min(busy, key=lambda w: w.sent, default=None)
        running = time.monotonic() - oldest.sent if oldest is not None else 0.0
        if running >= min(_WAITING_AFTER_S, timeout / 2):
            task = oldest.task
            bar.set_postfix_str(f"{task['scene']}/{task['frame']} s={task['sigma']} {task['method']} running "
                                f"{running:.0f} s of the {timeout:g} s --timeout")

    context = _worker_context()
    threads = max(1, (os.cpu_count() or 1) // config.workers)
    init_args = (config.root, config.york, config.map_kind, threads)
    workers = [_Worker(context, init_args) for _ in range(min(config.workers, len(todo)))]
    queue = iter(todo)
    left = len(todo)

    def replace(worker):
        workers[workers.index(worker)] = _Worker(context, init_args)
        worker.stop(kill=True)

    try:
        while left:
            for worker in workers:
                if worker.ready and worker.task is None:
                    task = next(queue, None)
                    if task is not None:
                        worker.send(task)
            busy = [w for w in workers if w.task is not None]
            # wake at least every few seconds, so the progress line can say a row is waiting on the timeout
            deadline = min([w.sent + timeout for w in busy] + [time.monotonic() + min(_PROGRESS_EVERY_S,
                                                                                       timeout / 4)])
            show_waiting(busy)
            handles = {w.conn: w for w in workers}
            handles.update({w.process.sentinel: w for w in workers})
            ready = wait_for(list(handles), timeout=max(0.0, deadline - time.monotonic()))
            seen = set()
            for handle in ready:
                worker = handles[handle]
                if id(worker) in seen:
                    continue
                seen.add(id(worker))
                message = None
                try:
                    if worker.conn.poll():
                        message = worker.conn.recv()
                except (EOFError, OSError):
                    message = None
                if message == "ready":
                    worker.ready = True
                elif isinstance(message, dict):
                    worker.task = None
                    record(message)
                    left -= 1
                elif not worker.process.is_alive() or handle is worker.process.sentinel:
                    worker.process.join(1)
                    if worker.task is not None:
                        code = worker.process.exitcode
                        record(_failed(worker.task, f"the method ended its worker process (exit code {code}); "
                                                    "the worker was replaced"))
                        left -= 1
                    elif not worker.ready:
                        raise JdrInputError(f"{config.root}: a bench worker failed to start (exit code "
                                            f"{worker.process.exitcode}; its error is printed above)")
                    replace(worker)
            now = time.monotonic()
            for worker in list(workers):
                if worker.task is not None and now - worker.sent > timeout:
                    record(_failed(worker.task, f"timed out after {timeout:g} s (--timeout); the worker was "
                                                "replaced"))
                    left -= 1
                    replace(worker)
    finally:
        for worker in workers:
            worker.stop(kill=left > 0)
        bar.close()


# --- on a Dask cluster ----------------------------------------------------------------------------------------

def _execute_dask(workers, config: BenchConfig, todo: list[dict], results: _ResultFile, summary: BenchSummary,
                  timeout: float) -> None:
    """Every row a task on the cluster (:func:`_dask_row`); rows are written here as they finish, with
    the guarantees of :func:`_execute` (containment and the timeout hold in each task's child process)."""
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
    """A Dask task: one row in this worker thread's persistent child (:func:`jdr._cluster.call_in_child`).
    A method that ends the child or passes ``timeout`` costs its row (``failed``) and the child, not the worker."""
    from jdr._cluster import ChildDied, ChildTimeout, call_in_child, task_threads

    count = task_threads(context)
    try:
        return call_in_child("benchmark.bench:_child_row", (init_args + (count,), task), threads=count,
                             timeout=timeout)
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
    row = _run_row(dict(task, env_id=_WORKER["env_id"]))
    if row["env_id"] != task["env_id"]:
        row["_environment"] = _WORKER["environment"]
    return row
