"""A registered method, and the contract its output keeps.

:class:`Method` is what :func:`jdr.get_method` returns: the function and what the
harness needs to know of it (its options and their checks, citations, what its
options resolve to). :func:`check_output` is the boundary check of every
method's result, built in or plugin.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..errors import JdrInputError
from ._options import kind_name, same_kind

__all__ = ["Method", "Alias", "MethodOutputError", "check_output", "OUTPUT_RANGE", "DEFAULT_TIMEOUT_512",
           "default_timeout"]

#: The arguments every method receives; not options.
_SIGNATURE_ARGUMENTS = {"bayer", "map_x", "map_y", "pattern", "sigma", "noise"}


@dataclass(frozen=True)
class Alias:
    """``name[option=value, ...]`` names another method: ``target[...]`` without ``option``.

    ``ignored`` lists options the aliased method accepts and the target has no use for; they
    are dropped on the way (so that old specs keep working).
    """

    option: str
    value: str
    target: "Method"
    ignored: tuple[str, ...] = ()

    def matches(self, params: dict) -> bool:
        """Whether ``params`` select this alias."""
        return params.get(self.option) == self.value

    def route(self, params: dict) -> dict:
        """The target's options for the aliased method's ``params``."""
        return {k: v for k, v in params.items() if k != self.option and k not in self.ignored}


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
    #: ``"module:function"`` that compiles or loads the method's kernels (``jdr bench`` runs it in each
    #: worker before timing the method), or "".
    warm_up: str = ""
    #: Option values that name another method (:class:`Alias`): ``joint[config=pnp]`` is ``pnp``.
    aliases: tuple[Alias, ...] = ()

    def routed(self, params: dict | None) -> tuple["Method", dict]:
        """The method that runs ``params`` and its options: the target of a matching alias, else this one."""
        params = dict(params or {})
        for alias in self.aliases:
            if alias.matches(params):
                return alias.target, alias.route(params)
        return self, params

    def warm(self) -> None:
        """Run :attr:`warm_up` (nothing where there is none)."""
        if self.warm_up:
            import importlib

            module, _, function = self.warm_up.partition(":")
            getattr(importlib.import_module(module), function)()

    def citations(self, params: dict | None = None) -> tuple[str, ...]:
        """The reference keys of this method run with ``params``."""
        method, params = self.routed(params)
        keys = method.cite(params) if callable(method.cite) else method.cite
        return tuple(dict.fromkeys(keys))

    def resolved(self, params: dict) -> dict:
        """What ``params`` resolve to beyond their values (:attr:`describe`), ``{}`` when they say it all."""
        method, params = self.routed(params)
        return method.describe(params) if method.describe is not None else {}

    def parameters(self) -> list[str]:
        """The method's own keyword parameters.

        The keyword-only ones of its function, then the ``extra_parameters`` that a
        ``**params`` catch-all accepts.
        """
        named = [p.name for p in inspect.signature(self.function).parameters.values()
                 if p.kind == p.KEYWORD_ONLY and p.name not in _SIGNATURE_ARGUMENTS]
        return named + [name for name in self.extra_parameters if name not in named]

    @property
    def accepts_noise(self) -> bool:
        """Whether the method takes the raw noise description (a keyword-only ``noise``)."""
        return declares_noise(inspect.unwrap(self.function))  # a plugin's own function

    def validate_options(self, params: dict, *, command_line: bool = False, label: str | None = None) -> None:
        """Refuse unknown options, values of the wrong type and values the method rejects.

        With ``command_line`` (values parsed from text: ``--param``, ``name[k=v]``),
        a value must have the type of the option's default (a number for a float
        default, an integer for an int default, ``true``/``false`` for a bool, text
        for a string) and options in ``api_only`` are refused; from Python any
        object may be passed (``config=JointConfig(...)``). The method's
        ``check_options`` then checks the values either way. Options that select an
        alias are checked by its target.
        """
        method, routed = self.routed(params)
        if method is not self:
            method.validate_options(routed, command_line=command_line, label=label or self.name)
            return
        label = label or self.name
        unknown = set(params) - set(self.parameters())
        if unknown:
            raise JdrInputError(f"method '{label}' has no option {', '.join(sorted(unknown))} "
                                f"(it takes: {', '.join(self.parameters()) or 'none'})")
        if command_line:
            api = sorted(set(params) & set(self.api_only))
            if api:
                raise JdrInputError(f"method '{label}': option {', '.join(api)} is for the Python API only")
            defaults = self.defaults()
            for key, value in params.items():
                if key in defaults and not same_kind(defaults[key], value):
                    raise JdrInputError(f"method '{label}': option {key}={value!r} should be "
                                        f"{kind_name(defaults[key])} like its default {defaults[key]!r}")
        if self.check_options is not None:
            self.check_options(dict(params))

    def defaults(self) -> dict:
        """The default values of the function's keyword-only options."""
        return {p.name: p.default for p in inspect.signature(self.function).parameters.values()
                if p.kind == p.KEYWORD_ONLY and p.default is not inspect.Parameter.empty}


def declares_noise(function: Callable) -> bool:
    """Whether ``function`` has a keyword-only ``noise`` parameter."""
    return any(p.name == "noise" and p.kind == p.KEYWORD_ONLY for p in inspect.signature(function).parameters.values())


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
    """A method's result is not an ``h x w x 3`` image in [0, 1] on the map's grid.

    A wrong shape or type, NaN or infinity, or values far outside [0, 1].
    """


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
