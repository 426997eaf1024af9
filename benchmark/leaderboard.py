"""``jdr leaderboard``: mean PSNR/SSIM per method and noise level from bench CSVs, ranked.

Rows are grouped by protocol and noise: the thesis's ``srgb`` protocol by sigma,
the ``raw`` protocol by noise profile (its sigma column, what each method was
told, varies by image and is not a group).

Rows with ``status=failed`` are not averaged; their count is shown. Beside PSNR
and SSIM each ranked table gives the mean CIEDE2000 colour error and the PSNR of
the centre, middle and periphery rings (rows of schema 3; older rows leave them
blank). Methods are
ranked by mean PSNR within each (dataset, map kind, sigma[, scene]) group; ``n``
is the number of images averaged, and a group whose methods saw different
numbers of images is flagged, because their means are then not comparable.

For the York dataset (recognised by its ``dataset_id``, the fingerprint of the
authors' release, whatever its name) the thesis's own numbers (Tables 5.2-5.5: three images per
scene at sigma 0, 10, 15, 20, its own protocol) are printed beside ours for the
methods they share (``bilinear``, ``hql``, and the thesis's "proposed" beside
every ``joint`` entry), labelled as the thesis's. ``beside="5.1"`` (``jdr
leaderboard --thesis 5.1``) prints the thesis's Table 5.1 (the Multi-FoV scenes
``room`` and ``city`` at sigma = 15) beside any dataset's rows of those scenes,
e.g. the ``multifov`` preset's: per scene with ``--by scene``, else the mean over
the thesis's 30 images (5 room, 25 city).
"""

from __future__ import annotations

import os
import sys
from importlib.resources import files
from pathlib import Path

import numpy as np
import pandas as pd

from jdr.errors import JdrInputError
from jdr.files import atomic_path

from ._specs import YORK_DATASET_IDS
from .bench import KEY, METRIC_COLUMNS, inspect_results, read_environments

#: How a method whose averaged rows include stale ones is marked in the tables.
STALE_MARK = " (stale)"

__all__ = ["load_results", "leaderboard", "thesis_table", "thesis_table_5_1", "render", "write_text", "FORMATS",
           "provenance_notes", "THESIS_TABLES"]

THESIS_TABLES = ("5.1",)

FORMATS = ("md", "csv", "html")
#: York scene folder -> the thesis's scene name.
YORK_SCENES = {"Cigarette box": "box", "Chair": "chair", "Skull": "skull", "Teddy": "teddy"}
_THESIS_METHODS = {"bilinear": "bilinear", "hql": "hql"}


def load_results(paths) -> pd.DataFrame:
    """Concatenate bench CSVs (schema-checked); a key present twice keeps the last row."""
    frames, environments = [], {}
    for path in paths:
        if Path(path).is_dir():
            raise JdrInputError(f"{path}: is a folder, not a CSV file")
        if not Path(path).is_file():
            raise JdrInputError(f"{path}: no such file")
        frame = _checked_table(Path(path))
        environments.update(read_environments(path))
        if len(frame):
            frames.append(frame.assign(_file=Path(path).name))
    if not frames:
        raise JdrInputError(f"{', '.join(map(str, paths))}: no rows")
    table = pd.concat(frames, ignore_index=True)
    # One name, several fingerprints: different datasets that must not be averaged together.
    ids = table.groupby("dataset")["dataset_id"].nunique()
    for name in ids[ids > 1].index:
        rows = table["dataset"] == name
        table.loc[rows, "dataset"] = name + " [" + table.loc[rows, "dataset_id"].str[:8] + "]"
    for column in ("sigma", "psnr", "ssim", "seconds") + tuple(METRIC_COLUMNS):
        table[column] = pd.to_numeric(table[column], errors="coerce")
    table["sigma"] = table["sigma"].astype(float)
    overlaps = _overlaps(table)
    table = table.drop_duplicates(subset=KEY, keep="last").drop(columns="_file").reset_index(drop=True)
    table.attrs["overlaps"] = overlaps
    raw = table["protocol"] == "raw"
    table.loc[raw, "sigma"] = float("nan")  # a raw row's level is its noise profile
    table["level_order"] = table["sigma"] + np.where(table["protocol"] == "photo", _PHOTO_ORDER, 0.0)
    if raw.any():
        from jdr.noise import parse_noise

        order = {n: 1000.0 + float(parse_noise(n).std(0.18)) for n in table.loc[raw, "noise"].unique()}
        table.loc[raw, "level_order"] = table.loc[raw, "noise"].map(order)
    table.attrs["environments"] = environments
    table["stale"] = stale_reasons(table)
    return table


#: The score columns, held as numbers; every other column is text, each distinct value stored once.
_NUMERIC = ("psnr", "ssim", "seconds") + tuple(METRIC_COLUMNS)


def _checked_table(path: Path) -> pd.DataFrame:
    """A bench CSV's rows, schema-checked, as a compact table (:func:`_chunk_frame`), kept in the cache.

    The table of the file as it is now comes from :mod:`benchmark._index_cache` when an earlier
    command made it; otherwise the file is read and checked, and its table kept.
    """
    from . import _index_cache

    try:
        current = _index_cache.stamp(path)
    except OSError:
        current = None
    cached = _index_cache.load(path, current, kind="table") if current else None
    if cached is not None:
        return cached["table"]
    parts: list[pd.DataFrame] = []
    inspect_results(path, keep=lambda columns: parts.append(_chunk_frame(columns)))
    table = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()
    if current is not None and current == _index_cache.stamp(path):
        _index_cache.store(path, current, dict(table=table), kind="table")
    return table


def _chunk_frame(columns: dict[str, list[str]]) -> pd.DataFrame:
    """A checked chunk of a bench CSV, by column, as a compact frame: scores as numbers, repeated text shared.

    An ok row without finite scores (an older file) is a failure, not a blank.
    """
    frame = pd.DataFrame({c: pd.to_numeric(pd.Series(v, dtype=object), errors="coerce") if c in _NUMERIC
                          else pd.Series(list(map(sys.intern, v)), dtype=object) for c, v in columns.items()})
    unscored = (frame["status"] == "ok") & ~(np.isfinite(frame["psnr"]) & np.isfinite(frame["ssim"]))
    frame.loc[unscored, "status"] = "failed"
    frame.loc[unscored, "error"] = "recorded as ok without finite PSNR/SSIM"
    return frame


def stale_reasons(table: pd.DataFrame) -> pd.Series:
    """Per row, why it is not what this jdr computes under its method's name ("" if it is).

    The reasons are :func:`benchmark._results.stale_reason`'s. A method that cannot be loaded here is not judged.
    """
    import jdr

    from ._results import stale_reason
    from ._specs import current_params

    reasons = pd.Series("", index=table.index, dtype=object)
    version = jdr.__version__
    planned = {}
    for (method, params, made_by), index in table.groupby(["method", "params", "jdr_version"],
                                                            dropna=False).groups.items():
        if method not in planned:
            planned[method] = current_params(method, params)
        if planned[method] is not None:
            reasons[index] = stale_reason(dict(params=params, jdr_version=made_by), planned[method], version)
    return reasons


def _overlaps(table: pd.DataFrame) -> dict[tuple[str, str], str]:
    """Per (dataset, map kind): rows whose key is in more than one file, which the last file's row replaces.

    Said in words, with the jdr versions of the rows replaced and kept where they differ.
    """
    repeated = table[table.duplicated(subset=KEY, keep=False)]
    found = {}
    for (dataset, map_kind), part in repeated.groupby(["dataset", "map_kind"], sort=False):
        files = part.groupby(KEY, dropna=False)["_file"].nunique()
        across = int((files > 1).sum())
        if not across:
            continue
        names = ", ".join(sorted(part["_file"].unique()))
        versions = sorted(set(part["jdr_version"].astype(str)))
        found[(dataset, map_kind)] = (
            f"{across} rows are in more than one file ({names}): the last file's row is kept"
            + (f", though the rows were made by different jdr versions ({', '.join(versions)})"
               if len(versions) > 1 else ""))
    return found


def provenance_notes(table: pd.DataFrame) -> dict[tuple[str, str], list[str]]:
    """Warnings per (dataset, map kind) about where the rows come from.

    Flags rows from several environments (and which packages differ), rows
    without environment information (jdr 0.1.0 files), rows of one key in several
    files (the last one kept; with the versions where they differ), environment ids missing
    from the sidecars, and rows computed from a working tree with uncommitted
    changes (``git_rev`` ending in ``+dirty``), and methods whose rows ran with
    different ``params`` (one name, several configurations).
    """
    known = table.attrs.get("environments", {})
    notes = {}
    for (dataset, map_kind), part in table.groupby(["dataset", "map_kind"], sort=False):
        overlap = table.attrs.get("overlaps", {}).get((dataset, map_kind))
        lines = [overlap] if overlap else []
        ids = sorted(set(part["env_id"]) - {""})
        if len(ids) > 1:
            differ = _differences([known.get(i) for i in ids])
            lines.append(f"rows from {len(ids)} software environments ({', '.join(ids)})"
                         + (f"; they differ in {differ}" if differ else "")
                         + ": means mix results of different package versions")
        missing = [i for i in ids if i not in known]
        if missing:
            lines.append(f"environment {', '.join(missing)} is not described in any .env.json beside the CSVs")
        bare = int((part["env_id"] == "").sum())
        if bare:
            lines.append(f"{bare} of {len(part)} rows carry no environment (written by jdr 0.1.0, before versions "
                         "were recorded)")
        dirty = int(part["git_rev"].astype(str).str.endswith("+dirty").sum())
        if dirty:
            lines.append(f"{dirty} of {len(part)} rows were computed from a working tree with uncommitted changes "
                         "(git_rev ...+dirty): the code behind them is not in any commit")
        stale = part[part["stale"] != ""] if "stale" in part else part.iloc[:0]
        if len(stale):
            why = "; ".join(f"{r}: {', '.join(sorted(set(g['method'])))}"
                            for r, g in stale.groupby("stale", sort=False))
            lines.append(f"{len(stale)} of {len(part)} rows are stale, marked{STALE_MARK} ({why}): they are not "
                         "what this jdr computes under those names, so they are not ranked as current; "
                         "jdr bench --redo-changed recomputes them")
        options = part.groupby("method")["params"].nunique()
        for method in options[options > 1].index:
            lines.append(f"the rows of '{method}' ran with {options[method]} different option records (params): "
                         "its means mix different configurations (a default that changed between runs)")
        if lines:
            notes[(dataset, map_kind)] = lines
    return notes


def _differences(environments) -> str:
    """``numpy (2.3.5 / 2.4.0), python (3.13.0 / 3.13.1)`` for the fields that differ."""
    environments = [e for e in environments if e]
    if len(environments) < 2:
        return ""
    flat = [dict({k: v for k, v in e.items() if k != "packages"}, **e.get("packages", {})) for e in environments]
    names = sorted(set().union(*flat))
    return ", ".join(f"{n} ({' / '.join(str(f.get(n)) for f in flat)})" for n in names
                     if len({str(f.get(n)) for f in flat}) > 1)


def thesis_table() -> pd.DataFrame:
    """The thesis's Tables 5.2-5.5 in long form: sigma, scene, image, method, psnr, ssim."""
    source = files("benchmark").joinpath("data/thesis_tables_5_2_to_5_5.csv")
    out = _thesis_long(source, ["sigma", "scene", "image"])
    out["sigma"] = out["sigma"].astype(float)
    return out


def _thesis_long(source, keys) -> pd.DataFrame:
    """A transcribed thesis table (``METHOD_psnr``, ``METHOD_ssim`` columns) in long form."""
    with source.open() as handle:
        wide = pd.read_csv(handle, comment="#")
    long = []
    for method in ("bilinear", "hql", "proposed"):
        part = wide[keys].copy()
        part["method"] = method
        part["psnr"], part["ssim"] = wide[f"{method}_psnr"], wide[f"{method}_ssim"]
        long.append(part)
    return pd.concat(long, ignore_index=True)


def thesis_table_5_1() -> pd.DataFrame:
    """The thesis's Table 5.1 in long form: scene, images, method, psnr, ssim (sigma = 15)."""
    return _thesis_long(files("benchmark").joinpath("data/thesis_table_5_1.csv"), ["scene", "images"])


def _thesis_method(method: str) -> str | None:
    if method in _THESIS_METHODS:
        return _THESIS_METHODS[method]
    return "proposed" if method == "joint" or method.startswith("joint[") else None


def leaderboard(table: pd.DataFrame, *, by_scene: bool = False, sigmas=None, beside: str | None = None,
                frames=None, max_seconds: float | None = None) -> pd.DataFrame:
    """The ranked summary: one row per (dataset, map_kind, sigma, [scene,] method); ``beside="5.1"``.

    The thesis's Table 5.1 in the thesis columns (module docstring); ``frames``: only these frame numbers (so that
    a method run on a few poses is ranked on the same pairs as the others); ``max_seconds``: only the methods
    whose median seconds per 512 x 512 image (each row's time scaled by its pixel count, over the method's ok rows
    of the dataset at sigma > 0 or raw) are at most that.
    """
    if beside is not None and beside not in THESIS_TABLES:
        raise JdrInputError(f"--thesis must be one of {', '.join(THESIS_TABLES)}, got '{beside}'")
    if frames is not None:
        table = table[pd.to_numeric(table["frame"], errors="coerce").isin(sorted(frames))]
        if table.empty:
            raise JdrInputError(f"no rows of frames {', '.join(map(str, sorted(frames)))}")
    if sigmas is not None:
        table = table[table["sigma"].isin([float(s) for s in sigmas]) | (table["protocol"] == "raw")]
        if not (table["protocol"] != "raw").any():
            raise JdrInputError(f"no rows at sigma {', '.join(map(str, sigmas))}")
    if max_seconds is not None:
        table = _fast_class(table, max_seconds)
    group = _GROUP + (["scene"] if by_scene else [])
    ok = table[table["status"] == "ok"]
    summary = (ok.groupby(group + ["method"], sort=False, dropna=False)
               .agg(psnr=("psnr", "mean"), ssim=("ssim", "mean"), seconds=("seconds", "median"),
                    n=("psnr", "size"), stale=("stale", lambda s: int((s != "").sum())),
                    **{c: (c, "mean") for c in METRIC_COLUMNS})
               .reset_index())
    failed = (table[table["status"] != "ok"].groupby(group + ["method"], dropna=False).size().rename("failed")
              .reset_index())
    summary = summary.merge(failed, on=group + ["method"], how="outer")
    summary["failed"] = summary["failed"].fillna(0).astype(int)
    summary["n"] = summary["n"].fillna(0).astype(int)
    summary["stale"] = summary["stale"].fillna(0).astype(int)
    # level_order is the sigma in the srgb protocol, the sigma + _PHOTO_ORDER in the photo one
    summary["sigma"] = (summary["level_order"] - np.where(summary["protocol"] == "photo", _PHOTO_ORDER, 0.0)
                        ).where(summary["protocol"] != "raw")
    summary["rank"] = summary.groupby(group, dropna=False)["psnr"].rank(ascending=False, method="min")
    summary["comparable"] = summary.groupby(group, dropna=False)["n"].transform(lambda n: n.nunique() == 1)

    summary["thesis_psnr"] = float("nan")
    summary["thesis_ssim"] = float("nan")
    # York is recognised by its content (the fingerprint of the authors' release), not by its name:
    # a user's own pairs read with --york get no thesis numbers beside them.
    york_ids = table.groupby("dataset")["dataset_id"].agg(lambda ids: set(ids) <= set(YORK_DATASET_IDS))
    york = summary["dataset"].map(york_ids).fillna(False).astype(bool)
    if york.any():
        thesis = thesis_table()
        keys = ["sigma"] + (["scene"] if by_scene else [])
        means = thesis.groupby(keys + ["method"])[["psnr", "ssim"]].mean()
        for index in summary.index[york]:
            method = _thesis_method(summary.at[index, "method"])
            if method is None:
                continue
            key = [summary.at[index, "sigma"]]
            if by_scene:
                key.append(YORK_SCENES.get(summary.at[index, "scene"], summary.at[index, "scene"]))
            key = tuple(key) + (method,)
            if key in means.index:
                summary.at[index, "thesis_psnr"], summary.at[index, "thesis_ssim"] = means.loc[key]
    if beside == "5.1":
        _beside_table_5_1(summary, by_scene)
    summary = summary.sort_values(group + ["rank"], na_position="last").reset_index(drop=True)
    columns = (group[:2] + ["protocol", "noise", "sigma"] + group[5:]
               + ["rank", "method", "psnr", "ssim", "seconds", "n", "failed", "stale", "comparable", "thesis_psnr",
                  "thesis_ssim"] + METRIC_COLUMNS + ["level_order"])
    board = summary[columns].copy()
    board.attrs["provenance"] = provenance_notes(table)
    board.attrs["beside"] = beside
    return board


def _fast_class(table: pd.DataFrame, max_seconds: float) -> pd.DataFrame:
    if not (max_seconds > 0 and max_seconds < float("inf")):
        raise JdrInputError(f"--max-seconds must be a number of seconds > 0, got {max_seconds:g}")
    timed = table[(table["status"] == "ok") & ((table["protocol"] == "raw") | (table["sigma"].astype(float) > 0))]
    per_512 = (timed["seconds"].astype(float) * 512.0 ** 2
               / (timed["height"].astype(float) * timed["width"].astype(float)))
    median = per_512.groupby([timed["dataset"], timed["method"]]).median()
    fast = set(median[median <= max_seconds].index)
    kept = table[[key in fast for key in zip(table["dataset"], table["method"])]]
    if kept.empty:
        raise JdrInputError(f"no method within {max_seconds:g} s per 512 x 512 image")
    return kept


#: The columns that make a ranked group: a level is a sigma (srgb and photo protocols) or a noise profile (raw).
_GROUP = ["dataset", "map_kind", "level_order", "protocol", "noise"]
#: Added to a photo row's sigma for its level's place: after the srgb levels, before the raw ones (1000 +).
_PHOTO_ORDER = 500.0


def _level(protocol: str, noise: str, sigma) -> str:
    if protocol == "raw":
        return f"raw protocol, noise {noise}"
    return f"photo protocol, sigma = {sigma:g}" if protocol == "photo" else f"sigma = {sigma:g}"


def _beside_table_5_1(summary: pd.DataFrame, by_scene: bool) -> None:
    """Fill the thesis columns of the sigma = 15 rows with Table 5.1 (per scene, or its image-weighted mean)."""
    thesis = thesis_table_5_1()
    for index in summary.index[(summary["sigma"] == 15.0) & (summary["protocol"] == "srgb")]:
        method = _thesis_method(summary.at[index, "method"])
        if method is None:
            continue
        rows = thesis[thesis["method"] == method]
        if by_scene:
            rows = rows[rows["scene"] == summary.at[index, "scene"]]
            if rows.empty:
                continue
        weights = rows["images"] / rows["images"].sum()
        summary.at[index, "thesis_psnr"] = float((rows["psnr"] * weights).sum())
        summary.at[index, "thesis_ssim"] = float((rows["ssim"] * weights).sum())


def _fmt(value, digits):
    return "" if pd.isna(value) else f"{value:.{digits}f}"


def _section_tables(board: pd.DataFrame, by_scene: bool):
    group = ["dataset", "map_kind", "protocol", "noise", "sigma"] + (["scene"] if by_scene else [])
    has_thesis = board["thesis_psnr"].notna().any()
    has_colour = board["ciede2000"].notna().any()
    for key, part in board.groupby(group, sort=False, dropna=False):
        title = f"{key[0]} (map {key[1]}), {_level(key[2], key[3], key[4])}" + (f", scene {key[5]}" if by_scene else "")
        rows = []
        for _, r in part.iterrows():
            row = {"rank": "" if pd.isna(r["rank"]) else int(r["rank"]),
                   "method": r["method"] + (STALE_MARK if r["stale"] else ""),
                   "PSNR (dB)": _fmt(r["psnr"], 2), "SSIM": _fmt(r["ssim"], 3), "median s": _fmt(r["seconds"], 3),
                   "n": int(r["n"])}
            if has_colour:
                row["CIEDE2000"] = _fmt(r["ciede2000"], 2)
                row["PSNR centre / middle / periphery"] = " / ".join(
                    _fmt(r[c], 2) for c in METRIC_COLUMNS[1:]) if pd.notna(r["psnr_centre"]) else ""
            if r["failed"]:
                row["n"] = f"{int(r['n'])} ({int(r['failed'])} failed)"
            if has_thesis:
                row["thesis PSNR"] = _fmt(r["thesis_psnr"], 2)
                row["thesis SSIM"] = _fmt(r["thesis_ssim"], 3)
            rows.append(row)
        notes = []
        if not part["comparable"].all():
            notes.append("methods here were scored on different numbers of images: their means are not comparable")
        if part["stale"].any():
            notes.append(f"methods marked{STALE_MARK} average rows that this jdr would not compute under that name "
                         "(another version, other options or an edited plugin): not a current result")
        yield title, pd.DataFrame(rows), notes


def _summary_tables(board: pd.DataFrame):
    """One compact table per dataset and map kind.

    Methods (best mean PSNR first) x sigma, PSNR / SSIM, with the provenance warnings of the group.
    """
    provenance = board.attrs.get("provenance", {})
    for (dataset, map_kind), part in board.groupby(["dataset", "map_kind"], sort=False):
        order = part.groupby("method")["psnr"].mean().sort_values(ascending=False).index
        stale = set(part.loc[part["stale"] > 0, "method"])
        table = pd.DataFrame(index=[m + (STALE_MARK if m in stale else "") for m in order])
        table.index.name = "method"
        for (_, protocol, noise, sigma), rows in part.groupby(["level_order", "protocol", "noise", "sigma"],
                                                               dropna=False):
            rows = rows.set_index("method")
            column = {"raw": f"raw {noise}", "photo": f"photo sigma {sigma:g}"}.get(protocol, f"sigma {sigma:g}")
            table[column] = [f"{_fmt(rows.at[m, 'psnr'], 2)} / {_fmt(rows.at[m, 'ssim'], 3)}"
                             if m in rows.index else "" for m in order]
        yield (f"{dataset} (map {map_kind}): mean PSNR (dB) / SSIM", table.reset_index(),
               provenance.get((dataset, map_kind), []))


def _thesis_note(board: pd.DataFrame) -> str:
    if not board["thesis_psnr"].notna().any():
        return ""
    if board.attrs.get("beside") == "5.1":
        return ("thesis PSNR / SSIM: the thesis's published numbers (Lan 2020, Table 5.1: the Multi-FoV dataset of "
                "Zhang et al. 2016, real renders of scenes room (5 images) and city (25) at sigma 15, its own "
                "protocol; per scene, or their image-weighted mean; 'proposed' is shown beside every joint entry), "
                "not ours: our room and city are other scenes built in their spirit.")
    return ("thesis PSNR / SSIM: the thesis's published numbers (Lan 2020, Tables 5.2-5.5: mean of its 3 images "
            "per scene, its own protocol and images; 'proposed' is shown beside every joint entry), not ours.")


#: The HTML pages' style (leaderboard and report): readable tables, figures that fit the page.
PAGE_STYLE = ("body{font-family:sans-serif;max-width:72em;margin:auto;padding:0 1em} table.board{border-collapse:"
              "collapse} .board td,.board th{padding:2px 10px;text-align:right} .board th{cursor:pointer;"
              "background:#e8e8e8;position:sticky;top:0} .board th[data-order]::after{content:attr(data-order)}"
              " .board tr:nth-child(even){background:#f3f3f3} figure{margin:1.5em 0} figure img{max-width:100%;"
              "cursor:zoom-in;border:1px solid #ddd} figcaption{font-size:0.92em;color:#333;margin-top:0.3em}"
              " dialog{max-width:96vw;max-height:94vh;overflow:auto;padding:0;border:0} dialog img{display:block;"
              "cursor:zoom-out} footer{margin:2em 0;padding-top:0.5em;border-top:1px solid #ccc;font-size:0.85em;"
              "color:#555}")

#: Sortable tables (click a heading; numbers sort as numbers) and click-to-zoom figures; no library.
PAGE_SCRIPT = """
document.querySelectorAll('table.board').forEach(table => {
  table.querySelectorAll('thead th').forEach((th, col) => th.addEventListener('click', () => {
    const body = table.tBodies[0], up = th.dataset.order !== ' \u25b2';
    const key = row => { const text = row.cells[col].textContent.trim(), num = parseFloat(text);
                         return isNaN(num) ? text : num; };
    const rows = Array.from(body.rows).sort((a, b) => { const x = key(a), y = key(b);
      return (typeof x === typeof y ? (x < y ? -1 : x > y ? 1 : 0) : (typeof x === 'number' ? -1 : 1)) * (up ? 1 : -1); });
    table.querySelectorAll('thead th').forEach(h => delete h.dataset.order);
    th.dataset.order = up ? ' \u25b2' : ' \u25bc';
    rows.forEach(r => body.appendChild(r));
  }));
});
const zoom = document.getElementById('zoom');
if (zoom) {
  document.querySelectorAll('img.zoomable').forEach(img => img.addEventListener('click', () => {
    const big = document.createElement('img'); big.src = img.src; big.alt = img.alt;
    zoom.replaceChildren(big); zoom.showModal(); }));
  zoom.addEventListener('click', () => zoom.close());
}
"""


def render(board: pd.DataFrame, fmt: str = "md", *, by_scene: bool = False, title: str = "jdr leaderboard") -> str:
    """Format a :func:`leaderboard` as Markdown, CSV or HTML."""
    if fmt not in FORMATS:
        raise JdrInputError(f"--format must be one of {', '.join(FORMATS)}, got '{fmt}'")
    if fmt == "csv":
        return board.to_csv(index=False, float_format="%.4f")
    note = _thesis_note(board)
    if fmt == "md":
        parts = [f"# {title}", ""]
        if note:
            parts += [f"_{note}_", ""]
        if not by_scene:
            for heading, table, notes in _summary_tables(board):
                parts += [f"## {heading}", "", table.to_markdown(index=False, disable_numparse=True), ""]
                parts += [f"> warning: {n}" for n in notes] + ([""] if notes else [])
        for heading, table, notes in _section_tables(board, by_scene):
            parts += [f"## {heading}", "", table.to_markdown(index=False, disable_numparse=True), ""]
            parts += [f"> {n}" for n in notes] + ([""] if notes else [])
        return "\n".join(parts)
    body = [f"<h1>{title}</h1>"] + ([f"<p><em>{note}</em></p>"] if note else [])
    if not by_scene:
        for heading, table, notes in _summary_tables(board):
            body += [f"<h2>{heading}</h2>", table.to_html(index=False, border=0, classes="board")]
            body += [f"<p><strong>warning: {n}</strong></p>" for n in notes]
    for heading, table, notes in _section_tables(board, by_scene):
        body += [f"<h2>{heading}</h2>", table.to_html(index=False, border=0, classes="board")]
        body += [f"<p><strong>{n}</strong></p>" for n in notes]
    return (f"<!doctype html>\n<html lang='en'><head><meta charset='utf-8'><title>{title}</title>"
            f"<style>{PAGE_STYLE}</style></head><body>\n" + "\n".join(body) + f"\n<script>{PAGE_SCRIPT}</script>"
            "</body></html>\n")


def write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary name and a rename."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)
