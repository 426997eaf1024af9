"""jdr bench: rows, resume after a kill, seeds, failures, plugins, bad input."""

import csv
import hashlib
import json
import math
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from benchmark.bench import COLUMNS, KEY, YORK_DATASET_ID, BenchConfig, parse_method_spec, read_results, run_bench
from jdr.cfa import mosaic
from jdr.cli import main
from jdr.datasets import PairedDataset
from jdr.methods import _registry
from jdr.metrics import ciede2000, psnr, ring_psnr, ssim
from jdr.noise import awgn

SCENES = ("planes", "smooth")  # the tiny_dataset fixture (conftest.py)

REPO = Path(__file__).resolve().parents[2]

SLOW_PLUGIN = '''
import time
import jdr

def slow_bilinear(bayer, map_x, map_y, pattern, sigma, *, delay=0.25):
    """bilinear, slowly: gives a test time to kill the run mid-way."""
    time.sleep(delay)
    return jdr.rectify(bayer, map_x, map_y, method="bilinear", pattern=pattern)
'''

BROKEN_PLUGIN = '''
import numpy as np

def raises(bayer, map_x, map_y, pattern, sigma):
    raise ValueError("this plugin always fails")

def wrong_shape(bayer, map_x, map_y, pattern, sigma):
    return np.zeros((5, 5, 3), np.float32)
'''


def _keys(rows):
    keys = [tuple(r[k] for k in KEY) for r in rows]
    assert len(keys) == len(set(keys)), "duplicate rows"
    return keys


def _scores(rows):
    return {tuple(r[k] for k in KEY): (r["status"], r["psnr"], r["ssim"]) for r in rows}


def test_rows_match_an_independent_computation(tiny_dataset, tmp_path):
    out = tmp_path / "run.csv"
    assert main(["bench", "--data", str(tiny_dataset), "--methods", "bilinear,hql,nlm", "--sigmas", "0,10",
                 "--quiet", "--out", str(out)]) == 0
    rows = read_results(out)
    assert len(rows) == 2 * 2 * 2 * 3
    assert set(_keys(rows)) == {(tiny_dataset.name, s, f"{i:04d}", sigma, m, "calibrated", "0", "srgb", "")
                                for s in SCENES for i in (1, 2) for sigma in ("0", "10")
                                for m in ("bilinear", "hql", "nlm")}
    assert all(r["status"] == "ok" and r["error"] == "" for r in rows)
    assert {r["git_rev"] for r in rows} != {""} and {r["jdr_version"] for r in rows} != {""}
    params = json.loads(rows[0]["params"])
    assert re.fullmatch(r"[0-9a-f]{16}", params.pop("code_sha256")) and params == {"interpolation": "linear"}
    codes = {r["method"]: json.loads(r["params"])["code_sha256"] for r in rows}
    assert codes["bilinear"] == codes["hql"] != codes["nlm"]  # one module's methods share it; NLM owns buades2005
    assert {(r["height"], r["width"]) for r in rows} == {("64", "64")}

    # Recompute two rows with the library directly: mosaic, seeded noise, rectify, score.
    data = PairedDataset(tiny_dataset, map_kind="calibrated")
    import jdr
    for row in (rows[0], rows[-1]):
        pair = data.load(row["scene"], row["frame"])
        bayer = awgn(mosaic(pair.fisheye), float(row["sigma"]), 0, image_id=f"{row['scene']}/{row['frame']}")
        image = jdr.rectify(bayer, pair.map.map_x, pair.map.map_y, method=row["method"], sigma=float(row["sigma"]))
        assert float(row["psnr"]) == pytest.approx(psnr(pair.pinhole, image, pair.map.mask()), abs=1e-3)
        assert float(row["ssim"]) == pytest.approx(ssim(pair.pinhole, image, pair.map.mask()), abs=1e-4)
        assert float(row["ciede2000"]) == pytest.approx(ciede2000(pair.pinhole, image, pair.map.mask()), abs=1e-3)
        rings = ring_psnr(pair.pinhole, image, pair.map.mask())
        assert [float(row[c]) for c in ("psnr_centre", "psnr_middle", "psnr_periphery")] == pytest.approx(
            rings, abs=1e-3)
    by_method = {m: np.mean([float(r["psnr"]) for r in rows if r["method"] == m and r["sigma"] == "10"])
                 for m in ("bilinear", "nlm")}
    assert by_method["nlm"] > by_method["bilinear"]  # the denoiser earns its place at sigma 10


def test_rerun_skips_present_rows(tiny_dataset, tmp_path):
    out = tmp_path / "run.csv"
    args = ["bench", "--data", str(tiny_dataset), "--methods", "bilinear", "--sigmas", "0", "--quiet", "--out",
            str(out)]
    assert main(args) == 0
    before = out.read_bytes()
    assert main(args) == 0
    assert out.read_bytes() == before
    assert main(args[:-3] + ["--sigmas", "0,5", "--quiet", "--out", str(out)]) == 0
    rows = read_results(out)
    assert len(rows) == 8 and out.read_bytes().startswith(before)


def test_kill_and_resume_equals_one_uninterrupted_run(tiny_dataset, tmp_path):
    plugin = tmp_path / "slow_plugin.py"
    plugin.write_text(SLOW_PLUGIN)
    methods = f"hql,{plugin}:slow_bilinear"
    common = ["bench", "--data", str(tiny_dataset), "--methods", methods, "--sigmas", "0,15", "--quiet"]

    reference = tmp_path / "reference.csv"
    assert main(common + ["--out", str(reference)]) == 0

    killed = tmp_path / "killed.csv"
    process = subprocess.Popen([sys.executable, "-m", "jdr.cli"] + common + ["--out", str(killed)], cwd=REPO,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if killed.exists() and killed.read_text().count("\n") >= 5:  # header + 4 rows
            break
        time.sleep(0.05)
    process.send_signal(signal.SIGKILL)
    process.wait()
    partial = read_results(killed)
    assert 4 <= len(partial) < 16, "the kill should land mid-run"

    assert main(common + ["--out", str(killed)]) == 0
    resumed = read_results(killed)
    assert sorted(_keys(resumed)) == sorted(_keys(read_results(reference)))
    assert _scores(resumed) == _scores(read_results(reference))


@pytest.mark.parametrize("workers", [1, 2])
def test_kill_at_random_moments_then_resume(tiny_dataset, tmp_path, workers):
    """SIGKILL at seeded random moments (before the header, mid-row, near the end): the file always
    reads as a valid CSV, and a re-run gives exactly the rows of an uninterrupted run, no key twice."""
    plugin = tmp_path / "slow_plugin.py"
    plugin.write_text(SLOW_PLUGIN)
    common = ["bench", "--data", str(tiny_dataset), "--methods", f"hql,{plugin}:slow_bilinear[delay=0.05]",
              "--sigmas", "0,15", "--workers", str(workers), "--quiet"]
    reference = tmp_path / "reference.csv"
    start = time.monotonic()
    assert main(common + ["--out", str(reference)]) == 0
    duration = time.monotonic() - start + 1.5  # and the start of a fresh interpreter
    expected = _scores(read_results(reference))
    rng = np.random.default_rng(11 + workers)
    thirds = np.linspace(0.3, duration, 4)  # one seeded moment in each third of the run: early, mid-run, late
    for attempt, delay in enumerate(rng.uniform(thirds[:-1], thirds[1:])):
        killed = tmp_path / f"killed{attempt}.csv"
        process = subprocess.Popen([sys.executable, "-m", "jdr.cli"] + common + ["--out", str(killed)], cwd=REPO,
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(delay)
        process.send_signal(signal.SIGKILL)
        process.wait()
        if killed.exists():
            _keys(read_results(killed))  # valid, no duplicates, whatever moment the kill hit
        assert main(common + ["--out", str(killed)]) == 0
        resumed = read_results(killed)
        assert sorted(_keys(resumed)) == sorted(expected) and _scores(resumed) == expected, f"kill at {delay:.2f} s"


def test_torn_last_line_is_cut_and_recomputed(tiny_dataset, tmp_path):
    out = tmp_path / "run.csv"
    args = ["bench", "--data", str(tiny_dataset), "--methods", "bilinear", "--sigmas", "5", "--quiet",
            "--out", str(out)]
    assert main(args) == 0
    complete = out.read_bytes()
    lines = complete.splitlines(keepends=True)
    out.write_bytes(b"".join(lines[:-1]) + lines[-1][:20])  # a kill in the middle of the last write
    assert len(read_results(out)) == len(lines) - 2  # readers ignore the torn line
    assert main(args) == 0
    assert out.read_bytes().startswith(b"".join(lines[:-1]))  # finished rows untouched
    assert _scores(read_results(out)) == _scores([dict(zip(COLUMNS, r)) for r in csv.reader(
        complete.decode().splitlines()[1:])])


def test_same_seed_same_scores_other_seed_other_noise(tiny_dataset, tmp_path):
    def run(name, seed):
        out = tmp_path / name
        run_bench(BenchConfig(root=str(tiny_dataset), out=str(out), methods=("bilinear", "joint"), sigmas=(15,),
                              seed=seed, progress=False))
        return {tuple(r[k] for k in KEY if k != "seed"): (r["psnr"], r["ssim"]) for r in read_results(out)}

    first, again, other = run("a.csv", 7), run("b.csv", 7), run("c.csv", 8)
    assert first == again
    assert all(first[k] != other[k] for k in first)


def test_workers_give_the_same_rows(tiny_dataset, tmp_path):
    serial, parallel = tmp_path / "serial.csv", tmp_path / "parallel.csv"
    common = ["bench", "--data", str(tiny_dataset), "--methods", "bilinear,joint", "--sigmas", "10", "--quiet"]
    assert main(common + ["--out", str(serial)]) == 0
    assert main(common + ["--workers", "2", "--out", str(parallel)]) == 0
    assert _scores(read_results(parallel)) == _scores(read_results(serial))


def test_failing_plugins_are_recorded_and_the_run_goes_on(tiny_dataset, tmp_path):
    plugin = tmp_path / "broken_plugin.py"
    plugin.write_text(BROKEN_PLUGIN)
    out = tmp_path / "run.csv"
    assert main(["bench", "--data", str(tiny_dataset), "--methods", f"bilinear,{plugin}:raises,{plugin}:wrong_shape",
                 "--sigmas", "0", "--quiet", "--out", str(out)]) == 0
    rows = read_results(out)
    assert len(rows) == 12
    status = {r["method"].rsplit(":", 1)[-1]: r for r in rows}
    assert status["bilinear"]["status"] == "ok"
    assert status["raises"]["status"] == "failed" and "this plugin always fails" in status["raises"]["error"]
    assert status["wrong_shape"]["status"] == "failed" and "(5, 5, 3)" in status["wrong_shape"]["error"]
    assert all(r["psnr"] == "" for r in rows if r["status"] == "failed")
    # --retry-failed runs them again (they fail again) without duplicating rows
    assert main(["bench", "--data", str(tiny_dataset), "--methods", f"bilinear,{plugin}:raises,{plugin}:wrong_shape",
                 "--sigmas", "0", "--quiet", "--retry-failed", "--out", str(out)]) == 0
    assert len(_keys(read_results(out))) == 12


def test_example_plugin_from_the_readme(tiny_dataset, tmp_path):
    out = tmp_path / "run.csv"
    spec = f"{REPO / 'examples' / 'plugin_method.py'}:vng_rectify"
    assert main(["bench", "--data", str(tiny_dataset), "--methods", f"bilinear,{spec}", "--sigmas", "0,10",
                 "--quiet", "--out", str(out)]) == 0
    all_rows = read_results(out)
    rows = [r for r in all_rows if r["method"] == "vng"]  # the name it declares
    assert len(rows) == 8 and all(r["status"] == "ok" for r in rows)
    params = json.loads(rows[0]["params"])
    source = hashlib.sha256((REPO / "examples" / "plugin_method.py").read_bytes()).hexdigest()[:16]
    assert params == {"median": 3, "plugin": spec, "source_sha256": source}

    def mean(method):
        return np.mean([float(r["psnr"]) for r in all_rows if r["method"] == method and r["sigma"] == "0"])

    assert mean("vng") > mean("bilinear") + 0.5  # VNG demosaicks better than bilinear on clean input


def test_a_long_first_run_of_a_plugin_suggests_one_frame_first(tiny_dataset, tmp_path, monkeypatch, capsys):
    import benchmark._specs as specs

    monkeypatch.setattr(specs, "FIRST_TRY_ROWS", 6)
    spec = f"{REPO / 'examples' / 'plugin_method.py'}:vng_rectify"
    out = tmp_path / "run.csv"
    assert main(["bench", "--data", str(tiny_dataset), "--methods", f"bilinear,{spec}", "--sigmas", "0,10",
                 "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "16 rows to run, 8 of" in err and "try it on one frame first (--max-frames 1" in err
    # the plugin has rows now, and built-in methods without options never get the hint
    assert main(["bench", "--data", str(tiny_dataset), "--methods", f"hql,{spec}", "--sigmas", "0,10,15",
                 "--out", str(out)]) == 0
    assert "try it on one frame" not in capsys.readouterr().err
    assert main(["bench", "--data", str(tiny_dataset), "--methods", "nlm[h_ratio=0.8]", "--sigmas", "0,10",
                 "--max-frames", "1", "--out", str(out)]) == 0
    assert "try it on one frame" not in capsys.readouterr().err  # already one frame


def test_entry_point_plugins_are_found(tmp_path, monkeypatch):
    """A package that declares a ``jdr.methods`` entry point: its method is listed and callable by name."""
    (tmp_path / "my_jdr_plugin.py").write_text("from jdr.methods.baselines import demosaick\n"
                                               "from jdr.maps import remap\n"
                                               "def rectify(bayer, map_x, map_y, pattern, sigma):\n"
                                               "    '''menon then remap, as a plugin'''\n"
                                               "    return remap(demosaick(bayer, pattern, algorithm='menon2007'),"
                                               " map_x, map_y)\n")
    dist = tmp_path / "my_jdr_plugin-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: my-jdr-plugin\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[jdr.methods]\nmy_menon = my_jdr_plugin:rectify\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(_registry, "_PLUGINS_LOADED", False)
    _registry._load_builtins()
    monkeypatch.setattr(_registry, "_REGISTRY", dict(_registry._REGISTRY))
    import jdr
    from jdr.synthetic import synthetic_pair

    assert "my_menon" in jdr.methods()
    fisheye, pinhole, rmap = synthetic_pair(64, 180.0, supersample=2)
    ours = jdr.rectify(mosaic(fisheye), rmap.map_x, rmap.map_y, method="my_menon")
    builtin = jdr.rectify(mosaic(fisheye), rmap.map_x, rmap.map_y, method="menon2007")
    assert np.array_equal(ours, builtin)
    assert parse_method_spec("my_menon").name == "my_menon"


@pytest.mark.parametrize("extra, message", [
    (["--methods", "nosuchmethod"], "unknown method 'nosuchmethod'"),
    (["--methods", "nosuchmodule_xyz:f"], "cannot import module"),
    (["--methods", "joint[nosuch=1]"], "no option nosuch"),
    (["--sigmas", "-5"], "--sigmas must be numbers >= 0"),
    (["--scenes", "nowhere"], "no scene nowhere"),
    (["--frames", "99"], "selection (scenes, frames) is empty"),
    (["--frames", "a-b"], "--frames wants numbers"),
    (["--pattern", "XXXX"], "pattern"),
    (["--workers", "0"], "--workers must be >= 1"),
])
def test_bad_input_is_one_line_and_exit_2(tiny_dataset, tmp_path, capsys, extra, message):
    out = tmp_path / "run.csv"
    code = main(["bench", "--data", str(tiny_dataset), "--quiet", "--out", str(out)] + extra)
    err = capsys.readouterr().err
    assert code == 2 and message in err and err.count("\n") == 1
    assert not out.exists() or len(read_results(out)) == 0


def test_foreign_csvs_are_refused_and_kept(tiny_dataset, tmp_path, capsys):
    other = tmp_path / "other.csv"
    other.write_text("a,b,c\n1,2,3\n")
    assert main(["bench", "--data", str(tiny_dataset), "--methods", "bilinear", "--quiet", "--out", str(other)]) == 2
    assert "not a jdr bench CSV of this schema" in capsys.readouterr().err
    assert other.read_text() == "a,b,c\n1,2,3\n"

    out = tmp_path / "run.csv"
    assert main(["bench", "--data", str(tiny_dataset), "--methods", "bilinear", "--sigmas", "0", "--quiet",
                 "--out", str(out)]) == 0
    with out.open() as handle:
        rows = list(csv.DictReader(handle))
    rows[0]["dataset_id"] = "0123456789abcdef"  # the same name, other files
    with out.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, COLUMNS, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    before = out.read_bytes()
    assert main(["bench", "--data", str(tiny_dataset), "--methods", "bilinear", "--sigmas", "0,5", "--quiet",
                 "--out", str(out)]) == 2
    assert "holds results of another dataset" in capsys.readouterr().err
    assert out.read_bytes() == before


def test_york_rows(york_root, tmp_path):
    out = tmp_path / "york.csv"
    assert main(["bench", "--york", str(york_root), "--methods", "bilinear", "--sigmas", "15", "--frames", "1",
                 "--quiet", "--out", str(out)]) == 0
    rows = {r["scene"]: r for r in read_results(out)}
    assert set(rows) == {"Chair", "Cigarette box", "Skull", "Teddy"}
    assert {r["dataset"] for r in rows.values()} == {"york"}
    assert {r["map_kind"] for r in rows.values()} == {"fov160to16mm512px"}
    assert {r["dataset_id"] for r in rows.values()} == {YORK_DATASET_ID}  # the constant is the real files'
    # SPEC section 5's measured sigma-15 bilinear figures (independent measurement, +-0.15 dB for the noise draw)
    for scene, expected in {"Chair": 27.78, "Cigarette box": 25.91, "Skull": 28.27, "Teddy": 27.90}.items():
        assert math.isclose(float(rows[scene]["psnr"]), expected, abs_tol=0.4), scene


def test_bench_help_lists_the_real_default_methods():
    import subprocess
    import sys

    from benchmark.bench import DEFAULT_METHODS

    help_text = subprocess.run([sys.executable, "-m", "jdr.cli", "bench", "--help"], capture_output=True,
                               text=True, check=True).stdout
    assert ",".join(DEFAULT_METHODS) in "".join(help_text.split())
