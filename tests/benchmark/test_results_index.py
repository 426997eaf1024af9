"""The bench CSV read a chunk at a time, and its index kept between runs (issue 46, item 12)."""

import shutil

import pytest

from benchmark import _index_cache, _results
from benchmark.bench import BenchConfig, read_results, run_bench
from benchmark.leaderboard import load_results
from jdr.errors import JdrInputError


@pytest.fixture()
def bench_csv(tiny_dataset, tmp_path):
    out = tmp_path / "run.csv"
    run_bench(BenchConfig(root=str(tiny_dataset), methods=("bilinear", "hql"), sigmas=(0.0, 5.0), out=str(out),
                          progress=False))
    return out


def _lines(path):
    return path.read_text().splitlines(keepends=True)


def test_small_chunks_read_the_same_rows_and_name_the_same_lines(bench_csv, monkeypatch):
    whole = read_results(bench_csv)
    monkeypatch.setattr(_results, "_CHUNK_ROWS", 3)
    assert read_results(bench_csv) == whole and len(whole) > 6
    lines = _lines(bench_csv)
    bad = bench_csv.with_name("bad.csv")
    bad.write_text("".join(lines[:8] + [lines[8].replace(",ok,", ",maybe,", 1)] + lines[9:]))
    with pytest.raises(JdrInputError, match=r"line 9 has status 'maybe'"):
        read_results(bad)
    bad.write_text("".join(lines + [lines[2]]))  # the second data line again, in another chunk
    with pytest.raises(JdrInputError, match=rf"line {len(lines) + 1} repeats the row of line 3 "):
        read_results(bad)
    table = load_results([bench_csv])
    assert len(table) == len(whole) and table["psnr"].dtype.kind == "f"


def test_the_second_run_reads_the_index_not_the_rows(bench_csv, tiny_dataset, monkeypatch):
    stored = read_results(bench_csv)
    config = BenchConfig(root=str(tiny_dataset), methods=("bilinear", "hql", "opencv_ea"), sigmas=(0.0, 5.0),
                         out=str(bench_csv), progress=False)

    def no_reading(path):
        raise AssertionError(f"{path} was read again")

    monkeypatch.setattr(_results, "_CsvText", no_reading)
    summary = run_bench(config)  # bench_csv's index was kept when its run closed the file
    assert summary.skipped == len(stored) and summary.written == len(stored) // 2
    assert run_bench(config).written == 0  # the appended rows are in the index too
    monkeypatch.undo()
    assert len(read_results(bench_csv)) == len(stored) * 3 // 2


def test_an_edit_of_one_byte_is_read_and_checked_again(bench_csv, tiny_dataset):
    lines = _lines(bench_csv)
    lines[3] = lines[3].replace(",ok,", ",ko,", 1)  # the same size, another status
    bench_csv.write_text("".join(lines))
    config = BenchConfig(root=str(tiny_dataset), methods=("bilinear",), sigmas=(0.0,), out=str(bench_csv),
                         progress=False)
    with pytest.raises(JdrInputError, match="line 4 has status 'ko'"):
        run_bench(config)


def test_a_damaged_cache_is_no_error(bench_csv, tiny_dataset):
    for entry in _index_cache.cache_folder().glob("*.pickle"):
        entry.write_bytes(b"not a pickle")
    copy = bench_csv.with_name("copy.csv")
    shutil.copy(bench_csv, copy)
    config = BenchConfig(root=str(tiny_dataset), methods=("bilinear", "hql"), sigmas=(0.0, 5.0), out=str(copy),
                         progress=False)
    assert run_bench(config).written == 0
