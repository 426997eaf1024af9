"""A full disk (issue 46, item 9): one line naming the file and the reason, the old file intact, no leftovers.

A small tmpfs stands in for the disk (mounting needs root, as on the project's machines and CI; elsewhere
the tests skip).
"""

import subprocess

import pytest

from jdr.cli import main


@pytest.fixture
def full_disk(tmp_path):
    mount = tmp_path / "disk"
    mount.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(mount)],
                      capture_output=True).returncode:
        pytest.skip("cannot mount a tmpfs here (needs root)")
    try:
        yield mount
    finally:
        subprocess.run(["umount", str(mount)], capture_output=True)


def _fill(folder, leave: int = 0):
    """Fill the disk but for about ``leave`` bytes."""
    import os

    free = os.statvfs(folder).f_bavail * os.statvfs(folder).f_frsize
    (folder / "filler").write_bytes(bytes(max(0, free - leave)))
    if not leave:  # to the last byte: what the pages still hold too
        with open(folder / "filler", "ab", buffering=0) as handle:
            try:
                while True:
                    handle.write(bytes(512))
                    handle.flush()
            except OSError:
                pass


def _one_line(capsys, command, *fragments):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"jdr {command}: error:"), err
    for fragment in fragments:
        assert fragment in err[0], err[0]


def test_bench_on_a_full_disk_keeps_its_csv_and_leaves_nothing(full_disk, tiny_dataset, capsys):
    out = full_disk / "b.csv"
    assert main(["bench", "--data", str(tiny_dataset), "--methods", "bilinear", "--sigmas", "0", "--scenes",
                 "smooth", "--quiet", "--out", str(out)]) == 0
    capsys.readouterr()
    before = out.read_bytes()
    _fill(full_disk)
    assert main(["bench", "--data", str(tiny_dataset), "--methods", "bilinear,hql,menon2007", "--sigmas",
                 "0,5,10,15,20", "--scenes", "smooth", "--quiet", "--out", str(out)]) == 2
    _one_line(capsys, "bench", "No space left on device")
    # the finished rows stay as they were; a row that did not fit is not half-written
    from benchmark.bench import read_results

    after = out.read_bytes()
    assert after.startswith(before) and after.endswith(b"\n"), after[-200:]
    assert len(read_results(out)) >= 1
    assert sorted(p.name for p in full_disk.iterdir()) == ["b.csv", "b.env.json", "filler"]


def test_map_on_a_full_disk_is_one_line_and_writes_nothing(full_disk, capsys):
    _fill(full_disk, leave=40_000)  # room for a start, not for the map: HDF5 used to crash half-way
    assert main(["map", "--lens", "equidistant", "--size", "256", "--out", str(full_disk / "m.h5")]) == 2
    _one_line(capsys, "map", "m.h5", "No space left on device")
    assert sorted(p.name for p in full_disk.iterdir()) == ["filler"]


def test_render_on_a_full_disk_is_one_line_and_leaves_no_folder_or_file(full_disk, capsys):
    """Issue 46, item 8: a traceback ('Blender wrote no readable image'), a 0-byte temporary PNG, new folders."""
    pytest.importorskip("bpy", reason="bpy (Blender as a Python module) is not installed")
    _fill(full_disk, leave=40_000)
    assert main(["render", "--out", str(full_disk / "ds"), "--preset", "tiny", "--scenes", "box", "--boards", "0",
                 "--size", "64", "--samples", "1", "--quiet"]) == 2
    _one_line(capsys, "render", "0001.png", "No space left on device")
    assert sorted(p.name for p in full_disk.iterdir()) == ["filler"]
