"""The jointness study's matched table: joint[config=pnp, prior=D] against the separate D, paired per image."""

import re

import numpy as np
import pandas as pd
import pytest

from benchmark import jointness
from benchmark.bench import BenchConfig, read_results, run_bench
from benchmark.leaderboard import load_results

JOINT = "joint[config=pnp,prior=nlm,formulation=forward,iterations=2]"


@pytest.fixture(scope="module")
def bench_csv(tiny_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("jointness") / "rows.csv"
    run_bench(BenchConfig(root=str(tiny_dataset), out=str(out), methods=("nlm", JOINT, "bilinear"), sigmas=(5, 15),
                          workers=1, progress=False))
    return out


def test_the_gain_is_the_paired_difference_of_the_bench_rows(bench_csv):
    rows = pd.DataFrame(read_results(bench_csv))
    matched = jointness.matched_table(load_results([bench_csv]))
    assert list(matched["joint"].unique()) == [JOINT] and set(matched["separate"]) == {"nlm"}
    assert sorted(matched["sigma"]) == [5.0, 15.0] and (matched["n"] == 4).all()
    for _, r in matched.iterrows():
        at = rows[rows["sigma"].astype(float) == r["sigma"]]
        joint = at[at["method"] == JOINT].set_index(["scene", "frame"])["psnr"].astype(float)
        separate = at[at["method"] == "nlm"].set_index(["scene", "frame"])["psnr"].astype(float)
        gains = joint - separate.reindex(joint.index)
        assert r["psnr_gain"] == pytest.approx(gains.mean())
        assert r["psnr_joint"] == pytest.approx(joint.mean())
        assert r["joint_wins"] == pytest.approx((gains > 0).mean())
        assert r["psnr_gain_low"] < r["psnr_gain"] < r["psnr_gain_high"]
        assert np.isfinite(r[["psnr_centre_gain", "psnr_periphery_gain", "ciede2000_gain", "time_ratio"]].astype(float)).all()
    assert f"`{JOINT}`" in jointness.render_markdown(matched)


def test_a_failed_image_leaves_both_sides(bench_csv, tmp_path):
    """An image where the joint side failed is out of the separate mean too: the comparison stays paired."""
    lines = bench_csv.read_text().splitlines()
    damaged = [lines[0]]
    for line in lines[1:]:
        if "config=pnp" in line and ",planes,0001,5," in line:
            line = line.replace(",ok,", ",failed,", 1)
        damaged.append(line)
    path = tmp_path / "damaged.csv"
    path.write_text("\n".join(damaged) + "\n")
    matched = jointness.matched_table(load_results([path])).set_index("sigma")
    assert matched.loc[5.0, "n"] == 3 and matched.loc[15.0, "n"] == 4


def test_a_csv_without_matched_rows_is_refused_and_nothing_written(bench_csv, tmp_path, capsys):
    only_separate = tmp_path / "sep.csv"
    lines = [line for line in bench_csv.read_text().splitlines() if "config=pnp" not in line]
    only_separate.write_text("\n".join(lines) + "\n")
    out = tmp_path / "jointness.csv"
    assert jointness.main([str(only_separate), "--out", str(out)]) == 2
    assert "no joint[config=pnp, prior=...] rows" in capsys.readouterr().err and not out.exists()
    assert jointness.main([str(bench_csv), "--out", str(tmp_path / "j.txt")]) == 2
    assert jointness.main([str(bench_csv), "--out", str(out), "--markdown", str(tmp_path / "j.md")]) == 0
    assert out.exists() and "## tiny" in (tmp_path / "j.md").read_text()


def test_the_report_gets_the_matched_table_as_a_section(bench_csv, tmp_path):
    from jdr.cli import main

    out = tmp_path / "report"
    assert main(["report", str(bench_csv), "--out", str(out), "--jointness", str(bench_csv)]) == 0
    page, markdown = (out / "index.html").read_text(), (out / "index.md").read_text()
    assert "<h2>Joint vs separate, the same prior on both sides</h2>" in page and JOINT in page
    assert "## Joint vs separate, the same prior on both sides" in markdown
    assert re.search(r"^### tiny_dataset\d* \(srgb, map calibrated\)$", markdown, re.M)
    # a jointness CSV without matched rows is refused before any figure, and no report is left
    separate = tmp_path / "sep.csv"
    separate.write_text("\n".join(l for l in bench_csv.read_text().splitlines() if "config=pnp" not in l) + "\n")
    assert main(["report", str(bench_csv), "--out", str(tmp_path / "r2"), "--jointness", str(separate)]) == 2
    assert not (tmp_path / "r2").exists()


def test_the_prior_is_read_from_pnp_and_from_its_alias():
    from benchmark.jointness import _prior_of

    assert _prior_of("pnp[prior=nlm]") == "nlm"
    assert _prior_of("joint[config=pnp,prior=nlm,iterations=2]") == "nlm"
    assert _prior_of("joint[config=thesis]") is None and _prior_of("nlm") is None
    from benchmark.jointness import separate_pipeline

    assert separate_pipeline("joint[config=pnp,prior=ffdnet]") == "ffdnet"
    assert separate_pipeline("joint[config=pnp,prior=ffdnet,weights=jdr,formulation=direct,noise_level=map]") == \
        "ffdnet[weights=jdr]"
