"""Raw sensor noise (Poisson-Gaussian), the variance-stabilising transform and its exact unbiased
inverse, the (a, b) estimator, and the camera ISP."""

import numpy as np
import pytest

import jdr
from jdr.cfa import mosaic
from jdr.errors import JdrInputError
from jdr.isp import DEFAULT_CAMERA, XYZ_FROM_SRGB, srgb_decode, srgb_encode
from jdr.noise import (
    PROFILES,
    PoissonGaussian,
    anscombe,
    estimate_poisson_gaussian,
    inverse_anscombe,
    parse_noise,
    poisson_gaussian,
)
from jdr.synthetic import texture


@pytest.mark.parametrize("name", ["indoor", "dark"])
def test_poisson_gaussian_mean_and_variance_per_intensity_bin(name):
    model = PROFILES[name]
    levels = np.linspace(0.15, 0.6, 7)  # 4 standard deviations from clipping
    clean = np.repeat(levels, 40000).reshape(7, -1)
    noisy = poisson_gaussian(clean, PoissonGaussian(model.a, model.b, 0), 3).astype(np.float64)
    for level, row in zip(levels, noisy):
        variance = model.a * level + model.b
        assert abs(row.mean() - level) < 4 * np.sqrt(variance / row.size)
        assert abs(row.var() / variance - 1) < 0.03
    # The shot term is Poisson: counts z / a are integers before the read noise (b = 0).
    counts = poisson_gaussian(clean[:1, :1000], PoissonGaussian(model.a, 0.0, 0), 3) / model.a
    assert np.allclose(counts, np.round(counts), atol=1e-3)


def test_clipping_quantisation_and_seeds():
    ramp = np.linspace(-0.1, 1.3, 4096).reshape(64, 64)
    z = poisson_gaussian(ramp, "dim", 7, image_id="box/0001")
    assert z.dtype == np.float32 and z.min() >= 0 and z.max() <= 1
    assert np.allclose(z * 4095, np.round(z * 4095), atol=1e-3)  # 12-bit grid
    assert np.array_equal(z, poisson_gaussian(ramp, "dim", 7, image_id="box/0001"))
    assert not np.array_equal(z, poisson_gaussian(ramp, "dim", 7, image_id="box/0002"))
    assert not np.array_equal(z, poisson_gaussian(ramp, "dim", 8, image_id="box/0001"))
    assert not np.array_equal(z, poisson_gaussian(ramp, "dark", 7, image_id="box/0001"))


def test_parse_noise():
    assert parse_noise("Dim") is PROFILES["dim"]
    model = parse_noise("pg:a=0.002, b=1e-5, bits=14")
    assert (model.a, model.b, model.bits) == (0.002, 1e-5, 14)
    assert parse_noise(model.spec) == PoissonGaussian(0.002, 1e-5, 14)
    # Brooks et al. 2019: log(read) = 2.18 log(shot) + 1.20
    assert PROFILES["dark"].b == pytest.approx(np.exp(2.18 * np.log(0.012) + 1.20))
    for bad, message in [("loud", "unknown noise profile"), ("pg:a=-1,b=0", ">= 0"), ("pg:a=nan,b=0", "finite"),
                         ("pg:a=0.1", "both"), ("pg:a=x,b=1", "not a number"), ("pg:a=1,b=1,c=2", "not one of"),
                         ("pg:a=inf,b=0", "finite"), ("pg:a=1,b=1,bits=3", "bit depth")]:
        with pytest.raises(JdrInputError, match=message):
            parse_noise(bad)


@pytest.mark.parametrize("model", [PROFILES["dark"], PROFILES["indoor"], PoissonGaussian(0.01, 4e-4, 0)])
def test_exact_unbiased_inverse_is_unbiased_where_the_algebraic_one_is_not(model):
    """Makitalo and Foi 2013: the ideal denoiser in the transformed domain returns E[f(z)]; the exact
    unbiased inverse maps it back to y, the algebraic inverse does not at low counts."""
    rng = np.random.default_rng(11)
    for y in (0.0005, 0.002, 0.01, 0.05, 0.3):
        z = model.a * rng.poisson(np.full(1_000_000, y) / model.a) + rng.standard_normal(1_000_000) * np.sqrt(model.b)
        transformed = anscombe(z, model)
        assert 0.85 < transformed.var() < 1.25  # stabilised to about unit variance
        expected = transformed.mean()
        exact = inverse_anscombe(np.array([expected]), model)[0]
        assert abs(exact - y) < 0.02 * y + 2e-5
        algebraic = (expected / 2) ** 2 * model.a - 0.375 * model.a - model.b / model.a
        if y <= 0.01:
            assert abs(algebraic - y) > 5 * abs(exact - y)


def _gradient(size=512):
    yy, xx = np.mgrid[0:size, 0:size] / size
    return np.clip(0.03 + 0.9 * xx + 0.05 * np.sin(yy * 40) * (yy > 0.5), 0, 1)


@pytest.mark.parametrize("image", ["gradient", "smooth"])
@pytest.mark.parametrize("name", list(PROFILES))
def test_estimator_recovers_the_noise_parameters(image, name):
    """Tuned (percentile 50, 16 bins, overlapping details) on the gradient with seeds 0-2 and 20-22; checked
    here on seeds 30-32 and on a second image: a within 8 %, the noise's standard deviation within 15 %
    over intensities 0.05-0.9."""
    clean = _gradient() if image == "gradient" else mosaic(texture("smooth", 512) * 0.9 + 0.03)
    model = PROFILES[name]
    levels = np.linspace(0.05, 0.9, 50)
    for seed in (30, 31, 32):
        a, b = estimate_poisson_gaussian(poisson_gaussian(clean, model, seed))
        assert abs(a / model.a - 1) < 0.08
        assert np.max(np.abs(np.sqrt(a * levels + b) / model.std(levels) - 1)) < 0.15


def test_estimator_refuses_what_it_cannot_measure():
    with pytest.raises(JdrInputError, match="too small"):
        estimate_poisson_gaussian(np.zeros((8, 8)))
    with pytest.raises(JdrInputError, match="unclipped"):
        estimate_poisson_gaussian(np.ones((256, 256)))


def test_srgb_curve_against_published_values():
    # IEC 61966-2-1: 0.5 linear encodes to 0.735357; 0.0031308 is the knee (12.92 x).
    assert srgb_encode(np.array(0.5)) == pytest.approx(0.735357, abs=1e-6)
    assert srgb_encode(np.array(0.0031308)) == pytest.approx(0.0404500, abs=1e-6)
    x = np.linspace(0, 1, 101)
    assert np.allclose(srgb_decode(srgb_encode(x)), x, atol=1e-12)


def test_isp_round_trip_and_the_camera():
    cam = DEFAULT_CAMERA
    assert cam.neutral[1] == 1.0 and cam.neutral.max() == 1.0 and (cam.neutral[[0, 2]] < 1).all()
    assert np.allclose(cam.unprocess(np.ones((1, 1, 3)))[0, 0], cam.neutral)  # white gives the as-shot neutral
    rgb = np.random.default_rng(0).random((16, 16, 3))
    assert np.allclose(cam.process(cam.unprocess(rgb)), srgb_encode(rgb), atol=1e-5)
    # dcraw's cam_rgb: rows of cam_xyz @ xyz_rgb normalised to sum 1
    cam_rgb = cam.camera_from_xyz @ XYZ_FROM_SRGB
    assert np.allclose(cam.camera_from_srgb, cam_rgb / cam_rgb.sum(1, keepdims=True))
    with pytest.raises(JdrInputError):
        cam.process(np.zeros((4, 4)))


def test_methods_receive_the_noise_description():
    """rectify(noise=...) passes the model to methods that declare it and the equivalent sigma to others."""
    seen = {}

    def plugin_with(bayer, map_x, map_y, pattern, sigma, *, noise=None):
        seen["with"] = (sigma, noise)
        return np.zeros(map_x.shape + (3,), np.float32)

    def plugin_without(bayer, map_x, map_y, pattern, sigma):
        seen["without"] = sigma
        return np.zeros(map_x.shape + (3,), np.float32)

    import sys
    import types

    module = types.ModuleType("jdr_test_noise_plugins")
    module.plugin_with, module.plugin_without = plugin_with, plugin_without
    sys.modules[module.__name__] = module
    bayer = np.full((32, 32), 0.25, np.float32)
    map_x, map_y = np.meshgrid(np.arange(16, dtype=np.float32) + 8, np.arange(16, dtype=np.float32) + 8)
    jdr.rectify(bayer, map_x, map_y, method=f"{module.__name__}:plugin_with", noise="dim")
    jdr.rectify(bayer, map_x, map_y, method=f"{module.__name__}:plugin_without", noise="dim")
    expected = 255 * np.sqrt(PROFILES["dim"].a * 0.25 + PROFILES["dim"].b)
    assert seen["with"][1] is PROFILES["dim"] and seen["with"][0] == pytest.approx(expected, rel=1e-5)
    assert seen["without"] == pytest.approx(expected, rel=1e-5)
    assert "noise" not in jdr.get_method(f"{module.__name__}:plugin_with").parameters()


def test_stabilised_denoisers_beat_the_equivalent_sigma(smooth_pair):
    """On Poisson-Gaussian noise, nlm through the transform is better than nlm told one sigma."""
    fisheye, pinhole, rmap = smooth_pair
    raw = mosaic(DEFAULT_CAMERA.unprocess(srgb_decode(fisheye)))
    truth = DEFAULT_CAMERA.process(np.clip(DEFAULT_CAMERA.unprocess(srgb_decode(pinhole)), 0, 1))
    noisy = poisson_gaussian(raw, "dark", 0)
    mask = rmap.mask()
    scores = {vst: jdr.metrics.psnr(truth, DEFAULT_CAMERA.process(
        jdr.rectify(noisy, rmap.map_x, rmap.map_y, method="nlm", noise="dark", vst=vst)), mask) for vst in (True, False)}
    plain = jdr.metrics.psnr(truth, DEFAULT_CAMERA.process(jdr.rectify(noisy, rmap.map_x, rmap.map_y)), mask)
    assert scores[True] > scores[False] + 0.3 and scores[True] > plain + 1.0
