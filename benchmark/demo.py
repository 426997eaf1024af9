"""``make demo``: the whole story on the built-in default.

1. render the ``default`` dataset preset with Blender into ``out/demo`` (or reuse
   it: a re-run skips intact views) — ``jdr render``;
2. calibrate the fisheye from its chessboards (``calibration.h5``) — ``jdr calibrate``;
3. bench every method at sigma = 0 ... 20 on the calibrated map (``results.csv``;
   resumable) — ``jdr bench``;
4. print the leaderboard (also written as ``leaderboard.md``) — ``jdr leaderboard``;
5. write the figures and a page (``report/index.html``) — ``jdr report``; a re-run whose
   ``results.csv`` and jdr version are those the report was drawn from keeps it
   (``.report.json`` in ``out`` says which).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from pathlib import Path

from jdr.errors import JdrInputError
from jdr.files import atomic_path

OUT = Path("out") / "demo"


def run(out: Path, *, preset: str = "default", workers: int = 1) -> int:
    """``make demo``: render the ``preset`` into ``out``, calibrate it, benchmark, report; returns the exit status."""
    from datagen.calibrate import calibrate_dataset
    from datagen.dataset import render_dataset

    from .bench import BenchConfig, run_bench
    from .leaderboard import leaderboard, load_results, render, write_text
    from .report import write_report

    start = time.perf_counter()
    print(f"[1/5] render: the '{preset}' preset into {out}")
    render_dataset(out, preset=preset)
    print(f"      done in {time.perf_counter() - start:.0f} s")

    print("[2/5] calibrate: chessboards -> K, D, reverse map")
    result = calibrate_dataset(out)
    print(f"      {out / 'calibration.h5'}: reprojection RMS {result.rms:.3f} px, calibrated vs analytic map "
          f"{result.map_rms_px:.3f} px RMS ({int(result.used.sum())} of {len(result.files)} boards)")

    csv_path = out / "results.csv"
    print(f"[3/5] bench: every method, sigma 0-20, calibrated map -> {csv_path}")
    summary = run_bench(BenchConfig(root=str(out), out=str(csv_path), workers=workers, redo_changed=True))
    print(f"      {summary.written} rows written, {summary.skipped} already there, {summary.seconds:.0f} s")

    print("[4/5] leaderboard")
    board = leaderboard(load_results([csv_path]))
    text = render(board, "md", title=f"jdr leaderboard: {out} ({preset} preset)")
    write_text(out / "leaderboard.md", text)
    print(text)

    print("[5/5] report")
    source = _report_source(csv_path)
    stamp = out / ".report.json"
    if (out / "report" / "index.html").is_file() and stamp.is_file() and _read_json(stamp) == source:
        print(f"      {out / 'report'} is up to date (drawn from these rows)")
    else:
        report = write_report([csv_path], out / "report", data_root=out)
        with atomic_path(stamp) as tmp:
            tmp.write_text(json.dumps(source))
        print(f"      {len(report.figures)} figures")
    print(f"\nfiles (after {time.perf_counter() - start:.0f} s):\n"
          f"  dataset       {out}/<scene>/fisheye|perspective, {out}/chessboards, {out}/manifest.json\n"
          f"  calibration   {out / 'calibration.h5'}\n"
          f"  results       {csv_path}\n"
          f"  leaderboard   {out / 'leaderboard.md'}\n"
          f"  report        {out / 'report' / 'index.html'}")
    return 0


def _report_source(csv_path: Path) -> dict:
    """What the demo's report is drawn from: the rows (their file's sha256) and the jdr version drawing them."""
    import jdr

    return {"results_sha256": hashlib.sha256(csv_path.read_bytes()).hexdigest(), "jdr": jdr.__version__}


def _read_json(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def main(argv=None) -> int:
    """The command line: parse ``argv`` and run; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(OUT), help="dataset and results folder (default: out/demo)")
    parser.add_argument("--preset", default="default", help="dataset preset (default: default)")
    parser.add_argument("--workers", type=int, default=1, help="bench processes (default: 1)")
    args = parser.parse_args(argv)
    try:
        return run(Path(args.out), preset=args.preset, workers=args.workers)
    except JdrInputError as exc:
        print(f"make demo: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
