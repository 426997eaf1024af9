"""What a bench run is: method specs, the configuration, its checks, and the plan of rows.

Part of ``jdr bench`` (:mod:`benchmark.bench`).
"""

from __future__ import annotations

import functools
import inspect
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import jdr
from jdr.cfa import check_pattern
from jdr.datasets import PairedDataset
from jdr.errors import JdrInputError
from jdr.maps import check_map
from jdr.methods import get_method, split_method_spec
from jdr.noise import parse_noise

from ._photo import PHOTO, PHOTO_METHODS, check_protocol_methods, photo_options
from ._results import KEY, PROTOCOLS
from .revision import git_revision

#: What ``jdr bench`` runs without ``--methods``: every built-in method, and the
#: thesis's and the guided configurations of the joint solver beside the default one.
DEFAULT_METHODS = ("bilinear", "hql", "menon2007", "opencv_ea", "nlm", "nlm_bayer", "joint",
                   "joint[config=guided]", "joint[config=local]", "joint[config=thesis]")
#: :func:`dataset_fingerprint` of the thesis authors' public York release (70 pairs and
#: ``fov160to16mm512px.mat``): how the leaderboard recognises York by content, not by name.
YORK_DATASET_ID = "06c1731caa4f6e21"
#: York's fingerprint in every jdr version: 0.1 hashed the map file's bytes (``320408ff...``).
YORK_DATASET_IDS = (YORK_DATASET_ID, "320408ff29c4143c")


@dataclass(frozen=True)
class MethodSpec:
    """A method as the benchmark names it: ``name`` plus options.

    ``spec`` is how it loads; ``label`` is how its rows name it: the same for a built-in method,
    a plugin's declared (or canonical) name plus the options for a plugin.
    """

    spec: str
    name: str
    params: dict = field(default_factory=dict, hash=False, compare=False)
    label: str = ""

    def __post_init__(self):
        if not self.label:
            object.__setattr__(self, "label", self.spec)


def parse_method_spec(spec: str) -> MethodSpec:
    """``name``, ``name[key=value,...]`` (values parsed as JSON when they parse), a plugin or a photo pipeline."""
    spec = spec.strip()
    name, params = split_method_spec(spec)
    if name == PHOTO:  # the photo protocol's pipelines (benchmark._photo), not a mosaic method
        return MethodSpec(spec, name, photo_options(params, spec))
    method = get_method(name)
    method.validate_options(params, command_line=True, label=spec)
    label = method.name + spec[len(name):] if method.plugin else spec
    return MethodSpec(spec, name, params, label)


def loadable_spec(method: str, params: str | dict | None) -> str:
    """The spec that loads a row's method.

    Its label, or for a plugin the location its rows record (``params["plugin"]``) with the label's options.
    """
    record = json.loads(params or "{}") if isinstance(params, str) else dict(params or {})
    location = record.get("plugin")
    if not location:
        return method
    name, _ = split_method_spec(method)
    return str(location) + method[len(name):]


_parse_cached = functools.lru_cache(maxsize=64)(parse_method_spec)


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
    #: a Dask scheduler's address or ``local:N`` (:mod:`jdr.cluster`); None: ``workers`` processes here
    dask: str | None = None


def _open_dataset(root: str, york: bool, map_kind: str | None) -> PairedDataset:
    if not Path(root).is_dir():
        raise JdrInputError(f"{root}: {'is not a folder' if Path(root).exists() else 'no such dataset folder'}")
    if york:
        if map_kind is not None:
            raise JdrInputError(f"{root}: the York dataset has one map (the authors' .mat); drop --map")
        return PairedDataset(root)
    if not (Path(root) / "calibration.h5").is_file():
        data = PairedDataset(root) if (Path(root) / "manifest.json").is_file() else None
        if data is not None and data.map_path is None:  # every pair has its own exact map (--lens-random)
            return data
        raise JdrInputError(f"{root}: no calibration.h5 (run 'jdr calibrate {root}' first)")
    return PairedDataset(root, map_kind=map_kind or "calibrated")


def _map_label(data: PairedDataset) -> str:
    return data.map.kind if data.map.kind != "unknown" else data.map_path.stem


def _defaults(method: MethodSpec) -> dict:
    """The options a row ran with: the function's keyword defaults, overridden by the spec."""
    if method.name == PHOTO:
        return dict(method.params)  # photo_options filled in the defaults
    entry = get_method(method.name)
    function = inspect.unwrap(entry.function)
    params = {p.name: p.default for p in inspect.signature(function).parameters.values()
              if p.kind == p.KEYWORD_ONLY and p.default is not inspect.Parameter.empty
              and p.name not in ("pattern", "sigma", "noise", "trace", "reference")}
    params.update(method.params)
    params.update(entry.resolved(params))  # what a named configuration resolves to (an alias's target's)
    if entry.plugin:  # what made the row: the plugin's source, and where it loads from (not part of its identity)
        params.update(plugin=entry.plugin, source_sha256=entry.source_sha256)
    else:  # a built-in's: the code it runs (its own files, jdr's shared ones, this harness)
        params.update(code_sha256=builtin_code_digest(entry, method.params))
    return {k: v if isinstance(v, (int, float, str, bool, type(None))) else repr(v) for k, v in params.items()}


#: The harness files that compute a row's numbers (the noise, the protocols, the scores): part of every
#: built-in row's code digest.
HARNESS = tuple(Path(__file__).resolve().parent / name for name in
                ("bench.py", "_execution.py", "_photo.py", "_protocols.py", "_results.py", "_specs.py"))


def builtin_code_digest(entry, params: dict) -> str:
    """The digest of the code a built-in method's row runs (:func:`jdr.methods._code.code_digest`, this harness)."""
    from jdr.methods._code import code_digest

    target, _ = entry.routed(params)
    return code_digest(inspect.unwrap(target.function).__module__, extra=HARNESS)


def current_params(method: str, params: str | None) -> str | None:
    """The ``params`` this jdr records for a row's method (its label and recorded params).

    None when the method cannot be loaded here (a plugin that is gone, a missing optional package).
    """
    try:
        spec = parse_method_spec(loadable_spec(method, params))
        return json.dumps(_defaults(spec), sort_keys=True)
    except (JdrInputError, ImportError, OSError):
        return None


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
    _no_repeats([spec.label for spec in specs], "--methods")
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
                    tasks.append(dict(common, scene=scene, frame=frame, method=spec.label, spec=spec.spec,
                                      params=params[spec.spec], **level))
    if not tasks:
        raise JdrInputError(f"{config.root}: the selection (scenes, frames) is empty")
    return tasks


def _check_pairs(data: PairedDataset, pairs, *, linear: bool = False) -> None:
    """Every pair that rows will be computed for can be scored (before the first row).

    With ``linear`` (the raw protocol) its linear renders too.
    """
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
        from jdr.cluster import parse_dask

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
        raise JdrInputError(f"--noise is for --protocol raw; the {config.protocol} protocol takes --sigmas")
    specs = [parse_method_spec(m) for m in config.methods]
    check_protocol_methods(config.protocol, [s.name for s in specs])
    return specs


def default_methods(protocol: str) -> tuple[str, ...]:
    """What ``jdr bench`` runs under ``protocol`` without ``--methods``."""
    return PHOTO_METHODS if protocol == PHOTO else DEFAULT_METHODS


#: A plan above this many rows of a method that has none yet gets a hint to try one frame first.
FIRST_TRY_ROWS = 100


def _first_try_hint(config: BenchConfig, specs: list[MethodSpec], todo: list[dict], present: dict) -> str | None:
    """A hint for a long first run of a plugin or of new options: a mistake would cost the whole sweep."""
    done_methods = {key[KEY.index("method")] for key in present}
    fresh = [s.label for s in specs if s.label not in done_methods and (":" in s.name or s.params)]
    if not fresh or len(todo) <= FIRST_TRY_ROWS or config.max_frames is not None:
        return None
    return (f"{len(todo)} rows to run, {sum(t['method'] in fresh for t in todo)} of {', '.join(fresh)}, which "
            "has no row in this file yet; try it on one frame first (--max-frames 1 --sigmas 15): a mistake then "
            "costs one row, not the sweep")


