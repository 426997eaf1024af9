import numpy as np
import pytest

from jdr.errors import JdrInputError
from jdr.noise import awgn


def test_same_key_same_noise():
    base = np.full((64, 64), 0.5, np.float32)
    a = awgn(base, 15, seed=3, image_id="york/Chair/0001")
    b = awgn(base, 15, seed=3, image_id="york/Chair/0001")
    assert np.array_equal(a, b)


def test_different_keys_independent_noise():
    base = np.full((64, 64), 0.5, np.float32)
    ref = awgn(base, 15, seed=3, image_id="a") - base
    for other in (awgn(base, 15, seed=4, image_id="a"), awgn(base, 15, seed=3, image_id="b"),
                  awgn(base, 10, seed=3, image_id="a") * 1.5):
        corr = np.corrcoef(ref.ravel(), (other - base).ravel())[0, 1]
        assert abs(corr) < 0.05


def test_noise_statistics_and_clipping():
    base = np.full((256, 256), 0.5, np.float32)
    noisy = awgn(base, 10, seed=0)
    assert noisy.dtype == np.float32
    assert np.std(noisy - base) == pytest.approx(10 / 255, rel=0.02)
    assert abs(np.mean(noisy - base)) < 1e-3
    clipped = awgn(np.zeros((64, 64), np.float32), 20, seed=0)
    assert clipped.min() == 0.0 and clipped.max() <= 1.0
    assert np.array_equal(awgn(base, 0, seed=0), base)


@pytest.mark.parametrize("sigma", [-1, float("nan"), float("inf")])
def test_bad_sigma(sigma):
    with pytest.raises(JdrInputError):
        awgn(np.zeros((4, 4)), sigma)
