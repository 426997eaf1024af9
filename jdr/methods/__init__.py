"""Demosaick/rectify methods, all reached through :func:`jdr.rectify`."""

from ._registry import Method, get_method, methods, rectify, register_method
from . import baselines  # noqa: F401  (registers the baselines)

__all__ = ["Method", "get_method", "methods", "rectify", "register_method"]
