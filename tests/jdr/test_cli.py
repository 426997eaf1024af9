import subprocess
import sys

import h5py
import numpy as np
import pytest

from jdr import read_image, write_image
from jdr.cli import main
from jdr.maps import RectificationMap, write_map


@pytest.fixture
def files(tmp_path, smooth_pair):
    fisheye, pinhole, rmap = smooth_pair
    write_image(tmp_path / "fisheye.png", fisheye)
    write_map(tmp_path / "map.h5", rmap)
    return tmp_path


def run(argv, capsys):
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_help_lists_commands():
    proc = subprocess.run([sys.executable, "-m", "jdr.cli", "--help"], capture_output=True, text=True)
    assert proc.returncode == 0
    for command in ("rectify", "mosaic", "methods"):
        assert command in proc.stdout


def test_mosaic_then_rectify(files, capsys, smooth_pair):
    from jdr.metrics import psnr

    code, out, _ = run(["mosaic", str(files / "fisheye.png"), "--sigma", "5", "--seed", "1",
                        "--out", str(files / "bayer.png")], capsys)
    assert code == 0 and "bayer.png" in out
    bayer = read_image(files / "bayer.png")
    assert bayer.ndim == 2 and bayer.shape == (128, 128)
    code, out, _ = run(["rectify", str(files / "bayer.png"), "--map", str(files / "map.h5"), "--method", "hql",
                        "--out", str(files / "out.png")], capsys)
    assert code == 0
    rect = read_image(files / "out.png")
    assert rect.shape == (128, 128, 3)
    assert psnr(smooth_pair[1], rect, smooth_pair[2].mask()) > 28
    # The same seed gives the same file.
    run(["mosaic", str(files / "fisheye.png"), "--sigma", "5", "--seed", "1", "--out", str(files / "b2.png")], capsys)
    assert (files / "b2.png").read_bytes() == (files / "bayer.png").read_bytes()


def _bad(argv, capsys, match, out_file):
    code, _, err = run(argv, capsys)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and match in err, err
    assert not out_file.exists()
    assert not list(out_file.parent.glob(".*tmp*"))


def test_bad_inputs(files, capsys, smooth_pair):
    out = files / "out.png"
    write_image(files / "bayer.png", smooth_pair[0][..., 1])
    bayer, mp = str(files / "bayer.png"), str(files / "map.h5")
    # Map of the wrong shape for this mosaic: values fall outside the sensor.
    write_image(files / "small.png", smooth_pair[0][:64, :64, 1])
    _bad(["rectify", str(files / "small.png"), "--map", mp, "--out", str(out)], capsys, "map.h5: ", out)
    # NaN map values.
    rmap = smooth_pair[2]
    nan_x = rmap.map_x.copy()
    nan_x[0, 0] = np.nan
    with h5py.File(files / "nan.h5", "w") as h:
        h["map_x"], h["map_y"] = nan_x, rmap.map_y
    _bad(["rectify", bayer, "--map", str(files / "nan.h5"), "--out", str(out)], capsys, "nan.h5: map holds 1 NaN", out)
    # Out-of-range map values.
    write_map(files / "far.h5", RectificationMap(rmap.map_x * 3, rmap.map_y, kind="analytic"))
    _bad(["rectify", bayer, "--map", str(files / "far.h5"), "--out", str(out)], capsys, "fall outside", out)
    # Odd-sized and three-channel mosaics.
    write_image(files / "odd.png", smooth_pair[0][:127, :127, 1])
    _bad(["rectify", str(files / "odd.png"), "--map", mp, "--out", str(out)], capsys, "odd.png: Bayer mosaic size", out)
    _bad(["rectify", str(files / "fisheye.png"), "--input", "mosaic", "--map", mp, "--out", str(out)], capsys,
         "has 3", out)  # without --input mosaic a colour image is a photo (tests/jdr/test_photos.py)
    # Unknown method and pattern.
    _bad(["rectify", bayer, "--map", mp, "--method", "magic", "--out", str(out)], capsys, "unknown method", out)
    _bad(["rectify", bayer, "--map", mp, "--pattern", "RGBG", "--out", str(out)], capsys, "unknown Bayer", out)
    # Missing and corrupt files.
    _bad(["rectify", str(files / "none.png"), "--map", mp, "--out", str(out)], capsys, "none.png: no such file", out)
    (files / "corrupt.png").write_bytes(b"\x89PNG garbage")
    _bad(["rectify", str(files / "corrupt.png"), "--map", mp, "--out", str(out)], capsys, "not a readable image", out)
    (files / "corrupt.h5").write_bytes(b"garbage")
    _bad(["rectify", bayer, "--map", str(files / "corrupt.h5"), "--out", str(out)], capsys, "corrupt.h5", out)
    _bad(["rectify", bayer, "--map", mp, "--out", str(files / "out.jpg")], capsys, "output must be", files / "out.jpg")
    # Argument errors are one line and status 2 too.
    _bad(["rectify", bayer, "--out", str(out)], capsys, "--map", out)
    # mosaic's own bad input.
    _bad(["mosaic", str(files / "odd.png"), "--out", str(out)], capsys, "RGB", out)
    _bad(["mosaic", str(files / "fisheye.png"), "--sigma", "-3", "--out", str(out)], capsys, "sigma", out)


def test_existing_output_survives_a_failed_run(files, capsys):
    out = files / "out.png"
    out.write_bytes(b"finished work")
    code, _, _ = run(["rectify", str(files / "fisheye.png"), "--input", "mosaic", "--map", str(files / "map.h5"),
                      "--out", str(out)], capsys)
    assert code == 2 and out.read_bytes() == b"finished work"


def test_methods_command(capsys):
    code, out, _ = run(["methods"], capsys)
    assert code == 0 and "bilinear" in out and "hql" in out
    lines = {line.split()[0]: line for line in out.splitlines()}
    # the plug-and-play solver is listed apart, with its options; joint names it as its alias only
    assert "prior" in lines["pnp"] and "lam" in lines["pnp"]
    assert "prior" not in lines["joint"] and "joint[config=pnp,...] is pnp[...]" in lines["joint"]


def test_rectify_takes_a_method_as_bench_names_it(files, capsys, smooth_pair):
    """``--method 'nlm[h_ratio=0.5]'`` is ``--method nlm --param h_ratio=0.5``; the same option twice is refused."""
    run(["mosaic", str(files / "fisheye.png"), "--sigma", "10", "--seed", "1", "--out", str(files / "b.png")], capsys)
    common = [str(files / "b.png"), "--map", str(files / "map.h5"), "--sigma", "10"]
    code, out, _ = run(["rectify", *common, "--method", "nlm[h_ratio=0.5]", "--out", str(files / "a.png")], capsys)
    assert code == 0 and "method nlm[h_ratio=0.5]" in out
    assert run(["rectify", *common, "--method", "nlm", "--param", "h_ratio=0.5", "--out", str(files / "c.png")],
               capsys)[0] == 0
    assert np.array_equal(read_image(files / "a.png"), read_image(files / "c.png"))
    run(["rectify", *common, "--method", "nlm", "--out", str(files / "e.png")], capsys)
    assert not np.array_equal(read_image(files / "a.png"), read_image(files / "e.png"))  # the option took effect
    out = files / "d.png"
    _bad(["rectify", *common, "--method", "nlm[h_ratio=0.5]", "--param", "h_ratio=0.7", "--out", str(out)], capsys,
         "--method 'nlm[h_ratio=0.5]' and --param both set h_ratio", out)
    _bad(["rectify", *common, "--method", "nlm[h_ratio]", "--out", str(out)], capsys, "is not KEY=VALUE", out)
    _bad(["rectify", *common, "--method", "nlm[mu=2]", "--out", str(out)], capsys, "has no option mu", out)


def test_a_map_of_another_frame_size_is_refused(files, capsys, smooth_pair):
    """A map that records its sensor's size refuses a mosaic of another size, naming both (it would
    otherwise sample an off-centre part of it)."""
    from dataclasses import replace

    _, _, rmap = smooth_pair
    write_map(files / "wide.h5", replace(rmap, sensor_shape=(120, 160)))
    run(["mosaic", str(files / "fisheye.png"), "--out", str(files / "b.png")], capsys)
    out = files / "out.png"
    _bad(["rectify", str(files / "b.png"), "--map", str(files / "wide.h5"), "--out", str(out)], capsys,
         "wide.h5: the map is of a 160 x 120 frame, the mosaic", out)
    write_map(files / "same.h5", replace(rmap, sensor_shape=(128, 128)))
    assert run(["rectify", str(files / "b.png"), "--map", str(files / "same.h5"), "--out", str(out)], capsys)[0] == 0
