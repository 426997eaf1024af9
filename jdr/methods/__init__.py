"""Demosaick/rectify methods, all reached through :func:`jdr.rectify`.

One module per paper (``lan2020``, ``venkatakrishnan2013``, ``zhang2018``, ...); the
registry (:mod:`._registry`), plugins (:mod:`._plugins`), option specs (:mod:`._options`),
the method record and its output contract (:mod:`._method`) and :func:`rectify`
(:mod:`._rectify`) each have a module of their own.
"""

# Importing the paper modules registers their methods (venkatakrishnan2013 imports lan2020 first: pnp
# names joint[config=pnp] its alias).
from . import baselines, buades2005, dabov2007, gharbi2016, lan2020, venkatakrishnan2013, zhang2018  # noqa: F401
from ._method import DEFAULT_TIMEOUT_512, OUTPUT_RANGE, Method, MethodOutputError, check_output, default_timeout
from ._options import split_method_spec
from ._plugins import PLUGIN_GROUP
from ._rectify import rectify
from ._registry import get_method, methods, register_alias, register_method

__all__ = ["Method", "MethodOutputError", "PLUGIN_GROUP", "OUTPUT_RANGE", "DEFAULT_TIMEOUT_512", "check_output",
           "default_timeout", "get_method", "methods", "rectify", "register_method", "register_alias",
           "split_method_spec"]
