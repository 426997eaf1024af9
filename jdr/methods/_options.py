"""Method options as text and their types: ``name[key=value, ...]`` specs.

How ``jdr bench --methods`` and ``jdr rectify --method`` name a method with options,
and the type rules a value given as text must meet (:meth:`jdr.methods.Method.validate_options`).
"""

from __future__ import annotations

import json

import numpy as np

from ..errors import JdrInputError

__all__ = ["split_method_spec", "option_value", "is_real_number", "same_kind", "kind_name", "check_run_options"]


def option_value(text: str):
    """A method option's value as given on the command line: JSON where it parses, else the string."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def split_method_spec(spec: str) -> tuple[str, dict]:
    """Split ``name`` or ``name[key=value,...]`` into ``(name, options)``.

    Values are parsed as JSON where they parse, else kept as strings: how ``jdr bench`` and
    ``jdr rectify`` name a method with options.
    """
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


def is_real_number(value) -> bool:
    """Whether an option value is a real number: int or float (numpy's too), not a bool or a string."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def same_kind(default, value) -> bool:
    """Whether a value given as text has the type of the option's ``default``."""
    if isinstance(default, bool):
        return isinstance(value, (bool, np.bool_))
    if isinstance(default, (int, np.integer)):
        return isinstance(value, (int, np.integer)) and not isinstance(value, bool)
    if isinstance(default, (float, np.floating)):
        return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    if isinstance(default, str):
        return isinstance(value, str)
    return True  # None and other defaults: the method checks


def kind_name(default) -> str:
    """The type of ``default`` in words, for an error message."""
    if isinstance(default, bool):
        return "true or false"
    if isinstance(default, (int, np.integer)):
        return "an integer"
    if isinstance(default, (float, np.floating)):
        return "a number"
    return "text" if isinstance(default, str) else type(default).__name__


def check_run_options(params: dict, label: str, *, run_options: tuple[str, ...]) -> dict:
    """Check the options that steer a run rather than define the method; returns the other options.

    ``vst`` must be a bool, ``trace`` a list to fill (or None), ``reference`` an
    ``h x w x 3`` array (or None); the others named in ``run_options`` are dropped unchecked
    (the solver checks them: ``backend``, ``device``).
    """
    params = dict(params)
    found = {name: params.pop(name) for name in run_options if name in params}
    if not isinstance(found.get("vst", True), (bool, np.bool_)):
        raise JdrInputError(f"{label}: vst must be true or false")
    trace, reference = found.get("trace"), found.get("reference")
    if trace is not None and not isinstance(trace, list):
        raise JdrInputError(f"{label}: trace must be a list to fill (or None), got {type(trace).__name__}")
    if reference is not None and not (isinstance(reference, np.ndarray) and reference.ndim == 3):
        raise JdrInputError(f"{label}: reference must be an h x w x 3 image array (or None), got "
                            f"{type(reference).__name__}")
    return params
