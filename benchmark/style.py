"""One colour and one marker per method, the same in every report and plot.

Built-in methods and the configurations on the committed boards have a fixed place in
:data:`KNOWN` (a new method is appended, never inserted, so no colour moves); any other spec (a
plugin, other options) gets a colour and marker from a digest of its spec, so it too keeps them
from one report to the next. Colours are Paul Tol's "muted" and "bright" schemes plus greys
(colour-blind safe), paired with distinct markers so no two known methods share both.

References: P. Tol, "Colour schemes", SRON technical note SRON/EPS/TN/09-002 (2021).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

__all__ = ["KNOWN", "MethodStyle", "method_style", "legend_outside"]

#: Methods in the order they got their style (append only).
KNOWN = ("bilinear", "hql", "menon2007", "opencv_ea", "nlm", "nlm_bayer", "bm3d", "demosaicnet", "ffdnet",
         "ffdnet_demosaicnet", "joint", "joint[config=guided]", "joint[config=local]", "joint[config=thesis]",
         "joint[config=pnp,prior=ffdnet]", "joint[config=pnp,prior=nlm]", "joint[config=pnp,prior=bm3d]",
         "joint[config=pnp,prior=ffdnet,iterations=1]")

_COLOURS = ("#332288", "#88CCEE", "#44AA99", "#117733", "#999933", "#DDCC77", "#CC6677", "#882255", "#AA4499",
            "#4477AA", "#EE6677", "#228833", "#CCBB44", "#66CCEE", "#AA3377", "#BBBBBB", "#555555", "#000000")
_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*", "<", ">", "h", "p", "d", "8", "H", "o", "s", "^")


@dataclass(frozen=True)
class MethodStyle:
    """How a method is drawn: ``colour``, ``marker``, and a heavier line for the joint solver."""

    colour: str
    marker: str
    linewidth: float

    def line(self) -> dict:
        """Keyword arguments for ``Axes.plot``."""
        return {"color": self.colour, "marker": self.marker, "linewidth": self.linewidth}


def method_style(spec: str) -> MethodStyle:
    """The style of a method spec (a name, ``name[options]`` or a plugin)."""
    width = 2.4 if str(spec).startswith("joint") else 1.4
    if spec in KNOWN:
        i = KNOWN.index(spec)
        return MethodStyle(_COLOURS[i], _MARKERS[i], width)
    digest = int.from_bytes(hashlib.sha256(str(spec).encode()).digest()[:4], "big")
    return MethodStyle(_COLOURS[digest % len(_COLOURS)], ("1", "2", "3", "4", "+", "x")[digest // 97 % 6], width)


def legend_outside(ax, **kwargs) -> None:
    """A legend to the right of the axes, off the data."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, frameon=False,
              fontsize=kwargs.pop("fontsize", 8), **kwargs)
