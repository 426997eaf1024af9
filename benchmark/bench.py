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

``--protocol photo`` scores what ``jdr rectify`` does with a demosaicked photo (a
camera's JPEG): the fisheye render in sRGB with the same seeded Gaussian noise on
each colour, resampled by photo pipelines (``photo[interpolation=...,antialias=...,
denoise=...]``, :mod:`benchmark._photo`); scored as the srgb protocol.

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
- **One method name, one method.** What made a row is part of what it is: its
  ``params`` record the options it ran with and, for a method whose options
  name a configuration (``joint``'s ``config``), a digest of what they resolve to
  (:func:`jdr.methods.lan2020.describe_joint`), and the digest of the code it ran:
  a built-in method's ``code_sha256`` (the files the method owns, jdr's shared
  files and this harness: :func:`benchmark._specs.builtin_code_digest`; a row from
  before that digest is judged by its ``jdr_version``), a plugin's the digest of its
  source file (``source_sha256``). A run
  that would record another producer under a name the file has is refused with
  how many rows are stale and why (:func:`benchmark._results.stale_reason`),
  file untouched, so a changed default or an edited plugin never mixes with the
  old one under one name; ``--redo-changed`` recomputes those rows instead (the
  old ones are replaced through a temporary file + rename) when they are all in
  the run's selection. The leaderboard marks stale rows.

Method specs: a registered name (``jdr methods``), ``name[key=value,...]`` to
set options (``joint[config=thesis]``; the spec, options included, is the
``method`` column), or a plugin ``module:function`` / ``file.py:function``,
whose ``method`` column is the name it declares (``function.name``) or
``FILE_STEM:FUNCTION``, so two spellings of its path are one method.
"""

from __future__ import annotations

import contextlib
import sys
import time
from pathlib import Path

import jdr
from jdr.datasets import dataset_fingerprint, parse_frames
from jdr.environment import capture, environment_id
from jdr.files import check_output_file
from jdr.methods import default_timeout

from ._execution import _execute, _execute_dask
from ._protocols import noisy_mosaic, raw_mosaic, raw_truth, rectify_spec
from ._results import (
    COLUMNS,
    COLUMNS_V1,
    COLUMNS_V2,
    COLUMNS_V3,
    KEY,
    METRIC_COLUMNS,
    PROTOCOLS,
    SCHEMA,
    BenchSummary,
    _changed_rows,
    _key_of,
    _ResultFile,
    environment_path,
    inspect_results,
    read_environments,
    read_results,
    row_is_ok,
)
from ._specs import (
    DEFAULT_METHODS,
    YORK_DATASET_ID,
    BenchConfig,
    MethodSpec,
    _check_config,
    _check_pairs,
    _first_try_hint,
    _map_label,
    _open_dataset,
    _plan,
    default_methods,
    parse_method_spec,
)

__all__ = ["COLUMNS", "KEY", "BenchConfig", "MethodSpec", "parse_method_spec", "parse_frames", "run_bench",
           "read_results", "inspect_results", "row_is_ok", "dataset_fingerprint", "noisy_mosaic", "rectify_spec",
           "DEFAULT_METHODS", "default_methods", "YORK_DATASET_ID", "COLUMNS_V1", "COLUMNS_V2", "METRIC_COLUMNS", "SCHEMA",
           "environment_path", "read_environments", "raw_mosaic", "raw_truth", "PROTOCOLS", "COLUMNS_V3"]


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
        present = results.present
        retry = {k for k, ok in present.items() if not ok} if config.retry_failed else set()
        retry |= _changed_rows(results.found.producers, tasks, out, redo=config.redo_changed,
                               version=jdr.__version__, present=present)
        todo = [t for t in tasks if _key_of(t) not in present or _key_of(t) in retry]
        _check_pairs(data, dict.fromkeys((t["scene"], t["frame"]) for t in todo), linear=config.protocol == "raw")
        hint = _first_try_hint(config, specs, todo, present)
        if hint and config.progress:
            print(f"jdr bench: {hint}", file=sys.stderr)
        with contextlib.ExitStack() as stack:
            workers = None
            if todo and config.dask is not None:  # the cluster answers, and its workers fit, before the file is touched
                from jdr.cluster import connect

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


