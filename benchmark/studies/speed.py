"""The speed table: start-up, every method at 512 and 1024 px, the PnP time/quality curve, the test suite.

One script for every speed figure of issue 47, each a median of ``--repeats`` runs with its baseline timed in
the same process (machines of one kind differ by 2x here, so a ratio is what carries over):

- ``startup``: ``python -c pass`` (the baseline), ``import jdr``, ``jdr --version``, ``jdr methods``, each a
  whole fresh process, the runs interleaved;
- ``methods``: ``jdr.rectify(..., sigma=15)`` for every registered method and the board's named variants, at
  each size, in a fresh child process per (method, size) (its peak resident memory its own), in rounds of
  ``hql``, the method, ``hql`` on the same input (the ratio: the median of each round's method time over the
  mean of its two ``hql`` times); a plug-and-play method is also timed against its matched separate pipeline
  (its prior with the same weights), in the same rounds. A method whose first run takes longer than
  ``--long`` seconds is run once;
- ``pnp``: the time/quality curve of the PnP solvers per iteration count, on York's tuning frames 0006 and
  0010 (all scenes) at sigma 15: mean PSNR and median seconds, with the matched separate pipeline's beside them;
- ``suite``: ``make test``'s suite (``python -m pytest -n 2 --dist loadscope --no-loadscope-reorder``), its wall
  seconds as a whole process (one run: minutes).

The input of ``methods`` is a textured plane rendered in code (:mod:`jdr.synthetic`), 180 deg fisheye to
16 mm pinhole, RGGB, sigma = 15 (that of :mod:`benchmark.studies.speed_learned`)::

    python -m benchmark.studies.speed --out results/speed.csv --markdown results/speed.md
    python -m benchmark.studies.speed --parts startup,methods --sizes 512 --methods "hql;joint"
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

__all__ = ["main", "PARTS", "VARIANTS", "PNP_CURVES"]

PARTS = ("startup", "methods", "pnp", "suite")
SIGMA = 15.0
REPO = Path(__file__).resolve().parents[2]
#: The board's named variants timed beside every registered method's defaults.
VARIANTS = ("joint[config=guided]", "joint[config=pnp,prior=ffdnet,iterations=1]", "joint[config=pnp,prior=nlm]",
            "joint[config=pnp,prior=ffdnet,weights=jdr,formulation=direct,noise_level=map]", "ffdnet[weights=jdr]")
#: The PnP solvers of the curve, and the iteration counts they run at.
PNP_CURVES = ("joint[config=pnp,prior=ffdnet]",
              "joint[config=pnp,prior=ffdnet,weights=jdr,formulation=direct,noise_level=map]")
PNP_ITERATIONS = (1, 2, 3, 4, 6, 8)
TUNING_FRAMES = ("0006", "0010")


# --------------------------------------------------------------------------------------------
# Start-up: whole processes
# --------------------------------------------------------------------------------------------

def _startup_commands() -> dict[str, list[str]]:
    script = Path(sys.executable).with_name("jdr")
    jdr = [str(script)] if script.is_file() else [sys.executable, "-m", "jdr.cli"]
    return {"python -c pass": [sys.executable, "-c", "pass"], "import jdr": [sys.executable, "-c", "import jdr"],
            "jdr --version": jdr + ["--version"], "jdr methods": jdr + ["methods"]}


def startup_rows(repeats: int) -> list[dict]:
    """Each start-up command's median wall seconds and peak MB over ``repeats`` interleaved runs."""
    from benchmark.studies._study import run_measured

    commands = _startup_commands()
    runs = {name: [] for name in commands}
    for command in commands.values():  # one unmeasured run each: the page cache warm
        run_measured(command, REPO)
    for _ in range(repeats):
        for name, command in commands.items():
            seconds, peak, status = run_measured(command, REPO)
            if status:
                raise RuntimeError(f"{name} exited with {status}")
            runs[name].append((seconds, peak))
    base = float(np.median([s for s, _ in runs["python -c pass"]]))
    return [dict(part="startup", name=name, size="", seconds=round(float(np.median([s for s, _ in r])), 4),
                 repeats=repeats, baseline="python -c pass", baseline_seconds=round(base, 4),
                 ratio=round(float(np.median([s for s, _ in r])) / base, 2), peak_mb=round(max(p for _, p in r)))
            for name, r in runs.items()]


# --------------------------------------------------------------------------------------------
# Methods: a child process per (method, size)
# --------------------------------------------------------------------------------------------

def method_specs() -> list[str]:
    """Every registered, available method by its name, then :data:`VARIANTS`."""
    import jdr

    return sorted(jdr.methods()) + list(VARIANTS)


def _rounds(method, baseline, separate, repeats: int, long_s: float) -> tuple[list, list, list]:
    """Seconds of ``repeats`` rounds of ``baseline``, ``method``, [``separate``], ``baseline``, interleaved.

    Interleaving puts each method run beside baseline runs of the same moment, so a ratio is a median of
    ratios taken seconds apart (these machines drift by tens of per cent within a minute). One round when
    the method's first run passes ``long_s``. Returns the method's, the baseline's (two a round) and the
    separate pipeline's seconds (empty without one).
    """
    from benchmark.studies._study import seconds_of

    own, base, sep = [], [], []
    while len(own) < repeats and (not own or own[0] <= long_s):
        base.append(seconds_of(baseline))
        own.append(seconds_of(method))
        if separate is not None:
            sep.append(seconds_of(separate))
        base.append(seconds_of(baseline))
    return own, base, sep


def _child(size: int, spec: str, repeats: int, long_s: float) -> dict:
    import jdr
    from benchmark.bench import parse_method_spec
    from benchmark.jointness import separate_pipeline
    from benchmark.studies.speed_joint import _inputs, _peak_rss_mb

    method = parse_method_spec(spec)
    separate = separate_pipeline(spec)
    sep = parse_method_spec(separate) if separate else None

    def call(name, params, data):
        return lambda: jdr.rectify(*data, method=name, sigma=SIGMA, **params)

    warm = _inputs(64, SIGMA)
    for each in (method, sep, parse_method_spec("hql")):
        if each is not None:
            call(each.name, each.params, warm)()  # kernels compiled or loaded, weights read
    baseline = _peak_rss_mb()
    data = _inputs(size, SIGMA)
    own, base, sep_times = _rounds(call(method.name, method.params, data), call("hql", {}, data),
                                   call(sep.name, sep.params, data) if sep else None, repeats, long_s)
    ratios = [m / ((a + b) / 2) for m, a, b in zip(own, base[::2], base[1::2], strict=True)]
    row = dict(part="methods", name=spec, size=size, seconds=round(float(np.median(own)), 6), repeats=len(own),
               baseline="hql", baseline_seconds=round(float(np.median(base)), 6),
               ratio=round(float(np.median(ratios)), 2), peak_mb=round(_peak_rss_mb()), start_mb=round(baseline))
    if sep:
        row.update(separate=separate, separate_seconds=round(float(np.median(sep_times)), 6),
                   ratio_separate=round(float(np.median([m / t for m, t in zip(own, sep_times, strict=True)])), 2))
    return row


def method_rows(specs, sizes, repeats: int, long_s: float) -> list[dict]:
    """One row per (spec, size), each from its own child process; a failure is printed and left out."""
    rows = []
    for spec in specs:
        for size in sizes:
            proc = subprocess.run([sys.executable, "-m", "benchmark.studies.speed", "--child", str(size), spec,
                                   str(repeats), str(long_s)], capture_output=True, text=True, cwd=REPO)
            if proc.returncode:
                print(f"{spec} {size}: failed: {(proc.stderr.strip().splitlines() or ['?'])[-1]}", flush=True)
                continue
            row = json.loads(proc.stdout.strip().splitlines()[-1])
            rows.append(row)
            print(f"{spec:78s} {size:5d} {row['seconds']:9.3f} s  {row['ratio']:7.1f}x hql"
                  + (f"  {row['ratio_separate']:.2f}x {row['separate']}" if "separate" in row else ""), flush=True)
    return rows


# --------------------------------------------------------------------------------------------
# The PnP curve on York's tuning frames
# --------------------------------------------------------------------------------------------

def _takes_iterations(method) -> bool:
    """Whether ``iterations`` is an option of this PnP spec (not with ``formulation=direct``)."""
    import jdr
    from jdr.errors import JdrInputError

    try:
        jdr.get_method(method.name).validate_options(dict(method.params, iterations=2))
    except JdrInputError:
        return False
    return True


def pnp_rows(york: Path, specs=PNP_CURVES, iterations=PNP_ITERATIONS, *, limit: int | None = None) -> list[dict]:
    """Per PnP spec and iteration count: mean PSNR and median seconds on York 0006/0010 at sigma 15.

    ``limit``: only the first so many of those pairs (a quick look; the table uses all ten).
    """
    import jdr
    from benchmark._protocols import noisy_mosaic
    from benchmark.bench import parse_method_spec
    from benchmark.jointness import separate_pipeline
    from jdr.datasets import PairedDataset
    from jdr.metrics import psnr

    data = PairedDataset(york)
    pairs = [data.load(scene, frame) for frame in TUNING_FRAMES for scene in data.scenes][:limit]
    inputs = [(noisy_mosaic(pair, SIGMA, 0, "RGGB"), pair) for pair in pairs]

    def measure(name, params):
        jdr.rectify(*(inputs[0][0], inputs[0][1].map.map_x, inputs[0][1].map.map_y), method=name, sigma=SIGMA,
                    **params)  # warm
        scores, times = [], []
        for bayer, pair in inputs:
            start = time.perf_counter()
            out = jdr.rectify(bayer, pair.map.map_x, pair.map.map_y, method=name, sigma=SIGMA, **params)
            times.append(time.perf_counter() - start)
            scores.append(psnr(pair.pinhole, out, pair.map.mask()))
        return float(np.mean(scores)), float(np.median(times))

    rows = []
    for spec in specs:
        method = parse_method_spec(spec)
        separate = parse_method_spec(separate_pipeline(spec))
        sep_psnr, sep_seconds = measure(separate.name, separate.params)
        counts = iterations if _takes_iterations(method) else (None,)  # formulation=direct: one denoiser call
        for k in counts:
            value, seconds = measure(method.name, dict(method.params) if k is None else dict(method.params,
                                                                                              iterations=k))
            rows.append(dict(part="pnp", name=spec, size=512, iterations="" if k is None else k,
                             seconds=round(seconds, 4),
                             repeats=len(inputs), psnr=round(value, 3), separate=separate.spec,
                             separate_seconds=round(sep_seconds, 4), separate_psnr=round(sep_psnr, 3),
                             ratio_separate=round(seconds / sep_seconds, 2), gain_db=round(value - sep_psnr, 3)))
            print(f"{spec} iterations={k or '-'}: {value:.2f} dB ({value - sep_psnr:+.2f} over {separate.spec}), "
                  f"{seconds:.2f} s ({seconds / sep_seconds:.2f}x)", flush=True)
    return rows


# --------------------------------------------------------------------------------------------
# The test suite
# --------------------------------------------------------------------------------------------

def suite_rows(workers: int) -> list[dict]:
    """``make test``'s suite as a whole process: its wall seconds (one run)."""
    from benchmark.studies._study import run_measured

    command = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider"]
    if workers:
        command += ["-n", str(workers), "--dist", "loadscope", "--no-loadscope-reorder"]  # as make test runs it
    seconds, peak, status = run_measured(command, REPO)
    return [dict(part="suite", name=f"pytest -n {workers}" if workers else "pytest", size="",
                 seconds=round(seconds, 1), repeats=1, exit_status=status, peak_mb=round(peak))]


# --------------------------------------------------------------------------------------------
# The table
# --------------------------------------------------------------------------------------------

def markdown(rows: list[dict]) -> str:
    """The rows as Markdown, one table per part."""
    import pandas as pd

    table = pd.DataFrame(rows)
    columns = {"startup": ["name", "seconds", "baseline_seconds", "ratio", "peak_mb"],
               "methods": ["name", "size", "seconds", "repeats", "ratio", "separate", "ratio_separate", "peak_mb"],
               "pnp": ["name", "iterations", "psnr", "gain_db", "seconds", "ratio_separate"],
               "suite": ["name", "seconds", "exit_status"]}
    titles = {"startup": "Start-up (whole processes; baseline `python -c pass`)",
              "methods": f"Methods at sigma {SIGMA:g} (ratio: to `hql` in the same process)",
              "pnp": "PnP per iteration count, York 0006/0010 at sigma 15 (gain and ratio: to the matched separate "
                     "pipeline)", "suite": "The test suite"}
    parts = []
    for part in PARTS:
        chunk = table[table["part"] == part]
        if len(chunk):
            shown = chunk[[c for c in columns[part] if c in chunk.columns]].astype(object).fillna("")
            parts.append(f"## {titles[part]}\n\n{shown.to_markdown(index=False)}\n")
    return "\n".join(parts)


def main(argv=None) -> int:
    """The command line: parse ``argv`` and run; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--parts", default=",".join(PARTS), help=f"which of {', '.join(PARTS)} (default: all)")
    parser.add_argument("--sizes", default="512,1024")
    parser.add_argument("--methods", default=None, help="method specs separated by ';' (default: every method "
                        "and the board's variants)")
    parser.add_argument("--repeats", type=int, default=3, help="runs per figure (start-up: 3 x as many)")
    parser.add_argument("--long", type=float, default=20.0, help="seconds past which one run is the figure")
    parser.add_argument("--york", default=str(REPO.parent / "shared" / "york"), help="the York dataset (pnp)")
    parser.add_argument("--test-workers", type=int, default=2)
    parser.add_argument("--out", default=None, help="the rows as CSV (and NAME.env.json)")
    parser.add_argument("--markdown", default=None, help="the tables as Markdown")
    parser.add_argument("--child", nargs=4, metavar=("SIZE", "SPEC", "REPEATS", "LONG"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        size, spec, repeats, long_s = args.child
        print(json.dumps(_child(int(size), spec, int(repeats), float(long_s))))
        return 0
    parts = [p for p in args.parts.split(",") if p]
    unknown = sorted(set(parts) - set(PARTS))
    if unknown:
        print(f"speed: unknown part(s) {', '.join(unknown)} (choose from {', '.join(PARTS)})", file=sys.stderr)
        return 2
    if "pnp" in parts and not (Path(args.york) / "fov160to16mm512px.mat").is_file():
        print(f"speed: {args.york}: not the York dataset (the pnp part needs it; --york)", file=sys.stderr)
        return 2
    rows = []
    if "startup" in parts:
        rows += startup_rows(3 * args.repeats)
    if "methods" in parts:
        specs = args.methods.split(";") if args.methods else method_specs()
        rows += method_rows([s for s in specs if s], [int(s) for s in args.sizes.split(",") if s], args.repeats,
                            args.long)
    if "pnp" in parts:
        rows += pnp_rows(Path(args.york))
    if "suite" in parts:
        rows += suite_rows(args.test_workers)
    text = markdown(rows)
    print(text)
    if args.out:
        from benchmark.studies._study import write_rows

        keys = list(dict.fromkeys(k for row in rows for k in row))
        write_rows(args.out, [{k: row.get(k, "") for k in keys} for row in rows])
    if args.markdown:
        from jdr.files import atomic_path

        with atomic_path(args.markdown) as tmp:
            Path(tmp).write_text(f"# jdr speed table\n\nMade by `python -m benchmark.studies.speed` "
                                 f"({os.cpu_count()} CPUs).\n\n{text}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
