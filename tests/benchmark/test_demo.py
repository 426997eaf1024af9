"""make demo's whole story (render, calibrate, bench, leaderboard, report) on the tiny preset."""

import hashlib
import json

import pytest

import jdr
from benchmark.bench import DEFAULT_METHODS, read_results
from benchmark.demo import run


def test_demo_runs_the_whole_story_and_resumes(tmp_path, capsys):
    pytest.importorskip("bpy", reason="bpy (Blender) is not installed")
    out = tmp_path / "demo"
    assert run(out, preset="tiny") == 0
    text = capsys.readouterr().out
    rows = read_results(out / "results.csv")
    scenes = {r["scene"] for r in rows}
    assert len(rows) == len(scenes) * 5 * len(DEFAULT_METHODS) and all(r["status"] == "ok" for r in rows)
    assert {r["map_kind"] for r in rows} == {"calibrated"}
    assert (out / "calibration.h5").is_file() and (out / "leaderboard.md").is_file()
    assert (out / "report" / "index.html").is_file() and len(list((out / "report").glob("panel_*.png"))) == 2
    assert "sigma = 15" in text and "report/index.html" in text
    before = (out / "results.csv").read_bytes()
    drawn = (out / "report" / "index.html").stat().st_mtime_ns
    assert run(out, preset="tiny") == 0  # a re-run reuses renders, rows and the report drawn from them
    text = capsys.readouterr().out
    assert "0 rows written" in text and (out / "results.csv").read_bytes() == before
    assert "is up to date" in text and (out / "report" / "index.html").stat().st_mtime_ns == drawn
    # kept only for these rows and this jdr: other rows, or another version, draw it again
    assert json.loads((out / ".report.json").read_text()) == {"results_sha256": hashlib.sha256(before).hexdigest(),
                                                               "jdr": jdr.__version__}
