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


def test_ssim_matches_skimage_wang_settings(images):
    ref, est = images
    expected = structural_similarity(ref, est, data_range=1.0, channel_axis=-1, gaussian_weights=True, sigma=1.5,
                                     use_sample_covariance=False)
    assert ssim(ref, est) == pytest.approx(expected, abs=1e-9)
    assert ssim(ref, ref) == pytest.approx(1.0)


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
