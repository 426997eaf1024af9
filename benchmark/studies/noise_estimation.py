"""How well :func:`jdr.noise.estimate_poisson_gaussian` recovers (a, b) on rendered raw mosaics.

For every fisheye view of a dataset with linear renders, every noise profile and
a few seeds: the raw protocol's mosaic (:func:`benchmark.bench.raw_mosaic`), the
estimate, and its errors: ``a`` relative, and the worst relative error of the
noise's standard deviation ``sqrt(a y + b)`` over intensities 0.05-0.9. The
estimator's settings were chosen on a synthetic gradient (seeds 0-2,
``tests/jdr/test_noise_raw.py``), not on these images.

    python -m benchmark.studies.noise_estimation data/default --out results/noise_estimation.csv
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
import pandas as pd

from jdr.datasets import PairedDataset
from jdr.errors import JdrInputError
from jdr.noise import PROFILES, estimate_poisson_gaussian

from ..bench import raw_mosaic

LEVELS = np.linspace(0.05, 0.9, 50)


def measure(root: str, seeds=(100, 101, 102)) -> pd.DataFrame:
    """The Poisson-Gaussian estimate against each profile's truth, per pair, profile and noise seed."""
    data = PairedDataset(root)
    rows = []
    for scene in data.scenes:
        for frame in data.frames(scene):
            pair = data.load(scene, frame, linear=True)
            for name, model in PROFILES.items():
                for seed in seeds:
                    bayer = raw_mosaic(pair, model, seed, "RGGB")
                    try:
                        a, b = estimate_poisson_gaussian(bayer)
                    except JdrInputError as exc:
                        rows.append(dict(scene=scene, frame=frame, profile=name, seed=seed, error=str(exc)))
                        continue
                    std_error = np.max(np.abs(np.sqrt(a * LEVELS + b) / model.std(LEVELS) - 1))
                    rows.append(dict(scene=scene, frame=frame, profile=name, seed=seed, a=a, b=b, true_a=model.a,
                                     true_b=model.b, a_error=a / model.a - 1, std_error=float(std_error), error=""))
    return pd.DataFrame(rows)


def main(argv=None) -> int:
    """The command line: parse ``argv`` and run; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data", help="a dataset folder with linear renders (jdr render)")
    parser.add_argument("--out", help="CSV of every estimate")
    args = parser.parse_args(argv)
    table = measure(args.data)
    ok = table[table["error"] == ""]
    summary = ok.groupby("profile", sort=False).agg(
        estimates=("a", "size"), a_error_median=("a_error", lambda v: float(np.median(np.abs(v)))),
        a_error_worst=("a_error", lambda v: float(np.max(np.abs(v)))),
        std_error_median=("std_error", "median"), std_error_worst=("std_error", "max"))
    summary["refused"] = table[table["error"] != ""].groupby("profile").size().reindex(summary.index).fillna(0)
    print(summary.to_markdown(floatfmt=".3f"))
    if args.out:
        from benchmark.studies._study import write_rows

        write_rows(args.out, table, float_format="%.6g")
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
