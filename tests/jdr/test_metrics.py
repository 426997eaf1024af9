import numpy as np
import pytest
from skimage.metrics import peak_signal_noise_ratio, structural_similarity

from jdr.errors import JdrInputError
from jdr.metrics import psnr, ssim


@pytest.fixture
def images():
    rng = np.random.default_rng(0)
    ref = rng.random((40, 48, 3))
    est = np.clip(ref + rng.normal(0, 0.05, ref.shape), 0, 1)
    return ref, est


def test_psnr_matches_skimage(images):
    ref, est = images
    assert psnr(ref, est) == pytest.approx(peak_signal_noise_ratio(ref, est, data_range=1.0), abs=1e-9)
    assert psnr(ref, ref) == float("inf")
    # Known value: uniform error 0.1 -> 20 dB.
    assert psnr(np.zeros((4, 4)), np.full((4, 4), 0.1)) == pytest.approx(20.0)


def _skimage_ssim(ref, est, **options):
    return structural_similarity(ref, est, data_range=1.0, gaussian_weights=True, sigma=1.5,
                                 use_sample_covariance=False, **options)


def test_ssim_matches_skimage_wang_settings(images):
    ref, est = images
    assert ssim(ref, est) == pytest.approx(_skimage_ssim(ref, est, channel_axis=-1), abs=1e-12)
    assert ssim(ref[..., 1], est[..., 1]) == pytest.approx(_skimage_ssim(ref[..., 1], est[..., 1]), abs=1e-12)
    assert ssim(ref, ref) == pytest.approx(1.0)
    with pytest.raises(JdrInputError, match="at least 11 x 11"):
        ssim(ref[:10], est[:10])


def test_ssim_of_a_york_frame_is_skimage_s_map_averaged_in_the_mask(york_root):
    from benchmark.bench import noisy_mosaic
    from jdr import rectify
    from jdr.datasets import PairedDataset

    pair = PairedDataset(york_root).load("Teddy", "0003")
    out = rectify(noisy_mosaic(pair, 10, 0, "RGGB"), pair.map.map_x, pair.map.map_y, method="bilinear")
    ref, est, mask = pair.pinhole.astype(np.float64), out.astype(np.float64), pair.map.mask()
    _, smap = _skimage_ssim(ref, est, channel_axis=-1, full=True)
    inner = np.zeros(mask.shape, bool)
    inner[5:-5, 5:-5] = True  # skimage leaves out half its 11 px window at the border
    assert ssim(ref, est, mask) == pytest.approx(smap.mean(axis=-1)[mask & inner].mean(), abs=1e-12)
    assert ssim(ref, est) == pytest.approx(_skimage_ssim(ref, est, channel_axis=-1), abs=1e-12)
    assert 0.3 < ssim(ref, est, mask) < 0.99


def test_mask_restricts_the_average(images):
    ref, _ = images
    est = ref.copy()
    est[:, :24] = 0.0
    mask = np.zeros(ref.shape[:2], bool)
    mask[:, 30:] = True
    assert psnr(ref, est, mask) == float("inf")
    assert psnr(ref, est) < 15
    assert ssim(ref, est, mask) > ssim(ref, est)


def test_metric_errors(images):
    ref, est = images
    with pytest.raises(JdrInputError, match="shape"):
        psnr(ref, est[:-1])
    with pytest.raises(JdrInputError, match="no pixel"):
        psnr(ref, est, np.zeros(ref.shape[:2], bool))


# Sharma, Wu and Dalal (2005), Table 1: CIELAB pairs and their CIEDE2000 difference (external reference values).
SHARMA_2005 = [
    ((50.0, 2.6772, -79.7751), (50.0, 0.0, -82.7485), 2.0425),
    ((50.0, 3.1571, -77.2803), (50.0, 0.0, -82.7485), 2.8615),
    ((50.0, -1.3802, -84.2814), (50.0, 0.0, -82.7485), 1.0000),
    ((50.0, 2.5, 0.0), (73.0, 25.0, -18.0), 27.1492),
    ((60.2574, -34.0099, 36.2677), (60.4626, -34.1751, 39.4387), 1.2644),
    ((22.7233, 20.0904, -46.6940), (23.0331, 14.9730, -42.5619), 2.0373),
]


def test_ciede2000_reproduces_sharma_2005():
    from skimage.color import lab2rgb

    from jdr.metrics import ciede2000

    checked = 0
    for lab1, lab2, expected in SHARMA_2005:
        rgb1, rgb2 = lab2rgb(np.array([[lab1]])), lab2rgb(np.array([[lab2]]))
        inside = np.all((rgb1 > 0) & (rgb1 < 1)) and np.all((rgb2 > 0) & (rgb2 < 1))
        if inside:  # pairs whose colours are in the sRGB gamut go through our RGB path exactly
            assert ciede2000(rgb1, rgb2) == pytest.approx(expected, abs=2e-3), (lab1, lab2)
            checked += 1
    assert checked == 3  # the last three; the first three lie outside sRGB
    # Greys by hand: a* = b* = 0, so dE00 = |dL| / S_L, S_L = 1 + 0.015 (L - 50)^2 / sqrt(20 + (L - 50)^2).
    from skimage.color import rgb2lab

    grey1, grey2 = np.full((2, 3, 3), 0.4), np.full((2, 3, 3), 0.45)
    l1, l2 = rgb2lab(grey1)[0, 0, 0], rgb2lab(grey2)[0, 0, 0]
    mean = (l1 + l2) / 2
    s_l = 1 + 0.015 * (mean - 50) ** 2 / np.sqrt(20 + (mean - 50) ** 2)
    assert ciede2000(grey1, grey2) == pytest.approx(abs(l2 - l1) / s_l, rel=1e-6)
    assert ciede2000(grey1, grey1) == 0.0


def test_rings_have_equal_areas_and_ring_psnr_by_hand():
    from jdr.metrics import ring_masks, ring_psnr

    rings = ring_masks((6, 6))
    assert rings.sum(axis=(1, 2)).tolist() == [12, 12, 12] and np.all(rings.sum(axis=0) == 1)
    # The 12 pixels nearest the centre of a 6 x 6 grid: the 2 x 2 core (r = 0.71) and its 8 edge
    # neighbours (r = 1.58); the next 4 (r = 2.12) tie with none, so 12 is exact.
    assert rings[0][2:4, 2:4].all() and rings[0].sum() == 12 and rings[2][0, 0] and rings[2][5, 5]
    ref = np.zeros((6, 6, 3))
    est = np.zeros((6, 6, 3))
    for k, error in enumerate((0.1, 0.01, 0.001)):  # constant error per ring: PSNR = -20 log10(error)
        est[rings[k]] = error
    assert ring_psnr(ref, est) == pytest.approx((20.0, 40.0, 60.0))
    mask = ~rings[2]
    centre, middle, periphery = ring_psnr(ref, est, mask)
    assert (centre, middle) == pytest.approx((20.0, 40.0)) and np.isnan(periphery)


def test_ciede2000_with_a_mask_averages_the_masked_pixels(images):
    from skimage.color import deltaE_ciede2000, rgb2lab

    from jdr.metrics import ciede2000

    ref, est = images
    mask = np.zeros(ref.shape[:2], bool)
    mask[5:20, 7:30] = True
    expected = deltaE_ciede2000(rgb2lab(ref), rgb2lab(est))[mask].mean()
    assert ciede2000(ref, est, mask) == pytest.approx(expected, rel=1e-9)
    assert ciede2000(ref, est, mask, ref_lab=rgb2lab(ref)) == pytest.approx(expected, rel=1e-9)
    from jdr.metrics import cielab

    assert np.abs(cielab(ref) - rgb2lab(ref)).max() < 1e-10
    assert ciede2000(ref, est, mask, ref_lab=cielab(ref)) == pytest.approx(expected, rel=1e-12)
    assert ciede2000(est, est, mask) == ciede2000(est, est, ref_lab=cielab(est)) == 0.0


def test_ciede2000_of_a_york_frame_is_skimage_s(york_root):
    """skimage's rgb2lab and deltaE_ciede2000 (a whole-array pass per step) against the compiled pass, on a
    rendered scene's colours: a rectified York frame at sigma 15 (out-of-range values clipped, as both do)."""
    from skimage.color import deltaE_ciede2000, rgb2lab

    from benchmark.bench import noisy_mosaic
    from jdr import rectify
    from jdr.datasets import PairedDataset
    from jdr.metrics import ciede2000, cielab

    pair = PairedDataset(york_root).load("Skull", "0005")
    out = rectify(noisy_mosaic(pair, 15, 0, "RGGB"), pair.map.map_x, pair.map.map_y, method="hql")
    ref, mask = pair.pinhole.astype(np.float64), pair.map.mask()
    est = 2.0 * out.astype(np.float64) - 0.1  # overshooting both ways (a dark scene), as an unclipped method may
    assert est.min() < 0 and est.max() > 1  # the clipping is exercised
    expected = deltaE_ciede2000(rgb2lab(np.clip(ref, 0, 1)), rgb2lab(np.clip(est, 0, 1)))
    assert ciede2000(ref, est, mask) == pytest.approx(expected[mask].mean(), rel=1e-10)
    assert ciede2000(ref, est, mask, ref_lab=cielab(ref)) == pytest.approx(expected[mask].mean(), rel=1e-10)
    assert ciede2000(ref, est) == pytest.approx(expected.mean(), rel=1e-10) and expected.mean() > 1
