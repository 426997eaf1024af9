"""The release: one version everywhere, and ``make results`` (benchmark.release) planning, running,
resuming and checking every result file."""

import csv
import json
import re
import shutil
import tomllib
from pathlib import Path

import pytest

import jdr
from benchmark import release
from benchmark.bench import read_results
from benchmark.release import STEPS, Step, check_results, plan, run
from benchmark.revision import CODE_PATHSPEC
from jdr.citations import REFERENCES
from jdr.cli import main
from jdr.errors import JdrInputError

REPO = Path(__file__).resolve().parents[2]


def test_one_version_everywhere():
    """pyproject, the package, CITATION.cff, the changelog and jdr's own reference say one version."""
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    version = project["version"]
    assert jdr.__version__ == version and REFERENCES["jdr"]["version"] == version
    cff = (REPO / "CITATION.cff").read_text()
    assert re.search(rf"^version: {re.escape(version)}$", cff, re.M)
    released = re.search(r'^date-released: "(\d{4}-\d{2}-\d{2})"$', cff, re.M).group(1)
    changelog = (REPO / "CHANGELOG.md").read_text()
    entry = re.search(rf"^## \[{re.escape(version)}\] - (\d{{4}}-\d{{2}}-\d{{2}})$", changelog, re.M)
    assert entry, f"CHANGELOG.md has no section for {version}"
    assert entry.group(1) == released, "CITATION.cff's date-released is the changelog's date of this version"
    assert re.search(rf"^\[{re.escape(version)}\]: https://", changelog, re.M)
    # the newest released section is this version (Unreleased may sit above it)
    first = re.search(r"^## \[(\d+\.\d+\.\d+)\]", changelog, re.M).group(1)
    assert first == version
    repository = project["urls"]["Repository"]
    assert REFERENCES["jdr"]["url"] == repository and f'repository-code: "{repository}"' in cff


def test_every_result_file_belongs_to_a_step():
    """Each file committed in results/ is some step's output (or the release's own notes)."""
    outputs = {o for s in STEPS for o in s.outputs}
    committed = {p.name for p in (REPO / "results").iterdir()} - {"README.md", "RELEASE.md", "RELEASE.json"}
    assert committed <= outputs, f"no release step writes {sorted(committed - outputs)}"
    names = [s.name for s in STEPS]
    assert len(names) == len(set(names))
    for step in STEPS:
        assert set(step.needs) <= set(names), step.name
        for command in step.commands:  # every command names an existing module or the jdr CLI
            assert command.startswith(("jdr ", "python -m benchmark.")), command


def test_plan_orders_needs_first_and_skips_what_cannot_run(tmp_path):
    state = {"steps": {}}
    p = plan(["default"], state=state, version=jdr.__version__, york=None, kodak=None)
    assert [s.name for s in p.order] == ["data-default", "default"]
    assert p.seconds_left() == sum(s.estimate_s for s in p.order)
    whole = plan(None, state=state, version=jdr.__version__, york=tmp_path / "none", kodak=None)
    assert "no York dataset" in whole.skipped["york"] and whole.skipped["jointness"].startswith("needs ")
    assert "york" not in plan(["paper"], state=state, version=jdr.__version__, york=None, kodak=None).skipped
    with pytest.raises(JdrInputError, match="no step nope"):
        plan(["nope"], state=state, version=jdr.__version__, york=None, kodak=None)
    old = {"steps": {"data-default": {"status": "done", "version": "0.0.9", "source": "x", "wall_s": 5}}}
    assert plan(["default"], state=old, version=jdr.__version__, york=None, kodak=None).status["data-default"] \
        == "stale"
    source = release._source()
    done = {"status": "done", "version": jdr.__version__, "source": source, "wall_s": 5}
    by_name = {s.name: s for s in STEPS}
    current = {"steps": {"kodak24": dict(done, templates=list(by_name["kodak24"].commands))}}
    assert plan(["kodak24"], state=current, version=jdr.__version__, york=None, kodak=tmp_path).status \
        == {"kodak24": "done"}
    edited = {"steps": {"kodak24": dict(done, templates=["python -m benchmark.studies.kodak24 --other"])}}
    assert plan(["kodak24"], state=edited, version=jdr.__version__, york=None, kodak=tmp_path).status \
        == {"kodak24": "stale"}
    gone = plan(["kodak24"], state=current, version=jdr.__version__, york=None, kodak=tmp_path,
                results=tmp_path / "no-results")
    assert gone.status == {"kodak24": "missing"}


def test_the_release_digest_leaves_out_its_own_driver():
    from jdr.cluster import source_digest

    driver = ("benchmark/release.py", "benchmark/_release_code.py")  # they run commands, computing no number
    assert release._source() == source_digest(exclude=driver) != source_digest()
    assert all(any(p == f":(exclude){path}" for p in CODE_PATHSPEC) for path in driver)


def _tiny_steps(source: Path, data: str) -> tuple[Step, ...]:
    return (
        Step("data-tiny", (f"cp -r {source} {data}",), folders=(data,), estimate_s=5),
        Step("tiny", (f"jdr bench --data {data} --name tiny --methods bilinear,hql --sigmas 0 --scenes smooth "
                      "--frames 1 --quiet --out results/tiny.csv",
                      "echo ran >> counter.txt",
                      "test -f flag || { touch flag; exit 3; }",
                      "jdr leaderboard results/tiny.csv --out results/tiny_leaderboard.md"),
             outputs=("tiny.csv", "tiny.env.json", "tiny_leaderboard.md"), needs=("data-tiny",), estimate_s=10),
    )


def test_a_release_runs_resumes_and_checks_its_files(tmp_path, tiny_dataset, capsys):
    work = tmp_path / "work"
    results = work / "results"
    results.mkdir(parents=True)
    (results / "tiny.csv").write_text("an older file\n")  # superseded, never deleted
    steps = _tiny_steps(tiny_dataset, "data")
    superseded = tmp_path / "superseded"
    kwargs = dict(results=results, steps=steps, cwd=work, superseded=superseded)
    # the third command fails the first time: the step stops there and says so
    assert run(["tiny"], **kwargs) == 3
    state = json.loads((results / "RELEASE.json").read_text())
    assert state["steps"]["data-tiny"]["status"] == "done" and state["steps"]["tiny"]["status"] == "running"
    assert [p.read_text() for p in superseded.rglob("tiny.csv")] == ["an older file\n"]
    rows = read_results(results / "tiny.csv")
    assert len(rows) == 2 and {r["jdr_version"] for r in rows} == {jdr.__version__}
    # resumed: the finished commands do not run again (bench resumes itself), the rest do
    capsys.readouterr()
    assert run(["tiny"], **kwargs) == 0
    out = capsys.readouterr().out
    assert re.search(r"data-tiny +done", out) and re.search(r"\ntiny +running", out)
    assert (work / "counter.txt").read_text() == "ran\n"
    assert len(read_results(results / "tiny.csv")) == 2
    state = json.loads((results / "RELEASE.json").read_text())
    record = state["steps"]["tiny"]
    assert record["status"] == "done" and record["version"] == jdr.__version__ and record["env_id"]
    assert [c["rc"] for c in record["commands"]] == [0, 0, 0, 0] and record["wall_s"] > 0
    # done steps are skipped while the code is unchanged
    capsys.readouterr()
    assert run(["tiny"], **kwargs) == 0
    assert (work / "counter.txt").read_text() == "ran\n"
    notes = (results / "RELEASE.md").read_text()
    assert f"# Release jdr {jdr.__version__}" in notes and "| tiny | done |" in notes
    assert "jdr leaderboard results/tiny.csv" in notes and "CPUs" in notes
    assert re.search(r"\| tiny\.csv \| 2 \| " + re.escape(jdr.__version__), notes)
    # a clone has no data/: a done dataset whose folder is gone stays done while nothing to run reads it
    shutil.rmtree(work / "data")
    capsys.readouterr()
    assert run(["tiny"], **kwargs) == 0
    out = capsys.readouterr().out
    assert re.search(r"data-tiny +done", out) and re.search(r"\ntiny +done", out) and not (work / "data").exists()
    # --redo: the step again from nothing although done, its file moved aside; the dataset it reads
    # is gone, so it is rendered again first
    committed = (results / "tiny.csv").read_bytes()
    assert run(["tiny"], redo=True, **kwargs) == 0
    out = capsys.readouterr().out
    assert re.search(r"data-tiny +missing", out) and re.search(r"\ntiny +redo", out)
    assert (work / "data" / "calibration.h5").is_file() and (work / "counter.txt").read_text() == "ran\nran\n"
    assert committed in [p.read_bytes() for p in superseded.rglob("tiny.csv")]
    rows = read_results(results / "tiny.csv")
    assert len(rows) == 2 and {r["method"] for r in rows} == {"bilinear", "hql"}


def test_the_check_names_what_is_not_from_this_release(tmp_path, tiny_dataset):
    results = tmp_path / "results"
    results.mkdir()
    with open(results / "old_study.csv", "w", newline="") as handle:
        csv.writer(handle).writerows([["seed", "map_rms_px"], [0, 0.03]])
    with open(results / "other_version.csv", "w", newline="") as handle:
        csv.writer(handle).writerows([["seed", "jdr_version", "git_rev", "env_id"], [0, "0.0.9", "unknown", "e"]])
    from benchmark.studies._study import write_rows

    write_rows(results / "study.csv", [dict(seed=0, map_rms_px=0.03)])
    assert (results / "study.env.json").is_file()
    assert main(["bench", "--data", str(tiny_dataset), "--methods", "bilinear", "--sigmas", "0", "--scenes", "smooth",
                 "--quiet", "--out", str(results / "bench.csv")]) == 0
    with open(results / "bench.csv") as handle:
        rows = list(csv.DictReader(handle))
    with open(results / "stale.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, list(rows[0]), lineterminator="\n")
        writer.writeheader()
        # rows of another version whose method ran other code (a row is stale by its code digest, not its version)
        old_code = [dict(r, jdr_version="0.0.9", params=json.dumps(dict(json.loads(r["params"]), code_sha256="0" * 16)))
                    for r in rows]
        writer.writerows(old_code)
    checks = {c.name: c for c in check_results(results, jdr.__version__)}
    assert checks["old_study.csv"].problems == ["no jdr_version column (not made by a release)"]
    assert "rows of jdr 0.0.9" in checks["other_version.csv"].problems
    assert "2 stale rows" in checks["stale.csv"].problems and "rows of jdr 0.0.9" in checks["stale.csv"].problems
    for name in ("study.csv", "bench.csv"):  # made here: only uncommitted code can be held against them
        assert checks[name].versions == [jdr.__version__]
        assert all("uncommitted" in p for p in checks[name].problems), checks[name].problems


def test_make_results_prints_the_plan(capsys):
    assert release.main(["--plan", "--only", "default"]) == 0
    out = capsys.readouterr().out
    assert "release plan" in out and "data-default" in out and "left to run:" in out
    assert release.main(["--only", "nope", "--plan"]) == 2
    assert "no step nope" in capsys.readouterr().err


@pytest.mark.parametrize("only", [",", "", " , "])
def test_an_empty_only_is_refused_not_read_as_every_step(only, capsys):
    """``--only ,`` named no step; read as "all" it would start the whole release (issue 46, item 11)."""
    from benchmark.release import main

    assert main(["--only", only, "--plan"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "names no step" in err[0]


@pytest.mark.parametrize("content, message", [
    (bytes(range(256)) * 2, "unreadable release state (UnicodeDecodeError)"),
    (b'{"steps": {"york": "done"}}', "step 'york' is str, not a record"),
    (b'{"steps": {"york": {"status": "done", "wall_s": "abc"}}}', "wall_s 'abc'"),
    (b'{"steps": {"york": {"status": "running", "commands": 5}}}', "commands of type int"),
    (b'{"steps": {"york": {"status": "running", "commands": [{"command": "x"}]}}}', "without its command, rc"),
    (b'{"steps": {"york": {"status": "finished"}}}', "status 'finished'"),
])
def test_a_damaged_state_is_one_line_and_stays_as_it_was(tmp_path, capsys, content, message):
    """Issue 46, item 3: the state's structure is checked before any use, and the file is not rewritten."""
    from benchmark.release import main

    (tmp_path / "RELEASE.json").write_bytes(content)
    assert main(["--results", str(tmp_path), "--plan"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert (tmp_path / "RELEASE.json").read_bytes() == content


def test_the_check_names_a_binary_csv_instead_of_a_traceback(tmp_path, capsys):
    from benchmark.release import main

    (tmp_path / "default.csv").write_bytes(bytes(range(256)) * 4)
    assert main(["--results", str(tmp_path), "--check"]) == 1
    assert "default.csv: unreadable, not a UTF-8 CSV" in capsys.readouterr().out


def test_the_check_does_not_vouch_for_empty_files_or_unknown_revisions(tmp_path, capsys):
    """Issue 46, item 6: an empty CSV, a header-only one and rows of a revision git does not know are flagged."""
    import csv

    from benchmark.release import main

    committed = REPO / "results" / "kodak24.csv"
    header = committed.read_text().splitlines()[0]
    (tmp_path / "kodak24.csv").write_text(header + "\n")
    rows = list(csv.DictReader(committed.open(newline="")))
    rows[0]["git_rev"] = "0123456789"
    with (tmp_path / "noise_estimation.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerow(rows[0])
    (tmp_path / "empty.csv").write_text("")
    assert main(["--results", str(tmp_path), "--check"]) == 1
    out = capsys.readouterr().out
    assert "kodak24.csv: no rows" in out and "empty.csv: no rows" in out
    assert "revision 0123456789 cannot be checked here" in out


def test_sigterm_stops_the_running_command_and_its_children_and_keeps_the_state(tmp_path):
    """Issue 46, item 5: SIGTERM (a scheduler, ``timeout``) ends the driver in one line, stops the step's
    command with its own children (a bench and its workers), and leaves the step 'running' to resume."""
    import signal
    import subprocess
    import sys
    import time

    results, pids = tmp_path / "results", tmp_path / "pids"
    results.mkdir()
    # the command starts a child of its own, as jdr bench starts its workers
    child = f"sleep 120 & echo $$ $! > {pids}; wait"
    script = ("import sys\nfrom benchmark import release\n"
              f"release.STEPS = (release.Step('slow', ({child!r},), estimate_s=1),)\n"
              "release.STOP_GRACE_S = 3.0\n"
              f"sys.exit(release.main(['--results', {str(results)!r}]))\n")
    driver = subprocess.Popen([sys.executable, "-c", script], cwd=REPO, stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not (pids.is_file() and len(pids.read_text().split()) == 2) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert pids.is_file(), "the step's command did not start"
    driver.send_signal(signal.SIGTERM)
    try:
        driver.wait(timeout=30)
    finally:
        driver.kill()
    err = driver.stderr.read().strip().splitlines()
    assert driver.returncode == 143 and len(err) == 1 and "stopped by SIGTERM" in err[0], err
    def running(pid):  # a killed process may stay a zombie until its new parent reaps it
        try:
            return Path(f"/proc/{pid}/stat").read_text().split(") ")[-1][0] not in "ZX"
        except (OSError, IndexError):
            return False

    for pid in map(int, pids.read_text().split()):
        deadline = time.monotonic() + 5
        while running(pid) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not running(pid), f"process {pid} outlived the driver"
    state = json.loads((results / "RELEASE.json").read_text())
    assert state["steps"]["slow"]["status"] == "running" and state["steps"]["slow"]["commands"] == []


def test_a_read_only_results_folder_is_refused_before_anything_moves(tmp_path, capsys):
    """Issue 46, item 4: a read-only results/ failed half-way through moving the old files aside."""
    import subprocess

    from benchmark.release import Step, run

    source, results = tmp_path / "source", tmp_path / "results"
    source.mkdir()
    results.mkdir()
    (source / "old.csv").write_text("kept\n")
    if subprocess.run(["mount", "--bind", "-o", "ro", str(source), str(results)], capture_output=True).returncode:
        pytest.skip("no read-only bind mount here (needs root)")
    try:
        steps = (Step("one", ("echo ran > ran.txt",), outputs=("old.csv",)),)
        with pytest.raises(JdrInputError, match="cannot write in"):
            run(["one"], results=results, steps=steps, cwd=tmp_path, superseded=tmp_path / "superseded")
        assert (results / "old.csv").read_text() == "kept\n" and not (tmp_path / "ran.txt").exists()
        assert not (tmp_path / "superseded").exists()
    finally:
        subprocess.run(["umount", str(results)], capture_output=True)


def test_a_step_asked_for_without_its_dataset_is_one_line_and_runs_nothing(tmp_path, capsys):
    """Issue 46, item 11: ``--only york`` without the York folder was a skip, exit 1, its reason on stdout only."""
    from benchmark.release import main

    assert main(["--results", str(tmp_path), "--only", "york", "--york", str(tmp_path / "no_york")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--only york: no York dataset at" in err[0] and "nothing was run" in err[0], err
    assert not (tmp_path / "RELEASE.json").exists() and not (tmp_path / "RELEASE.md").exists()


def test_the_check_holds_each_file_to_the_digest_its_step_recorded(tmp_path, tiny_dataset, capsys):
    """Issue 46, item 6: a hand-edited PSNR, a cut file and a file of an unrecorded step are flagged."""
    work = tmp_path / "work"
    results = work / "results"
    results.mkdir(parents=True)
    steps = _tiny_steps(tiny_dataset, "data")
    kwargs = dict(results=results, steps=steps, cwd=work, superseded=tmp_path / "superseded")
    assert run(["tiny"], **kwargs) == 3 and run(["tiny"], **kwargs) == 0
    state = json.loads((results / "RELEASE.json").read_text())
    recorded = state["steps"]["tiny"]["files"]
    assert recorded["tiny.csv"]["rows"] == 2 and set(recorded) == {"tiny.csv", "tiny.env.json", "tiny_leaderboard.md"}
    assert not [c for c in check_results(results, jdr.__version__, steps=steps) if any("recorded" in p for p in
                                                                                          c.problems)]
    text = (results / "tiny.csv").read_text()
    rows = list(csv.DictReader(text.splitlines()))
    edited = text.replace(rows[0]["psnr"], f"{float(rows[0]['psnr']) + 1.0:.4f}", 1)
    (results / "tiny.csv").write_text(edited)
    checks = {c.name: c for c in check_results(results, jdr.__version__, steps=steps)}
    assert any("differs from the file step tiny recorded (2 rows" in p for p in checks["tiny.csv"].problems)
    (results / "tiny.csv").write_text(text[:-20])  # cut inside the last row
    checks = {c.name: c for c in check_results(results, jdr.__version__, steps=steps)}
    assert "its last row is cut off (a torn file)" in checks["tiny.csv"].problems
    del state["steps"]["tiny"]["files"]  # a state from before digests were recorded
    (results / "tiny.csv").write_text(text)
    checks = {c.name: c for c in check_results(results, jdr.__version__, state=state, steps=steps)}
    assert any("recorded no digest of it" in p for p in checks["tiny.csv"].problems)


def _in_process(command: str, cwd: Path) -> int:
    """A step's ``jdr`` command run in this process (so that a patched file digest reaches it)."""
    import shlex

    return main(shlex.split(command)[1:])


def test_a_change_to_one_method_reruns_only_its_rows_and_what_is_built_from_them(tmp_path, tiny_dataset, capsys,
                                                                                monkeypatch):
    from jdr.methods import _code

    results = tmp_path / "results"
    results.mkdir()
    bench = (f"jdr bench --data {tiny_dataset} --name tiny --sigmas 0,10 --scenes smooth --frames 1 --quiet "
             f"--workers 1")
    steps = (Step("both", (f"{bench} --methods bilinear,nlm --out {results}/both.csv",
                           f"jdr leaderboard {results}/both.csv --out {results}/both.md"),
                  outputs=("both.csv", "both.env.json", "both.md")),
             Step("plain", (f"{bench} --methods bilinear,hql --out {results}/plain.csv",),
                  outputs=("plain.csv", "plain.env.json")),
             Step("table", (f"jdr leaderboard {results}/both.csv --out {results}/table.md",), outputs=("table.md",),
                  needs=("both",)))
    monkeypatch.setattr(release, "_run_command", _in_process)
    kwargs = dict(results=results, steps=steps, cwd=tmp_path, superseded=tmp_path / "superseded")
    assert run(**kwargs) == 0
    before = {r["method"] + r["sigma"]: r for r in read_results(results / "both.csv")}
    plain = (results / "plain.csv").read_bytes()
    # NLM's module changes (its digest, as an edit would): only the step that runs NLM re-runs, in place
    real = _code.file_sha
    monkeypatch.setattr(_code, "file_sha", lambda path: "e" * 64 if path.name == "buades2005.py" else real(path))
    monkeypatch.setattr(release, "_source", lambda: "another digest of all the code")
    capsys.readouterr()
    p = plan(state=release.load_state(results), version=jdr.__version__, york=None, kodak=None, steps=steps,
             results=results, cwd=tmp_path)
    assert p.status == {"both": "changed", "plain": "done", "table": "changed"}
    assert "jdr/methods/buades2005.py changed" in p.reasons["both"]
    assert "needs both, which runs again in place" in p.reasons["table"]
    assert run(**kwargs) == 0
    out = capsys.readouterr().out
    assert re.search(r"both +changed .*buades2005\.py changed", out) and "runs in place" in out
    after = {r["method"] + r["sigma"]: r for r in read_results(results / "both.csv")}
    assert after.keys() == before.keys()
    for key in ("bilinear0", "bilinear10"):  # kept as they were, not recomputed
        assert after[key] == before[key]
    for key in ("nlm0", "nlm10"):  # recomputed with the new code's digest
        assert json.loads(after[key]["params"])["code_sha256"] != json.loads(before[key]["params"])["code_sha256"]
    assert (results / "plain.csv").read_bytes() == plain
    assert list((tmp_path / "superseded").rglob("both.csv"))  # a copy of the file as it was
    assert (results / "both.env.json").is_file() and list((tmp_path / "superseded").rglob("both.md"))
    state = release.load_state(results)
    assert all(release.step_status(s, state, jdr.__version__) == "done" for s in steps)
    checks = {c.name: c for c in check_results(results, jdr.__version__, state=state, steps=steps)}
    assert [p for p in checks["both.csv"].problems if "uncommitted" not in p] == []
