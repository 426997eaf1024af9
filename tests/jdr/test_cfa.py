import cv2
import numpy as np
import pytest
from colour_demosaicing import demosaicing_CFA_Bayer_bilinear, mosaicing_CFA_Bayer

from jdr.cfa import OPENCV_BAYER_CODES, PATTERNS, channel_masks, check_bayer, mosaic
from jdr.errors import JdrInputError

COLOUR = np.array([0.8, 0.4, 0.2], np.float32)


@pytest.mark.parametrize("pattern", PATTERNS)
def test_mosaic_tile_colours(pattern):
    rgb = np.broadcast_to(COLOUR, (4, 6, 3)).copy()
    bayer = mosaic(rgb, pattern)
    index = {"R": 0, "G": 1, "B": 2}
    for k, (row, col) in enumerate([(0, 0), (0, 1), (1, 0), (1, 1)]):
        assert bayer[row, col] == COLOUR[index[pattern[k]]]
        assert bayer[row + 2, col + 4] == COLOUR[index[pattern[k]]]


@pytest.mark.parametrize("pattern", PATTERNS)
def test_mosaic_agrees_with_colour_demosaicing(pattern):
    rgb = np.random.default_rng(1).random((8, 10, 3))
    assert np.array_equal(mosaic(rgb, pattern), mosaicing_CFA_Bayer(rgb, pattern))


@pytest.mark.parametrize("pattern", PATTERNS)
def test_masks_partition(pattern):
    masks = channel_masks((6, 8), pattern)
    assert (masks.sum(axis=0) == 1).all()
    assert masks[1].sum() == 24 and masks[0].sum() == 12 and masks[2].sum() == 12


@pytest.mark.parametrize("pattern", PATTERNS)
def test_round_trip_through_demosaickers(pattern):
    rgb = np.broadcast_to(COLOUR, (16, 16, 3)).copy()
    bayer = mosaic(rgb, pattern)
    assert np.allclose(demosaicing_CFA_Bayer_bilinear(bayer, pattern)[4:-4, 4:-4], COLOUR, atol=1e-6)
    # OpenCV's names differ from the rest of the world: pin the channel order.
    raw = np.round(bayer * 255).astype(np.uint8)
    out = cv2.cvtColor(raw, getattr(cv2, f"COLOR_Bayer{OPENCV_BAYER_CODES[pattern]}2RGB"))
    assert np.allclose(out[4:-4, 4:-4] / 255.0, COLOUR, atol=1 / 255)


def test_rggb_is_opencv_bayer_bg():
    assert OPENCV_BAYER_CODES["RGGB"] == "BG"


def test_bad_patterns_and_mosaics():
    with pytest.raises(JdrInputError, match="unknown Bayer pattern"):
        mosaic(np.zeros((4, 4, 3)), "RGBG")
    with pytest.raises(JdrInputError, match="RGB"):
        mosaic(np.zeros((4, 4)))
    with pytest.raises(JdrInputError, match="even"):
        check_bayer(np.zeros((5, 4)))
    with pytest.raises(JdrInputError, match="one channel"):
        check_bayer(np.zeros((4, 4, 3)))
    assert check_bayer(np.full((2, 2), 255, np.uint8)).max() == 1.0
    assert pytest.approx(check_bayer(np.full((2, 2), 65535, np.uint16)).max()) == 1.0
