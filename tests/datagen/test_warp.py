"""jdr warp: the fisheye view of photos, which rectifies back to the photo; resumable; bad input in one line."""

import json
import shutil
from pathlib import Path

import pytest
from scipy import ndimage

from datagen.warp import WarpSettings, warp_photos
from jdr.cli import main
from jdr.datasets import PairedDataset
from jdr.maps import remap
from jdr.metrics import psnr

KODAK = Path(__file__).resolve().parents[3] / "shared" / "kodak24"


@pytest.fixture(scope="module")
def photos(tmp_path_factory):
    """Two real photographs: Kodak24's kodim03 and kodim23 where ../shared has them, else scikit-image's."""
    folder = tmp_path_factory.mktemp("photos")
    names = [KODAK / "kodim03.png", KODAK / "kodim23.png"]
    if all(p.is_file() for p in names):
        for p in names:
            shutil.copy(p, folder / p.name)
    else:
        import skimage.data

        from jdr import write_image

        write_image(folder / "astronaut.png", skimage.data.astronaut() / 255.0)
        write_image(folder / "coffee.png", skimage.data.coffee() / 255.0)
    return folder


def _at_pixel_scale(image):
    """``image`` (H, W, 3) blurred by a Gaussian of sigma 1 px in each channel."""
    return ndimage.gaussian_filter(image, (1.0, 1.0, 0.0))


def test_the_fisheye_view_rectifies_back_to_the_photo(photos, tmp_path):
    out = tmp_path / "warped"
    warp_photos(photos, out, WarpSettings(size=(1024, 1024), target_size=(512, 512)), progress=False)
    data = PairedDataset(out, map_kind="analytic")
    assert data.scenes == ["photos"] and len(data.frames("photos")) == 2
    for frame in data.frames("photos"):
        pair = data.load("photos", frame)
        mask = pair.map.mask(pair.fisheye.shape[:2])
        assert mask.mean() > 0.99  # the 97 deg pinhole lies inside the 180 deg fisheye
        back = remap(pair.fisheye, pair.map.map_x, pair.map.map_y)
        # At the scale of a pixel (Gaussian, sigma 1 px), past the two bilinear resamplings' loss of fine
        # texture, which depends on the photo (skimage's astronaut: 32.5 dB unblurred, Kodak's 36.5-38.1),
        # the round trip is the photo: 39.9-47.1 dB on these four photos; a geometry off by half a pixel
        # gives 31.1-36.5 dB.
        photo = _at_pixel_scale(pair.pinhole)[mask]
        assert psnr(photo, _at_pixel_scale(back)[mask]) >= 38.0
        assert psnr(photo, _at_pixel_scale(ndimage.shift(back, (0.5, 0, 0), order=1))[mask]) < 38.0
        # outside the photo's field the fisheye is black, inside it is the photo
        centre = pair.fisheye[500:524, 500:524]
        assert centre.std() > 0.01 and pair.fisheye[:40, :40].max() == 0.0


def test_a_rerun_keeps_the_frames_and_other_settings_are_refused(photos, tmp_path, capsys):
    out = tmp_path / "w"
    record = warp_photos(photos, out, WarpSettings(size=(256, 256)), progress=False)
    first = {p: (out / p).stat().st_mtime_ns for p in record["files"]}
    assert json.loads((out / "warp.json").read_text())["files"] == record["files"]
    warp_photos(photos, out, WarpSettings(size=(256, 256)), progress=False)
    assert {p: (out / p).stat().st_mtime_ns for p in record["files"]} == first
    before = (out / "warp.json").read_bytes()
    assert main(["warp", str(photos), "--out", str(out), "--size", "320", "--quiet"]) == 2
    assert "other settings" in capsys.readouterr().err
    assert (out / "warp.json").read_bytes() == before


@pytest.mark.parametrize("argv, message", [
    (["{missing}", "--out", "{case}/o"], "no such folder of photos"),
    (["{empty}", "--out", "{case}/o"], "no photos"),
    (["{photos}", "--out", "{case}/o", "--size", "15"], "even and >= 16"),
    (["{photos}", "--out", "{case}/o", "--supersample", "0"], "--supersample"),
    (["{photos}", "--out", "{case}/o", "--lens", "nolens"], "lens"),
    (["{photos}", "--out", "{busy}"], "holds no warp.json"),
])
def test_bad_input_is_one_line_and_writes_nothing(photos, tmp_path, capsys, argv, message):
    (tmp_path / "empty").mkdir()
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("mine")
    paths = dict(missing=tmp_path / "nope", empty=tmp_path / "empty", photos=photos, case=tmp_path, busy=tmp_path / "busy")
    assert main(["warp", *(a.format(**paths) for a in argv)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and err[0].startswith("jdr warp: error:")
    assert not (tmp_path / "o").exists() and sorted(p.name for p in (tmp_path / "busy").iterdir()) == ["notes.txt"]
