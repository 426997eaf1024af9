import numpy as np
import pytest

from jdr import write_image
from jdr.datasets import PairedDataset, parse_frames
from jdr.errors import JdrInputError
from jdr.maps import RectificationMap, analytic_map, write_map


def test_york_reader(york_root):
    data = PairedDataset(york_root)
    assert data.scenes == ["Chair", "Cigarette box", "Skull", "Teddy"]
    assert len(data) == 70
    assert data.frames("Teddy")[:2] == ["0001", "0002"]  # fisheye.mp4 beside the frames is ignored
    pair = data.load("Chair", "0001")
    assert pair.fisheye.shape == pair.pinhole.shape == (512, 512, 3)
    assert pair.fisheye.dtype == np.float32 and 0 <= pair.fisheye.min() and pair.fisheye.max() <= 1
    assert pair.map.shape == (512, 512)
    # Corners of a 160 deg fisheye image lie outside its image circle: black.
    assert pair.fisheye[:5, :5].max() < 0.02


def test_york_first_frames_bilinear_psnr(york_root):
    """SPEC section 3: noise-free bilinear + bilinear on York frames, 24.1-38.9 dB."""
    import jdr
    from jdr.cfa import mosaic
    from jdr.metrics import psnr

    data = PairedDataset(york_root)
    ranges = {"Cigarette box": (24.1, 29.6), "Chair": (35.0, 38.2), "Skull": (30.2, 38.1), "Teddy": (37.6, 38.9)}
    for scene, (low, high) in ranges.items():
        pair = data.load(scene, "0001")
        out = jdr.rectify(mosaic(pair.fisheye), pair.map.map_x, pair.map.map_y, method="bilinear")
        assert low - 0.05 <= psnr(pair.pinhole, out) <= high + 0.05, scene


def _png_dataset(root, scenes=("a", "b"), frames=2, size=32, map_suffix=".h5"):
    rng = np.random.default_rng(0)
    for scene in scenes:
        for f in range(1, frames + 1):
            write_image(root / scene / "fisheye" / f"{f:04d}.png", rng.random((size, size, 3)))
            write_image(root / scene / "perspective" / f"{f:04d}.png", rng.random((size, size, 3)))
    write_map(root / f"map{map_suffix}", RectificationMap(*analytic_map(size, 180), kind="analytic"))


def test_png_layout(tmp_path):
    _png_dataset(tmp_path)
    (tmp_path / "a" / "fisheye" / "0003.png").write_bytes(b"")  # no partner: not a pair
    data = PairedDataset(tmp_path)
    pairs = list(data)
    assert [(p.scene, p.frame) for p in pairs] == [("a", "0001"), ("a", "0002"), ("b", "0001"), ("b", "0002")]
    assert pairs[0].map.kind == "analytic"


def test_dataset_errors(tmp_path):
    with pytest.raises(JdrInputError, match="no such dataset folder"):
        PairedDataset(tmp_path / "missing")
    with pytest.raises(JdrInputError, match="no <scene>/fisheye"):
        PairedDataset(tmp_path)
    _png_dataset(tmp_path)
    write_map(tmp_path / "second.h5", RectificationMap(*analytic_map(32, 180), kind="analytic"))
    with pytest.raises(JdrInputError, match="expected one .mat or .h5 map"):
        PairedDataset(tmp_path)
    data = PairedDataset(tmp_path, map_path=tmp_path / "second.h5")
    with pytest.raises(JdrInputError, match="no scene 'z'"):
        data.frames("z")
    (tmp_path / "a" / "fisheye" / "0001.png").write_bytes(b"garbage")
    with pytest.raises(JdrInputError, match="0001.png: not a readable image"):
        data.load("a", "0001")


def test_parse_frames():
    assert parse_frames("1, 3,5-7,5") == {1, 3, 5, 6, 7} and parse_frames("") is None and parse_frames(None) is None
    for text, message in (("-2", "--poses wants numbers >= 0"), ("4-2", "--poses range '4-2' is empty"),
                          ("1,x", "--poses wants numbers and ranges")):
        with pytest.raises(JdrInputError, match=message):
            parse_frames(text, option="--poses")


def test_the_fingerprint_is_the_maps_values_not_the_files_bytes(tmp_path):
    """A calibration file that gains an attribute or a group keeps its dataset's id; a changed map does not."""
    import h5py

    from jdr.datasets import dataset_fingerprint

    root = tmp_path / "d"
    write_image(root / "s" / "fisheye" / "0001.png", np.zeros((32, 32, 3)))
    write_image(root / "s" / "perspective" / "0001.png", np.zeros((32, 32, 3)))
    map_x, map_y = analytic_map(32, 180.0)
    write_map(root / "calibration.h5", RectificationMap(map_x, map_y, kind="analytic"),
              RectificationMap(map_x + 0.01, map_y, kind="calibrated"))
    first = dataset_fingerprint(PairedDataset(root))
    assert dataset_fingerprint(PairedDataset(root, map_kind="analytic")) == first  # one dataset, both maps
    with h5py.File(root / "calibration.h5", "a") as handle:
        handle.attrs["corner_values"] = "linear"
        handle.create_group("uncertainty").attrs["expected_map_error_px"] = 0.02
    assert dataset_fingerprint(PairedDataset(root)) == first
    with h5py.File(root / "calibration.h5", "a") as handle:
        handle["calibrated/map_x"][0, 0] += 0.5
    assert dataset_fingerprint(PairedDataset(root)) != first
