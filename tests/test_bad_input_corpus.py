"""The bad-input corpus: every command against inputs a new user (or a careless plugin) gives it.

Each case is a command line, the exit status it must end with, a fragment of the
one-line message it must print (``jdr CMD: error: ...``, exactly one line on
stderr), the files that must be byte-for-byte untouched (sha256 before and after,
whole folders included) and the outputs that must not appear. Cases that end with
status 0 carry a ``check`` of what the run must have written instead (a torn line
repaired, failed rows with the reason, rows equal to a clean run).

The cases are grouped by the failure classes of the integrity issue (``klass``):

1 CSV altered before it was refused      7 data or options found bad mid-run
2 non-finite results recorded as ok      8 duplicate rows, silent selection changes
3 a method corrupting later inputs       9 a failed report damaging the old one
4 no time limit                         10 unbounded sizes
5 a method ending the run               11 (leaderboard: tests/benchmark/test_leaderboard_report.py)
6 tracebacks instead of one line        12 misleading messages, and inputs of our own

Run in-process (fast); a case with ``process=True`` runs ``python -m jdr.cli`` in a
subprocess because it ends its process on purpose (a timeout in ``jdr rectify``).
With ``JDR_CORPUS_SUBPROCESS=1`` every case runs in a subprocess with a 60 s
limit: that is how the corpus is measured against an older jdr.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import pytest
from conftest import REPO, make_tiny_dataset

ALL_IN_SUBPROCESS = os.environ.get("JDR_CORPUS_SUBPROCESS") == "1"

PLUGINS = '''
import os
import sys
import time

import numpy as np

import jdr


def _good(bayer, map_x, map_y, pattern):
    return np.array(jdr.rectify(bayer, map_x, map_y, method="bilinear", pattern=pattern))


def nan_all(bayer, map_x, map_y, pattern, sigma):
    return np.full(np.shape(map_x) + (3,), np.nan, np.float32)


def nan_part(bayer, map_x, map_y, pattern, sigma):
    out = _good(bayer, map_x, map_y, pattern)
    out[10:12, 10:12] = np.nan
    return out


def inf(bayer, map_x, map_y, pattern, sigma):
    out = _good(bayer, map_x, map_y, pattern)
    out[20, 20, 1] = np.inf
    return out


def scale255(bayer, map_x, map_y, pattern, sigma):
    return _good(bayer, map_x, map_y, pattern) * 255.0


def shift_map(bayer, map_x, map_y, pattern, sigma):
    map_x -= 1  # a plausible 1-based fix, done in place
    return _good(bayer, map_x, map_y, pattern)


def shift_map_forced(bayer, map_x, map_y, pattern, sigma):
    map_x.flags.writeable = True  # a determined plugin: it only changes its own copy
    bayer.flags.writeable = True
    map_x -= 1
    bayer[:] = 0
    return _good(bayer, map_x, map_y, pattern)


def hang(bayer, map_x, map_y, pattern, sigma):
    time.sleep(10 ** 6)


def spin(bayer, map_x, map_y, pattern, sigma):
    while True:
        pass


def exits(bayer, map_x, map_y, pattern, sigma):
    sys.exit(0)


def hard_exit(bayer, map_x, map_y, pattern, sigma):
    os._exit(0)


def wrong_shape(bayer, map_x, map_y, pattern, sigma):
    return np.zeros((5, 5, 3), np.float32)


def wrong_type(bayer, map_x, map_y, pattern, sigma):
    return "an image"


def bad_cite(bayer, map_x, map_y, pattern, sigma):
    return _good(bayer, map_x, map_y, pattern)


bad_cite.cite = 5


def raises(bayer, map_x, map_y, pattern, sigma):
    raise ValueError("plugin bug")
'''

EXIT_AT_IMPORT = "import sys\nsys.exit(3)\n\ndef f(bayer, map_x, map_y, pattern, sigma):\n    pass\n"


def sha(path: Path) -> str:
    """sha256 of a file, or of a folder tree (names and contents)."""
    if path.is_dir():
        digest = hashlib.sha256()
        for item in sorted(path.rglob("*")):
            digest.update(str(item.relative_to(path)).encode())
            if item.is_file():
                digest.update(item.read_bytes())
        return "dir:" + digest.hexdigest()
    return hashlib.sha256(path.read_bytes()).hexdigest() if path.exists() else "absent"


# --- materials: built once, copied into each case's folder ---------------------------------------------------

def _write_png(path: Path, array) -> None:
    import cv2

    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), array)


def _variant(base: Path, root: Path, change: Callable[[Path], None]) -> Path:
    shutil.copytree(base, root)
    change(root)
    return root


def _csv_rows(path: Path) -> list[list[str]]:
    return list(csv.reader(io.StringIO(path.read_text())))


def _write_rows(path: Path, rows) -> None:
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerows(rows)
    path.write_text(buffer.getvalue())


@pytest.fixture(scope="session")
def materials(tmp_path_factory):
    import cv2
    import h5py

    from jdr.cli import main

    root = tmp_path_factory.mktemp("corpus_materials")
    data = make_tiny_dataset(root / "data")
    m = {"data": data}

    def set_image(relpath, array):
        return lambda d: _write_png(d / relpath, array)

    fish = cv2.imread(str(data / "smooth/fisheye/0001.png"))
    m["dataB"] = _variant(data, root / "dataB", set_image("smooth/fisheye/0002.png", fish[:, ::-1]))
    m["gray_data"] = _variant(data, root / "gray_data", set_image("smooth/fisheye/0001.png",
                                                                   cv2.cvtColor(fish, cv2.COLOR_BGR2GRAY)))
    m["corrupt_data"] = _variant(data, root / "corrupt_data", lambda d: (d / "smooth/fisheye/0001.png").write_bytes(
        (d / "smooth/fisheye/0001.png").read_bytes()[:200]))
    m["odd_data"] = _variant(data, root / "odd_data", set_image("smooth/fisheye/0001.png", fish[:63, :63]))
    m["small_fish_data"] = _variant(data, root / "small_fish_data", set_image("smooth/fisheye/0001.png",
                                                                               fish[::2, ::2]))
    m["mapsize_data"] = _variant(data, root / "mapsize_data", set_image("smooth/perspective/0001.png",
                                                                         fish[:48, :48]))
    m["lonely_data"] = _variant(data, root / "lonely_data", set_image("smooth/fisheye/0003.png", fish))
    m["no_map_data"] = _variant(data, root / "no_map_data", lambda d: (d / "calibration.h5").unlink())

    good = root / "good.csv"
    assert main(["bench", "--data", str(data), "--methods", "bilinear", "--sigmas", "0,5", "--scenes", "smooth",
                 "--quiet", "--out", str(good)]) == 0
    m["good_csv"] = good
    raw = good.read_bytes()
    (root / "good_noeol.csv").write_bytes(raw[:-1])
    m["good_noeol_csv"] = root / "good_noeol.csv"
    (root / "torn.csv").write_bytes(raw + raw.splitlines(keepends=True)[1][:37])
    m["torn_csv"] = root / "torn.csv"
    (root / "other_schema_noeol.csv").write_text("a,b,c\n1,2,3")
    m["other_schema_noeol_csv"] = root / "other_schema_noeol.csv"
    (root / "binary.csv").write_bytes(bytes(range(256)) * 4)
    m["binary_csv"] = root / "binary.csv"
    (root / "torn_header.csv").write_text("dataset,data")
    m["torn_header_csv"] = root / "torn_header.csv"
    (root / "garbage_tail.csv").write_bytes(raw + b"hello")
    m["garbage_tail_csv"] = root / "garbage_tail.csv"
    rows = _csv_rows(good)
    _write_rows(root / "dup.csv", rows + [rows[-1]])
    m["dup_csv"] = root / "dup.csv"
    _write_rows(root / "fields.csv", rows + [rows[-1][:5]])
    m["fields_csv"] = root / "fields.csv"
    header = rows[0]
    nan_rows = [list(r) for r in rows]
    nan_rows[1][header.index("psnr")] = "nan"
    _write_rows(root / "nan_ok.csv", nan_rows)
    m["nan_ok_csv"] = root / "nan_ok.csv"

    bayer = root / "bayer.png"
    assert main(["mosaic", str(data / "smooth/fisheye/0001.png"), "--out", str(bayer)]) == 0
    m["bayer"] = bayer
    grey = cv2.imread(str(bayer), cv2.IMREAD_UNCHANGED)
    _write_png(root / "bayer_rgba.png", np.dstack([grey] * 4))
    m["bayer_rgba"] = root / "bayer_rgba.png"
    _write_png(root / "bayer_odd.png", grey[:63, :64])
    m["bayer_odd"] = root / "bayer_odd.png"
    m["rgb"] = data / "smooth/fisheye/0001.png"
    m["map"] = data / "calibration.h5"
    with h5py.File(root / "map_group.h5", "w") as handle:
        handle.create_group("map_x")
        handle.create_dataset("map_y", data=np.zeros((64, 64), np.float32))
    m["map_group"] = root / "map_group.h5"
    with h5py.File(root / "map_chunks.h5", "w") as handle:
        values = np.random.default_rng(0).random((64, 64), dtype=np.float32) * 60
        handle.create_dataset("map_x", data=values, chunks=(16, 16), compression="gzip")
        handle.create_dataset("map_y", data=values, chunks=(16, 16), compression="gzip")
    blob = bytearray((root / "map_chunks.h5").read_bytes())
    blob[-2500:-500] = bytes(2000)  # zero the compressed chunks near the end of the file
    (root / "map_chunks.h5").write_bytes(bytes(blob))
    m["map_chunks"] = root / "map_chunks.h5"
    with h5py.File(root / "map_nan.h5", "w") as handle:
        handle.create_dataset("map_x", data=np.full((64, 64), np.nan, np.float32))
        handle.create_dataset("map_y", data=np.zeros((64, 64), np.float32))
    m["map_nan"] = root / "map_nan.h5"
    with h5py.File(root / "map_empty.h5", "w") as handle:
        handle.create_dataset("something", data=np.zeros(3))
    m["map_empty"] = root / "map_empty.h5"
    _write_png(root / "bayer8.png", grey[:8, :8])
    m["bayer8"] = root / "bayer8.png"
    with h5py.File(root / "map8.h5", "w") as handle:
        y8, x8 = np.mgrid[0:8, 0:8].astype(np.float32)
        handle.create_dataset("map_x", data=x8)
        handle.create_dataset("map_y", data=y8)
    m["map8"] = root / "map8.h5"
    # an installed PyTorch whose import fails, as a missing CUDA library or a NumPy ABI mismatch makes it
    (root / "broken_torch" / "torch").mkdir(parents=True)
    (root / "broken_torch" / "torch" / "__init__.py").write_text(
        'raise ImportError("libcudart.so.13: cannot open shared object file: No such file or directory")\n')
    m["broken_torch"] = root / "broken_torch"
    import scipy.io

    scipy.io.savemat(root / "map_nomapx.mat", {"x": np.zeros((4, 4))})
    m["map_nomapx"] = root / "map_nomapx.mat"
    (root / "not_h5.h5").write_bytes(b"this is not HDF5\n" * 10)
    m["not_h5"] = root / "not_h5.h5"

    (root / "plugins.py").write_text(PLUGINS)
    m["plugins"] = root / "plugins.py"
    (root / "exit_at_import.py").write_text(EXIT_AT_IMPORT)
    m["exit_at_import"] = root / "exit_at_import.py"

    report = root / "report"
    assert main(["report", str(good), "--out", str(report)]) == 0
    m["report"] = report
    (root / "folder").mkdir()
    m["folder"] = root / "folder"
    (root / "plain_file").write_text("I am a file\n")
    m["file"] = root / "plain_file"
    # calibration files for jdr map / jdr render --lens
    from jdr.cameras import KannalaBrandt, write_opencv_yaml

    m["kb_yaml"] = write_opencv_yaml(root / "kb.yaml", KannalaBrandt([[200.0, 0, 320.0], [0, 200.0, 240.0],
                                                                      [0, 0, 1]], [0.02, -0.01, 0.002, -0.0004],
                                                                     640, 480))
    (root / "pinhole.yaml").write_text(
        "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\ncamera_matrix: !!opencv-matrix\n   rows: 3\n"
        "   cols: 3\n   dt: d\n   data: [ 500., 0., 320., 0., 500., 240., 0., 0., 1. ]\n"
        "distortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n"
        "   data: [ 0.1, 0.01, 0., 0., 0. ]\n")
    m["pinhole_yaml"] = root / "pinhole.yaml"
    (root / "nokeys.yaml").write_text("%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\n")
    m["nokeys_yaml"] = root / "nokeys.yaml"
    (root / "notes.txt").write_text("focal length about 2 mm, quite wide\n")
    m["notes_txt"] = root / "notes.txt"
    # raw files for the raw protocol: a linear EXR with a NaN, a truncated DNG, a good DNG
    import OpenEXR

    from jdr.dng import write_dng
    from jdr.files import write_linear

    nan = np.full((32, 32, 3), 0.5, np.float32)
    nan[3, 4, 0] = np.nan
    with OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage},
                      {c: nan[..., i].copy() for i, c in enumerate("RGB")}) as exr:
        exr.write(str(root / "nan.exr"))
    m["nan_exr"] = root / "nan.exr"
    m["linear_exr"] = write_linear(root / "linear.exr", np.full((32, 32, 3), 0.25, np.float32))
    m["good_dng"] = write_dng(root / "good.dng", np.full((32, 32), 0.5, np.float32))
    (root / "truncated.dng").write_bytes(m["good_dng"].read_bytes()[:300])
    m["truncated_dng"] = root / "truncated.dng"
    # cut two thirds of the way: the decoders start, then complain on stderr (issue 27)
    blob = m["good_dng"].read_bytes()
    (root / "cut.dng").write_bytes(blob[:len(blob) * 2 // 3])
    m["cut_dng"] = root / "cut.dng"
    blob = bayer.read_bytes()
    (root / "cut.png").write_bytes(blob[:len(blob) * 2 // 3])
    m["cut_png"] = root / "cut.png"
    photos = root / "cut_photos"
    photos.mkdir()
    ok, jpeg = cv2.imencode(".jpg", cv2.imread(str(data / "smooth/fisheye/0001.png")))
    (photos / "a.jpg").write_bytes(jpeg.tobytes()[:jpeg.size * 2 // 3])
    m["cut_photos"] = photos
    abc_rows = [list(r) for r in rows]
    abc_rows[1][header.index("psnr")] = "abc"
    _write_rows(root / "abc_ok.csv", abc_rows)
    m["abc_ok_csv"] = root / "abc_ok.csv"
    blank_rows = [list(r) for r in rows]
    blank_rows[1][header.index("seconds")] = ""
    _write_rows(root / "blank_seconds.csv", blank_rows)
    m["blank_seconds_csv"] = root / "blank_seconds.csv"
    import h5py

    with h5py.File(root / "complex.h5", "w") as handle:
        handle["map_x"] = np.zeros((8, 8), np.complex64) + 1 + 2j
        handle["map_y"] = np.zeros((8, 8), np.complex64) + 1
    m["complex_map"] = root / "complex.h5"
    from jdr.maps import analytic_map

    small_x, small_y = analytic_map(32, 180.0)  # the map of a 32 px frame, given with the 64 px mosaic
    import scipy.io

    scipy.io.savemat(root / "small_frame.mat", {"mapx": small_x, "mapy": small_y})
    m["small_frame_map"] = root / "small_frame.mat"
    m["manifest_list"] = _variant(data, root / "manifest_list", lambda d: (d / "manifest.json").write_text("[]"))
    m["manifest_nosettings"] = _variant(data, root / "manifest_nosettings", lambda d: (d / "manifest.json").write_text(
        json.dumps({"format": "jdr-dataset/1", "identity": {}, "files": {}})))
    m["manifest_badsettings"] = _variant(data, root / "manifest_badsettings", lambda d: (d / "manifest.json").write_text(
        json.dumps({"format": "jdr-dataset/1", "identity": {}, "files": {}, "settings": {"size": "big"}})))
    return m


# --- the cases ------------------------------------------------------------------------------------------------

@dataclass
class Case:
    id: str
    klass: int
    argv: list[str]
    code: int
    message: str | None = None
    untouched: tuple[str, ...] = ()
    absent: tuple[str, ...] = ()
    check: Callable | None = None
    process: bool = False
    copies: tuple[str, ...] = field(default=())  # materials copied into the case folder (the case may change them)
    unwritten: tuple[str, ...] = ()  # folders in which nothing may be created, even for a moment (mtime kept)
    skip: Callable[[], str | None] | None = None  # a reason to skip the case on this machine
    pythonpath: str | None = None  # a material folder put first on PYTHONPATH (the case then runs in a subprocess)


B = ["bench", "--quiet"]
SMALL = ["--scenes", "smooth", "--frames", "1", "--sigmas", "0"]


def _warns_smaller_frame(p, out, err):
    """The rectified image is written as asked, with one warning line naming the map and the smaller frame."""
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "small_frame.mat: its values stay inside the top-left 32 x 32 px" in lines[0], err
    assert (p["case"] / "o.png").is_file()


def _rows(path):
    from benchmark.bench import read_results

    return read_results(path)


def _starts_with_old_rows(name):
    def check(p, out, err):
        old = p[f"{name}_before"]
        text = p[name].read_bytes()
        complete = old[:old.rfind(b"\n") + 1]
        assert text.startswith(complete), "finished rows must be kept as they were"
        assert text.endswith(b"\n") and len(_rows(p[name])) == len(_csv_rows_bytes(complete)) - 1 + 2
    return check


def _csv_rows_bytes(raw: bytes):
    return list(csv.reader(io.StringIO(raw.decode())))


def _unterminated_row_kept(p, out, err):
    old = p["good_noeol_csv_before"]
    text = p["good_noeol_csv"].read_bytes()
    assert text.startswith(old + b"\n"), "the complete last row must be kept and get its newline"


def _failed_with(fragment, plugin_method):
    def check(p, out, err):
        rows = {r["method"].rsplit(":", 1)[-1]: r for r in _rows(p["out"])}
        row = rows[plugin_method]
        assert row["status"] == "failed" and row["psnr"] == "" and fragment in row["error"], row
        assert rows["bilinear"]["status"] == "ok", "the run must go on after the failing method"
        assert all(r["status"] != "ok" or (np.isfinite(float(r["psnr"])) and np.isfinite(float(r["ssim"])))
                   for r in rows.values())
    return check


def _clean_after(plugin_method):
    """The rows after a method that changed its inputs are those of a clean run."""
    def check(p, out, err):
        from jdr.cli import main as jdr_main

        clean = p["case"] / "clean.csv"
        assert jdr_main(B + ["--data", str(p["data"]), "--methods", "bilinear,hql", "--out", str(clean)]
                        + SMALL) == 0
        scores = {r["method"]: (r["status"], r["psnr"], r["ssim"]) for r in _rows(clean)}
        ours = {r["method"].rsplit(":", 1)[-1]: (r["status"], r["psnr"], r["ssim"]) for r in _rows(p["out"])}
        assert ours["bilinear"] == scores["bilinear"] and ours["hql"] == scores["hql"]
        if plugin_method == "shift_map":
            assert ours[plugin_method][0] == "failed"
    return check


def _leaderboard_counts_failure(p, out, err):
    assert "1 failed" in out, out


def _report_replaced(p, out, err):
    names = sorted(f.name for f in p["report"].iterdir())
    assert "index.html" in names and not any(n.startswith(".") for n in names)
    assert not [f for f in p["report"].parent.iterdir() if f.name.startswith(".report.")], "no staging left"


def _retried(p, out, err):
    rows = _rows(p["nan_ok_csv"])
    assert all(np.isfinite(float(r["psnr"])) for r in rows if r["status"] == "ok") and len(rows) == 4


def _both_fail_then_ok(p, out, err):
    rows = {r["method"].rsplit(":", 1)[-1]: r for r in _rows(p["out"])}
    assert rows["hang"]["status"] == "failed" and "timed out" in rows["hang"]["error"]
    assert rows["spin"]["status"] == "failed" and "timed out" in rows["spin"]["error"]
    assert rows["bilinear"]["status"] == "ok" and rows["hql"]["status"] == "ok"


def _quiet_stderr(p, out, err):
    """Nothing but jdr's own lines on stderr: no library warning, no traceback at shutdown."""
    assert not err.strip(), f"stderr must be empty after a good --quiet run, got: {err[-600:]}"


def _hang_progress_and_quiet_exit(p, out, err):
    assert "running" in err and "--timeout" in err, "the progress line must name the row that waits"
    assert "leaked semaphore" not in err and "Traceback" not in err, err[-600:]
    rows = {r["method"].rsplit(":", 1)[-1]: r for r in _rows(p["out"])}
    assert rows["hang"]["status"] == "failed" and rows["bilinear"]["status"] == "ok"


def _no_output(out):
    assert not out.strip(), f"stdout must be empty, got: {out[:300]}"


def _csv_in_new_folder(p, out, err):
    made = p["case"] / "new" / "sub" / "out.csv"
    assert made.is_file() and len(_rows(made)) == 1


def _no_gpu_here() -> str | None:
    """Skip reason when Cycles sees a GPU (``--device gpu`` would then render)."""
    try:
        from datagen.render import cycles_device
    except ImportError:
        return "bpy is not installed"
    return "Cycles sees a GPU on this machine" if cycles_device("auto")[0] == "GPU" else None


def plugin(name):
    return "{plugins}:" + name


def _no_bm3d() -> str | None:
    from jdr.methods.dabov2007 import HAVE_BM3D

    return None if HAVE_BM3D else "the bm3d extra is not installed"


def _no_ffdnet() -> str | None:
    from jdr.methods import _torch
    from jdr.methods.zhang2018 import WEIGHTS

    return _torch.missing(WEIGHTS) or None


CASES = [
    # issue 46: a native crash, a broken PyTorch and a plugin's citation, each one line now
    Case("rectify-bm3d-8px", 6, ["rectify", "{bayer8}", "--map", "{map8}", "--method", "bm3d", "--sigma", "15",
                                 "--out", "{case}/o.png"], 2, "BM3D needs at least 16 x 16 px",
         absent=("{case}/o.png",), process=True, skip=_no_bm3d),
    Case("rectify-pnp-bm3d-8px", 6, ["rectify", "{bayer8}", "--map", "{map8}", "--method",
                                     "joint[config=pnp,prior=bm3d]", "--sigma", "15", "--out", "{case}/o.png"], 2,
         "BM3D needs at least 16 x 16 px", absent=("{case}/o.png",), process=True, skip=_no_bm3d),
    Case("bench-broken-torch", 6, B + ["--data", "{data}", "--methods", "bilinear,ffdnet", "--out", "{out}"] + SMALL,
         2, "PyTorch is installed but cannot be imported", absent=("{out}",), pythonpath="broken_torch",
         skip=_no_ffdnet),
    Case("rectify-plugin-cite-not-text", 6, ["rectify", "{bayer}", "--map", "{map}", "--method", plugin("bad_cite"),
                                             "--out", "{case}/o.png"], 2, "is not text", absent=("{case}/o.png",)),
    # 1: a file refused must stay byte-for-byte; repair only what is provably a torn row of this dataset
    Case("bench-other-schema-no-eol", 1, B + ["--data", "{data}", "--out", "{other_schema_noeol_csv}"] + SMALL, 2,
         "not a jdr bench CSV of this schema", untouched=("other_schema_noeol_csv",),
         copies=("other_schema_noeol_csv",)),
    Case("bench-binary-csv", 1, B + ["--data", "{data}", "--out", "{binary_csv}"] + SMALL, 2, "not a jdr bench CSV",
         untouched=("binary_csv",), copies=("binary_csv",)),
    Case("bench-torn-header", 1, B + ["--data", "{data}", "--out", "{torn_header_csv}"] + SMALL, 2,
         "only the start of a jdr bench header", untouched=("torn_header_csv",), copies=("torn_header_csv",)),
    Case("bench-no-eol-other-dataset", 1, B + ["--data", "{dataB}", "--out", "{good_noeol_csv}"] + SMALL, 2,
         "holds results of another dataset", untouched=("good_noeol_csv",), copies=("good_noeol_csv",)),
    Case("bench-other-dataset", 1, B + ["--data", "{dataB}", "--out", "{good_csv}"] + SMALL, 2,
         "holds results of another dataset", untouched=("good_csv",), copies=("good_csv",)),
    Case("bench-torn-other-dataset", 1, B + ["--data", "{dataB}", "--out", "{torn_csv}"] + SMALL, 2,
         "holds results of another dataset", untouched=("torn_csv",), copies=("torn_csv",)),
    Case("bench-garbage-last-line", 1, B + ["--data", "{data}", "--out", "{garbage_tail_csv}"] + SMALL, 2,
         "neither a whole row nor a torn row", untouched=("garbage_tail_csv",), copies=("garbage_tail_csv",)),
    Case("bench-duplicate-keys-in-file", 1, B + ["--data", "{data}", "--out", "{dup_csv}"] + SMALL, 2,
         "repeats the row of line", untouched=("dup_csv",), copies=("dup_csv",)),
    Case("bench-wrong-field-count", 1, B + ["--data", "{data}", "--out", "{fields_csv}"] + SMALL, 2,
         "fields, expected", untouched=("fields_csv",), copies=("fields_csv",)),
    Case("bench-torn-row-repaired", 1, B + ["--data", "{data}", "--methods", "bilinear", "--scenes", "smooth",
                                            "--sigmas", "0,5,10", "--out", "{torn_csv}"], 0,
         check=_starts_with_old_rows("torn_csv"), copies=("torn_csv",)),
    Case("bench-unterminated-row-kept", 1, B + ["--data", "{data}", "--methods", "bilinear", "--scenes", "smooth",
                                                "--sigmas", "0,5,10", "--out", "{good_noeol_csv}"], 0,
         check=_unterminated_row_kept, copies=("good_noeol_csv",)),
    Case("bench-out-not-csv", 1, B + ["--data", "{data}", "--out", "{case}/x.txt"] + SMALL, 2, "must be one of .csv",
         absent=("{case}/x.txt",)),

    # 2: non-finite or out-of-range output is a failed row (bench) or an error (rectify)
    Case("bench-nan-all", 2, B + ["--data", "{data}", "--methods", plugin("nan_all") + ",bilinear", "--out",
                                  "{out}"] + SMALL, 0, check=_failed_with("non-finite", "nan_all")),
    Case("bench-nan-part", 2, B + ["--data", "{data}", "--methods", plugin("nan_part") + ",bilinear", "--out",
                                   "{out}"] + SMALL, 0, check=_failed_with("12 non-finite", "nan_part")),
    Case("bench-inf", 2, B + ["--data", "{data}", "--methods", plugin("inf") + ",bilinear", "--out", "{out}"] + SMALL,
         0, check=_failed_with("non-finite", "inf")),
    Case("bench-0-255-output", 2, B + ["--data", "{data}", "--methods", plugin("scale255") + ",bilinear", "--out",
                                       "{out}"] + SMALL, 0, check=_failed_with("far outside [0, 1]", "scale255")),
    Case("rectify-nan", 2, ["rectify", "{bayer}", "--map", "{map}", "--method", plugin("nan_part"), "--out",
                            "{case}/o.png"], 2, "non-finite values", absent=("{case}/o.png",)),
    Case("rectify-inf", 2, ["rectify", "{bayer}", "--map", "{map}", "--method", plugin("inf"), "--out",
                            "{case}/o.png"], 2, "non-finite values", absent=("{case}/o.png",)),
    Case("rectify-0-255", 2, ["rectify", "{bayer}", "--map", "{map}", "--method", plugin("scale255"), "--out",
                              "{case}/o.png"], 2, "scaled to 0-255", absent=("{case}/o.png",)),
    Case("leaderboard-nan-ok-row", 2, ["leaderboard", "{nan_ok_csv}"], 0, check=_leaderboard_counts_failure,
         untouched=("nan_ok_csv",)),
    Case("bench-retry-nan-ok-row", 2, B + ["--data", "{data}", "--methods", "bilinear", "--scenes", "smooth",
                                           "--sigmas", "0,5", "--retry-failed", "--out", "{nan_ok_csv}"], 0,
         check=_retried, copies=("nan_ok_csv",)),

    # 3: a method cannot change what the methods after it receive
    Case("bench-plugin-shifts-map", 3, B + ["--data", "{data}", "--methods", plugin("shift_map") + ",bilinear,hql",
                                            "--out", "{out}"] + SMALL, 0, check=_clean_after("shift_map")),
    Case("bench-plugin-forces-write", 3, B + ["--data", "{data}", "--methods",
                                              plugin("shift_map_forced") + ",bilinear,hql", "--out", "{out}"] + SMALL,
         0, check=_clean_after("shift_map_forced")),
    Case("rectify-plugin-shifts-map", 3, ["rectify", "{bayer}", "--map", "{map}", "--method", plugin("shift_map"),
                                          "--out", "{case}/o.png"], 2, "read-only", absent=("{case}/o.png",),
         untouched=("map", "bayer")),

    # 4: time limits
    Case("bench-hang-serial", 4, B + ["--data", "{data}", "--methods", ",".join([plugin("hang"), "bilinear",
                                                                                 plugin("spin"), "hql"]),
                                      "--timeout", "1.5", "--out", "{out}"] + SMALL, 0, check=_both_fail_then_ok),
    Case("bench-hang-workers", 4, B + ["--data", "{data}", "--methods", ",".join([plugin("hang"), "bilinear",
                                                                                  plugin("spin"), "hql"]),
                                       "--timeout", "1.5", "--workers", "2", "--out", "{out}"] + SMALL, 0,
         check=_both_fail_then_ok),
    Case("rectify-hang", 4, ["rectify", "{bayer}", "--map", "{map}", "--method", plugin("hang"), "--timeout", "1",
                             "--out", "{case}/o.png"], 2, "timed out after 1 s", absent=("{case}/o.png",),
         process=True),
    Case("rectify-spin", 4, ["rectify", "{bayer}", "--map", "{map}", "--method", plugin("spin"), "--timeout", "1",
                             "--out", "{case}/o.png"], 2, "timed out after 1 s", absent=("{case}/o.png",),
         process=True),
    Case("bench-timeout-zero", 4, B + ["--data", "{data}", "--timeout", "0", "--out", "{out}"] + SMALL, 2,
         "--timeout must be", absent=("out",)),
    Case("rectify-timeout-negative", 4, ["rectify", "{bayer}", "--map", "{map}", "--timeout", "-1", "--out",
                                         "{case}/o.png"], 2, "--timeout must be", absent=("{case}/o.png",)),

    # 5: nothing a method does ends the run
    Case("bench-sys-exit", 5, B + ["--data", "{data}", "--methods", plugin("exits") + ",bilinear", "--out",
                                   "{out}"] + SMALL, 0, check=_failed_with("sys.exit(0)", "exits")),
    Case("bench-os-exit", 5, B + ["--data", "{data}", "--methods", plugin("hard_exit") + ",bilinear", "--out",
                                  "{out}"] + SMALL, 0, check=_failed_with("ended its worker process", "hard_exit")),
    Case("bench-os-exit-workers", 5, B + ["--data", "{data}", "--methods", plugin("hard_exit") + ",bilinear",
                                          "--workers", "2", "--out", "{out}"] + SMALL, 0,
         check=_failed_with("ended its worker process", "hard_exit")),
    Case("bench-exit-at-import", 5, B + ["--data", "{data}", "--methods", "{exit_at_import}:f", "--out", "{out}"]
         + SMALL, 2, "sys.exit(3)", absent=("out",)),
    Case("rectify-sys-exit", 5, ["rectify", "{bayer}", "--map", "{map}", "--method", plugin("exits"), "--out",
                                 "{case}/o.png"], 2, "sys.exit(0)", absent=("{case}/o.png",)),
    Case("rectify-os-exit", 5, ["rectify", "{bayer}", "--map", "{map}", "--method", plugin("hard_exit"), "--out",
                                "{case}/o.png"], 2, "os._exit(0)", absent=("{case}/o.png",)),
    Case("rectify-exit-at-import", 5, ["rectify", "{bayer}", "--map", "{map}", "--method", "{exit_at_import}:f",
                                       "--out", "{case}/o.png"], 2, "sys.exit(3)", absent=("{case}/o.png",)),
    Case("bench-raises-and-wrong-type", 5, B + ["--data", "{data}", "--methods", ",".join(
        [plugin("raises"), plugin("wrong_type"), "bilinear"]), "--out", "{out}"] + SMALL, 0,
        check=_failed_with("plugin bug", "raises")),

    # 6: one line and exit 2 instead of a traceback
    *[Case(f"{cmd}-out-is-folder", 6, argv + ["--out", "{folder}"], 2, "is a folder", untouched=("folder",))
      for cmd, argv in (
          ("rectify", ["rectify", "{bayer}", "--map", "{map}"]),
          ("mosaic", ["mosaic", "{rgb}"]),
          ("leaderboard", ["leaderboard", "{good_csv}"]),
          ("bench", B + ["--data", "{data}"] + SMALL),
      )],
    *[Case(f"{cmd}-out-is-file", 6, argv + ["--out", "{file}"], 2, "is not a folder", untouched=("file",))
      for cmd, argv in (
          ("report", ["report", "{good_csv}"]),
          ("render", ["render", "--preset", "tiny", "--quiet"]),
      )],
    *[Case(f"{cmd}-out-under-file", 6, argv + ["--out", "{file}/" + name], 2, "is a file, not a folder",
           untouched=("file",))
      for cmd, argv, name in (
          ("rectify", ["rectify", "{bayer}", "--map", "{map}"], "o.png"),
          ("mosaic", ["mosaic", "{rgb}"], "o.png"),
          ("leaderboard", ["leaderboard", "{good_csv}"], "o.md"),
          ("bench", B + ["--data", "{data}"] + SMALL, "o.csv"),
          ("report", ["report", "{good_csv}"], "rep"),
          ("render", ["render", "--preset", "tiny"], "ds"),
      )],
    *[Case(f"{cmd}-out-unwritable", 6, argv + ["--out", "/proc/jdr-corpus/" + name], 2, "cannot")
      for cmd, argv, name in (
          ("rectify", ["rectify", "{bayer}", "--map", "{map}"], "o.png"),
          ("mosaic", ["mosaic", "{rgb}"], "o.png"),
          ("leaderboard", ["leaderboard", "{good_csv}"], "o.md"),
          ("bench", B + ["--data", "{data}"] + SMALL, "o.csv"),
          ("report", ["report", "{good_csv}"], "rep"),
          ("render", ["render", "--preset", "tiny"], "ds"),
      )],
    Case("rectify-map-corrupt-chunks", 6, ["rectify", "{bayer}", "--map", "{map_chunks}", "--out", "{case}/o.png"],
         2, "map_chunks.h5", absent=("{case}/o.png",), untouched=("map_chunks",)),
    Case("rectify-map-x-is-group", 6, ["rectify", "{bayer}", "--map", "{map_group}", "--out", "{case}/o.png"], 2,
         "is not a dataset", absent=("{case}/o.png",)),
    Case("rectify-param-trace", 6, ["rectify", "{bayer}", "--map", "{map}", "--method", "joint", "--param",
                                    "trace=5", "--out", "{case}/o.png"], 2, "Python API only",
         absent=("{case}/o.png",)),
    Case("rectify-param-reference", 6, ["rectify", "{bayer}", "--map", "{map}", "--method", "joint", "--param",
                                        'reference="x"', "--out", "{case}/o.png"], 2, "Python API only",
         absent=("{case}/o.png",)),
    Case("bench-option-trace", 6, B + ["--data", "{data}", "--methods", "joint[trace=5]", "--out", "{out}"] + SMALL,
         2, "Python API only", absent=("out",)),
    Case("rectify-wrong-shape", 6, ["rectify", "{bayer}", "--map", "{map}", "--method", plugin("wrong_shape"),
                                    "--out", "{case}/o.png"], 2, "returned shape (5, 5, 3)", absent=("{case}/o.png",)),
    Case("rectify-wrong-type", 6, ["rectify", "{bayer}", "--map", "{map}", "--method", plugin("wrong_type"),
                                   "--out", "{case}/o.png"], 2, "returned", absent=("{case}/o.png",)),
    Case("rectify-plugin-raises", 6, ["rectify", "{bayer}", "--map", "{map}", "--method", plugin("raises"),
                                      "--out", "{case}/o.png"], 2, "plugin bug", absent=("{case}/o.png",)),
    Case("calibrate-manifest-list", 6, ["calibrate", "{manifest_list}"], 2, "not a jdr dataset manifest",
         untouched=("manifest_list",), copies=("manifest_list",)),
    Case("calibrate-manifest-no-settings", 6, ["calibrate", "{manifest_nosettings}"], 2, "'settings' is missing",
         untouched=("manifest_nosettings",), copies=("manifest_nosettings",)),
    Case("calibrate-manifest-bad-settings", 6, ["calibrate", "{manifest_badsettings}"], 2, "damaged settings",
         untouched=("manifest_badsettings",), copies=("manifest_badsettings",)),

    # 7: the whole plan (data and options) is checked before the first row: nothing is written
    *[Case(f"bench-{name}", 7, B + ["--data", "{" + name + "}", "--out", "{out}"] + SMALL, 2, message,
           absent=("out",))
      for name, message in (("gray_data", "expected an RGB image"), ("corrupt_data", "not a readable image"),
                            ("odd_data", "even sides"), ("small_fish_data", "outside the 32 x 32 sensor"),
                            ("mapsize_data", "does not match the map"))],
    *[Case(f"bench-option-{slug}", 7, B + ["--data", "{data}", "--methods", spec, "--out", "{out}"] + SMALL, 2,
           message, absent=("out",))
      for slug, spec, message in (("config-nope", "joint[config=nope]", "unknown config 'nope'"),
                                  ("mu-abc", "joint[mu=abc]", "mu must be a finite number"),
                                  ("mu-negative", "joint[mu=-1]", "mu must be a finite number > 0"),
                                  ("iterations-float", "joint[iterations=2.5]", "iterations must be an integer"),
                                  ("nosuch", "joint[nosuch=1]", "no option nosuch"),
                                  ("nlm-even-window", "nlm[template_window=6]", "odd integer"),
                                  ("nlm-h-text", "nlm[h_ratio=strong]", "should be a number"),
                                  ("interp-nope", "bilinear[interpolation=nope]", "unknown interpolation"),
                                  ("plugin-option-type", plugin("raises") + "[x=1]", "no option x"))],
    Case("rectify-param-config-nope", 7, ["rectify", "{bayer}", "--map", "{map}", "--method", "joint", "--param",
                                          "config=nope", "--out", "{case}/o.png"], 2, "unknown config",
         absent=("{case}/o.png",)),

    # 8: no duplicate rows, no silent selection change
    Case("bench-sigmas-repeated", 8, B + ["--data", "{data}", "--sigmas", "0,0", "--scenes", "smooth", "--out",
                                          "{out}"], 2, "--sigmas lists 0 twice", absent=("out",)),
    Case("bench-sigmas-0-and-0.0", 8, B + ["--data", "{data}", "--sigmas", "0,0.0", "--scenes", "smooth", "--out",
                                           "{out}"], 2, "--sigmas lists", absent=("out",)),
    Case("bench-methods-repeated", 8, B + ["--data", "{data}", "--methods", "bilinear,bilinear", "--out", "{out}"]
         + SMALL, 2, "--methods lists bilinear twice", absent=("out",)),
    Case("bench-scenes-repeated", 8, B + ["--data", "{data}", "--scenes", "smooth,smooth", "--frames", "1,1",
                                          "--sigmas", "0", "--out", "{out}"], 2, "--scenes lists smooth twice",
         absent=("out",)),
    Case("bench-max-frames-negative", 8, B + ["--data", "{data}", "--max-frames", "-1", "--out", "{out}"] + SMALL,
         2, "--max-frames must be >= 1", absent=("out",)),
    Case("bench-max-frames-zero", 8, B + ["--data", "{data}", "--max-frames", "0", "--out", "{out}"] + SMALL, 2,
         "--max-frames must be >= 1", absent=("out",)),
    Case("bench-unpaired-frame", 8, B + ["--data", "{lonely_data}", "--scenes", "smooth", "--sigmas", "0", "--out",
                                         "{out}"], 2, "0003.png has no partner", absent=("out",)),
    Case("bench-frames-reversed-range", 8, B + ["--data", "{data}", "--frames", "5-3", "--out", "{out}"], 2,
         "is empty", absent=("out",)),
    Case("bench-frames-negative", 8, B + ["--data", "{data}", "--frames", "-1", "--out", "{out}"], 2,
         "--frames wants", absent=("out",)),

    # 9: a report that fails leaves the old one whole; checks come before the work
    Case("report-bad-iterations", 9, ["report", "{good_csv}", "--data", "{data}", "--iterations", "0", "--out",
                                      "{report}"], 2, "--iterations must be", untouched=("report",),
         copies=("report",)),
    Case("report-unknown-scene", 9, ["report", "{good_csv}", "--data", "{data}", "--scenes", "nowhere", "--out",
                                     "{report}"], 2, "no scene nowhere", untouched=("report",), copies=("report",)),
    Case("report-missing-dataset", 9, ["report", "{good_csv}", "--data", "{case}/nothing", "--out", "{report}"], 2,
         "no such dataset folder", untouched=("report",), copies=("report",)),
    Case("report-sigma-absent", 9, ["report", "{good_csv}", "--sigma", "7", "--out", "{report}"], 2,
         "the CSVs have sigma", untouched=("report",), copies=("report",)),
    Case("report-into-foreign-folder", 9, ["report", "{good_csv}", "--out", "{data}"], 2,
         "a jdr report does not write", untouched=("data",)),
    Case("report-replaces-whole", 9, ["report", "{good_csv}", "--out", "{report}"], 0, check=_report_replaced,
         copies=("report",)),

    # 10: bounded sizes
    Case("render-size-huge", 10, ["render", "--out", "{case}/ds", "--size", "1000000", "--quiet"], 2,
         "--allow-large", absent=("{case}/ds",)),
    Case("render-size-odd", 10, ["render", "--out", "{case}/ds", "--size", "255", "--quiet"], 2, "even number",
         absent=("{case}/ds",)),

    # 12: misleading messages; inputs of our own
    Case("rectify-bayer-is-folder", 12, ["rectify", "{folder}", "--map", "{map}", "--out", "{case}/o.png"], 2,
         "is a folder of inputs; --out must be a folder too"),
    Case("rectify-map-is-folder", 12, ["rectify", "{bayer}", "--map", "{folder}", "--out", "{case}/o.png"], 2,
         "is a folder, not a map file"),
    Case("bench-data-missing", 12, B + ["--data", "{case}/nothing", "--out", "{out}"] + SMALL, 2,
         "no such dataset folder", absent=("out",)),
    Case("bench-data-is-file", 12, B + ["--data", "{file}", "--out", "{out}"] + SMALL, 2, "is not a folder",
         absent=("out",)),
    Case("bench-no-calibration", 12, B + ["--data", "{no_map_data}", "--out", "{out}"] + SMALL, 2,
         "no calibration.h5", absent=("out",)),
    Case("rectify-4-channel-mosaic", 12, ["rectify", "{bayer_rgba}", "--input", "mosaic", "--map", "{map}", "--out",
                                          "{case}/o.png"], 2,
         "this image has 4", absent=("{case}/o.png",)),
    Case("rectify-odd-mosaic", 12, ["rectify", "{bayer_odd}", "--map", "{map}", "--out", "{case}/o.png"], 2,
         "must be even", absent=("{case}/o.png",)),
    Case("rectify-nan-map", 12, ["rectify", "{bayer}", "--map", "{map_nan}", "--out", "{case}/o.png"], 2,
         "NaN or infinite", absent=("{case}/o.png",)),
    Case("rectify-h5-without-map", 12, ["rectify", "{bayer}", "--map", "{map_empty}", "--out", "{case}/o.png"], 2,
         "holds no map", absent=("{case}/o.png",)),
    Case("rectify-mat-without-mapx", 12, ["rectify", "{bayer}", "--map", "{map_nomapx}", "--out", "{case}/o.png"],
         2, "lacks 'mapx'", absent=("{case}/o.png",)),
    Case("rectify-not-hdf5", 12, ["rectify", "{bayer}", "--map", "{not_h5}", "--out", "{case}/o.png"], 2,
         "not a readable HDF5", absent=("{case}/o.png",)),
    Case("rectify-missing-bayer", 12, ["rectify", "{case}/none.png", "--map", "{map}", "--out", "{case}/o.png"], 2,
         "no such file", absent=("{case}/o.png",)),
    Case("rectify-sigma-nan", 12, ["rectify", "{bayer}", "--map", "{map}", "--sigma", "nan", "--out",
                                   "{case}/o.png"], 2, "--sigma must be", absent=("{case}/o.png",)),
    Case("rectify-out-jpg", 12, ["rectify", "{bayer}", "--map", "{map}", "--out", "{case}/o.jpg"], 2,
         "output must be one of", absent=("{case}/o.jpg",)),
    Case("mosaic-sigma-negative", 12, ["mosaic", "{rgb}", "--sigma", "-1", "--out", "{case}/o.png"], 2,
         "--sigma must be", absent=("{case}/o.png",)),
    Case("mosaic-seed-negative", 12, ["mosaic", "{rgb}", "--seed", "-1", "--out", "{case}/o.png"], 2,
         "--seed must be", absent=("{case}/o.png",)),
    Case("mosaic-gray-input", 12, ["mosaic", "{bayer}", "--out", "{case}/o.png"], 2, "expected an RGB image",
         absent=("{case}/o.png",)),
    Case("bench-seed-negative", 12, B + ["--data", "{data}", "--seed", "-1", "--out", "{out}"] + SMALL, 2,
         "--seed must be >= 0", absent=("out",)),
    Case("bench-sigmas-nan", 12, B + ["--data", "{data}", "--sigmas", "nan", "--out", "{out}"], 2,
         "--sigmas must be numbers >= 0", absent=("out",)),
    Case("bench-sigmas-inf", 12, B + ["--data", "{data}", "--sigmas", "inf", "--out", "{out}"], 2,
         "--sigmas must be numbers >= 0", absent=("out",)),
    Case("bench-workers-negative", 12, B + ["--data", "{data}", "--workers", "-1", "--out", "{out}"] + SMALL, 2,
         "--workers must be >= 1", absent=("out",)),
    Case("bench-york-with-map", 12, B + ["--york", "{data}", "--map", "analytic", "--out", "{out}"] + SMALL, 2,
         "drop --map", absent=("out",)),
    Case("bench-plugin-file-missing", 12, B + ["--data", "{data}", "--methods", "{case}/none.py:f", "--out",
                                               "{out}"] + SMALL, 2, "no such plugin file", absent=("out",)),
    Case("bench-plugin-no-function", 12, B + ["--data", "{data}", "--methods", plugin("nothing_here"), "--out",
                                              "{out}"] + SMALL, 2, "has no attribute", absent=("out",)),
    Case("leaderboard-format-unknown", 12, ["leaderboard", "{good_csv}", "--format", "xml", "--out",
                                            "{case}/b.xml"], 2, "--format must be", absent=("{case}/b.xml",)),
    Case("leaderboard-csv-is-folder", 12, ["leaderboard", "{folder}"], 2, "is a folder"),
    Case("leaderboard-binary", 12, ["leaderboard", "{binary_csv}"], 2, "not a jdr bench CSV",
         untouched=("binary_csv",)),
    Case("leaderboard-torn-header", 12, ["leaderboard", "{torn_header_csv}"], 2, "start of a jdr bench header",
         untouched=("torn_header_csv",)),
    Case("calibrate-missing-folder", 12, ["calibrate", "{case}/nothing"], 2, "no such dataset folder"),
    Case("calibrate-no-manifest", 12, ["calibrate", "{folder}"], 2, "no manifest.json", untouched=("folder",),
         unwritten=("folder",)),
    Case("render-fov-zero", 12, ["render", "--out", "{case}/ds", "--fov", "0", "--quiet"], 2, "--fov must be",
         absent=("{case}/ds",)),
    Case("render-unknown-preset", 12, ["render", "--out", "{case}/ds", "--preset", "huge", "--quiet"], 2,
         "unknown preset", absent=("{case}/ds",)),
    Case("render-bad-shard", 12, ["render", "--out", "{case}/ds", "--shard", "3/2", "--quiet"], 2, "--shard K/N",
         absent=("{case}/ds",)),
    Case("render-unknown-scene", 12, ["render", "--out", "{case}/ds", "--scenes", "moon", "--quiet"], 2,
         "unknown scene moon", absent=("{case}/ds",)),

    # --dask and --device (issue 13): one line, nothing written, an existing CSV untouched
    Case("bench-dask-local-zero", 12, B + ["--data", "{data}", "--dask", "local:0", "--out", "{good_csv}"] + SMALL,
         2, "N >= 1 worker processes", untouched=("good_csv",), copies=("good_csv",)),
    Case("bench-dask-unreachable", 12, B + ["--data", "{data}", "--dask", "127.0.0.1:9", "--methods", "hql",
                                            "--out", "{good_csv}"] + SMALL, 2,
         "no Dask scheduler answers at tcp://127.0.0.1:9", untouched=("good_csv",), copies=("good_csv",)),
    Case("bench-dask-and-workers", 12, B + ["--data", "{data}", "--dask", "local:2", "--workers", "2", "--out",
                                            "{out}"] + SMALL, 2, "give one of them", absent=("out",)),
    Case("render-dask-and-shard", 12, ["render", "--out", "{case}/ds", "--dask", "local:2", "--shard", "1/2",
                                       "--quiet"], 2, "give one of them", absent=("{case}/ds",)),
    Case("render-dask-local-zero", 12, ["render", "--out", "{case}/ds", "--dask", "local:0", "--quiet"], 2,
         "N >= 1 worker processes", absent=("{case}/ds",)),
    Case("render-device-unknown", 12, ["render", "--out", "{case}/ds", "--device", "tpu", "--quiet"], 2,
         "invalid choice: 'tpu'", absent=("{case}/ds",)),
    Case("render-threads-negative", 12, ["render", "--out", "{case}/ds", "--threads", "-1", "--quiet"], 2,
         "--threads must be >= 0", absent=("{case}/ds",)),

    # lenses (jdr map, jdr render --lens): one line naming the file and the problem, nothing written
    Case("map-unknown-lens", 12, ["map", "--lens", "fishy", "--size", "64x48", "--out", "{case}/m.h5"], 2,
         "unknown lens 'fishy'", absent=("{case}/m.h5",)),
    Case("map-calib-missing", 12, ["map", "--lens", "kb:{case}/none.yaml", "--out", "{case}/m.h5"], 2,
         "none.yaml: no such calibration file", absent=("{case}/m.h5",)),
    Case("map-calib-unknown-format", 12, ["map", "--lens", "kb:{notes_txt}", "--out", "{case}/m.h5"], 2,
         "notes.txt: unknown calibration format", absent=("{case}/m.h5",)),
    Case("map-calib-missing-keys", 12, ["map", "--lens", "kb:{nokeys_yaml}", "--out", "{case}/m.h5"], 2,
         "nokeys.yaml: no 'camera_matrix'", absent=("{case}/m.h5",)),
    Case("map-calib-pinhole-model", 12, ["map", "--lens", "kb:{pinhole_yaml}", "--out", "{case}/m.h5"], 2,
         "pinhole radial-tangential", absent=("{case}/m.h5",)),
    Case("map-calib-wrong-model", 12, ["map", "--lens", "ocam:{kb_yaml}", "--out", "{case}/m.h5"], 2,
         "use 'kb:", absent=("{case}/m.h5",)),
    Case("map-aspect-mismatch", 12, ["map", "--lens", "kb:{kb_yaml}", "--size", "640x360", "--out", "{case}/m.h5"],
         2, "aspect ratio differs", absent=("{case}/m.h5",)),
    Case("map-fov-beyond-model", 12, ["map", "--lens", "orthographic", "--fov", "200", "--size", "64x48", "--out",
                                      "{case}/m.h5"], 2, "fov must be in (0, 180]", absent=("{case}/m.h5",)),
    Case("map-poly-not-monotone", 12, ["map", "--lens", "polynomial:0,-0.1,0.01,0,0", "--size", "64x48", "--out",
                                       "{case}/m.h5"], 2, "not monotone", absent=("{case}/m.h5",)),
    Case("map-fov-with-file", 12, ["map", "--lens", "kb:{kb_yaml}", "--fov", "190", "--out", "{case}/m.h5"], 2,
         "--fov does not apply", absent=("{case}/m.h5",)),
    Case("map-odd-size", 12, ["map", "--lens", "equisolid", "--size", "63x48", "--out", "{case}/m.h5"], 2,
         "even", absent=("{case}/m.h5",)),
    Case("map-out-suffix", 12, ["map", "--lens", "equisolid", "--size", "64x48", "--out", "{case}/m.png"], 2,
         "output must be one of", absent=("{case}/m.png",)),
    Case("map-keeps-existing-output", 12, ["map", "--lens", "kb:{notes_txt}", "--out", "{map}"], 2,
         "unknown calibration format", untouched=("map",)),
    Case("render-lens-unknown", 12, ["render", "--out", "{case}/ds", "--lens", "fishy", "--quiet"], 2,
         "unknown lens", absent=("{case}/ds",)),
    Case("render-lens-aspect", 12, ["render", "--out", "{case}/ds", "--lens", "kb:{kb_yaml}", "--size", "64x36",
                                    "--quiet"], 2, "aspect ratio differs", absent=("{case}/ds",)),
    Case("render-lens-master-too-large", 12, ["render", "--out", "{case}/ds", "--lens", "equidistant", "--size",
                                              "4096x3072", "--twin", "resampled", "--quiet"], 2,
         "master view (limit 8192)", absent=("{case}/ds",)),
    # the raw protocol (issue 10)
    Case("bench-raw-without-linear-renders", 12, B + ["--data", "{data}", "--protocol", "raw", "--noise", "dim",
                                                     "--scenes", "smooth", "--frames", "1", "--out", "{out}"], 2,
         "no linear render", untouched=("data",), absent=("{out}",)),
    Case("bench-raw-on-york", 12, B + ["--york", "{data}", "--protocol", "raw", "--noise", "dim", "--out", "{out}"],
         2, "8-bit sRGB images only", absent=("{out}",)),
    Case("bench-raw-negative-noise", 12, B + ["--data", "{data}", "--protocol", "raw", "--noise", "pg:a=0.01,b=-1",
                                             "--out", "{out}"], 2, "b to be a finite number >= 0", absent=("{out}",)),
    Case("bench-raw-keeps-existing-csv", 12, B + ["--data", "{data}", "--protocol", "raw", "--noise", "dim",
                                                 "--scenes", "smooth", "--frames", "1", "--out", "{good_csv}"], 2,
         "no linear render", untouched=("good_csv",)),
    Case("mosaic-exr-nan", 12, ["mosaic", "{nan_exr}", "--noise", "dim", "--out", "{case}/x.dng"], 2,
         "holds 1 NaN", absent=("{case}/x.dng",)),
    Case("mosaic-noise-unknown", 12, ["mosaic", "{linear_exr}", "--noise", "sunny", "--out", "{case}/x.dng"], 2,
         "unknown noise profile", absent=("{case}/x.dng",)),
    Case("rectify-dng-truncated", 12, ["rectify", "{truncated_dng}", "--map", "{map}", "--out", "{case}/x.png"], 2,
         "not a readable raw file", untouched=("truncated_dng",), absent=("{case}/x.png",)),
    # issue 27: the defects
    Case("bench-dask-no-port", 12, B + ["--data", "{data}", "--dask", "bogus-address", "--out", "{good_csv}"]
         + SMALL, 2, "needs a host and a port", untouched=("good_csv",), copies=("good_csv",)),
    Case("render-dask-no-port", 12, ["render", "--out", "{case}/ds", "--dask", "bogus", "--quiet"], 2,
         "needs a host and a port", absent=("{case}/ds",)),
    Case("map-size-huge", 10, ["map", "--lens", "equidistant", "--size", "60000x60000", "--out", "{case}/m.h5"], 2,
         "--allow-large", absent=("{case}/m.h5",)),
    Case("render-device-gpu-without-gpu", 12, ["render", "--out", "{case}/ds", "--preset", "tiny", "--device", "gpu",
                                               "--quiet"], 2, "Cycles sees no GPU", absent=("{case}/ds",),
         skip=_no_gpu_here),
    Case("render-device-gpu-deep-out", 12, ["render", "--out", "{case}/a/b/ds", "--preset", "tiny", "--device",
                                            "gpu", "--quiet"], 2, "Cycles sees no GPU", absent=("{case}/a",),
         skip=_no_gpu_here),
    Case("render-dask-unreachable", 12, ["render", "--out", "{case}/ds", "--preset", "tiny", "--dask",
                                         "tcp://127.0.0.1:9", "--quiet"], 2, "no Dask scheduler answers",
         absent=("{case}/ds",)),
    # issue 27: misleading or inconsistent answers
    Case("bench-sigmas-empty", 12, B + ["--data", "{data}", "--sigmas", "", "--out", "{out}"], 2,
         "--sigmas wants numbers", absent=("out",)),
    Case("bench-sigmas-empty-item", 12, B + ["--data", "{data}", "--sigmas", "0,,5", "--out", "{out}"], 2,
         "--sigmas wants numbers", absent=("out",)),
    Case("leaderboard-sigmas-empty", 12, ["leaderboard", "{good_csv}", "--sigmas", ""], 2, "--sigmas wants numbers"),
    Case("leaderboard-psnr-not-a-number", 12, ["leaderboard", "{abc_ok_csv}"], 2, "has psnr 'abc', not a number",
         untouched=("abc_ok_csv",)),
    # issue 46, item 11: answers that misled
    Case("leaderboard-ok-row-blank-seconds", 12, ["leaderboard", "{blank_seconds_csv}"], 2,
         "is an ok row without its seconds", untouched=("blank_seconds_csv",)),
    Case("rectify-complex-map", 12, ["rectify", "{bayer}", "--map", "{complex_map}", "--out", "{case}/o.png"], 2,
         "map values must be real numbers, got complex64", absent=("{case}/o.png",), untouched=("complex_map",)),
    Case("rectify-map-of-a-smaller-frame", 12, ["rectify", "{bayer}", "--map", "{small_frame_map}", "--out",
                                                "{case}/o.png"], 0, check=_warns_smaller_frame),
    Case("report-psnr-not-a-number", 12, ["report", "{abc_ok_csv}", "--out", "{case}/rep"], 2,
         "has psnr 'abc', not a number", untouched=("abc_ok_csv",), absent=("{case}/rep",)),
    Case("bench-psnr-not-a-number", 1, B + ["--data", "{data}", "--out", "{abc_ok_csv}"] + SMALL, 2,
         "has psnr 'abc', not a number", untouched=("abc_ok_csv",), copies=("abc_ok_csv",)),
    Case("rectify-patch-size-on-whole-image-config", 12, ["rectify", "{bayer}", "--map", "{map}", "--method",
                                                          "joint", "--param", "patch_size=16", "--out",
                                                          "{case}/o.png"], 2,
         "patch_size=16 asks for a patch solve, but config=auto solves the whole image", absent=("{case}/o.png",)),
    Case("rectify-patch-size-negative", 12, ["rectify", "{bayer}", "--map", "{map}", "--method", "joint", "--param",
                                             "patch_size=-1", "--out", "{case}/o.png"], 2,
         "patch_size must be an integer >= 2", absent=("{case}/o.png",)),
    Case("bench-out-in-new-folder", 12, B + ["--data", "{data}", "--methods", "bilinear", "--out",
                                             "{case}/new/sub/out.csv"] + SMALL, 0, check=_csv_in_new_folder),
    # library noise: run as a process, where C libraries write to the real stderr and stdout
    Case("rectify-cut-png", 12, ["rectify", "{cut_png}", "--map", "{map}", "--out", "{case}/o.png"], 2,
         "cut.png: not a readable image", absent=("{case}/o.png",), untouched=("cut_png",), process=True),
    Case("rectify-cut-dng", 12, ["rectify", "{cut_dng}", "--map", "{map}", "--out", "{case}/o.png"], 2,
         "not a readable raw file (Unexpected end of file", absent=("{case}/o.png",), untouched=("cut_dng",),
         process=True),
    Case("calibrate-images-cut-jpeg", 12, ["calibrate", "--images", "{cut_photos}", "--board", "9x6", "--square",
                                           "0.02", "--quiet", "--out", "{case}/c.h5"], 2, "a.jpg: ",
         absent=("{case}/c.h5",), untouched=("cut_photos",), process=True),
    Case("render-device-gpu-stdout-quiet", 12, ["render", "--out", "{case}/ds", "--preset", "tiny", "--device",
                                                "gpu", "--quiet"], 2, "Cycles sees no GPU", absent=("{case}/ds",),
         process=True, skip=_no_gpu_here, check=lambda p, out, err: _no_output(out)),
    Case("bench-hang-progress-quiet-exit", 4, ["bench", "--data", "{data}", "--methods",
                                               plugin("hang") + ",bilinear", "--timeout", "4", "--workers", "2",
                                               "--out", "{out}"] + SMALL, 0, check=_hang_progress_and_quiet_exit,
         process=True),
    Case("bench-dask-local-quiet-exit", 12, B + ["--data", "{data}", "--methods", "bilinear,hql", "--dask", "local:1",
                                                 "--out", "{out}"] + SMALL, 0, check=_quiet_stderr, process=True),
    Case("rectify-dng-keeps-existing-output", 12, ["rectify", "{good_dng}", "--map", "{map}", "--pattern", "GBRG",
                                                   "--out", "{case}/kept.png"], 2, "CFA pattern is RGGB",
         absent=("{case}/kept.png",)),
]


def _expand(text: str, paths: dict) -> str:
    for name, value in paths.items():
        text = text.replace("{" + name + "}", str(value))
    return text


def run_case(case: Case, materials: dict, folder: Path, capsys=None):
    """Run one case; returns (exit status, stdout, stderr, paths)."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = dict(materials, case=folder, out=folder / "out.csv")
    for name in case.copies:
        source = materials[name]
        target = folder / source.name
        (shutil.copytree if source.is_dir() else shutil.copy2)(source, target)
        paths[name] = target
    argv = [_expand(a, paths) for a in case.argv]
    watched = {name: paths[name] for name in case.untouched}
    watched.update({f"mtime:{name}": paths[name] for name in case.unwritten})
    before = {name: sha(p) if not name.startswith("mtime:") else p.stat().st_mtime_ns for name, p in watched.items()}
    for name in case.copies:
        paths[f"{name}_before"] = paths[name].read_bytes() if paths[name].is_file() else None
    if case.process or ALL_IN_SUBPROCESS or case.pythonpath:
        path = os.pathsep.join(([str(paths[case.pythonpath])] if case.pythonpath else []) + [str(REPO)])
        done = subprocess.run([sys.executable, "-m", "jdr.cli"] + argv, cwd=REPO, capture_output=True, text=True,
                              timeout=60, env=dict(os.environ, PYTHONPATH=path))
        code, out, err = done.returncode, done.stdout, done.stderr
    else:
        from jdr.cli import main

        code = main(argv)
        captured = capsys.readouterr()
        out, err = captured.out, captured.err
    after = {name: sha(p) if not name.startswith("mtime:") else p.stat().st_mtime_ns for name, p in watched.items()}
    return code, out, err, paths, before, after


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input(case, materials, tmp_path, capsys):
    reason = case.skip() if case.skip is not None else None
    if reason:
        pytest.skip(reason)
    code, out, err, paths, before, after = run_case(case, materials, tmp_path / "case", capsys)
    assert code == case.code, f"exit {code}, expected {case.code}; stderr: {err[-600:]}"
    if case.code != 0:
        lines = [line for line in err.splitlines() if line.strip()]
        assert len(lines) == 1 and lines[0].startswith("jdr ") and ": error: " in lines[0], err[-600:]
        assert case.message in lines[0], lines[0]
    assert after == before, "a file that must be untouched changed"
    for name in case.absent:
        target = Path(_expand(name, paths)) if "{" in name else paths[name]
        assert not target.exists(), f"{target} was created"
    if case.check is not None:
        case.check(paths, out, err)


def test_every_class_is_covered():
    assert {c.klass for c in CASES} >= {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 12}
    assert len({c.id for c in CASES}) == len(CASES)
