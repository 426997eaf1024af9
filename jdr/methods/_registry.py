"""The method registry behind :func:`jdr.rectify`, and the plugin interface.

Three ways a method reaches :func:`jdr.rectify` (and ``jdr bench``):

- built in, registered with :func:`register_method`;
- an installed package that declares an entry point in the group ``jdr.methods``::

      [project.entry-points."jdr.methods"]
      mymethod = "mypackage.module:rectify"

  the entry point's name becomes the method name;
- a spec ``"module:function"`` or ``"path/to/file.py:function"`` for code that is
  not installed.

A plugin is a function ``f(bayer, map_x, map_y, pattern, sigma)`` that returns
the ``H x W x 3`` RGB image on the map's grid (float in [0, 1]); ``bayer`` is a
float32 mosaic in [0, 1], ``pattern`` one of ``"RGGB"``, ``"BGGR"``, ``"GRBG"``,
``"GBRG"``, ``sigma`` the noise level in 8-bit units or ``None``. Keyword-only
parameters of ``f`` become the method's options, except ``noise``: a plugin that
declares a keyword-only ``noise`` receives the description of raw sensor noise
(a :class:`jdr.noise.PoissonGaussian`, or ``None`` under the thesis's Gaussian
protocol); one that does not still works and gets only ``sigma``, the Gaussian
level of the same mean variance.

A plugin's name in result files is the one its function declares (``f.name = "myname"``),
else ``FILE_STEM:FUNCTION`` for a file (so ``./x.py:f`` and ``/abs/x.py:f`` are one method) or the
``module:function`` spec. Its rows record where it loads from and the SHA-256 of its source file
(:attr:`Method.plugin`, :attr:`Method.source_sha256`): an edited plugin's old rows are stale.
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import os
import sys
import warnings
from dataclasses import dataclass
from importlib.metadata import entry_points
from pathlib import Path
from typing import Callable

import numpy as np

from .._io import sha256_file
from ..cfa import check_bayer, check_pattern
from ..errors import JdrInputError
from ..maps import check_map

__all__ = ["Method", "register_method", "methods", "get_method", "rectify", "PLUGIN_GROUP", "MethodOutputError",
           "check_output", "OUTPUT_RANGE", "default_timeout", "DEFAULT_TIMEOUT_512", "split_method_spec"]

#: Entry-point group through which installed packages add methods.
PLUGIN_GROUP = "jdr.methods"


@dataclass(frozen=True)
class Method:
    """A registered joint or sequential demosaick/rectify method.

    ``function(bayer, map_x, map_y, *, pattern, sigma, **params)`` takes a float32
    mosaic in [0, 1] and returns an ``H x W x 3`` float image on the map's grid.
    """

    name: str
    function: Callable[..., np.ndarray]
    description: str
    reference: str = ""
    denoises: bool = False
    extra_parameters: tuple[str, ...] = ()
    #: ``check_options(params)`` raises :class:`JdrInputError` for option values the method refuses.
    check_options: Callable[[dict], None] | None = None
    #: Options that only make sense from Python (lists to fill, arrays); refused on a command line.
    api_only: tuple[str, ...] = ()
    #: Keys of :data:`jdr.citations.REFERENCES` for the works the method implements, or a function
    #: ``cite(params) -> keys`` when they depend on its options.
    cite: tuple[str, ...] | Callable[[dict], tuple[str, ...]] = ()
    #: BibTeX entries a plugin declares itself (its function's ``cite`` attribute).
    bibtex: tuple[str, ...] = ()
    #: Why the method cannot run here (an optional package that is missing), or "".
    unavailable: str = ""
    #: ``describe(params) -> dict``: what ``params`` resolve to, beyond the option values themselves
    #: (a named configuration's parameters), for the record of a run; ``None``: the options say it all.
    describe: Callable[[dict], dict] | None = None
    #: Where a plugin loads from: ``/abs/path/file.py:function`` or ``module:function`` (an entry
    #: point's value too); "" for a built-in method.
    plugin: str = ""
    #: The first 16 hex digits of the SHA-256 of the plugin's source file as it was loaded; "" for a
    #: built-in method (its version is jdr's).
    source_sha256: str = ""

    def citations(self, params: dict | None = None) -> tuple[str, ...]:
        """The reference keys of this method run with ``params``."""
        keys = self.cite(dict(params or {})) if callable(self.cite) else self.cite
        return tuple(dict.fromkeys(keys))

    def parameters(self) -> list[str]:
        """The method's own keyword parameters (keyword-only ones, then ``extra_parameters``
        that a ``**params`` catch-all accepts)."""
        skip = {"bayer", "map_x", "map_y", "pattern", "sigma", "noise"}
        named = [p.name for p in inspect.signature(self.function).parameters.values()
                 if p.kind == p.KEYWORD_ONLY and p.name not in skip]
        return named + [name for name in self.extra_parameters if name not in named]

    @property
    def accepts_noise(self) -> bool:
        """Whether the method takes the raw noise description (a keyword-only ``noise``)."""
        return _declares_noise(inspect.unwrap(self.function))  # a plugin's own function

    def validate_options(self, params: dict, *, command_line: bool = False, label: str | None = None) -> None:
        """Refuse unknown options, values of the wrong type and values the method rejects.

        With ``command_line`` (values parsed from text: ``--param``, ``name[k=v]``),
        a value must have the type of the option's default (a number for a float
        default, an integer for an int default, ``true``/``false`` for a bool, text
        for a string) and options in ``api_only`` are refused; from Python any
        object may be passed (``config=JointConfig(...)``). The method's
        ``check_options`` then checks the values either way.
        """
        label = label or self.name
        unknown = set(params) - set(self.parameters())
        if unknown:
            raise JdrInputError(f"method '{label}' has no option {', '.join(sorted(unknown))} "
                                f"(it takes: {', '.join(self.parameters()) or 'none'})")
        if command_line:
            api = sorted(set(params) & set(self.api_only))
            if api:
                raise JdrInputError(f"method '{label}': option {', '.join(api)} is for the Python API only")
        defaults = {p.name: p.default for p in inspect.signature(self.function).parameters.values()
                    if p.kind == p.KEYWORD_ONLY and p.default is not inspect.Parameter.empty}
        for key, value in params.items() if command_line else ():
            if key in defaults and not _same_kind(defaults[key], value):
                raise JdrInputError(f"method '{label}': option {key}={value!r} should be "
                                    f"{_kind_name(defaults[key])} like its default {defaults[key]!r}")
        if self.check_options is not None:
            self.check_options(dict(params))


def _same_kind(default, value) -> bool:
    if isinstance(default, bool):
        return isinstance(value, (bool, np.bool_))
    if isinstance(default, (int, np.integer)):
        return isinstance(value, (int, np.integer)) and not isinstance(value, bool)
    if isinstance(default, (float, np.floating)):
        return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    if isinstance(default, str):
        return isinstance(value, str)
    return True  # None and other defaults: the method checks


def _kind_name(default) -> str:
    if isinstance(default, bool):
        return "true or false"
    if isinstance(default, (int, np.integer)):
        return "an integer"
    if isinstance(default, (float, np.floating)):
        return "a number"
    return "text" if isinstance(default, str) else type(default).__name__


_REGISTRY: dict[str, Method] = {}

#: A method's output may leave [0, 1] by interpolation overshoot (Malvar's kernels reach
#: -0.75 and 1.75 on [0, 1] input) and is then clipped; beyond this it is a wrong result
#: (e.g. 0-255 values), not overshoot.
OUTPUT_RANGE = (-1.0, 2.0)


#: Seconds one method call may take on a 512 x 512 rectified image before ``jdr rectify`` and
#: ``jdr bench`` give up on it; scaled with the pixel count above that. The slowest built-in
#: configuration takes about 1 s there (``joint[config=thesis]``), colour BM3D about 30 s.
DEFAULT_TIMEOUT_512 = 300.0


def default_timeout(shape: tuple[int, int]) -> float:
    """The default time limit of one method call on a rectified image of ``shape``, in seconds."""
    h, w = shape
    return DEFAULT_TIMEOUT_512 * max(1.0, h * w / 512.0 ** 2)


class MethodOutputError(RuntimeError):
    """A method returned something that is not an ``h x w x 3`` image in [0, 1] on the map's grid
    (wrong shape or type, NaN or infinity, values far outside [0, 1])."""


def check_output(out, shape: tuple[int, int], label: str) -> np.ndarray:
    """The boundary check of a method's result; returns it as float32 clipped to [0, 1].

    Raises
    ------
    MethodOutputError
        Wrong shape or dtype, any non-finite value, or values outside :data:`OUTPUT_RANGE`.
    """
    try:
        out = np.asarray(out)
    except Exception as exc:
        raise MethodOutputError(f"method '{label}' returned {type(out).__name__}, not an image ({exc})") from None
    if out.shape != tuple(shape) + (3,):
        raise MethodOutputError(f"method '{label}' returned shape {out.shape}, expected {tuple(shape) + (3,)}")
    if not np.issubdtype(out.dtype, np.floating):
        raise MethodOutputError(f"method '{label}' returned dtype {out.dtype}, expected a float image in [0, 1]")
    finite = np.isfinite(out)
    if not finite.all():
        bad = int(out.size - np.count_nonzero(finite))
        raise MethodOutputError(f"method '{label}' returned {bad} non-finite values (NaN or infinity) "
                                f"of {out.size}")
    low, high = float(out.min()), float(out.max())
    if low < OUTPUT_RANGE[0] or high > OUTPUT_RANGE[1]:
        raise MethodOutputError(f"method '{label}' returned values in [{low:.4g}, {high:.4g}], far outside "
                                f"[0, 1] (accepted up to [{OUTPUT_RANGE[0]:g}, {OUTPUT_RANGE[1]:g}] before "
                                "clipping): is it scaled to 0-255?")
    return np.clip(out.astype(np.float32, copy=False), 0.0, 1.0)


def _read_only(array: np.ndarray) -> np.ndarray:
    view = array.view()
    view.flags.writeable = False
    return view


def register_method(name: str, *, description: str, reference: str = "", denoises: bool = False,
                    extra_parameters: tuple[str, ...] = (), check_options: Callable[[dict], None] | None = None,
                    api_only: tuple[str, ...] = (), cite=(), unavailable: str = "",
                    describe: Callable[[dict], dict] | None = None):
    """Decorator that registers ``function`` under ``name`` for :func:`jdr.rectify`.

    ``extra_parameters`` names the options a ``**params`` argument of ``function`` accepts;
    ``check_options(params)`` refuses bad option values before any work (``jdr bench``
    checks every row's options up front); ``api_only`` names options a command line
    cannot give (lists and arrays); ``cite`` the keys of :data:`jdr.citations.REFERENCES`
    of the works it implements (or a function of its options returning them);
    ``unavailable`` says why it cannot run here (it is then listed, and refused by
    :func:`get_method` with that reason); ``describe(params)`` returns what the options
    resolve to when their names alone do not say it (``jdr bench`` records it in each
    row's ``params``, so that a changed default is not mistaken for the old one).
    """
    if not callable(cite):
        from ..citations import REFERENCES

        unknown = [key for key in cite if key not in REFERENCES]
        if unknown:
            raise ValueError(f"method '{name}': unknown reference {', '.join(unknown)}")

    def decorate(function):
        if name in _REGISTRY and _REGISTRY[name].function is not function:
            raise ValueError(f"method '{name}' is already registered")
        _REGISTRY[name] = Method(name, function, description, reference, denoises, tuple(extra_parameters),
                                 check_options, tuple(api_only), cite if callable(cite) else tuple(cite),
                                 unavailable=unavailable, describe=describe)
        return function

    return decorate


_PLUGINS_LOADED = False


def _declares_noise(function: Callable) -> bool:
    return any(p.name == "noise" and p.kind == p.KEYWORD_ONLY for p in inspect.signature(function).parameters.values())


def _file_digest(path) -> str:
    """The first 16 hex digits of a file's SHA-256 ("" if it cannot be read); records the file's
    size and modification time for :func:`_edited_since_loaded`."""
    try:
        stat = os.stat(path)
        digest = sha256_file(path)[:16]
    except OSError:
        return ""
    _DIGESTED[str(Path(path).resolve())] = (stat.st_mtime_ns, stat.st_size, digest)
    return digest


#: resolved path -> (mtime_ns, size, digest) of the plugin files digested so far
_DIGESTED: dict[str, tuple[int, int, str]] = {}


def _source_digest(function: Callable) -> str:
    """The digest (:func:`_file_digest`) of the file that defines ``function`` ("" if none); a
    plugin file's module records the digest of the bytes it was imported from."""
    module = sys.modules.get(getattr(inspect.unwrap(function), "__module__", None) or "")
    if getattr(module, "__jdr_source_sha256__", None):
        return module.__jdr_source_sha256__
    try:
        path = inspect.getsourcefile(inspect.unwrap(function))
    except TypeError:  # a builtin or C function
        path = None
    return _file_digest(path) if path and Path(path).is_file() else ""


def _edited_since_loaded(method: Method) -> bool:
    """Whether a file plugin's source changed since it was loaded (hashed again only when its size
    or modification time moved: this runs on every call of the method)."""
    location = method.plugin.rpartition(":")[0]
    if not location.endswith(".py"):
        return False
    try:
        stat = os.stat(location)
    except OSError:
        return True
    known = _DIGESTED.get(location)
    if known is not None and known[:2] == (stat.st_mtime_ns, stat.st_size):
        return known[2] != method.source_sha256
    return _file_digest(location) != method.source_sha256


def _display_name(function: Callable, default: str, origin: str) -> str:
    """The name a plugin declares for itself (its function's ``name`` attribute), else ``default``."""
    declared = getattr(function, "name", None)
    if declared is None:
        return default
    if (not isinstance(declared, str) or not declared.strip() or any(c in declared for c in "[],")
            or declared != declared.strip()):
        raise JdrInputError(f"{origin}: the declared name {declared!r} is not a name (text without "
                            "brackets, commas or surrounding spaces)")
    if declared in _REGISTRY and not _REGISTRY[declared].plugin:
        raise JdrInputError(f"{origin}: the declared name '{declared}' is a built-in method's")
    return declared


def _plugin_method(name: str, function: Callable, origin: str, *, location: str | None = None,
                   declared: bool = True) -> Method:
    """Wrap a plugin ``f(bayer, map_x, map_y, pattern, sigma, **options)`` as a :class:`Method`.

    Its name is the one the function declares (``f.name``), else ``name``; ``location`` is where
    it loads from (default ``origin``), recorded with its source file's digest. An entry point's
    name is its own (``declared=False``)."""
    if not callable(function):
        raise JdrInputError(f"{origin}: '{name}' is not a function")
    display = _display_name(function, name, origin) if declared else name
    options = tuple(p.name for p in inspect.signature(function).parameters.values()
                    if p.kind == p.KEYWORD_ONLY and p.name != "noise")
    takes_noise = _declares_noise(function)

    def call(bayer, map_x, map_y, *, pattern, sigma=None, noise=None, **params):
        if takes_noise:
            params["noise"] = noise
        return function(bayer, map_x, map_y, pattern, sigma, **params)

    call.__wrapped__ = function
    doc = (inspect.getdoc(function) or "").strip().splitlines()
    declared = getattr(function, "cite", ())
    entries = (declared,) if isinstance(declared, str) else tuple(str(e) for e in declared or ())
    return Method(display, call, doc[0] if doc else f"plugin {origin}", reference=origin, extra_parameters=options,
                  bibtex=entries, plugin=location or origin, source_sha256=_source_digest(function))


def _load_entry_points() -> None:
    global _PLUGINS_LOADED
    if _PLUGINS_LOADED:
        return
    _PLUGINS_LOADED = True
    for ep in entry_points(group=PLUGIN_GROUP):
        if ep.name in _REGISTRY:
            continue  # built-in names win; a plugin cannot shadow them
        try:
            function = ep.load()
        except Exception as exc:  # a broken plugin must not break the library
            warnings.warn(f"jdr: plugin '{ep.name}' ({ep.value}) failed to load: {exc}", stacklevel=2)
            continue
        if isinstance(function, Method):
            _REGISTRY[ep.name] = function
        else:
            try:
                _REGISTRY[ep.name] = _plugin_method(ep.name, function, f"entry point {ep.value}",
                                                    location=ep.value, declared=False)
            except JdrInputError as exc:
                warnings.warn(f"jdr: plugin '{ep.name}' ({ep.value}) refused: {exc}", stacklevel=2)


def _load_spec(spec: str) -> Method:
    """``module:function`` or ``path/file.py:function``."""
    target, _, attribute = spec.rpartition(":")
    if not target or not attribute.isidentifier():
        raise JdrInputError(f"method spec '{spec}' is not NAME, module:function or file.py:function")
    if target.endswith(".py"):
        path = Path(target)
        if not path.is_file():
            raise JdrInputError(f"{path}: no such plugin file (method '{spec}')")
        module_name = "jdr_plugin_" + "".join(c if c.isalnum() else "_" for c in str(path.resolve()))
        module = sys.modules.get(module_name)
        digest = _file_digest(path)
        if module is not None and getattr(module, "__jdr_source_sha256__", None) != digest:
            module = None  # edited since it was imported: import it again
        if module is None:
            loader_spec = importlib.util.spec_from_file_location(module_name, path)
            module = importlib.util.module_from_spec(loader_spec)
            try:
                loader_spec.loader.exec_module(module)
            except KeyboardInterrupt:
                raise
            except BaseException as exc:  # SystemExit too: importing a plugin must not end jdr
                raise JdrInputError(f"{path}: plugin failed to import: {_describe(exc)}") from None
            module.__jdr_source_sha256__ = digest
            sys.modules[module_name] = module
    else:
        try:
            module = importlib.import_module(target)
        except KeyboardInterrupt:
            raise
        except BaseException as exc:
            raise JdrInputError(f"method '{spec}': cannot import module '{target}': {_describe(exc)}") from None
    function = getattr(module, attribute, None)
    if function is None:
        raise JdrInputError(f"method '{spec}': '{target}' has no attribute '{attribute}'")
    if isinstance(function, Method):
        return function
    if target.endswith(".py"):  # one method whatever path spells the file: FILE_STEM:FUNCTION unless declared
        return _plugin_method(f"{path.stem}:{attribute}", function, spec,
                              location=f"{path.resolve()}:{attribute}")
    return _plugin_method(spec, function, spec)


def is_real_number(value) -> bool:
    """A finite-or-not real number option value: int or float (numpy's too), not a bool or a string."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def _describe(exc: BaseException) -> str:
    if isinstance(exc, SystemExit):
        return f"it called sys.exit({exc.code!r})"
    return f"{type(exc).__name__}: {exc}"


def methods(*, include_unavailable: bool = False) -> list[str]:
    """Names of the registered methods (built in and ``jdr.methods`` entry points), sorted;
    methods whose optional package is missing only with ``include_unavailable``."""
    _load_entry_points()
    return sorted(n for n, m in _REGISTRY.items() if (include_unavailable or not m.unavailable)
                  and not (m.plugin and ":" in n))  # not the specs loaded so far (file.py:function)


def get_method(name: str, *, usable: bool = True) -> Method:
    """The :class:`Method` called ``name``: a registered name, an entry point of the
    ``jdr.methods`` group, or a ``module:function`` / ``file.py:function`` spec.

    A method whose optional package is missing is refused with the reason, unless
    ``usable=False`` (to list it or cite it)."""
    if name not in _REGISTRY:
        _load_entry_points()
    if name in _REGISTRY and ":" in name and _edited_since_loaded(_REGISTRY[name]):
        del _REGISTRY[name]  # a plugin file edited since it was loaded (a notebook, a long-lived process)
    if name in _REGISTRY:
        method = _REGISTRY[name]
        if usable and method.unavailable:
            raise JdrInputError(f"method '{method.name}' is unavailable here: {method.unavailable}")
        return method
    if ":" in name:
        method = _load_spec(name)
        _REGISTRY[name] = method
        return method
    raise JdrInputError(f"unknown method '{name}' (known: {', '.join(methods())}; "
                        f"or give module:function or file.py:function)")


def option_value(text: str):
    """A method option's value as given on the command line: JSON where it parses, else the string."""
    import json

    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def split_method_spec(spec: str) -> tuple[str, dict]:
    """``name`` or ``name[key=value,...]`` (values parsed as JSON where they parse, else strings)
    -> ``(name, options)``: how ``jdr bench`` and ``jdr rectify`` name a method with options."""
    spec = spec.strip()
    name, params = spec, {}
    if spec.endswith("]") and "[" in spec:
        name, _, inner = spec[:-1].partition("[")
        for item in filter(None, (s.strip() for s in inner.split(","))):
            key, sep, value = item.partition("=")
            if not sep or not key.strip():
                raise JdrInputError(f"method '{spec}': option '{item}' is not KEY=VALUE")
            params[key.strip()] = option_value(value.strip())
    return name, params


def rectify(bayer: np.ndarray, map_x: np.ndarray, map_y: np.ndarray, method: str = "bilinear",
            pattern: str = "RGGB", *, sigma: float | None = None, noise=None, **params) -> np.ndarray:
    """Demosaick and rectify a Bayer mosaic onto the map's grid.

    Parameters
    ----------
    bayer : ndarray
        ``H x W`` mosaic (float in [0, 1], uint8 or uint16), even size.
    map_x, map_y : ndarray
        Reverse map: for each rectified pixel its location in the mosaic
        (``cv2.remap`` convention; :mod:`jdr.maps`).
    method : str
        A name from :func:`jdr.methods`, or a plugin spec ``module:function`` /
        ``path/file.py:function`` (see the module docstring).
    pattern : {"RGGB", "BGGR", "GRBG", "GBRG"}
        Colour of the top-left 2 x 2 tile.
    sigma : float, optional
        Noise level in 8-bit units, for methods that use it (denoisers, ``joint``);
        methods that do not denoise ignore it. With ``noise`` and no ``sigma``,
        the Gaussian level of the same mean variance
        (:meth:`jdr.noise.PoissonGaussian.equivalent_sigma`).
    noise : PoissonGaussian or str, optional
        Raw sensor noise of the mosaic (:func:`jdr.noise.parse_noise`): methods
        that declare a ``noise`` keyword receive it (the denoisers apply the
        variance-stabilising transform); others get only ``sigma``.
    **params
        The method's own options (see its docstring).

    Returns
    -------
    ndarray
        float32 ``h x w x 3`` image in [0, 1], ``(h, w)`` the map's shape.

    Raises
    ------
    JdrInputError
        Bad input or option (unknown, wrong type, refused by the method).
    MethodOutputError
        The method's result is not a finite ``h x w x 3`` float image near [0, 1]
        (see :func:`check_output`); overshoot within :data:`OUTPUT_RANGE` is clipped.

    Notes
    -----
    The method receives read-only views of ``bayer``, ``map_x`` and ``map_y``.
    """
    entry = get_method(method)
    pattern = check_pattern(pattern)
    bayer = check_bayer(bayer)
    map_x, map_y = check_map(map_x, map_y, bayer.shape)
    if sigma is not None and not (np.isfinite(sigma) and sigma >= 0):
        raise JdrInputError(f"sigma must be a finite number >= 0, got {sigma}")
    entry.validate_options(params, label=method)
    if noise is not None:
        from ..noise import parse_noise

        noise = parse_noise(noise)
        if sigma is None:
            sigma = noise.equivalent_sigma(bayer)
        if entry.accepts_noise:
            params = dict(params, noise=noise)
    # Read-only views: a method that writes into its inputs (say ``map_x -= 1``) fails loudly
    # instead of changing what the caller, and the methods after it, receive.
    out = entry.function(_read_only(bayer), _read_only(map_x), _read_only(map_y), pattern=pattern, sigma=sigma,
                         **params)
    return check_output(out, map_x.shape, method)
