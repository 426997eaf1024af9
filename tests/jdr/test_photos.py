"""Photos through a fisheye map: JPEG and 16-bit input as cv2.remap reads them, upright, gray kept gray,
no aliasing where the map minifies, a folder in and out, and a mosaic still a mosaic."""

import sys

import cv2
import numpy as np
import pytest
from PIL import Image

from jdr import read_image, write_image
from jdr.cli import main
from jdr.maps import RectificationMap, write_map
from jdr.photos import input_kind, map_footprint, read_photo, rectify_photo
from jdr.synthetic import synthetic_pair


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    root = tmp_path_factory.mktemp("photos")
    fisheye, _, rmap = synthetic_pair(128, 180.0, supersample=2)
    write_map(root / "map.h5", rmap)
    cv2.imwrite(str(root / "photo.jpg"), cv2.cvtColor((fisheye * 255).round().astype(np.uint8), cv2.COLOR_RGB2BGR),
                [cv2.IMWRITE_JPEG_QUALITY, 92])
    write_image(root / "photo16.png", fisheye, bit_depth=16)
    return root, fisheye, rmap


def _rectify(capsys, *argv):
    code = main(["rectify", *map(str, argv)])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _cv2_remap(image, rmap):
    return cv2.remap(image, rmap.map_x.astype(np.float32), rmap.map_y.astype(np.float32), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def test_a_jpeg_and_a_16_bit_png_rectify_as_cv2_remap_of_the_photo(scene, tmp_path, capsys):
    root, _, rmap = scene
    code, out, _ = _rectify(capsys, root / "photo.jpg", "--map", root / "map.h5", "--out", tmp_path / "j.png")
    assert code == 0 and "photo, linear, anti-aliased" in out
    decoded = cv2.cvtColor(cv2.imread(str(root / "photo.jpg")), cv2.COLOR_BGR2RGB).astype(np.float32) / 255
    assert map_footprint(rmap.map_x, rmap.map_y)[np.isfinite(rmap.map_x)].max() <= 1.0  # nothing to low-pass here
    assert np.abs(read_image(tmp_path / "j.png") - np.clip(_cv2_remap(decoded, rmap), 0, 1)).max() <= 0.5 / 255 + 1e-6
    code, _, _ = _rectify(capsys, root / "photo16.png", "--map", root / "map.h5", "--depth", "16", "--out",
                          tmp_path / "p.png")
    decoded = cv2.cvtColor(cv2.imread(str(root / "photo16.png"), cv2.IMREAD_UNCHANGED), cv2.COLOR_BGR2RGB)
    expected = _cv2_remap(decoded.astype(np.float32) / 65535, rmap)
    assert code == 0 and np.abs(read_image(tmp_path / "p.png") - np.clip(expected, 0, 1)).max() <= 0.5 / 65535 + 1e-6


def test_an_exif_rotated_photo_rectifies_upright(scene, tmp_path, capsys):
    root, fisheye, _ = scene
    upright = (fisheye[:, :96] * 255).round().astype(np.uint8)  # 96 x 128: not square, so a rotation shows
    stored = Image.fromarray(np.rot90(upright, k=1))  # the sensor's pixels, turned; the tag turns them back
    exif = stored.getexif()
    exif[0x0112] = 6  # "rotate 90 CW to display"
    stored.save(tmp_path / "turned.jpg", exif=exif.tobytes(), quality=95)
    photo = read_photo(tmp_path / "turned.jpg")
    assert photo.shape == (128, 96, 3) and np.abs(photo - upright / 255.0).mean() < 0.02
    rmap = RectificationMap(*np.meshgrid(np.arange(96, dtype=np.float32), np.arange(128, dtype=np.float32)),
                            kind="analytic")
    write_map(tmp_path / "id.h5", rmap)
    code, _, _ = _rectify(capsys, tmp_path / "turned.jpg", "--map", tmp_path / "id.h5", "--out", tmp_path / "o.png")
    assert code == 0 and np.abs(read_image(tmp_path / "o.png") - photo).max() <= 0.5 / 255 + 1e-6


def test_a_gray_jpeg_rectifies_as_gray_and_a_one_channel_png_stays_a_mosaic(scene, tmp_path, capsys):
    root, fisheye, rmap = scene
    gray = (fisheye.mean(axis=2) * 255).round().astype(np.uint8)
    cv2.imwrite(str(tmp_path / "gray.jpg"), gray, [cv2.IMWRITE_JPEG_QUALITY, 95])
    code, _, _ = _rectify(capsys, tmp_path / "gray.jpg", "--map", root / "map.h5", "--out", tmp_path / "g.png")
    out = read_image(tmp_path / "g.png")
    decoded = cv2.imread(str(tmp_path / "gray.jpg"), cv2.IMREAD_UNCHANGED).astype(np.float32) / 255
    assert code == 0 and out.ndim == 2 and np.abs(out - np.clip(_cv2_remap(decoded, rmap), 0, 1)).max() < 1e-2
    write_image(tmp_path / "gray.png", gray / 255.0)
    code, said, _ = _rectify(capsys, tmp_path / "gray.png", "--map", root / "map.h5", "--out", tmp_path / "m.png")
    assert code == 0 and "method bilinear" in said and read_image(tmp_path / "m.png").ndim == 3  # demosaicked
    code, said, _ = _rectify(capsys, tmp_path / "gray.png", "--input", "photo", "--map", root / "map.h5", "--out",
                             tmp_path / "p.png")
    assert code == 0 and "photo" in said and read_image(tmp_path / "p.png").ndim == 2
    assert input_kind("a.JPG", 1) == "photo" and input_kind("a.tif", 1) == "mosaic" and input_kind("a.png", 3) == \
        "photo"


def test_where_the_map_minifies_the_photo_is_low_passed_not_aliased():
    """A 1-px checkerboard through a 4x minifying map: the area average is flat grey, plain sampling is not."""
    size = 256
    board = np.repeat((np.indices((size, size)).sum(0) % 2)[..., None], 3, axis=2).astype(np.float32)
    ys, xs = np.mgrid[0:60, 0:60].astype(np.float32)
    map_x, map_y = 4 * xs + 1.3 + 0.07 * ys, 4 * ys + 1.1  # 4 sensor pixels per output pixel, a little skewed
    truth = 0.5
    plain = rectify_photo(board, map_x, map_y, antialias=False)
    smooth = rectify_photo(board, map_x, map_y)
    assert np.abs(plain - truth).mean() > 0.1
    assert np.abs(smooth - truth).max() < 0.03
    jacobian = np.array([[4.0, 0.07], [0.0, 4.0]])
    np.testing.assert_allclose(map_footprint(map_x, map_y)[5:-5, 5:-5], np.linalg.svd(jacobian)[1][0], rtol=1e-4)


def test_a_folder_in_and_out_is_resumable_and_never_touches_its_inputs(scene, tmp_path, capsys):
    root, fisheye, _ = scene
    source = tmp_path / "in"
    source.mkdir()
    for name in ("a.jpg", "b.jpg"):
        (source / name).write_bytes((root / "photo.jpg").read_bytes())
    write_image(source / "c.png", fisheye[..., 1])  # a mosaic beside the photos
    before = {p.name: p.read_bytes() for p in source.iterdir()}
    code, said, _ = _rectify(capsys, source, "--map", root / "map.h5", "--out", tmp_path / "out")
    assert code == 0 and "wrote 3 image(s)" in said
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["a.png", "b.png", "c.png"]
    stamp = (tmp_path / "out" / "a.png").stat().st_mtime_ns
    code, said, _ = _rectify(capsys, source, "--map", root / "map.h5", "--out", tmp_path / "out")
    assert code == 0 and "wrote 0 image(s)" in said and "3 already there" in said
    assert (tmp_path / "out" / "a.png").stat().st_mtime_ns == stamp
    for argv, message in ((["--out", source], "lies in the input folder"),
                          (["--out", source / "sub"], "lies in the input folder"),
                          (["--out", tmp_path / "x.png"], "--out must be a folder too")):
        code, _, err = _rectify(capsys, source, "--map", root / "map.h5", *argv)
        assert code == 2 and message in err and len(err.strip().splitlines()) == 1
    assert {p.name: p.read_bytes() for p in source.iterdir()} == before


@pytest.mark.parametrize("argv, message", [
    (["--method", "hql"], "--method and --param are for mosaics"),
    (["--pattern", "BGGR"], "--pattern describes a mosaic"),
    (["--input", "mosaic"], "cannot hold a Bayer mosaic"),
    (["--denoise", "nlm"], "needs the photo's noise level"),
])
def test_bad_photo_options_are_one_line(scene, tmp_path, capsys, argv, message):
    root, _, _ = scene
    code, _, err = _rectify(capsys, root / "photo.jpg", "--map", root / "map.h5", *argv, "--out", tmp_path / "o.png")
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "o.png").exists()


def test_a_denoised_photo_is_closer_to_the_clean_one(scene):
    _, fisheye, rmap = scene
    fisheye = cv2.GaussianBlur(fisheye, (0, 0), 1.5)  # a photo of smooth content: what a denoiser keeps
    noisy = np.clip(fisheye + np.random.default_rng(0).normal(0, 15 / 255, fisheye.shape), 0, 1).astype(np.float32)
    clean = rectify_photo(fisheye, rmap.map_x, rmap.map_y)
    plain = rectify_photo(noisy, rmap.map_x, rmap.map_y)
    denoised = rectify_photo(noisy, rmap.map_x, rmap.map_y, denoise="nlm", sigma=15)
    inside = np.isfinite(rmap.map_x)
    assert np.abs(denoised - clean)[inside].mean() < 0.9 * np.abs(plain - clean)[inside].mean()


def test_a_heif_photo_reads_upright_and_rectifies(scene, tmp_path, capsys, monkeypatch):
    pillow_heif = pytest.importorskip("pillow_heif")
    root, fisheye, rmap = scene
    pixels = (fisheye * 255).round().astype(np.uint8)
    upright = pixels[:, :96]  # 96 x 128: not square, so a rotation shows
    stored = pillow_heif.from_bytes("RGB", (128, 96), np.ascontiguousarray(np.rot90(upright, k=1)).tobytes())
    exif = Image.Exif()
    exif[0x0112] = 6  # "rotate 90 CW to display", as a phone held on its side writes it
    stored.save(tmp_path / "turned.heic", quality=95, exif=exif.tobytes())
    photo = read_photo(tmp_path / "turned.heic")
    assert photo.shape == (128, 96, 3) and np.abs(photo - upright / 255.0).mean() < 0.02
    pillow_heif.from_bytes("RGB", (128, 128), pixels.tobytes()).save(tmp_path / "photo.heic", quality=95)
    assert np.abs(read_photo(tmp_path / "photo.heic") - pixels / 255.0).mean() < 0.02
    code, out, _ = _rectify(capsys, tmp_path / "photo.heic", "--map", root / "map.h5", "--out", tmp_path / "h.png")
    expected = np.clip(_cv2_remap(read_photo(tmp_path / "photo.heic"), rmap), 0, 1)
    assert code == 0 and "photo" in out and np.abs(read_image(tmp_path / "h.png") - expected).max() <= 0.5 / 255 + 1e-6
    monkeypatch.setitem(sys.modules, "pillow_heif", None)  # as without the heif extra
    code, _, err = _rectify(capsys, tmp_path / "photo.heic", "--map", root / "map.h5", "--out", tmp_path / "n.png")
    assert code == 2 and "reading HEIF needs pillow-heif" in err and not (tmp_path / "n.png").exists()
