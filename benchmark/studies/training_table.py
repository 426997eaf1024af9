r"""The trained models against the published weights, on data nobody here made (issue 44): ``results/training.csv``.

Reads bench CSVs already written (the commands are in ``results/README.md``, "Trained on jdr
data") and summarises, per evaluation set, sigma and method, the mean PSNR, SSIM, CIEDE2000 and
ring PSNRs over the ``ok`` rows and the median seconds, each set on its own frames only, and how many
of those rows are stale (:func:`benchmark.leaderboard.stale_reasons`: not what this jdr computes
under the method's name, e.g. made with other weights); the Markdown marks such a method
``(stale)``, as ``jdr leaderboard`` does:

- ``york``: York's untuned frames (1-5, 7-9, 11-21 of each scene; 0006 and 0010 chose every option);
- ``york_tuning``: York's tuning frames 0006 and 0010 (shown, never reported as a result);
- any further ``NAME=CSV`` given (``kodak24_fisheye=results/training_kodak24_fisheye.csv``): all its rows.

Each method is tagged with the weights it runs (``published`` or ``jdr``) and its role
(``separate``: demosaick, denoise, remap; ``joint``: the joint solver with the network as its prior;
``end-to-end``: ``jdrnet``, one network from the mosaic and its map to the rectified image).
Writes ``--out`` (CSV) and the same path with ``.md``: a PSNR table per set, the trained rows
beside the published ones, and the gain of each trained entry over its published counterpart.

Usage::

    python -m benchmark.studies.training_table --out results/training.csv \
        --york results/training_york.csv,results/jointness_york.csv,results/training_pnp_york.csv \
        --counterparts results/york.csv
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

UNTUNED = tuple(range(1, 6)) + (7, 8, 9) + tuple(range(11, 22))
TUNING = (6, 10)
#: The trained entries and the published entries each is measured against (jdrnet: its target, ``ffdnet`` at
#: sigma 5-20, and its goal, ``ffdnet_demosaicnet`` everywhere).
COUNTERPARTS = (
    ("ffdnet[weights=jdr]", "ffdnet"),
    ("joint[config=pnp,prior=ffdnet,weights=jdr]", "joint[config=pnp,prior=ffdnet]"),
    ("joint[config=pnp,prior=ffdnet,weights=jdr,formulation=direct,noise_level=map]",
     "joint[config=pnp,prior=ffdnet]"),
    ("jdrnet", "ffdnet"),
    ("jdrnet", "ffdnet_demosaicnet"),
)
_METRICS = ("psnr", "ssim", "ciede2000", "psnr_centre", "psnr_middle", "psnr_periphery")


def _tags(method: str) -> dict:
    jdrnet = method.startswith("jdrnet")
    return dict(weights="jdr" if "weights=jdr" in method or jdrnet else "published",
                role="end-to-end" if jdrnet else "joint" if method.startswith(("joint[config=pnp", "pnp"))
                else "separate")


def summarise(table: pd.DataFrame, name: str) -> pd.DataFrame:
    """One row per (sigma, method): the means of :data:`_METRICS`, the median seconds, the rows and the stale rows."""
    ok = table[table["status"] == "ok"].copy()
    stale = ok["stale"] if "stale" in ok else pd.Series("", index=ok.index)
    ok["stale"] = stale.fillna("").astype(str).ne("").astype(int)
    if "noise" in ok and ok["noise"].fillna("").astype(str).ne("").all() and len(ok):
        ok["sigma"] = ok["noise"]  # the raw protocol: a noise profile a column (each image its own sigma)
    summary = (ok.groupby(["sigma", "method"], sort=True)
               .agg(n=("psnr", "size"), stale=("stale", "sum"), seconds=("seconds", "median"),
                    **{m: (m, "mean") for m in _METRICS})
               .reset_index())
    summary.insert(0, "set", name)
    tags = pd.DataFrame([_tags(m) for m in summary["method"]], index=summary.index)
    return pd.concat([summary.iloc[:, :3], tags, summary.iloc[:, 3:]], axis=1)


def _frames(table: pd.DataFrame, frames) -> pd.DataFrame:
    return table[pd.to_numeric(table["frame"], errors="coerce").isin(frames)]


def markdown(summary: pd.DataFrame) -> str:
    """Per set, mean PSNR by method and sigma, and each trained entry's gain over its counterpart."""
    from benchmark.leaderboard import STALE_MARK

    parts = []
    for name, part in summary.groupby("set", sort=False):
        pivot = part.pivot_table(index="method", columns="sigma", values="psnr")
        stale = set(part.loc[part["stale"] > 0, "method"])
        n = int(part["n"].max())
        parts.append(f"### {name} (mean PSNR dB, {n} images a point at most)\n")
        sigmas = list(pivot.columns)
        parts.append("| method | weights | " + " | ".join(f"sigma {s:g}" if isinstance(s, float) else str(s)
                                                           for s in sigmas) + " |")
        parts.append("|---|---|" + "---|" * len(sigmas))
        for method, row in pivot.iterrows():
            cells = " | ".join("" if pd.isna(v) else f"{v:.2f}" for v in row)
            mark = STALE_MARK if method in stale else ""
            parts.append(f"| `{method}`{mark} | {_tags(method)['weights']} | {cells} |")
        for trained, published in COUNTERPARTS:
            if trained in pivot.index and published in pivot.index:
                gain = pivot.loc[trained] - pivot.loc[published]
                cells = " | ".join("" if pd.isna(v) else f"{v:+.2f}" for v in gain)
                parts.append(f"| gain of `{trained}` over `{published}` | | {cells} |")
        if stale:
            parts.append(f"\nStale rows, marked{STALE_MARK}: {int(part['stale'].sum())}, of "
                         f"{', '.join(f'`{m}`' for m in sorted(stale))}: not what this jdr computes under those "
                         "names (jdr bench --redo-changed recomputes them).")
        parts.append("")
    return "\n".join(parts) + "\n"


def main(argv=None) -> int:
    """Read the CSVs, write the summary CSV and its Markdown."""
    from benchmark.leaderboard import load_results
    from benchmark.studies._study import write_rows
    from jdr.files import atomic_path

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--york", required=True, help="comma-separated bench CSVs of York")
    parser.add_argument("--counterparts", help="comma-separated bench CSVs of York whose rows of the trained "
                        "entries' published counterparts join the table (results/york.csv: ffdnet_demosaicnet)")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=CSV",
                        help="another evaluation set: its name and comma-separated bench CSVs (repeatable)")
    parser.add_argument("--out", default="results/training.csv")
    args = parser.parse_args(argv)
    york = load_results(args.york.split(","))
    if args.counterparts:
        board = load_results(args.counterparts.split(","))
        wanted = {published for _, published in COUNTERPARTS} - set(york["method"])
        york = pd.concat([york, board[board["method"].isin(wanted)]], ignore_index=True)
    parts = [summarise(_frames(york, UNTUNED), "york"), summarise(_frames(york, TUNING), "york_tuning")]
    for item in args.set:
        name, _, paths = item.partition("=")
        parts.append(summarise(load_results(paths.split(",")), name))
    summary = pd.concat(parts, ignore_index=True)
    write_rows(args.out, summary, float_format="%.4f")
    with atomic_path(Path(args.out).with_suffix(".md")) as tmp:
        tmp.write_text(markdown(summary))
    print(f"wrote {args.out} and {Path(args.out).with_suffix('.md')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
