"""Demosaick/rectify methods, all reached through :func:`jdr.rectify`."""

from ._registry import (PLUGIN_GROUP, Method, MethodOutputError, default_timeout, get_method, methods, rectify,
                        register_method)
from . import baselines, buades2005, dabov2007, gharbi2016, lan2020, zhang2018  # noqa: F401  (register the methods)

__all__ = ["Method", "MethodOutputError", "PLUGIN_GROUP", "default_timeout", "get_method", "methods", "rectify",
           "register_method"]
