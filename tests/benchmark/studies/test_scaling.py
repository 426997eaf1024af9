"""The scaling study runs jdr from the repository root, as its documented command does."""

import os
from pathlib import Path

from benchmark.studies import scaling

REPO = Path(__file__).resolve().parents[3]


def test_the_bench_part_reads_a_dataset_named_from_the_repository_root(tiny_dataset):
    assert scaling.REPO == REPO
    relative = os.path.relpath(tiny_dataset, REPO)  # `--data data/default` in results/README.md
    rows = scaling.bench_scaling(relative, 2, methods="bilinear,hql")  # the study's methods are slower, not other
    assert [r["config"] for r in rows] == ["--workers 1", "--workers 2", "--dask local:2"]
    assert all(r["identical"] for r in rows) and rows[0]["task"] == "bench 8 rows"
