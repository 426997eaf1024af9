"""DNG out and raw files in: our writer checked with an independent reader (rawpy / LibRaw), and
``jdr rectify`` on a DNG against ``jdr.rectify`` on the same array."""

import numpy as np
import pytest

rawpy = pytest.importorskip("rawpy", reason="rawpy (LibRaw) is not installed")

import jdr  # noqa: E402
from jdr.cfa import PATTERNS  # noqa: E402
from jdr.cli import main  # noqa: E402
from jdr.dng import read_raw, write_dng  # noqa: E402
from jdr.errors import JdrInputError  # noqa: E402
from jdr.files import write_linear  # noqa: E402
from jdr.isp import DEFAULT_CAMERA, srgb_decode  # noqa: E402
from jdr.maps import RectificationMap, write_map  # noqa: E402


@pytest.mark.parametrize("pattern", PATTERNS)
def test_rawpy_reads_our_cfa_and_values_exactly(tmp_path, pattern):
    mosaic = np.random.default_rng(0).random((48, 64)).astype(np.float32)
    path = write_dng(tmp_path / "x.dng", mosaic, pattern=pattern, bits=12, black_level=64)
    expected = (64 + np.round(mosaic * 4095)).astype(np.uint16)
    with rawpy.imread(str(path)) as raw:
        assert raw.raw_type == rawpy.RawType.Flat
        desc = raw.color_desc.decode()
        assert "".join(desc[i] for i in raw.raw_pattern.ravel()) == pattern
        assert np.array_equal(raw.raw_image_visible, expected)
        assert list(raw.black_level_per_channel) == [64] * 4 and raw.white_level == 64 + 4095
        gains = np.asarray(raw.camera_whitebalance[:3]) / raw.camera_whitebalance[1]
        assert np.allclose(gains, DEFAULT_CAMERA.wb_gains, rtol=1e-3)
        # LibRaw computes camera -> sRGB from our ColorMatrix1 itself: it must be ours
        assert np.allclose(np.asarray(raw.color_matrix)[:3, :3], DEFAULT_CAMERA.srgb_from_camera, atol=1e-4)
        assert raw.postprocess().shape == (48, 64, 3)  # LibRaw's own pipeline runs on it
    image = read_raw(path)
    assert image.pattern == pattern and image.black_level == 64 and image.white_level == 4159
    assert np.array_equal(image.bayer, ((expected.astype(np.float32) - 64) / 4095).astype(np.float32))


def test_integer_values_are_stored_as_given(tmp_path):
    values = np.arange(32 * 32, dtype=np.uint16).reshape(32, 32) % 4096
    with rawpy.imread(str(write_dng(tmp_path / "i.dng", values))) as raw:
        assert np.array_equal(raw.raw_image_visible, values)
    with pytest.raises(JdrInputError, match="raw values"):
        write_dng(tmp_path / "j.dng", values + 5000)
    assert not (tmp_path / "j.dng").exists()


def test_bad_raw_files(tmp_path):
    good = write_dng(tmp_path / "good.dng", np.full((32, 32), 0.5, np.float32))
    truncated = tmp_path / "truncated.dng"
    truncated.write_bytes(good.read_bytes()[:200])
    with pytest.raises(JdrInputError, match="truncated.dng: not a readable raw file"):
        read_raw(truncated)
    import tifffile

    linear = tmp_path / "linear.dng"  # a linear (demosaicked) DNG: three samples per pixel
    from jdr.dng import _rationals

    tags = [(271, "s", 0, "jdr", True), (272, "s", 0, "linear", True), (50706, "B", 4, (1, 4, 0, 0), True),
            (50707, "B", 4, (1, 1, 0, 0), True), (50708, "s", 0, "linear", True), (50714, "I", 1, 0, True),
            (50717, "I", 1, 4095, True), (50778, "H", 1, 21, True),
            (50721, "2i", 9, _rationals(DEFAULT_CAMERA.camera_from_xyz.ravel()), True),
            (50728, "2I", 3, _rationals(DEFAULT_CAMERA.neutral), True)]
    tifffile.imwrite(linear, np.full((32, 32, 3), 1000, np.uint16), photometric=34892, planarconfig="contig",
                     subfiletype=0, extratags=tags)
    with rawpy.imread(str(linear)) as raw:  # LibRaw reads it, as three channels
        assert raw.raw_type == rawpy.RawType.Stack
    with pytest.raises(JdrInputError, match="linear.dng: not a Bayer mosaic"):
        read_raw(linear)
    with pytest.raises(JdrInputError, match="no such file"):
        read_raw(tmp_path / "missing.dng")


def test_jdr_rectify_on_a_dng_equals_the_api_on_the_same_array(tmp_path, smooth_pair, capsys):
    fisheye, _, rmap = smooth_pair
    exr = write_linear(tmp_path / "scene.exr", srgb_decode(fisheye))
    assert main(["mosaic", str(exr), "--noise", "indoor", "--pattern", "GRBG", "--out", str(tmp_path / "x.dng")]) == 0
    write_map(tmp_path / "map.h5", RectificationMap(rmap.map_x, rmap.map_y, kind="analytic"))
    for method, noise in (("bilinear", "none"), ("nlm", "indoor")):
        out = tmp_path / f"{method}.png"
        assert main(["rectify", str(tmp_path / "x.dng"), "--map", str(tmp_path / "map.h5"), "--method", method,
                     "--noise", noise, "--depth", "16", "--out", str(out)]) == 0
        image = read_raw(tmp_path / "x.dng")
        assert image.pattern == "GRBG"
        expected = image.process(jdr.rectify(image.bayer, rmap.map_x, rmap.map_y, method=method, pattern="GRBG",
                                             noise=None if noise == "none" else noise))
        assert np.array_equal(jdr.read_image(out), np.round(np.clip(expected, 0, 1) * 65535).astype(np.float32) / 65535)
    # the mosaic's values are the camera's raw values of the linear image (plus noise): check the noise-free one
    assert main(["mosaic", str(exr), "--out", str(tmp_path / "clean.dng")]) == 0
    clean = read_raw(tmp_path / "clean.dng").bayer
    from jdr.files import read_linear

    expected = np.round(np.clip(jdr.cfa.mosaic(DEFAULT_CAMERA.unprocess(read_linear(exr)), "RGGB"), 0, 1) * 4095)
    assert np.array_equal(np.round(clean * 4095), expected)


@pytest.mark.parametrize("argv, message", [
    (["mosaic", "{png}", "--noise", "dim", "--out", "{out}.dng"], "need a scene-linear OpenEXR"),
    (["mosaic", "{exr}", "--noise", "pg:a=-1,b=0", "--out", "{out}.dng"], ">= 0"),
    (["mosaic", "{exr}", "--noise", "sunny", "--out", "{out}.dng"], "unknown noise profile"),
    (["mosaic", "{exr}", "--sigma", "5", "--out", "{out}.dng"], "--sigma is Gaussian noise"),
    (["rectify", "{dng}", "--map", "{map}", "--pattern", "BGGR", "--out", "{out}.png"], "CFA pattern is RGGB"),
    (["rectify", "{png}", "--map", "{map}", "--noise", "dim", "--out", "{out}.png"], "--noise describes"),
    (["rectify", "{dng}", "--map", "{map}", "--noise", "dim", "--sigma", "3", "--out", "{out}.png"], "not both"),
])
def test_bad_raw_input_is_one_line_and_writes_nothing(tmp_path, capsys, smooth_pair, argv, message):
    fisheye, _, rmap = smooth_pair
    files = {"png": tmp_path / "rgb.png", "exr": tmp_path / "lin.exr", "dng": tmp_path / "m.dng",
             "map": tmp_path / "map.h5", "out": tmp_path / "result"}
    jdr.write_image(files["png"], fisheye)
    write_linear(files["exr"], srgb_decode(fisheye))
    write_dng(files["dng"], jdr.cfa.mosaic(fisheye, "RGGB"))
    write_map(files["map"], RectificationMap(rmap.map_x, rmap.map_y, kind="analytic"))
    capsys.readouterr()
    assert main([a.format(**files) for a in argv]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not list(tmp_path.glob("result*"))


def test_linear_files_keep_highlights_beyond_float16(tmp_path):
    from jdr.files import read_linear

    rgb = np.full((4, 4, 3), 0.5, np.float32)
    write_linear(tmp_path / "half.exr", rgb)
    rgb[1, 2] = (1e5, 2.5e5, 7e4)  # the sun seen directly
    write_linear(tmp_path / "sun.exr", rgb)
    assert (tmp_path / "sun.exr").stat().st_size > (tmp_path / "half.exr").stat().st_size
    assert np.array_equal(read_linear(tmp_path / "sun.exr"), rgb)  # float32: exact, finite


def test_bad_exr(tmp_path):
    import OpenEXR

    from jdr.files import read_linear

    nan = np.ones((4, 4, 3), np.float32)
    nan[1, 1, 1] = np.nan
    with OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage},
                      {c: nan[..., i].copy() for i, c in enumerate("RGB")}) as f:
        f.write(str(tmp_path / "nan.exr"))
    with pytest.raises(JdrInputError, match="nan.exr: holds 1 NaN"):
        read_linear(tmp_path / "nan.exr")
    with OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage},
                      {"Y": np.ones((4, 4), np.float32)}) as f:
        f.write(str(tmp_path / "grey.exr"))
    with pytest.raises(JdrInputError, match="grey.exr: a linear render must hold R, G and B"):
        read_linear(tmp_path / "grey.exr")
    (tmp_path / "junk.exr").write_bytes(b"not an exr at all")
    with pytest.raises(JdrInputError, match="junk.exr: not a readable OpenEXR"):
        read_linear(tmp_path / "junk.exr")
