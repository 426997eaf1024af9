import cv2
import numpy as np
import pytest

import jdr
from jdr.cfa import mosaic
from jdr.errors import JdrInputError
from jdr.maps import remap
from jdr.metrics import psnr
from jdr.noise import awgn

BASELINES = ["bilinear", "hql", "menon2007", "opencv_ea"]


def test_registry_lists_baselines():
    assert set(BASELINES) <= set(jdr.methods())
    assert jdr.get_method("bilinear").parameters() == ["interpolation"]


@pytest.mark.parametrize("method", BASELINES)
def test_baseline_on_smooth_scene_is_close_to_remapped_truth(smooth_pair, method):
    fisheye, pinhole, rmap = smooth_pair
    mask = rmap.mask()
    truth = np.clip(remap(fisheye, rmap.map_x, rmap.map_y), 0, 1)
    out = jdr.rectify(mosaic(fisheye), rmap.map_x, rmap.map_y, method=method)
    assert out.shape == pinhole.shape and out.dtype == np.float32
    assert 0.0 <= out.min() and out.max() <= 1.0
    assert psnr(truth, out, mask) > 35.0
    assert psnr(pinhole, out, mask) > 30.0


@pytest.mark.parametrize("pattern", ["RGGB", "BGGR", "GRBG", "GBRG"])
def test_every_pattern_reconstructs_colour(smooth_pair, pattern):
    fisheye, _, rmap = smooth_pair
    truth = remap(fisheye, rmap.map_x, rmap.map_y)
    for method in BASELINES:
        out = jdr.rectify(mosaic(fisheye, pattern), rmap.map_x, rmap.map_y, method=method, pattern=pattern)
        assert psnr(truth, out, rmap.mask()) > 33.0, method


def test_bilinear_is_demosaick_then_remap(textured_pair):
    from colour_demosaicing import demosaicing_CFA_Bayer_bilinear

    fisheye, _, rmap = textured_pair
    bayer = mosaic(fisheye)
    expected = cv2.remap(demosaicing_CFA_Bayer_bilinear(bayer, "RGGB").astype(np.float32), rmap.map_x,
                         rmap.map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    out = jdr.rectify(bayer, rmap.map_x, rmap.map_y, method="bilinear")
    assert np.abs(out - np.clip(expected, 0, 1)).max() < 1e-5


def test_hql_beats_bilinear_on_detail_without_noise(textured_pair):
    fisheye, pinhole, rmap = textured_pair
    score = {m: psnr(pinhole, jdr.rectify(mosaic(fisheye), rmap.map_x, rmap.map_y, method=m), rmap.mask())
             for m in ("bilinear", "hql")}
    assert score["hql"] > score["bilinear"] + 0.5


def test_hql_amplifies_noise_on_smooth_content(smooth_pair):
    # The thesis's observation (section 5.2): HQL sharpens, and so amplifies noise.
    fisheye, pinhole, rmap = smooth_pair
    noisy = awgn(mosaic(fisheye), 20, seed=0, image_id="smooth")
    score = {m: psnr(pinhole, jdr.rectify(noisy, rmap.map_x, rmap.map_y, method=m), rmap.mask())
             for m in ("bilinear", "hql")}
    assert score["hql"] < score["bilinear"] - 0.3


def test_cubic_remap_option(smooth_pair):
    fisheye, pinhole, rmap = smooth_pair
    out = jdr.rectify(mosaic(fisheye), rmap.map_x, rmap.map_y, method="bilinear", interpolation="cubic")
    assert psnr(pinhole, out, rmap.mask()) > 30.0


def test_rectify_rejects_bad_input(smooth_pair):
    fisheye, _, rmap = smooth_pair
    bayer = mosaic(fisheye)
    with pytest.raises(JdrInputError, match="unknown method 'nope'"):
        jdr.rectify(bayer, rmap.map_x, rmap.map_y, method="nope")
    with pytest.raises(JdrInputError, match="unknown Bayer pattern"):
        jdr.rectify(bayer, rmap.map_x, rmap.map_y, pattern="XXXX")
    with pytest.raises(JdrInputError, match="even"):
        jdr.rectify(bayer[:-1], rmap.map_x, rmap.map_y)
    with pytest.raises(JdrInputError, match="one channel"):
        jdr.rectify(fisheye, rmap.map_x, rmap.map_y)
    with pytest.raises(JdrInputError, match="differ in shape"):
        jdr.rectify(bayer, rmap.map_x, rmap.map_y[:-2])
    with pytest.raises(JdrInputError, match="outside"):
        jdr.rectify(bayer[:64, :64], rmap.map_x, rmap.map_y)
    with pytest.raises(JdrInputError, match="no option mu"):
        jdr.rectify(bayer, rmap.map_x, rmap.map_y, mu=1.0)
    with pytest.raises(JdrInputError, match="unknown interpolation"):
        jdr.rectify(bayer, rmap.map_x, rmap.map_y, interpolation="sinc")
    with pytest.raises(JdrInputError, match="sigma"):
        jdr.rectify(bayer, rmap.map_x, rmap.map_y, sigma=-2)


def test_nlm_denoises_and_is_hql_without_noise(textured_pair):
    from jdr.synthetic import synthetic_pair

    fisheye, pinhole, rmap = textured_pair
    clean = mosaic(fisheye)
    assert np.array_equal(jdr.rectify(clean, rmap.map_x, rmap.map_y, method="nlm", sigma=0),
                          jdr.rectify(clean, rmap.map_x, rmap.map_y, method="hql"))
    fisheye, pinhole, rmap = synthetic_pair(256, 180.0, texture_name="smooth")
    noisy = awgn(mosaic(fisheye), 15, seed=0, image_id="nlm")
    mask = rmap.mask()
    base = psnr(pinhole, jdr.rectify(noisy, rmap.map_x, rmap.map_y, method="bilinear"), mask)
    assert psnr(pinhole, jdr.rectify(noisy, rmap.map_x, rmap.map_y, method="nlm", sigma=15), mask) > base + 2.0
    # Without sigma the noise level is estimated.
    assert psnr(pinhole, jdr.rectify(noisy, rmap.map_x, rmap.map_y, method="nlm"), mask) > base + 2.0


def test_nlm_bayer_denoises_the_mosaic_and_is_hql_without_noise(textured_pair):
    """Non-local means on the four Bayer sub-images before demosaicking: hql exactly at sigma 0,
    far above Malvar alone under noise and about as good as nlm on a smooth synthetic scene
    (on York's textures it is ahead: results/york_leaderboard.md); its input is not touched."""
    from jdr.synthetic import synthetic_pair

    fisheye, pinhole, rmap = textured_pair
    clean = mosaic(fisheye)
    assert np.array_equal(jdr.rectify(clean, rmap.map_x, rmap.map_y, method="nlm_bayer", sigma=0),
                          jdr.rectify(clean, rmap.map_x, rmap.map_y, method="hql"))
    fisheye, pinhole, rmap = synthetic_pair(256, 180.0, texture_name="smooth")
    noisy = awgn(mosaic(fisheye), 15, seed=0, image_id="nlm")
    before = noisy.copy()
    mask = rmap.mask()
    scores = {m: psnr(pinhole, jdr.rectify(noisy, rmap.map_x, rmap.map_y, method=m, sigma=15), mask)
              for m in ("hql", "nlm", "nlm_bayer")}
    assert np.array_equal(noisy, before)
    assert scores["nlm_bayer"] > scores["hql"] + 3.0 and scores["nlm_bayer"] > scores["nlm"] - 0.5, scores


def test_bm3d_denoises_or_is_listed_as_unavailable(smooth_pair):
    """Malvar + colour BM3D + remap: far above Malvar alone at sigma 20 on a smooth scene; without the
    optional package it is listed as unavailable and refused with the install command."""
    from jdr.methods.dabov2007 import HAVE_BM3D

    if not HAVE_BM3D:
        assert "bm3d" not in jdr.methods() and "bm3d" in jdr.methods(include_unavailable=True)
        with pytest.raises(JdrInputError, match=r"pip install -e '\.\[bm3d\]'"):
            jdr.get_method("bm3d")
        pytest.skip("bm3d is not installed (pip install -e '.[bm3d]')")
    fisheye, pinhole, rmap = smooth_pair
    bayer = awgn(mosaic(fisheye), 20, 0, image_id="bm3d")
    mask = rmap.mask()
    hql = jdr.rectify(bayer, rmap.map_x, rmap.map_y, method="hql")
    bm3d = jdr.rectify(bayer, rmap.map_x, rmap.map_y, method="bm3d", sigma=20)
    assert psnr(pinhole, bm3d, mask) > psnr(pinhole, hql, mask) + 4
    clean = jdr.rectify(mosaic(fisheye), rmap.map_x, rmap.map_y, method="bm3d", sigma=0)
    assert np.array_equal(clean, jdr.rectify(mosaic(fisheye), rmap.map_x, rmap.map_y, method="hql"))
    assert "dabov2007" in jdr.get_method("bm3d", usable=False).citations()
    with pytest.raises(JdrInputError, match="noise_factor must be"):
        jdr.rectify(bayer, rmap.map_x, rmap.map_y, method="bm3d", sigma=20, noise_factor=-1)


@pytest.mark.parametrize("algorithm", ["bilinear", "malvar2004"])
@pytest.mark.parametrize("pattern", ["RGGB", "GBRG"])
def test_large_mosaics_are_demosaicked_in_tiles_to_the_same_bit(algorithm, pattern, monkeypatch):
    from colour_demosaicing import demosaicing_CFA_Bayer_bilinear, demosaicing_CFA_Bayer_Malvar2004

    from jdr.methods import baselines

    monkeypatch.setattr(baselines, "DEMOSAICK_TILE", 64)  # odd-sized edge tiles included: 150 x 203 px
    bayer = np.random.default_rng(1).random((150, 203))
    whole = {"bilinear": demosaicing_CFA_Bayer_bilinear,
             "malvar2004": demosaicing_CFA_Bayer_Malvar2004}[algorithm](bayer, pattern).astype(np.float32)
    np.testing.assert_array_equal(baselines.demosaick(bayer, pattern, algorithm=algorithm), whole)


@pytest.mark.parametrize("method", ["nlm", "nlm_bayer"])
def test_non_local_means_in_strips_of_rows_is_the_one_call_image(york_root, method, monkeypatch):
    """OpenCV's colour non-local means runs on one core: jdr splits it into strips of rows, one per
    OpenCV thread, each widened by the filter's reach; the result is that of one call to the bit."""
    from jdr.datasets import PairedDataset
    from jdr.methods import buades2005

    pair = PairedDataset(york_root).load("Chair", "0004")
    bayer = awgn(mosaic(pair.fisheye), 15, seed=0, image_id="york/Chair/0004")
    args = (bayer, pair.map.map_x, pair.map.map_y)
    parts, whole, real = [], [], buades2005.in_strips

    def counted(filter_, image, *, reach):
        whole.append(image.shape[0])

        def one_part(part):
            parts.append(part.shape[0])
            return filter_(part)

        return real(one_part, image, reach=reach)

    before = cv2.getNumThreads()
    try:
        cv2.setNumThreads(1)
        one = jdr.rectify(*args, method=method, sigma=15)
        cv2.setNumThreads(3)
        monkeypatch.setattr(buades2005, "in_strips", counted)
        strips = jdr.rectify(*args, method=method, sigma=15)
    finally:
        cv2.setNumThreads(before)
    rows, = whole  # the rows of the part of the mosaic the map reads (of its sub-images for nlm_bayer)
    assert rows < bayer.shape[0] // (1 if method == "nlm" else 2)
    assert len(parts) == 3 and all(rows // 3 < part < rows // 2 for part in parts), parts
    assert np.array_equal(one, strips)


@pytest.mark.parametrize("method", ["nlm", "nlm_bayer"])
def test_non_local_means_on_the_part_the_map_reads_is_the_whole_mosaics_image(york_root, method):
    """The separate pipelines filter only the part of the fisheye the map reads (about half of York's),
    widened by their filters' reach: the image of the whole mosaic's pipeline, to the bit."""
    from jdr.datasets import PairedDataset
    from jdr.methods import baselines
    from jdr.methods.buades2005 import BAYER_TEMPLATE, denoise_rgb

    pair = PairedDataset(york_root).load("Skull", "0012")
    bayer = awgn(mosaic(pair.fisheye), 15, seed=0, image_id="york/Skull/0012")
    out = jdr.rectify(bayer, pair.map.map_x, pair.map.map_y, method=method, sigma=15)
    if method == "nlm":
        rgb = denoise_rgb(baselines.demosaick(bayer, "RGGB", algorithm="malvar2004"), 15, h_ratio=0.7)
    else:  # the four sub-images as one 4-channel image, h = sigma
        planes = np.stack([bayer[y::2, x::2] for y, x in ((0, 0), (0, 1), (1, 0), (1, 1))], axis=-1)
        u8 = np.round(np.clip(planes, 0, 1) * 255).astype(np.uint8)
        clean = cv2.fastNlMeansDenoising(u8, None, 15.0, BAYER_TEMPLATE, 21) / np.float32(255)
        denoised = np.empty(bayer.shape, np.float32)
        for q, (y, x) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):
            denoised[y::2, x::2] = clean[..., q]
        rgb = baselines.demosaick(denoised, "RGGB", algorithm="malvar2004")
    np.testing.assert_array_equal(out, np.clip(remap(rgb, pair.map.map_x, pair.map.map_y), 0, 1))  # rectify clips
    outside = bayer.copy()  # what the map does not read, even with the filters' reach, changes nothing
    outside[:8], outside[-8:], outside[:, :8], outside[:, -8:] = 0.0, 1.0, 0.5, 0.25
    np.testing.assert_array_equal(jdr.rectify(outside, pair.map.map_x, pair.map.map_y, method=method, sigma=15), out)
