"""Citable results: the environment of every row, old-schema files, provenance warnings, jdr cite, CITATION.cff."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

import jdr
from benchmark.bench import COLUMNS, COLUMNS_V1, YORK_DATASET_ID, environment_path, parse_method_spec, read_results
from benchmark.leaderboard import leaderboard, load_results, render
from jdr.citations import REFERENCES
from jdr.cli import main
from jdr.environment import capture, environment_id
from jdr.errors import JdrInputError

REPO = Path(__file__).resolve().parents[2]
PLUGIN = '''
import jdr

def cited(bayer, map_x, map_y, pattern, sigma):
    """bilinear, with a reference of its own"""
    return jdr.rectify(bayer, map_x, map_y, method="bilinear", pattern=pattern)

cited.cite = "@misc{myplugin2026, title = {My plugin}, author = {Doe, Jane}, year = {2026}}"
'''


def _bench(data, out, *extra):
    assert main(["bench", "--data", str(data), "--scenes", "smooth", "--frames", "1", "--quiet", "--out", str(out)]
                + list(extra)) == 0


def test_every_row_names_its_environment_and_the_sidecar_spells_it_out(tiny_dataset, tmp_path):
    out = tmp_path / "run.csv"
    _bench(tiny_dataset, out, "--methods", "bilinear,hql", "--sigmas", "0,5")
    rows = read_results(out)
    env = capture()
    assert {r["env_id"] for r in rows} == {environment_id(env)}
    sidecar = json.loads(environment_path(out).read_text())
    assert sidecar["format"] == "jdr-env/1" and sidecar["environments"] == {environment_id(env): env}
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")], "no temporary file left"
    assert out.read_text().splitlines()[0] == ",".join(COLUMNS)


def _as_schema_1(path):
    """Rewrite a bench CSV as jdr 0.1.0 wrote it: no env_id column."""
    with path.open() as handle:
        rows = list(csv.DictReader(handle))
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, COLUMNS_V1, lineterminator="\n", extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    environment_path(path).unlink(missing_ok=True)
    return rows


def test_old_schema_reads_and_is_upgraded_when_completed(tiny_dataset, tmp_path, capsys):
    out = tmp_path / "old.csv"
    _bench(tiny_dataset, out, "--methods", "bilinear", "--sigmas", "0")
    old = _as_schema_1(out)
    before = out.read_bytes()
    assert [(r["env_id"], r["protocol"], r["noise"]) for r in read_results(out)] == [("", "srgb", "")]
    board = leaderboard(load_results([out]))
    assert "carry no environment" in render(board)  # said, not failed
    _bench(tiny_dataset, out, "--methods", "bilinear", "--sigmas", "0")  # nothing to do: untouched
    assert out.read_bytes() == before
    capsys.readouterr()
    _bench(tiny_dataset, out, "--methods", "bilinear", "--sigmas", "0,5")
    assert "rewritten with the new columns" in capsys.readouterr().out
    rows = read_results(out)
    assert out.read_text().splitlines()[0] == ",".join(COLUMNS)
    assert [(r["sigma"], r["psnr"], r["env_id"]) for r in rows] == [
        (old[0]["sigma"], old[0]["psnr"], ""), ("5", rows[1]["psnr"], environment_id(capture()))]
    assert {r["protocol"] for r in rows} == {"srgb"}  # the old row, rewritten, says so


def test_leaderboard_flags_mixed_environments_and_dirty_trees(tiny_dataset, tmp_path):
    out = tmp_path / "run.csv"
    _bench(tiny_dataset, out, "--methods", "bilinear", "--sigmas", "0,5")
    with out.open() as handle:
        rows = list(csv.DictReader(handle))
    env = capture()
    other = dict(env, packages=dict(env["packages"], numpy="1.26.4"))
    rows[0]["git_rev"] = "abc1234567"
    rows[1]["env_id"], rows[1]["git_rev"] = environment_id(other), "abc1234567+dirty"
    with out.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, COLUMNS, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    sidecar = json.loads(environment_path(out).read_text())
    sidecar["environments"][environment_id(other)] = other
    environment_path(out).write_text(json.dumps(sidecar))
    text = render(leaderboard(load_results([out])))
    assert "rows from 2 software environments" in text
    assert f"numpy ({env['packages']['numpy']} / 1.26.4)" in text or f"numpy (1.26.4 / {env['packages']['numpy']})" in text
    assert "1 of 2 rows were computed from a working tree with uncommitted changes" in text
    clean = tmp_path / "clean.csv"
    _bench(tiny_dataset, clean, "--methods", "bilinear", "--sigmas", "0")
    assert "software environments" not in render(leaderboard(load_results([clean])))


def test_the_same_rows_in_two_files_of_two_versions_are_named_not_merged_silently(tiny_dataset, tmp_path):
    """Issue 46, item 11: one key in two CSVs, one stamped 0.1.0, was merged without a word."""
    new, old = tmp_path / "new.csv", tmp_path / "old.csv"
    _bench(tiny_dataset, new, "--methods", "bilinear", "--sigmas", "0")
    with new.open() as handle:
        rows = list(csv.DictReader(handle))
    for row in rows:
        row["jdr_version"] = "0.1.0"
    with old.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, COLUMNS, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    environment_path(old).write_text(environment_path(new).read_text())
    text = render(leaderboard(load_results([new, old])))
    assert (f"{len(rows)} rows are in more than one file (new.csv, old.csv): the last file's row is kept, though the "
            f"rows were made by different jdr versions (0.1.0, {rows and __import__('jdr').__version__})") in text
    assert "more than one file" not in render(leaderboard(load_results([new])))


def test_cite_lists_the_references_of_every_method(tiny_dataset, tmp_path, capsys):
    plugin = tmp_path / "cited_plugin.py"
    plugin.write_text(PLUGIN)
    out = tmp_path / "run.csv"
    _bench(tiny_dataset, out, "--methods", f"hql,nlm,joint[config=guided],{plugin}:cited", "--sigmas", "5")
    capsys.readouterr()
    assert main(["cite", str(out)]) == 0
    text = capsys.readouterr().out
    for key in ("jdr", "lan2020thesis", "lan2020arxiv", "malvar2004", "buades2005", "wang2004ssim",
                "sharma2005ciede2000", "vanderwalt2014skimage", "colour_demosaicing", "blender", "myplugin2026"):
        assert "{" + key + "," in text, key
    for key in ("menon2007", "dabov2007", "york2020dataset"):  # not used here
        assert "{" + key + "," not in text, key
    # jdr's entry names the release the rows come from, and the repository
    rows = read_results(out)
    (rev,), (env,), (dataset_id,) = ({r[c] for r in rows} for c in ("git_rev", "env_id", "dataset_id"))
    jdr_entry = text[text.index("@software{jdr,"):].split("\n}\n")[0]
    assert f"version = {{{jdr.__version__}}}" in jdr_entry and f"revision {rev}" in jdr_entry
    assert f"environment {env}" in jdr_entry and dataset_id in jdr_entry
    assert "url = {https://github.com/" in jdr_entry
    cff = tmp_path / "refs.cff"
    assert main(["cite", str(out), "--format", "cff", "--out", str(cff)]) == 0
    document = cff.read_text()
    assert f'version: "{jdr.__version__}"' in document and 'repository-code: "https://github.com/' in document
    assert (f'commit: "{rev}"' in document) != rev.endswith("+dirty")  # a commit only when there is one
    _validate_cff(cff)


def test_cite_york_and_cff_output_validates(tmp_path, capsys):
    rows = [dict(zip(COLUMNS, [""] * len(COLUMNS)), dataset="york", dataset_id=YORK_DATASET_ID, scene="Teddy",
                 frame="0001", sigma="0", method="menon2007", map_kind="fov160to16mm512px", seed="0",
                 pattern="RGGB", status="ok", psnr="30", ssim="0.9", seconds="0.1")]
    path = tmp_path / "york.csv"
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, COLUMNS, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    assert main(["cite", str(path)]) == 0
    text = capsys.readouterr().out
    assert "{york2020dataset," in text and "{menon2007," in text and "{blender," not in text
    cff = tmp_path / "refs.cff"
    assert main(["cite", str(path), "--format", "cff", "--out", str(cff)]) == 0
    _validate_cff(cff)
    assert "Menon" in cff.read_text()
    assert main(["cite", str(path), "--format", "ris"]) == 2
    assert "--format must be one of bibtex, cff" in capsys.readouterr().err


def _validate_cff(path):
    tool = Path(sys.executable).parent / "cffconvert"
    if not tool.exists():
        pytest.skip("cffconvert is not installed (pip install -e '.[test]')")
    done = subprocess.run([str(tool), "--validate", "-i", str(path)], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr


def test_citation_cff_validates_and_names_this_version():
    _validate_cff(REPO / "CITATION.cff")
    text = (REPO / "CITATION.cff").read_text()
    assert f"version: {jdr.__version__}" in text and REFERENCES["jdr"]["version"] == jdr.__version__
    assert REFERENCES["jdr"]["title"] in text
    for title in (REFERENCES["lan2020thesis"]["title"], REFERENCES["york2020dataset"]["title"]):
        assert title in text


def _rewrite_params(path, method, params):
    """Make ``method``'s rows look written by a jdr whose defaults resolved differently."""
    with path.open() as handle:
        rows = list(csv.DictReader(handle))
    for row in rows:
        if row["method"] == method:
            row["params"] = params
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, COLUMNS, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    return rows


def test_rows_of_a_changed_default_are_refused_or_redone_never_mixed(tiny_dataset, tmp_path, capsys):
    out = tmp_path / "run.csv"
    _bench(tiny_dataset, out, "--methods", "hql,joint", "--sigmas", "0,5")
    rows = read_results(out)
    recorded = {r["method"]: json.loads(r["params"]) for r in rows}
    assert len(recorded["joint"]["resolved"]) == 12 and "resolved" not in recorded["hql"]
    # jdr 0.1 recorded joint as {"backend": "auto", "config": "auto"}: the name of a default, not the default
    old = _rewrite_params(out, "joint", '{"backend": "auto", "config": "auto", "vst": true}')
    before = out.read_bytes()
    capsys.readouterr()
    assert main(["bench", "--data", str(tiny_dataset), "--scenes", "smooth", "--frames", "1", "--quiet",
                 "--methods", "hql,joint", "--sigmas", "0,5,10", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(out) in err and "2 row(s) are stale" in err and "--redo-changed" in err
    assert "2 of 'joint': options differ (resolved)" in err
    assert out.read_bytes() == before  # refused: nothing added, nothing lost
    # --redo-changed whose selection misses one changed row (sigma 5) is refused too
    assert main(["bench", "--data", str(tiny_dataset), "--scenes", "smooth", "--frames", "1", "--quiet",
                 "--methods", "joint", "--sigmas", "0", "--redo-changed", "--out", str(out)]) == 2
    assert "outside this selection" in capsys.readouterr().err and out.read_bytes() == before
    _bench(tiny_dataset, out, "--methods", "hql,joint", "--sigmas", "0,5,10", "--redo-changed")
    new = read_results(out)
    assert len(new) == 6 and len({r["params"] for r in new if r["method"] == "joint"}) == 1
    assert {r["params"] for r in new if r["method"] == "joint"} == {rows[1]["params"]}
    hql_before = [(r["sigma"], r["psnr"], r["params"]) for r in old if r["method"] == "hql"]
    assert [(r["sigma"], r["psnr"], r["params"]) for r in new if r["method"] == "hql" and r["sigma"] != "10"] \
        == hql_before  # the unchanged method's rows are kept as they were
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")], "no temporary file left"


def _rewrite_column(path, column, value, method=None):
    with path.open() as handle:
        rows = list(csv.DictReader(handle))
    for row in rows:
        if method is None or row["method"] == method:
            row[column] = value
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, COLUMNS, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)


def test_rows_of_another_version_are_stale_and_marked(tiny_dataset, tmp_path, capsys):
    """A built-in method's rows made by another jdr version before rows recorded their code's digest: refused,
    marked, cited as such, redone. (A row with the digest is judged by it: ``test_release``.)"""
    from benchmark.cite import collect

    out = tmp_path / "run.csv"
    _bench(tiny_dataset, out, "--methods", "bilinear,hql", "--sigmas", "0")
    board = leaderboard(load_results([out]))
    assert set(board["stale"]) == {0} and "(stale)" not in render(board)
    _rewrite_column(out, "jdr_version", "0.0.9", method="hql")
    with out.open() as handle:
        hql = next(r for r in csv.DictReader(handle) if r["method"] == "hql")
    params = json.loads(hql["params"])
    params.pop("code_sha256")
    _rewrite_column(out, "params", json.dumps(params, sort_keys=True), method="hql")
    before = out.read_bytes()
    capsys.readouterr()
    assert main(["bench", "--data", str(tiny_dataset), "--scenes", "smooth", "--frames", "1", "--quiet", "--methods",
                 "bilinear,hql", "--sigmas", "0,5", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"1 of 'hql': made by jdr 0.0.9 (this is {jdr.__version__})" in err and out.read_bytes() == before
    text = render(leaderboard(load_results([out])))
    assert "| hql (stale) " in text and "| bilinear " in text and "| bilinear (stale)" not in text
    assert "1 of 2 rows are stale" in text and "made by jdr 0.0.9" in text
    assert any("1 of 2 rows are stale" in n for n in collect([out]).notes)
    _bench(tiny_dataset, out, "--methods", "bilinear,hql", "--sigmas", "0,5", "--redo-changed")
    assert {r["jdr_version"] for r in read_results(out)} == {jdr.__version__}
    assert "(stale)" not in render(leaderboard(load_results([out])))


def test_the_training_table_marks_a_method_whose_rows_are_stale(tiny_dataset, tmp_path):
    """The trained-models table averages what its CSVs hold; a method with rows of other code is marked, not hidden."""
    from benchmark.studies import training_table

    out = tmp_path / "run.csv"
    _bench(tiny_dataset, out, "--methods", "bilinear,hql", "--sigmas", "0")
    with out.open() as handle:
        hql = next(r for r in csv.DictReader(handle) if r["method"] == "hql")
    params = json.loads(hql["params"])
    params.pop("code_sha256")
    _rewrite_column(out, "params", json.dumps(params, sort_keys=True), method="hql")
    _rewrite_column(out, "jdr_version", "0.0.9", method="hql")
    table = tmp_path / "training.csv"
    assert training_table.main(["--york", str(out), "--set", f"tiny={out}", "--out", str(table)]) == 0
    summary = {(r["set"], r["method"]): r for r in csv.DictReader(table.open())}
    rows = {r["method"]: r for r in read_results(out)}
    for name in ("york", "tiny"):
        assert summary[(name, "hql")]["stale"] == "1" and summary[(name, "bilinear")]["stale"] == "0"
        assert float(summary[(name, "hql")]["psnr"]) == pytest.approx(float(rows["hql"]["psnr"]), abs=1e-4)
    text = table.with_suffix(".md").read_text()
    assert text.count("| `hql` (stale) |") == 2 and "| `bilinear` |" in text and "`bilinear` (stale)" not in text
    assert text.count("Stale rows, marked (stale): 1, of `hql`: not what") == 2

EDITABLE_PLUGIN = """
import cv2

def rectify(bayer, map_x, map_y, pattern, sigma, *, gain=1.0):
    rgb = cv2.cvtColor((bayer * 65535).astype("uint16"), cv2.COLOR_BayerBG2RGB).astype("float32") / 65535
    return cv2.remap(rgb * gain, map_x, map_y, cv2.INTER_LINEAR)
"""


def test_an_edited_plugin_is_stale_and_two_spellings_are_one_method(tiny_dataset, tmp_path, capsys, monkeypatch):
    folder = tmp_path / "plugins"
    folder.mkdir()
    plugin = folder / "mine.py"
    plugin.write_text(EDITABLE_PLUGIN + "rectify.name = 'mine'\n")
    out = tmp_path / "run.csv"
    monkeypatch.chdir(tmp_path)
    # one run names the file relatively, the next absolutely: one method, no new rows
    _bench(tiny_dataset, out, "--methods", "plugins/mine.py:rectify", "--sigmas", "0")
    _bench(tiny_dataset, out, "--methods", f"{plugin}:rectify", "--sigmas", "0")
    _bench(tiny_dataset, out, "--methods", "./plugins/../plugins/mine.py:rectify[gain=1.0]", "--sigmas", "0")
    rows = read_results(out)
    assert {r["method"] for r in rows} == {"mine", "mine[gain=1.0]"} and len(rows) == 2
    assert len(leaderboard(load_results([out]))) == 2
    # the edited plugin's old rows are stale: refused, then recomputed
    plugin.write_text(EDITABLE_PLUGIN.replace("rgb * gain", "rgb * gain * 0.5") + "rectify.name = 'mine'\n")
    script = (f"import sys; from jdr.cli import main; sys.exit(main(['bench', '--data', {str(tiny_dataset)!r}, "
              "'--scenes', 'smooth', '--frames', '1', '--quiet', '--methods', 'plugins/mine.py:rectify', "
              f"'--sigmas', '0', '--out', {str(out)!r}]"
              "+ sys.argv[1:]))")
    refused = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True)
    assert refused.returncode == 2 and "1 of 'mine': its plugin's source changed" in refused.stderr
    stale = leaderboard(load_results([out]))
    assert int(stale.loc[stale["method"] == "mine", "stale"].iloc[0]) == 1
    redone = subprocess.run([sys.executable, "-c", script, "--redo-changed"], cwd=tmp_path, capture_output=True,
                            text=True)
    assert redone.returncode == 0, redone.stderr
    after = {r["frame"] + r["scene"]: float(r["psnr"]) for r in read_results(out) if r["method"] == "mine"}
    before = {r["frame"] + r["scene"]: float(r["psnr"]) for r in rows if r["method"] == "mine"}
    assert after.keys() == before.keys() and all(after[k] < before[k] - 1 for k in after)  # half as bright
    # a plugin without a declared name is FILE_STEM:FUNCTION, and a declared name cannot be a built-in's
    plugin.write_text(EDITABLE_PLUGIN)
    assert parse_method_spec(f"{plugin}:rectify").label == "mine:rectify"
    (folder / "bad.py").write_text(EDITABLE_PLUGIN + "rectify.name = 'hql'\n")
    with pytest.raises(JdrInputError, match="the declared name 'hql' is a built-in method's"):
        parse_method_spec(f"{folder / 'bad.py'}:rectify")


def test_leaderboard_says_when_one_name_holds_several_configurations(tiny_dataset, tmp_path):
    out = tmp_path / "run.csv"
    _bench(tiny_dataset, out, "--methods", "bilinear", "--sigmas", "0,5")
    assert "option records" not in render(leaderboard(load_results([out])))
    with out.open() as handle:
        rows = list(csv.DictReader(handle))
    rows[0]["params"] = '{"interpolation": "cubic"}'
    with out.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, COLUMNS, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    assert "the rows of 'bilinear' ran with 2 different option records" in render(leaderboard(load_results([out])))


def test_leaderboard_frames_ranks_methods_on_the_same_pairs(tiny_dataset, tmp_path, capsys):
    out = tmp_path / "run.csv"
    assert main(["bench", "--data", str(tiny_dataset), "--scenes", "smooth", "--quiet", "--methods", "bilinear",
                 "--sigmas", "0", "--out", str(out)]) == 0
    assert main(["bench", "--data", str(tiny_dataset), "--scenes", "smooth", "--frames", "1", "--quiet",
                 "--methods", "hql", "--sigmas", "0", "--out", str(out)]) == 0
    rows = read_results(out)
    everything = leaderboard(load_results([out]))
    assert set(zip(everything["method"], everything["n"])) == {("bilinear", 2), ("hql", 1)}
    first = leaderboard(load_results([out]), frames={1})
    assert set(zip(first["method"], first["n"])) == {("bilinear", 1), ("hql", 1)}
    bilinear_1 = next(float(r["psnr"]) for r in rows if r["method"] == "bilinear" and r["frame"] == "0001")
    assert abs(float(first.loc[first["method"] == "bilinear", "psnr"].iloc[0]) - bilinear_1) < 1e-9
    capsys.readouterr()
    assert main(["leaderboard", str(out), "--frames", "7"]) == 2
    assert "no rows of frames 7" in capsys.readouterr().err
