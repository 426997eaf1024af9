"""The front door: the README is short and its commands run as written; the docs' pages link to
pages that exist and every page is in the table of contents (the full build is ``make docs``)."""

import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "docs"))

import run_blocks  # noqa: E402

LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")


def test_the_readme_is_at_most_150_lines_with_its_picture():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 150
    picture = re.search(r"!\[[^\]]*\]\(([^)]+)\)", text).group(1)
    assert (ROOT / picture).is_file() and (ROOT / picture).stat().st_size > 50_000
    assert "python -m benchmark.figure" in text  # the command that made it


def test_the_readme_commands_run_as_written(tmp_path):
    """Every sh and python block of the README, in an empty folder, one after another."""
    report = run_blocks.run_page(ROOT / "README.md", tmp_path / "readme")
    ran = [line for line in report if "ran in" in line]
    assert len(ran) >= 2, report
    assert all("skipped (the CI runs both)" in line for line in report if "skipped" in line), report
    assert (tmp_path / "readme" / "tiny.csv").is_file() and (tmp_path / "readme" / "box.png").is_file()


def test_a_failing_block_names_its_page_and_line(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("# t\n\n```sh\necho fine\n```\n\n<!-- skip: slow -->\n```sh\nfalse\n```\n\n```python\n"
                    "raise SystemExit('no such thing')\n```\n")
    with pytest.raises(RuntimeError, match=r"(?s)page.md:13: the python block failed .*no such thing"):
        run_blocks.run_page(page, tmp_path / "work")


@pytest.mark.parametrize("page", sorted(p.relative_to(ROOT).as_posix() for p in [ROOT / "README.md",
                                                                                  *(ROOT / "docs").rglob("*.md")]
                                        if "_build" not in p.parts))
def test_every_relative_link_of_a_page_exists(page):
    text = (ROOT / page).read_text()
    for target in LINK.findall(text):
        if "://" in target or target.startswith("mailto:"):
            continue
        assert ((ROOT / page).parent / target).exists(), f"{page}: {target}"


def test_every_guide_and_tutorial_page_is_in_its_section_s_table_of_contents():
    index = (ROOT / "docs" / "index.md").read_text()
    for folder in ("guide", "tutorials"):
        assert f"{folder}/index\n" in index, folder  # a section page: its pages get the section's navigation
        section = (ROOT / "docs" / folder / "index.md").read_text()
        for page in (ROOT / "docs" / folder).glob("*.md"):
            assert page.stem == "index" or f"\n{page.stem}\n" in section, page


def test_the_guide_lists_the_methods_in_the_order_jdr_methods_does():
    import jdr

    text = (ROOT / "docs" / "guide" / "python-api.md").read_text()
    listed = re.findall(r"^- `([a-z0-9_]+)`:", text, flags=re.M)
    modules = {m: jdr.get_method(m).function.__module__ for m in jdr.methods()}
    # plugins (registered by other tests) are wrapped by the registry
    built_in = [m for m, module in modules.items() if module.startswith("jdr.methods.") and
                module != "jdr.methods._registry"]
    assert listed == built_in  # (another test may have registered an entry-point plugin)
    assert jdr.methods() == sorted(jdr.methods())


@pytest.mark.parametrize("command, page", [("bench", "benchmarking.md"), ("render", "datasets.md")])
def test_a_synopsis_in_the_guide_names_every_option_of_the_command(command, page):
    """The guide's synopsis of ``jdr COMMAND`` and its ``--help`` name the same options."""
    from jdr.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices[command]
    flags = {s for a in sub._actions for s in a.option_strings if s.startswith("--") and s != "--help"}
    text = (ROOT / "docs" / "guide" / page).read_text()
    synopsis = re.search(rf"```text\n(jdr {command} .*?)```", text, flags=re.S).group(1)
    assert set(re.findall(r"--[a-z][a-z-]*", synopsis)) == flags


def _quoted_tables(text: str, csv_name: str):
    """Each markdown table ``| sigma | METHOD | ... |`` in the paragraph that mentions ``csv_name`` or
    right after it (tables one after another count): its methods and rows of ``(sigma, ["PSNR / SSIM"])``."""
    table = re.compile(r"\| sigma \|(.*)\|\n\|[-| ]+\|\n((?:\|.*\|\n)+)")
    for match in re.finditer(re.escape(csv_name), text):
        position = text.find("\n\n", match.end())
        while position != -1:
            found = table.match(text, position + 2)
            if found is None:
                break
            methods = [m.strip().replace("joint (default)", "joint").replace("guided", "joint[config=guided]")
                       for m in found.group(1).split("|")]
            rows = [[c.strip().strip("*") for c in line.strip("|").split("|")]
                    for line in found.group(2).splitlines()]
            yield methods, [(float(r[0]), r[1:]) for r in rows]
            position = found.end() - 1 if text.startswith("\n\n", found.end() - 1) else -1


def test_the_figures_quoted_from_default_csv_are_its_figures():
    """docs/install.md and results/README.md quote results/default.csv's means: a release that regenerates
    the file must regenerate the quotes (or this fails)."""
    from benchmark.leaderboard import leaderboard, load_results

    board = leaderboard(load_results([ROOT / "results" / "default.csv"]))
    means = {(r.method, r.sigma): f"{r.psnr:.2f} / {r.ssim:.3f}" for r in board.itertuples()}
    checked = 0
    for page in ("docs/install.md", "results/README.md"):
        for methods, rows in _quoted_tables((ROOT / page).read_text(), "results/default.csv"):
            for sigma, cells in rows:
                assert cells == [means[(m, sigma)] for m in methods], f"{page}: sigma {sigma:g}"
                checked += 1
    assert checked >= 12  # install.md's two rows, results/README.md's two tables of five


def test_every_key_a_references_section_cites_is_in_the_bibliography():
    """A module's References cite :data:`jdr.citations.REFERENCES` by key (``- ``key``: ...``)."""
    import ast

    from jdr.citations import REFERENCES

    cited = {}
    for path in sorted(p for room in ("jdr", "datagen", "blender_scenes", "benchmark") for p in (ROOT / room).rglob("*.py")):
        doc = ast.get_docstring(ast.parse(path.read_text())) or ""
        if "References\n----------" in doc:
            section = doc.split("References\n----------", 1)[1]
            cited[str(path.relative_to(ROOT))] = re.findall(r"^- ``([a-z0-9_]+)``:", section, flags=re.M)
    assert {"jdr/methods/lan2020.py", "jdr/methods/venkatakrishnan2013.py", "jdr/methods/zhang2018.py",
            "jdr/metrics.py", "blender_scenes/random_spec.py"} <= set(cited)
    unknown = {name: [k for k in keys if k not in REFERENCES] for name, keys in cited.items()}
    assert not any(unknown.values()), unknown
