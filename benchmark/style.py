"""One colour and one marker per method, the same in every report and plot.

Built-in methods and the configurations on the committed boards have a fixed style (:data:`KNOWN`);
any other spec (a plugin, other options) gets a colour and marker from a digest of its spec, drawn
dash-dotted, so it too keeps them from one report to the next. Colours are from Paul Tol's
colour-blind-safe schemes, and no two known methods share colour, marker and line style.

References: P. Tol, "Colour schemes", SRON technical note SRON/EPS/TN/09-002 (2021).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

__all__ = ["KNOWN", "MethodStyle", "method_style", "legend_outside"]

#: Each known method's colour, marker and line style. Greys for the thesis's baselines, warm colours for
#: the joint solver's configurations, and a plug-in-prior configuration drawn dashed in its prior's
#: own colour, so a matched pair (``nlm`` and ``joint[config=pnp,prior=nlm]``) reads as one.
_STYLES = {
    "bilinear": ("#BBBBBB", "o", "-"), "hql": ("#555555", "s", "-"), "menon2007": ("#DDCC77", "^", "-"),
    "opencv_ea": ("#999933", "D", "-"), "nlm": ("#44AA99", "v", "-"), "nlm_bayer": ("#117733", "P", "-"),
    "bm3d": ("#332288", "X", "-"), "demosaicnet": ("#88CCEE", "*", "-"), "ffdnet": ("#4477AA", "<", "-"),
    "ffdnet_demosaicnet": ("#000000", ">", "-"), "joint": ("#EE6677", "h", "-"),
    "joint[config=guided]": ("#AA3377", "p", "-"), "joint[config=local]": ("#EE7733", "d", "-"),
    "joint[config=thesis]": ("#882255", "8", "-"), "joint[config=pnp,prior=ffdnet]": ("#4477AA", "H", "--"),
    "joint[config=pnp,prior=nlm]": ("#44AA99", "H", "--"), "joint[config=pnp,prior=bm3d]": ("#332288", "H", "--"),
    "joint[config=pnp,prior=ffdnet,iterations=1]": ("#4477AA", "H", ":"),
}
#: The methods with a fixed style.
KNOWN = tuple(_STYLES)
_HASHED_COLOURS = ("#332288", "#88CCEE", "#44AA99", "#117733", "#999933", "#DDCC77", "#CC6677", "#882255",
                   "#AA4499", "#EE7733", "#0077BB", "#009988")


@dataclass(frozen=True)
class MethodStyle:
    """How a method is drawn: ``colour``, ``marker``, line style, and a heavier line for the joint solver."""

    colour: str
    marker: str
    linewidth: float
    linestyle: str = "-"

    def line(self) -> dict:
        """Keyword arguments for ``Axes.plot``."""
        return {"color": self.colour, "marker": self.marker, "linewidth": self.linewidth, "linestyle": self.linestyle}


def method_style(spec: str) -> MethodStyle:
    """The style of a method spec (a name, ``name[options]`` or a plugin)."""
    width = 2.4 if str(spec).startswith("joint") else 1.4
    if spec in _STYLES:
        colour, marker, linestyle = _STYLES[spec]
        return MethodStyle(colour, marker, width, linestyle)
    digest = int.from_bytes(hashlib.sha256(str(spec).encode()).digest()[:4], "big")
    return MethodStyle(_HASHED_COLOURS[digest % len(_HASHED_COLOURS)], ("1", "2", "3", "4", "+", "x")[digest // 97 % 6],
                       width, "-.")


def legend_outside(ax) -> None:
    """A legend to the right of the axes, off the data."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, frameon=False, fontsize=8)
