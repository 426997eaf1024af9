"""The speed table's script (benchmark/studies/speed.py): each figure with its baseline from the same process."""

import csv

import pytest

from benchmark.studies import speed


def test_startup_and_methods_are_timed_against_their_baselines(tmp_path, capsys):
    out, md = tmp_path / "speed.csv", tmp_path / "speed.md"
    # three iterations: its start (the separate pipeline) and three denoiser calls, about 4.5x the separate pipeline
    # on a quiet machine, so one round stalled on a loaded machine does not bring the ratio to 1 (one iteration did)
    spec = "joint[config=pnp,prior=nlm,iterations=3]"
    assert speed.main(["--parts", "startup,methods", "--sizes", "64", "--methods", f"hql;{spec}", "--repeats", "1",
                       "--out", str(out), "--markdown", str(md)]) == 0
    rows = list(csv.DictReader(open(out)))
    startup = {r["name"]: r for r in rows if r["part"] == "startup"}
    assert set(startup) == {"python -c pass", "import jdr", "jdr --version", "jdr methods"}
    assert float(startup["python -c pass"]["ratio"]) == 1.0
    assert float(startup["import jdr"]["seconds"]) > float(startup["python -c pass"]["seconds"])
    assert all(int(r["repeats"]) == 3 for r in startup.values())
    methods = {r["name"]: r for r in rows if r["part"] == "methods"}
    assert set(methods) == {"hql", spec} and {r["size"] for r in methods.values()} == {"64"}
    for row in methods.values():
        assert float(row["ratio"]) == pytest.approx(float(row["seconds"]) / float(row["baseline_seconds"]), rel=0.05)
    pnp = methods[spec]
    assert pnp["separate"] == "nlm" and float(pnp["ratio_separate"]) > 1.0  # it starts from the separate pipeline
    assert methods["hql"]["separate"] == "" and (out.with_suffix(".env.json")).is_file()
    text = md.read_text()
    assert "## Start-up" in text and "## Methods" in text and spec in text


def test_the_pnp_curve_scores_each_iteration_count_against_the_separate_pipeline(york_root):
    direct = "joint[config=pnp,prior=nlm,formulation=direct]"
    rows = speed.pnp_rows(york_root, specs=("joint[config=pnp,prior=nlm]", direct), iterations=(1, 2), limit=1)
    assert [r["iterations"] for r in rows] == [1, 2, ""] and {r["separate"] for r in rows} == {"nlm"}
    assert rows[-1]["name"] == direct  # one denoiser call: its own point, no iteration count
    for row in rows:
        assert 20 < row["psnr"] < 50 and row["gain_db"] == pytest.approx(row["psnr"] - row["separate_psnr"], abs=2e-3)
        assert row["repeats"] == 1 and row["ratio_separate"] > 0
    assert all(r["ratio_separate"] > 1.0 for r in rows[:2])  # iterative: the separate pipeline is its start


def test_an_unknown_part_or_a_missing_york_is_one_line_and_exit_2(tmp_path, capsys):
    assert speed.main(["--parts", "startup,nonsense"]) == 2
    assert capsys.readouterr().err.strip() == "speed: unknown part(s) nonsense (choose from startup, methods, pnp, suite)"
    assert speed.main(["--parts", "pnp", "--york", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"speed: {tmp_path}: not the York dataset") and "\n" not in err
