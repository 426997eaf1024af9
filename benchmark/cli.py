"""``jdr bench``, ``jdr leaderboard`` and ``jdr report``: the harness's commands.

They are added to the ``jdr`` command through the ``jdr.commands`` entry-point group.
"""

from __future__ import annotations

import sys
from pathlib import Path

from jdr.errors import JdrInputError
from jdr.noise import NOISE_GRAMMAR

__all__ = ["register"]


def _floats(text: str) -> tuple[float, ...]:
    """``"0,5,10"`` -> ``(0.0, 5.0, 10.0)``; an empty list or an empty item (``0,,5``) is refused."""
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise JdrInputError(f"--sigmas wants numbers like 0,5,10, got '{text}'") from None


def _names(text: str | None):
    return tuple(s.strip() for s in text.split(",") if s.strip()) if text else None


_DEFAULT_SIGMAS = "0,5,10,15,20"


def _split_methods(text: str) -> tuple[str, ...]:
    """Split on commas outside ``[...]``, so ``joint[config=thesis,mu=2]`` stays whole."""
    items, depth, current = [], 0, ""
    for char in text:
        depth += (char == "[") - (char == "]")
        if char == "," and depth == 0:
            items.append(current)
            current = ""
        else:
            current += char
    items.append(current)
    return tuple(s.strip() for s in items if s.strip())


def _data_args(args):
    """(folder, is_york) from the mutually exclusive --data / --york (both None for report without data)."""
    return (args.york, True) if args.york else (args.data, False)


def _cmd_bench(args) -> int:
    from .bench import BenchConfig, default_methods, parse_frames, run_bench

    root, york = _data_args(args)
    config = BenchConfig(root=root, out=args.out, york=york, name=args.name,
                         methods=_split_methods(args.methods) if args.methods else default_methods(args.protocol),
                         sigmas=_floats(_DEFAULT_SIGMAS if args.sigmas is None else args.sigmas),
                         map_kind=args.map, scenes=_names(args.scenes),
                         frames=parse_frames(args.frames), max_frames=args.max_frames, seed=args.seed,
                         pattern=args.pattern, workers=args.workers, retry_failed=args.retry_failed,
                         redo_changed=args.redo_changed,
                         progress=not args.quiet, timeout=args.timeout, protocol=args.protocol,
                         noises=tuple(args.noise or ()), dask=args.dask)
    if args.protocol == "raw" and args.sigmas is not None:
        raise JdrInputError("--sigmas is for the srgb and photo protocols; the raw protocol's noise levels are --noise")
    summary = run_bench(config)
    if summary.upgraded:
        print(f"{summary.path}: written with an older schema: rewritten with the new columns (env_id, ciede2000, "
              f"ring PSNRs, protocol; the {summary.upgraded} old rows keep the ones they lack empty and read as "
              "protocol srgb)")
    print(f"{summary.path}: {summary.written} rows written ({summary.failed} failed), {summary.skipped} already "
          f"present, {summary.seconds:.1f} s")
    return 0


def _cmd_leaderboard(args) -> int:
    from jdr.files import check_output_file

    from .leaderboard import FORMATS, leaderboard, load_results, render, write_text

    if args.format not in FORMATS:
        raise JdrInputError(f"--format must be one of {', '.join(FORMATS)}, got '{args.format}'")
    if args.out:
        check_output_file(args.out)
    from .bench import parse_frames

    board = leaderboard(load_results(args.csv), by_scene=args.by == "scene",
                        sigmas=None if args.sigmas is None else _floats(args.sigmas), beside=args.thesis,
                        frames=parse_frames(args.frames), max_seconds=args.max_seconds)
    text = render(board, args.format, by_scene=args.by == "scene",
                  title=f"jdr leaderboard: {', '.join(Path(p).name for p in args.csv)}")
    if args.out:
        print(f"wrote {write_text(args.out, text)}")
    else:
        sys.stdout.write(text)
    return 0


def _cmd_report(args) -> int:
    from .report import write_report

    root, york = _data_args(args)
    report = write_report(args.csv, args.out, data_root=root, york=york, map_kind=args.map, sigma=args.sigma,
                          scenes=_names(args.scenes), iterations=args.iterations,
                          jointness=tuple(args.jointness))
    for note in report.notes:
        print(f"note: {note}")
    print(f"wrote {len(report.figures)} figures and {report.out / 'index.html'} ({report.out / 'index.md'})")
    return 0


def _cmd_cite(args) -> int:
    from jdr.citations import check_format
    from jdr.files import check_output_file

    from .cite import collect, render_citations
    from .leaderboard import write_text

    check_format(args.format)
    if args.out:
        check_output_file(args.out)
    text = render_citations(collect(args.csv), args.format)
    if args.out:
        print(f"wrote {write_text(args.out, text)}")
    else:
        sys.stdout.write(text)
    return 0


def register(sub) -> None:
    """Add the benchmark commands to the ``jdr`` parser."""
    p = sub.add_parser("bench", help="noise sweep: rectify every pair with every method, one CSV row each")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--data", help="a dataset folder written by 'jdr render' (and 'jdr calibrate')")
    where.add_argument("--york", help="the York dataset folder (its .mat map)")
    from ._photo import PHOTO_METHODS
    from .bench import DEFAULT_METHODS, PROTOCOLS

    p.add_argument("--methods", help="comma-separated method specs: NAME, NAME[key=value,...], module:function, "
                                     f"file.py:function (default: {','.join(DEFAULT_METHODS)}; bm3d and the "
                                     "learned methods only when named)")
    p.add_argument("--sigmas",
                   help="noise levels in 8-bit units, srgb protocol (default: 0,5,10,15,20)")
    p.add_argument("--protocol", default="srgb", choices=PROTOCOLS,
                   help="srgb: the thesis's (Gaussian noise on the 8-bit image; default); raw: Poisson-Gaussian "
                        "noise on the linear raw mosaic, one shared ISP (needs the dataset's linear renders); "
                        "photo: Gaussian noise on the demosaicked fisheye, rectified by photo pipelines "
                        f"(photo[interpolation=...,antialias=...,denoise=...]; default: {','.join(PHOTO_METHODS)})")
    p.add_argument("--noise", action="append", metavar="PROFILE",
                   help=f"raw protocol noise, repeatable: {NOISE_GRAMMAR}")
    p.add_argument("--map", choices=["calibrated", "analytic"], help="map of a generated dataset (default calibrated)")
    p.add_argument("--scenes", help="comma-separated scenes (default: all)")
    p.add_argument("--frames", help="frame numbers and ranges, e.g. 1,3,5-8 (default: all)")
    p.add_argument("--max-frames", type=int, help="at most this many frames per scene")
    p.add_argument("--seed", type=int, default=0, help="noise seed (default: 0)")
    p.add_argument("--pattern", default="RGGB", help="Bayer pattern (default: RGGB)")
    p.add_argument("--name", help="dataset name in the CSV (default: york, or the folder's name)")
    p.add_argument("--workers", type=int, default=1, help="processes (default: 1)")
    p.add_argument("--dask", metavar="ADDRESS|local:N",
                   help="compute every row as a task on a Dask cluster: a scheduler's address, or local:N worker "
                        "processes on this machine (instead of --workers)")
    p.add_argument("--retry-failed", action="store_true", help="run the rows recorded as failed again")
    p.add_argument("--redo-changed", action="store_true",
                   help="recompute the stale rows: those whose method now resolves to other options (a changed "
                        "default), a built-in method's rows of another jdr version, a plugin's rows of other "
                        "source; without it such a file is refused, with how many rows are stale and why")
    p.add_argument("--timeout", type=float, help="seconds one row may take before it is recorded as failed "
                                                 "(default: 300 per 512 x 512 px of the map). A method that hangs "
                                                 "holds its row that long; the progress line then names the row "
                                                 "and its seconds so far")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--out", required=True, help="results CSV (created, or completed when it exists)")
    p.set_defaults(handler=_cmd_bench)

    p = sub.add_parser("leaderboard", help="mean PSNR/SSIM per method and sigma from bench CSVs, ranked")
    p.add_argument("csv", nargs="+", help="bench CSV files")
    p.add_argument("--by", choices=["method", "scene"], default="method", help="'scene': one table per scene too")
    p.add_argument("--sigmas", help="only these noise levels, e.g. 0,10,15,20")
    p.add_argument("--frames", help="only these frame numbers, e.g. 1-3 (every method on the same pairs)")
    p.add_argument("--format", default="md", help="md (default), csv or html")
    p.add_argument("--out", help="write to this file (default: stdout)")
    p.add_argument("--thesis", help="print one of the thesis's tables beside: 5.1 (Multi-FoV room and city, "
                                    "sigma 15)")
    p.add_argument("--max-seconds", type=float, metavar="S",
                   help="only the methods whose median time per 512 x 512 image (scaled by pixel count) is at most "
                        "S seconds on that dataset: the fast class, e.g. 1")
    p.set_defaults(handler=_cmd_leaderboard)

    p = sub.add_parser("cite", help="BibTeX (or CFF) of jdr and of every method, metric and dataset in bench CSVs")
    p.add_argument("csv", nargs="*", help="bench CSV files (none: jdr, the thesis and the York dataset)")
    p.add_argument("--format", default="bibtex", help="bibtex (default) or cff")
    p.add_argument("--out", help="write to this file (default: stdout)")
    p.set_defaults(handler=_cmd_cite)

    p = sub.add_parser("report", help="PNG figures and an HTML/Markdown page from bench CSVs")
    p.add_argument("csv", nargs="+", help="bench CSV files")
    p.add_argument("--out", required=True, help="output folder")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--data", help="the dataset folder, for visual panels and the iteration curve")
    where.add_argument("--york", help="the York dataset folder, for visual panels and the iteration curve")
    p.add_argument("--map", choices=["calibrated", "analytic"], help="map of a generated dataset")
    p.add_argument("--sigma", type=float, help="noise level of the panels and runtime plot (default: 15)")
    p.add_argument("--scenes", help="scenes for the panels (default: the first 4)")
    p.add_argument("--iterations", type=int, default=20, help="iterations of the joint curve (default: 20)")
    p.add_argument("--jointness", nargs="+", metavar="CSV", default=(),
                   help="bench CSVs of joint[config=pnp,prior=D] and the separate D: adds their matched table "
                        "(python -m benchmark.jointness) as a section")
    p.set_defaults(handler=_cmd_report)
