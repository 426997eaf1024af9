r"""The jointness question: the same denoiser on both sides, joint against separate.

For each prior ``D`` (``nlm``, ``bm3d``, ``ffdnet``) the joint problem with ``D`` as its
prior (``joint[config=pnp, prior=D, ...]``, :mod:`jdr.methods.venkatakrishnan2013`)
is set against the separate pipeline with the same ``D`` (Malvar -> D -> remap: the
methods ``nlm``, ``bm3d``, ``ffdnet``), on the images both scored in the given bench
CSVs (a paired comparison: the same mosaic, noise seed and map). Per dataset,
protocol, noise level and prior: the mean PSNR / SSIM / CIEDE2000 and ring PSNRs
of each side, the mean paired difference with its 95 % interval (Student t over
the images), the share of images where joint wins, and the median seconds::

    python -m benchmark.jointness results/jointness_york.csv results/jointness_default_raw.csv \
        --out results/jointness.csv --markdown results/jointness.md

The rows of the bench CSVs come from the commands in ``results/README.md``
(section "The jointness study"). A joint spec is matched to its separate pipeline
by its ``prior`` (and its weights: ``joint[config=pnp, prior=ffdnet, weights=jdr]``, jdr's fine-tune
as the prior, against ``ffdnet[weights=jdr]``, the fine-tune made for the separate pipeline); a CSV
may hold several joint specs per prior (each is a row).
"""

from __future__ import annotations

import argparse
import html
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

from jdr.errors import JdrInputError
from jdr.methods import get_method

from .bench import parse_method_spec
from .leaderboard import load_results, write_text

__all__ = ["PRIORS", "matched_table", "render_markdown", "render_html", "main"]

PRIORS = ("nlm", "bm3d", "ffdnet")
METRICS = ("psnr", "ssim", "ciede2000", "psnr_centre", "psnr_middle", "psnr_periphery")
PAIR_KEY = ["dataset", "dataset_id", "map_kind", "protocol", "noise", "sigma", "scene", "frame", "seed", "pattern"]
GROUP = ["dataset", "map_kind", "protocol", "noise", "sigma"]


def _prior_of(method: str) -> str | None:
    """The prior of a ``pnp[...]`` (or ``joint[config=pnp, ...]``) spec (``ffdnet`` when it names none), else None."""
    try:
        spec = parse_method_spec(method)
    except JdrInputError:  # a plugin that is not importable here, or a method no longer known
        return None
    method, params = get_method(spec.name).routed(spec.params)  # the alias runs pnp
    if method.name != "pnp":
        return None
    prior = params.get("prior", "ffdnet")
    return prior if prior in PRIORS else None


def separate_pipeline(method: str) -> str | None:
    """The separate pipeline a joint spec is matched with: its prior, with the same weights.

    For jdr's fine-tuned pair that is ``ffdnet[weights=jdr]``: the separate side gets the fine-tune made for it.
    """
    prior = _prior_of(method)
    if prior is None:
        return None
    spec = parse_method_spec(method)
    _, params = get_method(spec.name).routed(spec.params)
    return f"{prior}[weights=jdr]" if params.get("weights") == "jdr" else prior


def matched_table(table: pd.DataFrame) -> pd.DataFrame:
    """One row per (dataset, map kind, protocol, noise, sigma, joint spec): joint against its separate pipeline.

    ``table`` is :func:`benchmark.leaderboard.load_results`'s frame. Only ``ok`` rows count;
    images where either side failed are left out of both (``n`` says how many remain).
    """
    ok = table[table["status"] == "ok"].copy()
    ok["noise"] = ok["noise"].fillna("")
    # the raw protocol's sigma is what each method was told, not a group; its noise profile is
    ok.loc[ok["protocol"] == "raw", "sigma"] = np.nan
    ok["sigma"] = ok["sigma"].fillna(-1.0)
    rows = []
    for method in sorted(ok["method"].unique()):
        prior, matched = _prior_of(method), separate_pipeline(method)
        if prior is None:
            continue
        joint = ok[ok["method"] == method]
        separate = ok[ok["method"] == matched]
        pairs = joint.merge(separate, on=PAIR_KEY, suffixes=("_joint", "_separate"))
        for group, part in pairs.groupby(GROUP, dropna=False):
            row = dict(zip(GROUP, group))
            row.update(prior=prior, joint=method, separate=matched, n=len(part))
            for metric in METRICS:
                a, b = part[f"{metric}_joint"].astype(float), part[f"{metric}_separate"].astype(float)
                row[f"{metric}_joint"] = a.mean()
                row[f"{metric}_separate"] = b.mean()
                row[f"{metric}_gain"] = (a - b).mean()
            gain = (part["psnr_joint"] - part["psnr_separate"]).astype(float)
            half = stats.t.ppf(0.975, len(gain) - 1) * gain.std(ddof=1) / np.sqrt(len(gain)) if len(gain) > 1 else np.nan
            row.update(psnr_gain_low=gain.mean() - half, psnr_gain_high=gain.mean() + half,
                       joint_wins=float((gain > 0).mean()),
                       seconds_joint=part["seconds_joint"].median(), seconds_separate=part["seconds_separate"].median())
            row["time_ratio"] = row["seconds_joint"] / row["seconds_separate"]
            rows.append(row)
    if not rows:
        raise JdrInputError("jointness: no joint[config=pnp, prior=...] rows with their separate pipeline's rows "
                            "on the same images in these CSVs")
    out = pd.DataFrame(rows)
    out["sigma"] = out["sigma"].where(out["sigma"] >= 0)
    return out.sort_values(["dataset", "protocol", "prior", "joint", "noise", "sigma"]).reset_index(drop=True)


def _level(row) -> str:
    return row["noise"] if row["protocol"] == "raw" else f"sigma {row['sigma']:g}"


HEADER = ("prior", "joint spec", "level", "n", "joint PSNR / SSIM", "separate PSNR / SSIM", "PSNR gain [95 %]",
          "SSIM gain", "CIEDE gain", "ring gains", "joint wins", "s joint / separate")
INTRO = ("Gain = joint minus separate, paired over the same images (95 % interval of the mean PSNR gain); "
         "ring gains: centre / middle / periphery PSNR; s: median seconds per image.")


def _cells(r) -> tuple[str, ...]:
    return (r["prior"], r["joint"], _level(r), str(r["n"]), f"{r['psnr_joint']:.2f} / {r['ssim_joint']:.3f}",
            f"{r['psnr_separate']:.2f} / {r['ssim_separate']:.3f}",
            f"{r['psnr_gain']:+.2f} [{r['psnr_gain_low']:+.2f}, {r['psnr_gain_high']:+.2f}]", f"{r['ssim_gain']:+.4f}",
            f"{r['ciede2000_gain']:+.2f}",
            f"{r['psnr_centre_gain']:+.2f} / {r['psnr_middle_gain']:+.2f} / {r['psnr_periphery_gain']:+.2f}",
            f"{r['joint_wins']:.0%}", f"{r['seconds_joint']:.2f} / {r['seconds_separate']:.2f} ({r['time_ratio']:.1f}x)")


def _sections(matched: pd.DataFrame):
    for (dataset, protocol, map_kind), part in matched.groupby(["dataset", "protocol", "map_kind"], sort=False):
        yield f"{dataset} ({protocol}, map {map_kind})", [_cells(r) for _, r in part.iterrows()]


def render_markdown(matched: pd.DataFrame, *, level: int = 1) -> str:
    """The matched table as Markdown, one section per dataset and protocol (headings from ``level``)."""
    lines = ["#" * level + " Joint vs separate, the same prior on both sides", "", INTRO, ""]
    for title, rows in _sections(matched):
        lines += ["#" * (level + 1) + f" {title}", "", "| " + " | ".join(HEADER) + " |",
                  "|" + "---|" * len(HEADER)]
        lines += ["| " + " | ".join(f"`{c}`" if i == 1 else c for i, c in enumerate(row)) + " |" for row in rows]
        lines.append("")
    return "\n".join(lines)


def render_html(matched: pd.DataFrame) -> str:
    """The matched table as an HTML fragment (a heading and one table per dataset and protocol)."""
    parts = ["<h2>Joint vs separate, the same prior on both sides</h2>", f"<p>{html.escape(INTRO)}</p>"]
    for title, rows in _sections(matched):
        parts.append(f"<h3>{html.escape(title)}</h3>")
        parts.append(pd.DataFrame(rows, columns=list(HEADER)).to_html(index=False, escape=True, border=0))
    return "\n".join(parts)


def main(argv=None) -> int:
    """The command line: parse ``argv`` and run; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("csvs", nargs="+", help="bench CSVs holding joint[config=pnp,...] rows and their separate "
                        "pipelines' rows")
    parser.add_argument("--out", required=True, help="the matched table (.csv)")
    parser.add_argument("--markdown", help="the same as Markdown (.md)")
    args = parser.parse_args(argv)
    try:
        if Path(args.out).suffix != ".csv":
            raise JdrInputError(f"{args.out}: the matched table is a .csv file")
        if args.markdown and Path(args.markdown).suffix != ".md":
            raise JdrInputError(f"{args.markdown}: --markdown writes a .md file")
        matched = matched_table(load_results(args.csvs))
    except JdrInputError as error:
        print(f"jointness: {error}", file=sys.stderr)
        return 2
    from benchmark.studies._study import write_rows

    write_rows(args.out, matched, float_format="%.4f")
    if args.markdown:
        write_text(args.markdown, render_markdown(matched) + "\n")
    print(render_markdown(matched))
    return 0


if __name__ == "__main__":
    sys.exit(main())
