"""The method registry: built-in methods, installed plugins and specs, by name.

:func:`register_method` adds a built-in method, :func:`register_alias` names one
method's option value as another method (``joint[config=pnp]`` is ``pnp``);
:func:`get_method` finds a method by name, loading the ``jdr.methods`` entry
points and ``module:function`` / ``file.py:function`` specs on first use
(:mod:`jdr.methods._plugins`).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Callable

from ..errors import JdrInputError
from . import _plugins
from ._method import Alias, Method

__all__ = ["register_method", "register_alias", "methods", "get_method"]

_REGISTRY: dict[str, Method] = {}
_PLUGINS_LOADED = False


def register_method(name: str, *, description: str, reference: str = "", denoises: bool = False,
                    extra_parameters: tuple[str, ...] = (), check_options: Callable[[dict], None] | None = None,
                    api_only: tuple[str, ...] = (), cite=(), unavailable: str = "",
                    describe: Callable[[dict], dict] | None = None, warm_up: str = ""):
    """Register ``function`` under ``name`` for :func:`jdr.rectify` (a decorator).

    ``extra_parameters`` names the options a ``**params`` argument of ``function`` accepts;
    ``check_options(params)`` refuses bad option values before any work (``jdr bench``
    checks every row's options up front); ``api_only`` names options a command line
    cannot give (lists and arrays); ``cite`` the keys of :data:`jdr.citations.REFERENCES`
    of the works it implements (or a function of its options returning them);
    ``unavailable`` says why it cannot run here (it is then listed, and refused by
    :func:`get_method` with that reason); ``describe(params)`` returns what the options
    resolve to when their names alone do not say it (``jdr bench`` records it in each
    row's ``params``, so that a changed default is not mistaken for the old one); ``warm_up``
    (``"module:function"``) names what compiles or loads the method's kernels, which ``jdr
    bench`` runs in each worker before it times the method's first row.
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
                                 unavailable=unavailable, describe=describe, warm_up=warm_up)
        return function

    return decorate


def register_alias(name: str, *, option: str, value: str, target: str, ignored: tuple[str, ...] = ()) -> None:
    """Make ``name[option=value, ...]`` run the registered method ``target`` with the other options.

    ``ignored`` names options of ``name`` that ``target`` has no use for (dropped). The
    aliased spec keeps its name in result files: its rows stay the rows they were.
    """
    source, goal = _REGISTRY[name], _REGISTRY[target]
    alias = Alias(option, value, goal, tuple(ignored))
    _REGISTRY[name] = replace(source, aliases=tuple(a for a in source.aliases if a.value != value) + (alias,))


#: The modules whose import registers the built-in methods (venkatakrishnan2013 after lan2020: pnp names
#: joint[config=pnp] its alias).
BUILTIN_MODULES = ("baselines", "buades2005", "dabov2007", "gharbi2016", "lan2020", "venkatakrishnan2013", "zhang2018",
                   "jdrnet")
_BUILTINS_LOADED = False


def _load_builtins() -> None:
    """Import the paper modules (once): their ``register_method`` decorators fill the registry."""
    global _BUILTINS_LOADED
    if _BUILTINS_LOADED:
        return
    _BUILTINS_LOADED = True
    import importlib

    for module in BUILTIN_MODULES:
        importlib.import_module(f"jdr.methods.{module}")


def _builtin_names() -> set[str]:
    _load_builtins()
    return {n for n, m in _REGISTRY.items() if not m.plugin}


def _load_entry_points() -> None:
    global _PLUGINS_LOADED
    _load_builtins()
    if _PLUGINS_LOADED:
        return
    _PLUGINS_LOADED = True
    _REGISTRY.update(_plugins.entry_point_methods(set(_REGISTRY), _builtin_names()))


def methods(*, include_unavailable: bool = False) -> list[str]:
    """Names of the registered methods (built in and ``jdr.methods`` entry points), sorted.

    Methods whose optional package is missing are listed only with ``include_unavailable``.
    """
    _load_entry_points()
    return sorted(n for n, m in _REGISTRY.items() if (include_unavailable or not m.unavailable)
                  and not (m.plugin and ":" in n))  # not the specs loaded so far (file.py:function)


def get_method(name: str, *, usable: bool = True) -> Method:
    """The :class:`Method` called ``name``.

    A registered name, an entry point of the ``jdr.methods`` group, or a
    ``module:function`` / ``file.py:function`` spec. A method whose optional package
    is missing is refused with the reason, unless ``usable=False`` (to list it or cite it).
    """
    _load_builtins()
    if name not in _REGISTRY:
        _load_entry_points()
    if name in _REGISTRY and ":" in name and _plugins.edited_since_loaded(_REGISTRY[name]):
        del _REGISTRY[name]  # a plugin file edited since it was loaded (a notebook, a long-lived process)
    if name in _REGISTRY:
        method = _REGISTRY[name]
        if usable and method.unavailable:
            raise JdrInputError(f"method '{method.name}' is unavailable here: {method.unavailable}")
        return method
    if ":" in name:
        method = _plugins.load_spec(name, builtin=_builtin_names())
        _REGISTRY[name] = method
        return method
    raise JdrInputError(f"unknown method '{name}' (known: {', '.join(methods())}; "
                        f"or give module:function or file.py:function)")
