"""``jdr report``: the figures of the thesis's Chapter 5 from bench CSVs, and a page.

Writes to ``OUT``:

- ``quality_vs_sigma_<dataset>.png``: mean PSNR and SSIM against sigma, one line per method;
- ``quality_vs_runtime_<dataset>.png``: mean PSNR against the median runtime at one sigma;
- ``joint_iterations.png``: PSNR and SSIM after each iteration of ``joint`` (the
  thesis's Figure 5.1), for its default and thesis configurations;
- ``panel_<scene>.png``: ground-truth fisheye, ground-truth pinhole and every
  method's result for one frame, with a zoomed crop below each (the thesis's
  Figure 5.3);
- ``index.html`` and ``index.md``: the leaderboard and all figures on one page.

The last two need the images: pass the dataset (``--data`` / ``--york``). The
results are recomputed with the CSV's seed, pattern and method options, so they
are the images the CSV scored.

Every argument is checked before the first figure; the report is drawn in a
temporary folder beside ``OUT`` and swapped in whole, so a failed run leaves an
existing report as it was, and a new one never mixes in figures of another run.
A folder holding files a report does not write is refused.
"""

from __future__ import annotations

import html
import os
import shutil
import textwrap
from dataclasses import dataclass
from pathlib import Path

import cv2
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

import jdr  # noqa: E402
from jdr.errors import JdrInputError  # noqa: E402
from jdr.files import atomic_path, check_output_dir  # noqa: E402
from jdr.metrics import psnr, ssim  # noqa: E402

from .bench import _open_dataset, noisy_mosaic, rectify_spec  # noqa: E402
from .leaderboard import PAGE_SCRIPT, PAGE_STYLE, leaderboard, load_results, render, write_text  # noqa: E402
from .style import legend_outside, method_style  # noqa: E402

__all__ = ["write_report", "Report"]


@dataclass
class Report:
    """A written report: its folder, its figures, and what it notes about the rows."""

    out: Path
    figures: list[Path]
    notes: list[str]


def _slug(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in str(text))


def _save(fig, path: Path, *, dpi: int = 110, tight: bool = True) -> Path:
    """Write ``fig`` as a PNG (a temporary name, then renamed) and close it.

    ``tight=False`` keeps the figure's own size, so a full-resolution panel stays one pixel per pixel.
    """
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, bbox_inches="tight" if tight else None, format="png")
    plt.close(fig)
    return path


def _method_order(board):
    """Methods ordered by their mean PSNR over all sigmas (best first), for stable colours and legends."""
    return list(board.groupby("method")["psnr"].mean().sort_values(ascending=False).index)


def _colours(methods):
    """Each method's fixed style (:mod:`benchmark.style`): the same in every report."""
    return {m: method_style(m) for m in methods}


def plot_quality_vs_sigma(board, dataset, out: Path, colours) -> Path:
    part = board[board["dataset"] == dataset]
    fig, axes = plt.subplots(1, 2, figsize=(12.5, 4))
    for method in _method_order(part):
        rows = part[part["method"] == method].sort_values("sigma")
        for ax, column in zip(axes, ("psnr", "ssim")):
            ax.plot(rows["sigma"], rows[column], label=method, **colours[method].line())
    for ax, label in zip(axes, ("PSNR (dB)", "SSIM")):
        ax.set_xlabel("noise sigma (8-bit units)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    legend_outside(axes[1])
    n = int(part["n"].max()) if len(part) else 0
    fig.suptitle(f"{dataset}: mean over {n} images per point (map {part['map_kind'].iloc[0]})")
    return _save(fig, out / f"quality_vs_sigma_{_slug(dataset)}.png")


def plot_quality_vs_runtime(board, dataset, sigma, out: Path, colours) -> Path:
    part = board[(board["dataset"] == dataset) & (board["sigma"] == sigma)]
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for _, r in part.iterrows():
        style = colours[r["method"]]
        ax.scatter(r["seconds"], r["psnr"], color=style.colour, marker=style.marker, s=50, label=r["method"])
    ax.set_xscale("log")
    _log_seconds_axis(ax.xaxis, part["seconds"])
    ax.set_xlabel("median seconds per image (this machine)")
    ax.set_ylabel("mean PSNR (dB)")
    ax.grid(alpha=0.3, which="both")
    ax.set_title(f"{dataset}: quality against runtime at sigma = {sigma:g}")
    legend_outside(ax)
    return _save(fig, out / f"quality_vs_runtime_{_slug(dataset)}.png")


def _log_seconds_axis(axis, seconds) -> None:
    """Plain-number labels on a log axis, 1-2-5 within two decades, powers of ten beyond: none overlap.

    Matplotlib's default labels a narrow log range at its minor ticks too (``2 x 10^0``, ``3 x 10^0``...),
    and they run into each other.
    """
    from matplotlib import ticker

    values = np.asarray(seconds, float)
    values = values[np.isfinite(values) & (values > 0)]
    decades = np.log10(values.max() / values.min()) if values.size else 0.0
    axis.set_major_locator(ticker.LogLocator(base=10, subs=(1.0, 2.0, 5.0) if decades <= 2 else (1.0,)))
    axis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_formatter(ticker.NullFormatter())


def plot_joint_iterations(data, frames, sigma, seed, pattern, iterations, out: Path) -> Path:
    """Figure 5.1: quality after each solve of (3.2), mean over ``frames``."""
    configs = {"joint (auto)": {}, "joint[config=thesis]": {"config": "thesis"}}
    curves = {}
    for label, params in configs.items():
        traces = []
        for scene, frame in frames:
            pair = data.load(scene, frame)
            trace = []
            jdr.rectify(noisy_mosaic(pair, sigma, seed, pattern), pair.map.map_x, pair.map.map_y, method="joint",
                        pattern=pattern, sigma=sigma, iterations=iterations, trace=trace, reference=pair.pinhole,
                        **params)
            traces.append([(t["psnr"], t["ssim"]) for t in trace])
        curves[label] = np.mean(np.asarray(traces), axis=0)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    twin = ax.twinx()
    steps = np.arange(1, iterations + 1)
    for (label, curve), style in zip(curves.items(), ("-", "--")):
        ax.plot(steps, curve[:, 0], style, color="tab:blue", marker=".", label=f"PSNR, {label}")
        twin.plot(steps, curve[:, 1], style, color="tab:red", marker=".", label=f"SSIM, {label}")
    ax.set_xlabel("iteration")
    ax.set_ylabel("PSNR (dB)", color="tab:blue")
    twin.set_ylabel("SSIM", color="tab:red")
    ax.grid(alpha=0.3)
    lines = ax.get_legend_handles_labels()[0] + twin.get_legend_handles_labels()[0]
    labels = ax.get_legend_handles_labels()[1] + twin.get_legend_handles_labels()[1]
    ax.legend(lines, labels, fontsize=8, loc="upper left", bbox_to_anchor=(1.12, 1.0), frameon=False)
    ax.set_title(f"joint: quality per iteration, sigma = {sigma:g}, mean of {len(frames)} images (thesis Fig. 5.1)")
    return _save(fig, out / "joint_iterations.png")


def _crop_box(pinhole, mask, side):
    """The ``side`` x ``side`` window inside the mask with the most gradient energy (deterministic)."""
    grey = cv2.cvtColor(pinhole.astype(np.float32), cv2.COLOR_RGB2GRAY)
    energy = np.hypot(cv2.Sobel(grey, cv2.CV_32F, 1, 0), cv2.Sobel(grey, cv2.CV_32F, 0, 1))
    inside = cv2.erode(mask.astype(np.uint8), np.ones((side, side), np.uint8), anchor=(0, 0),
                       borderValue=0).astype(bool)
    score = cv2.boxFilter(energy, -1, (side, side), anchor=(0, 0), normalize=False, borderType=cv2.BORDER_CONSTANT)
    score[~inside] = -1
    y, x = np.unravel_index(np.argmax(score), score.shape)
    return int(y), int(x)


def plot_panel(pair, results, sigma, out: Path, *, columns: int = 4) -> Path:
    """Figure 5.3 at full resolution.

    Ground truths and each method, each image at one pixel per pixel with its zoomed crop below it, ``columns``
    images a row.
    """
    mask = pair.map.mask()
    height, width = pair.pinhole.shape[:2]
    side = max(16, height // 8)
    y, x = _crop_box(pair.pinhole, mask, side)
    items = [("fisheye (truth)", pair.fisheye, None), ("pinhole (truth)", pair.pinhole, None)] + \
        [(name, image, (psnr(pair.pinhole, image, mask), ssim(pair.pinhole, image, mask)))
         for name, image in results.items()]
    columns = min(columns, len(items))
    rows = -(-len(items) // columns)
    dpi, title_in = 100, 0.55
    cell_w, cell_h = max(width, 240) / dpi, 2 * height / dpi + title_in
    head = 0.75  # inches for the (wrapped) title
    fig = plt.figure(figsize=(columns * cell_w, rows * cell_h + head), dpi=dpi)
    for k, (name, image, score) in enumerate(items):
        row, col = divmod(k, columns)
        left = col * cell_w / (columns * cell_w)
        top = 1 - (head + row * cell_h + title_in) / (rows * cell_h + head)
        w, h = (width / dpi) / (columns * cell_w), (height / dpi) / (rows * cell_h + head)
        full = fig.add_axes((left, top - h, w, h))
        full.imshow(np.clip(image, 0, 1), interpolation="nearest")
        full.set_title(name if score is None else f"{name}\n{score[0]:.2f} dB / {score[1]:.3f}", fontsize=10)
        crop = fig.add_axes((left, top - 2 * h, w, h))
        if k > 0:
            full.add_patch(plt.Rectangle((x - 0.5, y - 0.5), side, side, fill=False, edgecolor="yellow", linewidth=1))
            crop.imshow(np.clip(image[y:y + side, x:x + side], 0, 1), interpolation="nearest")
        for ax in (full, crop):
            ax.set_axis_off()
    title = (f"{pair.scene} / {pair.frame}, sigma = {sigma:g}: each image at full resolution, its {side} x {side} px "
             "crop below (the window of most detail in the truth); PSNR / SSIM over the valid mask")
    fig.suptitle(textwrap.fill(title, width=max(40, int(columns * cell_w * 11))), fontsize=11,
                 y=1 - 0.1 / (rows * cell_h + head), va="top")
    return _save(fig, out / f"panel_{_slug(pair.scene)}_{_slug(pair.frame)}.png", dpi=dpi, tight=False)


_REPORT_FILES = (".png", ".html", ".md")


def _check_report_folder(out: Path) -> None:
    """``out`` may be new, empty, or a report written before (which a new one replaces whole)."""
    check_output_dir(out)
    if out.is_dir():
        strangers = [p.name for p in out.iterdir() if not (p.is_file() and p.suffix.lower() in _REPORT_FILES)]
        if strangers:
            raise JdrInputError(f"{out}: holds {strangers[0]}" + (f" and {len(strangers) - 1} more" if
                                len(strangers) > 1 else "") + ", which a jdr report does not write; a report "
                                "replaces its folder whole, so choose a new or empty --out")


def write_report(csvs, out, *, data_root=None, york=False, map_kind=None, sigma=None, scenes=None,
                 iterations=20, max_panels=4, jointness=()) -> Report:
    """Write the figures and ``index.html`` / ``index.md`` into ``out``; see the module docstring.

    Every argument is checked before the first figure. The report is drawn in a
    temporary folder beside ``out`` and swapped in whole on success, so a failed
    run leaves an existing report as it was and a new one never mixes figures of
    two runs. ``jointness``: bench CSVs whose matched table (:func:`benchmark.jointness.matched_table`,
    joint with a plug-in prior against the separate pipeline with the same one) is added as a section.
    """
    out = Path(out)
    if int(iterations) != iterations or iterations < 1:
        raise JdrInputError(f"--iterations must be an integer >= 1, got {iterations}")
    _check_report_folder(out)
    table = load_results(csvs)
    matched = None
    if jointness:
        from .jointness import matched_table

        matched = matched_table(load_results(jointness))
    table = table[table["protocol"] == "srgb"]  # the figures are drawn against sigma; raw rows are the leaderboard's
    if table.empty:
        raise JdrInputError(f"{', '.join(map(str, csvs))}: only raw-protocol rows; the report draws the srgb "
                            "protocol (use 'jdr leaderboard' for raw rows)")
    table, restricted = _common_pairs(table)
    board = leaderboard(table)
    sigmas = sorted(board["sigma"].unique())
    chosen = float(sigma) if sigma is not None else (15.0 if 15.0 in sigmas else float(sigmas[-1]))
    if chosen not in sigmas:
        raise JdrInputError(f"--sigma {chosen:g}: the CSVs have sigma {', '.join(f'{s:g}' for s in sigmas)}")
    data = frames = None
    if data_root is not None:
        data = _open_dataset(str(data_root), york, map_kind)
        rows = table[(table["sigma"] == chosen) & (table["status"] == "ok")]
        if rows.empty:
            raise JdrInputError(f"{', '.join(map(str, csvs))}: no ok row at sigma {chosen:g} to draw panels from")
        unknown = [s for s in scenes or () if s not in data.scenes]
        if unknown:
            raise JdrInputError(f"{data_root}: no scene {', '.join(unknown)} (scenes: {', '.join(data.scenes)})")
        seed, pattern = int(rows["seed"].iloc[0]), rows["pattern"].iloc[0]
        picked = [s for s in (scenes or data.scenes) if s in set(rows["scene"])][:max_panels]
        if not picked:
            raise JdrInputError(f"{data_root}: none of the CSV's scenes at sigma {chosen:g} are in this dataset")
        frames = [(s, sorted(rows[rows["scene"] == s]["frame"])[0]) for s in picked]
        missing = [f"{s}/{f}" for s, f in frames if f not in data.frames(s)]
        if missing:
            raise JdrInputError(f"{data_root}: has no frame {', '.join(missing)} of the CSV: another dataset?")

    staging = out.parent / f".{out.name}.tmp-{os.getpid()}"
    staging.mkdir(parents=True)
    try:
        report = _draw(csvs, staging, table, board, chosen, data, frames, seed if data else None,
                       pattern if data else None, int(iterations), restricted, matched)
        _swap_in(staging, out)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return Report(out, [out / f.name for f in report.figures], report.notes)


def _short_caption(stem: str) -> str:
    """A figure's name in the contents: ``panel_box_0001`` -> ``panel box/0001``."""
    kind, _, rest = stem.partition("_")
    if kind == "panel":
        scene, _, frame = rest.rpartition("_")
        return f"panel {scene}/{frame}"
    return stem.replace("_", " ")


def _provenance(table) -> str:
    """The report's footer: what drew it (version, revision, environment, date) and what made its rows."""
    from datetime import datetime, timezone

    from jdr.environment import capture, environment_id

    from .revision import git_revision

    revisions = sorted({str(r) for r in table["git_rev"].dropna().unique() if str(r)}) if "git_rev" in table else []
    envs = sorted({str(e) for e in table["env_id"].dropna().unique() if str(e)}) if "env_id" in table else []
    made = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    return (f"Drawn by jdr {jdr.__version__} at revision {git_revision()}, environment {environment_id(capture())}, "
            f"on {made}. Rows from revision{'s' if len(revisions) != 1 else ''} {', '.join(revisions) or 'unknown'}"
            f", environment{'s' if len(envs) != 1 else ''} {', '.join(envs) or 'unknown'}.")


def _swap_in(staging: Path, out: Path) -> None:
    """Replace ``out`` by ``staging`` with two renames (the old report is removed only after)."""
    old = None
    if out.exists():
        old = out.parent / f".{out.name}.old-{os.getpid()}"
        os.replace(out, old)
    os.replace(staging, out)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _common_pairs(table):
    """The rows of the (scene, frame) pairs that every method of their dataset has, and a note per dataset cut.

    Each curve is then a mean over the same images: a method run on a few poses, such as ``bm3d``, would
    otherwise be drawn against the others' means over all of them.
    """
    keep, notes = [], []
    for dataset, part in table.groupby("dataset", sort=False):
        pairs = part["scene"].astype(str) + "/" + part["frame"].astype(str)
        per_method = pairs.groupby(part["method"]).agg(set)
        common = set.intersection(*per_method)
        if len(common) < pairs.nunique():
            short = sorted(m for m, p in per_method.items() if len(p) < pairs.nunique())
            notes.append(f"{dataset}: figures and leaderboard over the {len(common)} of {pairs.nunique()} pairs "
                         f"that every method has ({', '.join(short)} ran on fewer); 'jdr leaderboard' has all rows")
        keep.append(part[pairs.isin(common)])
    return pd.concat(keep), notes


def _draw(csvs, out: Path, table, board, chosen, data, frames, seed, pattern, iterations, restricted=(),
          matched=None) -> Report:
    figures, notes, captions = [], list(restricted), {}
    colours = _colours(board["method"].unique())
    for dataset in board["dataset"].unique():
        if board[(board["dataset"] == dataset)]["psnr"].notna().any():
            n = int(board[board["dataset"] == dataset]["n"].max())
            figures.append(plot_quality_vs_sigma(board, dataset, out, colours))
            captions[figures[-1].name] = (f"{dataset}: mean PSNR and SSIM against the noise sigma, {n} images a "
                                          "point, one line per method")
            figures.append(plot_quality_vs_runtime(board, dataset, chosen, out, colours))
            captions[figures[-1].name] = (f"{dataset}, sigma {chosen:g}: mean PSNR against the median seconds per "
                                          "image on the machine that ran the bench")

    if data is None:
        notes.append("no dataset given (--data / --york): the iteration curve and the visual panels are left out")
    else:
        specs = _method_order(board[board["sigma"] == chosen])
        for scene, frame in frames:
            pair = data.load(scene, frame)
            bayer = noisy_mosaic(pair, chosen, seed, pattern)
            results = {}
            for spec in specs:
                try:
                    results[spec] = rectify_spec(spec, bayer, pair.map, pattern=pattern, sigma=chosen)
                except KeyboardInterrupt:
                    raise
                except BaseException as exc:  # a plugin that is gone or fails: leave it out of the panel
                    notes.append(f"panel {scene}/{frame}: {spec} left out ({type(exc).__name__}: {exc})")
            figures.append(plot_panel(pair, results, chosen, out))
            captions[figures[-1].name] = (f"Scene {scene}, frame {frame}, sigma {chosen:g} (seed {seed}, {pattern}): "
                                          "the fisheye and pinhole truths and every method's result at full "
                                          "resolution, each with its zoomed crop below; click to enlarge")
        figures.append(plot_joint_iterations(data, frames, chosen, seed, pattern, iterations, out))
        captions[figures[-1].name] = (f"joint: PSNR and SSIM after each iteration at sigma {chosen:g}, mean of "
                                      f"{len(frames)} images (the thesis's Fig. 5.1)")

    markdown = render(board, "md", title="Leaderboard")
    page_md = ["# jdr report", "", f"From {', '.join(map(str, csvs))}; figures at sigma = {chosen:g}.", ""]
    page_md += [f"> {n}" for n in notes] + ([""] if notes else [])
    page_md += [f"![{captions.get(f.name, f.stem)}]({f.name})\n\n*{captions.get(f.name, f.stem)}*\n" for f in figures]
    page_md += [markdown.replace("# Leaderboard", "## Leaderboard")]
    if matched is not None:
        from .jointness import render_markdown

        page_md += ["", render_markdown(matched, level=2)]
    write_text(out / "index.md", "\n".join(page_md + ["", f"---\n{_provenance(table)}"]))
    board_html = render(board, "html", title="Leaderboard")
    inner = board_html.split("<body>", 1)[1].rsplit("<script>", 1)[0]
    body = [f"<h1>jdr report</h1><p>From {html.escape(', '.join(map(str, csvs)))}; figures at sigma = "
            f"{chosen:g}. Click a figure to see it at full size; click a table's heading to sort by it.</p>"]
    body += [f"<p><strong>{html.escape(n)}</strong></p>" for n in notes]
    links = [f"<a href='#{_slug(f.stem)}'>{html.escape(_short_caption(f.stem))}</a>" for f in figures]
    body += ["<nav><strong>Contents:</strong> " + " &middot; ".join(links + ["<a href='#leaderboard'>leaderboard</a>"])
             + "</nav>"]
    body += [f"<figure id='{_slug(f.stem)}'><img src='{f.name}' alt='{html.escape(captions.get(f.name, f.stem))}' "
             f"class='zoomable'><figcaption>{html.escape(captions.get(f.name, f.stem))}</figcaption></figure>"
             for f in figures]
    inner = inner.replace("<h1>Leaderboard</h1>", "<h2 id='leaderboard'>Leaderboard</h2>", 1)
    if matched is not None:
        from .jointness import render_html

        inner += render_html(matched)
    footer = f"<footer>{html.escape(_provenance(table))}</footer>"
    write_text(out / "index.html", "<!doctype html>\n<html lang='en'><head><meta charset='utf-8'>"
               f"<title>jdr report</title><style>{PAGE_STYLE}</style></head><body>\n" + "\n".join(body) + inner
               + footer + f"<dialog id='zoom'></dialog><script>{PAGE_SCRIPT}</script></body></html>\n")
    return Report(out, figures, notes)
