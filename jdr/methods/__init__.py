"""Demosaick/rectify methods, all reached through :func:`jdr.rectify`.

One module per paper (``lan2020``, ``venkatakrishnan2013``, ``zhang2018``, ...); the
registry (:mod:`._registry`), plugins (:mod:`._plugins`), option specs (:mod:`._options`),
the method record and its output contract (:mod:`._method`) and :func:`rectify`
(:mod:`._rectify`) each have a module of their own.
"""

# The paper modules register their methods when first asked for (:func:`get_method`, :func:`methods`,
# :func:`rectify`: ``_registry._load_builtins``), so importing jdr costs none of their libraries.
import sys as _sys
import types as _types

from ._method import DEFAULT_TIMEOUT_512, OUTPUT_RANGE, Method, MethodOutputError, check_output, default_timeout
from ._options import split_method_spec
from ._plugins import PLUGIN_GROUP
from ._rectify import rectify
from ._registry import get_method, methods, register_alias, register_method

__all__ = ["Method", "MethodOutputError", "PLUGIN_GROUP", "OUTPUT_RANGE", "DEFAULT_TIMEOUT_512", "check_output",
           "default_timeout", "get_method", "methods", "rectify", "register_method", "register_alias",
           "split_method_spec"]


class _CallableModule(_types.ModuleType):
    """``jdr.methods()`` lists the method names, as it did when ``jdr.methods`` was the function itself."""

    def __call__(self, *, include_unavailable: bool = False) -> list[str]:
        return methods(include_unavailable=include_unavailable)


_sys.modules[__name__].__class__ = _CallableModule
