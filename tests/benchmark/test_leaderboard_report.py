"""jdr leaderboard and jdr report on a small bench run; the thesis tables against the thesis text."""

import csv
import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from benchmark.bench import read_results
from benchmark.leaderboard import leaderboard, load_results, thesis_table
from jdr.cli import main

SEED_TEXT = Path(__file__).resolve().parents[3] / "shared" / "seed" / "000_47daa4565d816e6f.txt"


@pytest.fixture(scope="module")
def bench_csv(tiny_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("board") / "run.csv"
    assert main(["bench", "--data", str(tiny_dataset), "--methods", "bilinear,hql,nlm,joint", "--sigmas", "0,15",
                 "--quiet", "--out", str(out)]) == 0
    return out


def test_leaderboard_means_and_ranks(bench_csv):
    rows = read_results(bench_csv)
    board = leaderboard(load_results([bench_csv]))
    for sigma in (0.0, 15.0):
        part = board[board["sigma"] == sigma].set_index("method")
        for method in ("bilinear", "hql", "nlm", "joint"):
            values = [float(r["psnr"]) for r in rows if r["method"] == method and float(r["sigma"]) == sigma]
            assert part.at[method, "psnr"] == pytest.approx(np.mean(values), abs=1e-9)
            assert part.at[method, "n"] == 4
        ordered = part.sort_values("psnr", ascending=False)
        assert list(ordered["rank"]) == sorted(ordered["rank"])
        assert ordered["rank"].iloc[0] == 1
    assert board["thesis_psnr"].isna().all()  # not York: no thesis column values


@pytest.mark.parametrize("fmt", ["md", "csv", "html"])
def test_leaderboard_formats(bench_csv, tmp_path, capsys, fmt):
    out = tmp_path / f"board.{fmt}"
    assert main(["leaderboard", str(bench_csv), "--format", fmt, "--out", str(out)]) == 0
    text = out.read_text()
    assert "joint" in text and "nlm" in text
    if fmt == "md":
        assert "## " in text and "| rank" in text
    elif fmt == "html":
        assert text.startswith("<!doctype html>") and "<table" in text
    else:
        rows = list(csv.DictReader(text.splitlines()))
        assert len(rows) == 8 and {"psnr", "ssim", "n", "rank"} <= set(rows[0])


def test_leaderboard_by_scene(bench_csv, capsys):
    assert main(["leaderboard", str(bench_csv), "--by", "scene", "--sigmas", "15"]) == 0
    text = capsys.readouterr().out
    assert text.count("## ") == 2 and "scene planes" in text and "scene smooth" in text


def test_leaderboard_refuses_other_files(tmp_path, capsys):
    other = tmp_path / "other.csv"
    other.write_text("x,y\n1,2\n")
    assert main(["leaderboard", str(other)]) == 2
    assert "not a jdr bench CSV" in capsys.readouterr().err
    assert main(["leaderboard", str(tmp_path / "missing.csv")]) == 2


def _york_like_csv(path, dataset_id, name="york", scenes=("Chair", "Cigarette box")):
    from benchmark.bench import COLUMNS

    rows = [dict(dataset=name, dataset_id=dataset_id, scene=scene, frame="0001", sigma="15", method=method,
                 map_kind="fov160to16mm512px", seed="0", pattern="RGGB", status="ok", psnr="30", ssim="0.8",
                 seconds="0.1", height="512", width="512", params="{}", jdr_version="0", git_rev="x", error="")
            for scene in scenes for method in ("bilinear", "joint[config=thesis]", "nlm")]
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, COLUMNS, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    return path


def test_thesis_numbers_only_beside_the_york_release(tmp_path):
    """York is recognised by its fingerprint: the user's own pairs read with --york (dataset 'york',
    another id) get no thesis numbers, and the York release under another --name still does."""
    from benchmark.bench import YORK_DATASET_ID

    mine = leaderboard(load_results([_york_like_csv(tmp_path / "mine.csv", "0123456789abcdef")]))
    assert mine["thesis_psnr"].isna().all()
    renamed = leaderboard(load_results([_york_like_csv(tmp_path / "renamed.csv", YORK_DATASET_ID, "lab")]))
    assert renamed["thesis_psnr"].notna().sum() == 2
    both = leaderboard(load_results([tmp_path / "mine.csv", _york_like_csv(tmp_path / "york.csv", YORK_DATASET_ID)]))
    assert set(both["dataset"]) == {"york [01234567]", f"york [{YORK_DATASET_ID[:8]}]"}  # never averaged together
    assert set(both[both["thesis_psnr"].notna()]["dataset"]) == {f"york [{YORK_DATASET_ID[:8]}]"}


def test_thesis_numbers_beside_york(tmp_path):
    from benchmark.bench import YORK_DATASET_ID

    rows = [dict(dataset="york", dataset_id=YORK_DATASET_ID, scene=scene, frame="0001", sigma="15", method=method,
                 map_kind="fov160to16mm512px", seed="0", pattern="RGGB", status="ok", psnr="30", ssim="0.8",
                 seconds="0.1", height="512", width="512", params="{}", jdr_version="0", git_rev="x", error="")
            for scene in ("Chair", "Cigarette box") for method in ("bilinear", "joint[config=thesis]", "nlm")]
    path = tmp_path / "york.csv"
    from benchmark.bench import COLUMNS

    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, COLUMNS, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    board = leaderboard(load_results([path])).set_index("method")
    thesis = thesis_table()
    at15 = thesis[thesis["sigma"] == 15]
    assert board.at["bilinear", "thesis_psnr"] == pytest.approx(at15[at15.method == "bilinear"].psnr.mean())
    assert board.at["joint[config=thesis]", "thesis_ssim"] == pytest.approx(at15[at15.method == "proposed"].ssim.mean())
    assert np.isnan(board.at["nlm", "thesis_psnr"])
    by_scene = leaderboard(load_results([path]), by_scene=True)
    chair = by_scene[(by_scene.scene == "Chair") & (by_scene.method == "bilinear")]
    assert chair.thesis_psnr.iloc[0] == pytest.approx(np.mean([26.78, 26.02, 27.27]))


def test_thesis_tables_match_the_thesis_text():
    if not SEED_TEXT.is_file():
        pytest.skip(f"thesis text not found at {SEED_TEXT}")
    text = SEED_TEXT.read_text()
    thesis = thesis_table()
    for table, sigma in (("5.2", 0), ("5.3", 10), ("5.4", 15), ("5.5", 20)):
        start = text.index(f"Table {table}:")
        block = text[start:start + 1500]
        lines = [line.split() for line in block.splitlines() if re.fullmatch(r"[\d. ]+", line.strip() or "x")]
        numbers = np.array([[float(v) for v in line] for line in lines if len(line) == 6][:12])
        ours = thesis[thesis.sigma == sigma].pivot_table(index=["scene", "image"], columns="method",
                                                         values=["psnr", "ssim"])
        ours = ours.loc[["box", "chair", "skull", "teddy"]]
        expected = np.column_stack([ours["psnr"][m] for m in ("bilinear", "hql", "proposed")] +
                                   [ours["ssim"][m] for m in ("bilinear", "hql", "proposed")])
        np.testing.assert_allclose(numbers, expected, err_msg=f"Table {table}")


def test_report_writes_figures_and_page(bench_csv, tiny_dataset, tmp_path):
    out = tmp_path / "report"
    assert main(["report", str(bench_csv), "--data", str(tiny_dataset), "--out", str(out), "--iterations", "4"]) == 0
    names = {p.name for p in out.glob("*.png")}
    dataset = tiny_dataset.name
    assert {f"quality_vs_sigma_{dataset}.png", f"quality_vs_runtime_{dataset}.png", "joint_iterations.png",
            "panel_planes_0001.png", "panel_smooth_0001.png"} <= names
    for name in names:
        image = cv2.imread(str(out / name))
        assert image is not None and image.shape[0] > 200 and image.std() > 5, name
    page = (out / "index.html").read_text()
    assert all(f"src='{name}'" in page for name in names) and "<table" in page
    assert "joint" in (out / "index.md").read_text()


def test_report_without_the_dataset_still_plots(bench_csv, tmp_path, capsys):
    out = tmp_path / "report"
    assert main(["report", str(bench_csv), "--out", str(out)]) == 0
    assert "left out" in capsys.readouterr().out
    assert len(list(out.glob("quality_vs_*.png"))) == 2 and (out / "index.md").is_file()


def test_thesis_table_5_1_matches_the_thesis_text():
    if not SEED_TEXT.is_file():
        pytest.skip(f"thesis text not found at {SEED_TEXT}")
    from benchmark.leaderboard import thesis_table_5_1

    text = SEED_TEXT.read_text()
    block = text[text.index("Table 5.1:"):text.index("Table 5.2:")]
    rows = {line.split()[0]: [float(v) for v in line.split()[1:]] for line in block.splitlines()
            if re.fullmatch(r"(room|city)( [\d.]+){6}", line.strip())}
    ours = thesis_table_5_1().pivot_table(index="scene", columns="method", values=["psnr", "ssim"])
    for scene in ("room", "city"):
        expected = [ours.at[scene, ("psnr", m)] for m in ("bilinear", "hql", "proposed")] + \
                   [ours.at[scene, ("ssim", m)] for m in ("bilinear", "hql", "proposed")]
        assert rows[scene] == pytest.approx(expected, abs=1e-9), scene
    assert "5 images from room and 25" in " ".join(text.split())


def test_table_5_1_beside_room_and_city_rows(tmp_path, capsys):
    path = _york_like_csv(tmp_path / "multifov.csv", "0123456789abcdef", name="multifov", scenes=("room", "city"))
    board = leaderboard(load_results([path]), by_scene=True, beside="5.1")
    at15 = board[board["sigma"] == 15.0].set_index(["scene", "method"])
    assert at15.at[("room", "bilinear"), "thesis_psnr"] == pytest.approx(20.76)
    assert at15.at[("city", "joint[config=thesis]"), "thesis_ssim"] == pytest.approx(0.622)
    assert np.isnan(at15.at[("city", "nlm"), "thesis_psnr"])
    overall = leaderboard(load_results([path]), beside="5.1").set_index(["sigma", "method"])
    assert overall.at[(15.0, "bilinear"), "thesis_psnr"] == pytest.approx((5 * 20.76 + 25 * 24.24) / 30)
    assert main(["leaderboard", str(path), "--thesis", "5.1"]) == 0
    assert "Table 5.1" in capsys.readouterr().out
    assert main(["leaderboard", str(path), "--thesis", "9.9"]) == 2


def test_report_draws_every_method_over_the_same_pairs(tiny_dataset, tmp_path):
    from benchmark.report import write_report

    out = tmp_path / "run.csv"
    assert main(["bench", "--data", str(tiny_dataset), "--scenes", "smooth", "--quiet", "--methods", "bilinear",
                 "--sigmas", "0", "--out", str(out)]) == 0
    assert main(["bench", "--data", str(tiny_dataset), "--scenes", "smooth", "--frames", "1", "--quiet",
                 "--methods", "hql", "--sigmas", "0", "--out", str(out)]) == 0
    report = write_report([out], tmp_path / "report")
    assert any("over the 1 of 2 pairs that every method has (hql ran on fewer)" in n for n in report.notes)
    assert "1 of 2 pairs" in (tmp_path / "report" / "index.md").read_text()
    board_rows = [line for line in (tmp_path / "report" / "index.md").read_text().splitlines() if "| bilinear" in line]
    # the ranked table's n column: bilinear's mean is over frame 1 only, like hql's
    assert any(re.search(r"\|\s*1\s*\|\s*[\d.]+\s*\|\s*[\d.]+ / ", line) for line in board_rows), board_rows


def test_the_fast_class_keeps_the_methods_within_the_time_per_512_px_image(bench_csv, capsys):
    rows = [r for r in read_results(bench_csv) if float(r["sigma"]) > 0]
    per_512 = {}
    for r in rows:
        per_512.setdefault(r["method"], []).append(float(r["seconds"]) * 512 ** 2 / (int(r["height"]) * int(r["width"])))
    medians = {m: float(np.median(v)) for m, v in per_512.items()}
    cut = float(np.mean(sorted(medians.values())[1:3]))  # between the second and third fastest
    board = leaderboard(load_results([bench_csv]), max_seconds=cut)
    assert set(board["method"]) == {m for m, s in medians.items() if s <= cut} and board["method"].nunique() == 2
    # the kept methods rank among themselves, from 1
    assert set(board[board["sigma"] == 15.0]["rank"]) == {1.0, 2.0}
    assert main(["leaderboard", str(bench_csv), "--max-seconds", "0"]) == 2
    assert "--max-seconds must be a number of seconds > 0" in capsys.readouterr().err
    assert main(["leaderboard", str(bench_csv), "--max-seconds", "1e-12"]) == 2
    assert "no method within 1e-12 s per 512 x 512 image" in capsys.readouterr().err


def _browser_or_skip():
    import os
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "docs"))
    import check_browser

    if check_browser.browser_path() is None:
        if os.environ.get("JDR_REQUIRE_BROWSER"):
            pytest.fail("JDR_REQUIRE_BROWSER is set but no Chromium was found (apt-get install chromium)")
        pytest.skip("no Chromium on this machine (Debian: apt-get install chromium; CI installs it)")
    return check_browser


def test_the_report_in_a_real_browser(bench_csv, tiny_dataset, tmp_path):
    """Headless Chromium: no console error, every figure loaded, a page that is not blank, tables
    that sort on a click, a figure that opens at full size, and a footer that names what drew it."""
    check_browser = _browser_or_skip()
    out = tmp_path / "report"
    assert main(["report", str(bench_csv), "--data", str(tiny_dataset), "--out", str(out), "--iterations", "2"]) == 0
    [check] = check_browser.check_pages([out / "index.html"], screenshots=tmp_path / "shots")
    assert check.ok, check.summary()
    assert check.images == len(list(out.glob("*.png"))) >= 5
    page = (out / "index.html").read_text()
    assert "<footer>Drawn by jdr " in page and "revision" in page and "environment" in page
    assert "Scene planes, frame 0001, sigma 15" in page  # captions say what is shown, not file names

    from playwright.sync_api import sync_playwright

    with sync_playwright() as driver:
        browser = driver.chromium.launch(executable_path=check_browser.browser_path(), args=check_browser.CHROMIUM_ARGS)
        try:
            view = browser.new_page()
            view.goto((out / "index.html").as_uri())
            table = view.locator("table.board").last
            column = [h.strip() for h in table.locator("thead th").all_inner_texts()].index("PSNR (dB)")
            table.locator("thead th").nth(column).click()
            psnrs = [float(c) for c in table.locator(f"tbody tr td:nth-child({column + 1})").all_inner_texts()]
            assert psnrs == sorted(psnrs) and len(psnrs) == 4
            table.locator("thead th").nth(column).click()
            psnrs = [float(c) for c in table.locator(f"tbody tr td:nth-child({column + 1})").all_inner_texts()]
            assert psnrs == sorted(psnrs, reverse=True)
            panel = view.locator("img.zoomable[src^='panel_']").first
            shown = panel.evaluate("i => i.getBoundingClientRect().width")
            panel.click()
            big = view.locator("dialog#zoom img")
            assert view.locator("dialog#zoom").evaluate("d => d.open")
            assert big.evaluate("i => i.naturalWidth") == panel.evaluate("i => i.naturalWidth")
            assert big.evaluate("i => i.getBoundingClientRect().width") > shown or shown >= panel.evaluate(
                "i => i.naturalWidth")
        finally:
            browser.close()


def test_a_method_keeps_its_colour_and_marker_across_reports_and_plots():
    from benchmark.report import _colours
    from benchmark.style import KNOWN, method_style

    styles = {(method_style(m).colour, method_style(m).marker, method_style(m).linestyle) for m in KNOWN}
    assert len(styles) == len(KNOWN)  # no two known methods look alike
    assert len({method_style(m).colour for m in KNOWN if "pnp" not in m}) == len([m for m in KNOWN if "pnp" not in m])
    assert method_style("bilinear").colour != method_style("opencv_ea").colour
    # a plug-in-prior configuration wears its prior's colour, dashed
    assert method_style("joint[config=pnp,prior=nlm]").colour == method_style("nlm").colour
    assert method_style("joint[config=pnp,prior=nlm]").linestyle == "--"
    assert _colours(["joint", "bilinear"])["bilinear"] == _colours(["bm3d", "bilinear", "nlm"])["bilinear"]
    plugin = "examples/plugin_method.py:vng_rectify"
    assert method_style(plugin) == method_style(plugin) and method_style(plugin).marker not in "os^Dv"
