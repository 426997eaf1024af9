"""Methods from outside jdr: entry points, ``module:function`` and ``file.py:function`` specs.

Three ways a method reaches :func:`jdr.rectify` (and ``jdr bench``):

- built in, registered with :func:`jdr.register_method`;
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
import re
import sys
import warnings
from importlib.metadata import entry_points
from pathlib import Path
from typing import Callable

from ..errors import JdrInputError
from ..files import sha256_file
from ._method import Method, declares_noise

__all__ = ["PLUGIN_GROUP", "entry_point_methods", "load_spec", "edited_since_loaded"]

#: Entry-point group through which installed packages add methods.
PLUGIN_GROUP = "jdr.methods"

#: resolved path -> (mtime_ns, size, digest) of the plugin files digested so far
_DIGESTED: dict[str, tuple[int, int, str]] = {}


def _file_digest(path) -> str:
    """The first 16 hex digits of a file's SHA-256 ("" if it cannot be read).

    Records the file's size and modification time for :func:`edited_since_loaded`.
    """
    try:
        stat = os.stat(path)
        digest = sha256_file(path)[:16]
    except OSError:
        return ""
    _DIGESTED[str(Path(path).resolve())] = (stat.st_mtime_ns, stat.st_size, digest)
    return digest


def _source_digest(function: Callable) -> str:
    """The digest (:func:`_file_digest`) of the file that defines ``function`` ("" if none).

    A plugin file's module records the digest of the bytes it was imported from.
    """
    module = sys.modules.get(getattr(inspect.unwrap(function), "__module__", None) or "")
    if getattr(module, "__jdr_source_sha256__", None):
        return module.__jdr_source_sha256__
    try:
        path = inspect.getsourcefile(inspect.unwrap(function))
    except TypeError:  # a builtin or C function
        path = None
    return _file_digest(path) if path and Path(path).is_file() else ""


def edited_since_loaded(method: Method) -> bool:
    """Whether a file plugin's source changed since it was loaded.

    Hashed again only when its size or modification time moved: this runs on every call of the method.
    """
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


def _display_name(function: Callable, default: str, origin: str, builtin: set[str]) -> str:
    """The name a plugin declares for itself (its function's ``name`` attribute), else ``default``."""
    declared = getattr(function, "name", None)
    if declared is None:
        return default
    if (not isinstance(declared, str) or not declared.strip() or any(c in declared for c in "[],")
            or declared != declared.strip()):
        raise JdrInputError(f"{origin}: the declared name {declared!r} is not a name (text without "
                            "brackets, commas or surrounding spaces)")
    if declared in builtin:
        raise JdrInputError(f"{origin}: the declared name '{declared}' is a built-in method's")
    return declared


def _plugin_method(name: str, function: Callable, origin: str, *, builtin: set[str], location: str | None = None,
                   declared: bool = True) -> Method:
    """Wrap a plugin ``f(bayer, map_x, map_y, pattern, sigma, **options)`` as a :class:`Method`.

    Its name is the one the function declares (``f.name``), else ``name``; ``location`` is where
    it loads from (default ``origin``), recorded with its source file's digest. An entry point's
    name is its own (``declared=False``).
    """
    if not callable(function):
        raise JdrInputError(f"{origin}: '{name}' is not a function")
    display = _display_name(function, name, origin, builtin) if declared else name
    options = tuple(p.name for p in inspect.signature(function).parameters.values()
                    if p.kind == p.KEYWORD_ONLY and p.name != "noise")
    takes_noise = declares_noise(function)

    def call(bayer, map_x, map_y, *, pattern, sigma=None, noise=None, **params):
        if takes_noise:
            params["noise"] = noise
        return function(bayer, map_x, map_y, pattern, sigma, **params)

    call.__wrapped__ = function
    doc = (inspect.getdoc(function) or "").strip().splitlines()
    entries = _bibtex_entries(getattr(function, "cite", ()), display, origin)
    return Method(display, call, doc[0] if doc else f"plugin {origin}", reference=origin, extra_parameters=options,
                  bibtex=entries, plugin=location or origin, source_sha256=_source_digest(function))


_BIBTEX_ENTRY = re.compile(r"^\s*@[A-Za-z]+\s*\{\s*[^,\s]+\s*,", re.S)


def _bibtex_entries(cite, name: str, origin: str) -> tuple[str, ...]:
    """A plugin's declared references (its function's ``cite``) as BibTeX entries.

    ``cite`` is text or a list of texts; an entry that is no BibTeX (``@type{key, ...}``)
    is kept as the ``note`` of a ``@misc`` entry, so ``jdr cite`` writes valid BibTeX.
    """
    texts = (cite,) if isinstance(cite, str) else cite
    if not isinstance(texts, (list, tuple)) or not all(isinstance(e, str) for e in texts):
        raise JdrInputError(f"{origin}: the declared cite {cite!r} is not text (a BibTeX entry, or a list of them)")
    key = "".join(c if c.isalnum() else "_" for c in name).strip("_") or "plugin"
    entries = []
    for k, text in enumerate(e for e in texts if e.strip()):
        if _BIBTEX_ENTRY.match(text):
            entries.append(text)
        else:
            note = " ".join(text.split()).replace("{", "(").replace("}", ")")
            entries.append(f"@misc{{{key}_{k + 1},\n  note = {{{note}}}\n}}")
    return tuple(entries)


def entry_point_methods(taken: set[str], builtin: set[str]) -> dict[str, Method]:
    """The methods of the installed ``jdr.methods`` entry points whose names are not ``taken``.

    A plugin that fails to load or is refused is skipped with a warning: a broken plugin
    must not break the library.
    """
    found = {}
    for ep in entry_points(group=PLUGIN_GROUP):
        if ep.name in taken:
            continue  # built-in names win; a plugin cannot shadow them
        try:
            function = ep.load()
        except Exception as exc:
            warnings.warn(f"jdr: plugin '{ep.name}' ({ep.value}) failed to load: {exc}", stacklevel=3)
            continue
        if isinstance(function, Method):
            found[ep.name] = function
            continue
        try:
            found[ep.name] = _plugin_method(ep.name, function, f"entry point {ep.value}", builtin=builtin,
                                            location=ep.value, declared=False)
        except JdrInputError as exc:
            warnings.warn(f"jdr: plugin '{ep.name}' ({ep.value}) refused: {exc}", stacklevel=3)
    return found


def _import_file(path: Path, spec: str):
    """The module of a plugin file, imported again when its bytes changed since the last import."""
    if not path.is_file():
        raise JdrInputError(f"{path}: no such plugin file (method '{spec}')")
    module_name = "jdr_plugin_" + "".join(c if c.isalnum() else "_" for c in str(path.resolve()))
    module = sys.modules.get(module_name)
    digest = _file_digest(path)
    if module is not None and getattr(module, "__jdr_source_sha256__", None) == digest:
        return module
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
    return module


def _import_module(target: str, spec: str):
    try:
        return importlib.import_module(target)
    except KeyboardInterrupt:
        raise
    except BaseException as exc:
        raise JdrInputError(f"method '{spec}': cannot import module '{target}': {_describe(exc)}") from None


def load_spec(spec: str, *, builtin: set[str]) -> Method:
    """The method of a ``module:function`` or ``path/file.py:function`` spec.

    ``builtin`` holds the built-in names, which a plugin may not declare for itself.
    """
    target, _, attribute = spec.rpartition(":")
    if not target or not attribute.isidentifier():
        raise JdrInputError(f"method spec '{spec}' is not NAME, module:function or file.py:function")
    is_file = target.endswith(".py")
    module = _import_file(Path(target), spec) if is_file else _import_module(target, spec)
    function = getattr(module, attribute, None)
    if function is None:
        raise JdrInputError(f"method '{spec}': '{target}' has no attribute '{attribute}'")
    if isinstance(function, Method):
        return function
    if is_file:  # one method whatever path spells the file: FILE_STEM:FUNCTION unless declared
        path = Path(target)
        return _plugin_method(f"{path.stem}:{attribute}", function, spec, builtin=builtin,
                              location=f"{path.resolve()}:{attribute}")
    return _plugin_method(spec, function, spec, builtin=builtin)


def _describe(exc: BaseException) -> str:
    if isinstance(exc, SystemExit):
        return f"it called sys.exit({exc.code!r})"
    return f"{type(exc).__name__}: {exc}"
