"""The joint GLR solver against its literal reference and against the properties of Chapter 3."""

import os
import warnings
from dataclasses import replace

import numpy as np
import pytest

import jdr
from jdr.cfa import mosaic
from jdr.errors import JdrInputError
from jdr.methods import _glr_kernels as K
from jdr.methods.lan2020 import (
    CGNotConverged,
    JointConfig,
    auto_config,
    interpolate_same_colour,
    joint_rectify,
    local_config,
    rho_table,
    subimage_correlations,
)
from jdr.methods.lan2020_reference import reference_rectify
from jdr.metrics import psnr
from jdr.noise import awgn, estimate_noise_sigma
from jdr.synthetic import render_plane, synthetic_pair

BACKENDS = ["numpy"] + (["numba"] if K.HAVE_NUMBA else [])


@pytest.fixture(scope="module")
def small_noisy():
    fisheye, pinhole, rmap = synthetic_pair(64, 180.0, texture_name="astronaut")
    return awgn(mosaic(fisheye), 10, seed=0, image_id="small"), pinhole, rmap


@pytest.fixture(scope="module")
def reference_image(small_noisy):
    """The reference solver's image of a config, computed once for all backends."""
    bayer, _, rmap = small_noisy
    images = {}

    def image(config):
        if repr(config) not in images:
            images[repr(config)] = reference_rectify(bayer, rmap.map_x, rmap.map_y, config=config, sigma=10)
        return images[repr(config)]
    return image


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("config", [
    JointConfig(iterations=2, cg_tol=1e-7),  # thesis: 32 x 32 patches, stride 28, rho per patch
    JointConfig(iterations=2, cg_tol=1e-7, patch_size=None, stride=None, rho="local", graph="shared", mu=2.0,
                sigma_w=0.05, sigma_w_refine=0.04, data_term="bayer_bilinear", fidelity="data"),
    replace(local_config(10), iterations=2, cg_tol=1e-7),  # the Bayer-gradient graph (the default before 0.2)
    replace(auto_config(10), cg_tol=1e-7),  # the default: NLM pilot graph, chroma prior
    replace(auto_config(5), cg_tol=1e-7),  # ... with the Menon data term
    replace(auto_config(10), cg_tol=1e-7, fidelity="data", chroma_mu=0.5, iterations=2),
], ids=["thesis", "whole-image-shared-literal", "local", "auto", "auto-low-noise", "chroma-literal"])
def test_fast_solver_agrees_with_reference(small_noisy, reference_image, config, backend):
    """The reference solves the chroma prior as one coupled RGB system (no change of basis)."""
    bayer, _, rmap = small_noisy
    expected = reference_image(config)
    fast = joint_rectify(bayer, rmap.map_x, rmap.map_y, config=config, sigma=10, backend=backend).image
    assert np.abs(fast - expected).mean() < 1e-5


def test_chroma_prior_changes_colour_not_luminance(small_noisy):
    """chroma_mu acts on colour differences only: in one solve (fixed graph) the luminance
    R + G + B of the result does not depend on it, the colours do, and a stronger chroma
    prior makes R - G and B - G smoother."""
    bayer, _, rmap = small_noisy
    weak, strong = (joint_rectify(bayer, rmap.map_x, rmap.map_y, sigma=10, cg_tol=1e-8,
                                  config=replace(auto_config(10), chroma_mu=c, iterations=1)).image for c in (1.0, 8.0))
    inside = ((weak > 0) & (weak < 1) & (strong > 0) & (strong < 1)).all(axis=-1)  # not clipped
    assert inside.mean() > 0.5
    assert np.abs(weak.sum(-1) - strong.sum(-1))[inside].max() < 1e-4
    assert np.abs(weak - strong)[inside].mean() > 1e-3

    def chroma_roughness(image):
        diffs = image[..., [0, 2]] - image[..., [1]]
        return np.abs(np.diff(diffs, axis=0)).mean() + np.abs(np.diff(diffs, axis=1)).mean()
    assert chroma_roughness(strong) < 0.97 * chroma_roughness(weak)


@pytest.mark.skipif(not K.HAVE_NUMBA, reason="numba is not installed")
def test_numba_and_numpy_kernels_agree(small_noisy):
    bayer, _, rmap = small_noisy
    s1, v1 = K.pair_sums(bayer, rmap.map_x, rmap.map_y, sigma_v=6.0, backend="numpy")
    s2, v2 = K.pair_sums(bayer, rmap.map_x, rmap.map_y, sigma_v=6.0, backend="numba")
    assert np.allclose(s1, s2, atol=1e-5) and np.allclose(v1, v2, atol=1e-5)
    from jdr.methods.lan2020 import _local_rho_table

    table = _local_rho_table(bayer, 16, "RGGB")
    for shared in (False, True):
        a = K.bayer_gradients_sq(bayer, rmap.map_x, rmap.map_y, table, sigma_v=6.0, shared=shared, backend="numpy",
                                 rows_per_chunk=7)
        b = K.bayer_gradients_sq(bayer, rmap.map_x, rmap.map_y, table, sigma_v=6.0, shared=shared, backend="numba")
        assert a.shape == (4, 1 if shared else 3, 64, 64) and np.allclose(a, b, atol=1e-6)
    rng = np.random.default_rng(0)
    x = rng.random((3, 20, 24)).astype(np.float32)
    w = rng.random((4, 1, 20, 24)).astype(np.float32)
    assert np.allclose(K.laplacian_apply(x, w, backend="numpy"), K.laplacian_apply(x, w, backend="numba"), atol=1e-5)
    assert np.allclose(K.image_weights(x, 0.3, groups=3, backend="numpy"),
                       K.image_weights(x, 0.3, groups=3, backend="numba"), atol=1e-6)
    a, _, _ = K.conjugate_gradient(x, x, K.image_weights(x, 0.3, groups=3), 2.0, tol=1e-7, backend="numpy")
    b, _, _ = K.conjugate_gradient(x, x, K.image_weights(x, 0.3, groups=3), 2.0, tol=1e-7, backend="numba")
    assert np.abs(a - b).max() < 1e-5


@pytest.mark.parametrize("backend", BACKENDS)
def test_system_matrix_is_symmetric_positive_definite(backend):
    """(3.2)-(3.4): I + mu L is SPD for weights in [0, 1]."""
    h, w, mu = 5, 6, 3.0
    weights = np.random.default_rng(1).random((4, 1, h, w)).astype(np.float32)
    n = h * w
    basis = np.eye(n, dtype=np.float32).reshape(n, h, w)
    lap = K.laplacian_apply(basis, weights, backend=backend).reshape(n, n).T
    system = np.eye(n) + mu * lap
    assert np.allclose(system, system.T, atol=1e-6)
    assert np.linalg.eigvalsh(system).min() >= 1.0 - 1e-5
    assert np.allclose(lap.sum(axis=1), 0.0, atol=1e-5)  # L 1 = 0: constants are in its null space


def test_weights_lie_in_unit_interval(small_noisy):
    bayer, _, rmap = small_noisy
    rho = np.ones((1, 1, 3, 4), np.float32)
    weights = K.edge_weight(K.bayer_gradients_sq(bayer, rmap.map_x, rmap.map_y, rho, sigma_v=6.0), 0.035)
    assert weights.dtype == np.float32 and weights.min() >= 0.0 and weights.max() <= 1.0
    assert 0.05 < weights.mean() < 0.99  # neither all cut nor all joined
    assert K.edge_weight(np.array([0.0, 1e6]), 0.01).tolist() == [1.0, 0.0]


def test_rho_table_follows_section_3_4():
    corr = np.eye(4)
    corr[0, 3] = corr[3, 0] = 0.5   # R-B
    corr[0, 1] = corr[1, 0] = 0.2   # R-G1
    corr[0, 2] = corr[2, 0] = 0.7   # R-G2
    corr[3, 1] = corr[1, 3] = -0.4  # B-G1 (negative: clipped)
    corr[3, 2] = corr[2, 3] = 0.1   # B-G2
    rho = rho_table(corr, "RGGB")
    assert rho[0].tolist() == [1.0, 0.2, 0.7, 0.5]
    assert rho[2].tolist() == [0.5, 0.0, 0.1, 1.0]
    assert rho[1].tolist() == [0.7, 1.0, 1.0, 0.1]  # max over G1/G2 against R and B


def test_subimage_correlation_matches_numpy():
    bayer = np.random.default_rng(2).random((32, 40))
    corr = subimage_correlations(bayer, np.array([[2, 12, 3, 15]]))[0]
    subs = [bayer[qy::2, qx::2][2:12, 3:15].ravel() for qy in (0, 1) for qx in (0, 1)]
    assert np.allclose(corr, np.corrcoef(subs), atol=1e-9)


@pytest.mark.parametrize("config", ["thesis", "auto"])
def test_constant_image_stays_constant(config):
    size = 48
    fisheye = np.broadcast_to(np.array([0.6, 0.3, 0.2], np.float32), (size, size, 3))
    rmap = jdr.maps.RectificationMap(*jdr.maps.analytic_map(size, 180.0))
    out = jdr.rectify(mosaic(fisheye), rmap.map_x, rmap.map_y, method="joint", config=config, sigma=0)
    assert np.abs(out - fisheye[0, 0]).max() < 1e-4


def test_same_colour_interpolation_is_exact_on_linear_ramps():
    size = 40
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float64)
    rgb = np.stack([0.01 * xx + 0.1, 0.005 * xx + 0.01 * yy + 0.1, 0.02 * yy + 0.05], axis=-1)
    rng = np.random.default_rng(3)
    map_x = rng.uniform(3, size - 4, (10, 12)).astype(np.float32)
    map_y = rng.uniform(3, size - 4, (10, 12)).astype(np.float32)
    out = interpolate_same_colour(mosaic(rgb), map_x, map_y)
    expected = [0.01 * map_x + 0.1, 0.005 * map_x + 0.01 * map_y + 0.1, 0.02 * map_y + 0.05]
    assert np.abs(out - np.array(expected)).max() < 1e-5


def _edge_width(row):
    """10-90 % rise distance in pixels of a monotone step profile."""
    lo, hi = row[:5].mean(), row[-5:].mean()
    t = (row - lo) / (hi - lo)
    positions = np.arange(row.size)
    return np.interp(0.9, t, positions) - np.interp(0.1, t, positions)


def test_piecewise_constant_scene_keeps_sharp_edges():
    size = 96
    texture = np.zeros((2 * size, 2 * size, 3), np.float32)
    texture[:, :size] = (0.2, 0.25, 0.3)
    texture[:, size:] = (0.8, 0.7, 0.6)
    from jdr.cameras import EquidistantFisheye, Pinhole

    half = 1.05 * (size / 2) / Pinhole(size).focal_px
    fisheye = render_plane(EquidistantFisheye(size, 180.0), texture, half, 4)
    pinhole = render_plane(Pinhole(size), texture, half, 4)
    map_x, map_y = jdr.maps.analytic_map(size, 180.0)
    bayer = mosaic(fisheye)
    rows = slice(size // 2 - 3, size // 2 + 3)
    cols = slice(size // 2 - 8, size // 2 + 8)
    width = {}
    for method in ("bilinear", "joint"):
        out = jdr.rectify(bayer, map_x, map_y, method=method, sigma=0)
        width[method] = np.median([_edge_width(out[r, cols, 1]) for r in range(rows.start, rows.stop)])
    width["truth"] = np.median([_edge_width(pinhole[r, cols, 1]) for r in range(rows.start, rows.stop)])
    assert width["joint"] <= width["bilinear"] + 0.1
    assert width["joint"] <= width["truth"] + 1.5


def test_quality_rises_over_the_first_iterations():
    fisheye, pinhole, rmap = synthetic_pair(128, 180.0, texture_name="smooth")
    bayer = awgn(mosaic(fisheye), 15, seed=0, image_id="iter")
    trace = []
    jdr.rectify(bayer, rmap.map_x, rmap.map_y, method="joint", config="thesis", iterations=4, trace=trace,
                reference=pinhole)
    values = [t["psnr"] for t in trace]
    assert len(trace) == 4 and all("ssim" in t and t["cg_iterations"] >= 1 for t in trace)
    assert values[1] > values[0] and values[3] > values[0]


def test_joint_beats_bilinear_under_noise():
    fisheye, pinhole, rmap = synthetic_pair(256, 180.0, texture_name="smooth")
    bayer = awgn(mosaic(fisheye), 15, seed=0, image_id="smooth")
    mask = rmap.mask()
    base = psnr(pinhole, jdr.rectify(bayer, rmap.map_x, rmap.map_y, method="bilinear"), mask)
    # The thesis's parameters were tuned for York's renders; auto must clear the 2 dB bar anywhere.
    for config, margin in (("thesis", 0.5), ("auto", 2.0)):
        out = jdr.rectify(bayer, rmap.map_x, rmap.map_y, method="joint", sigma=15, config=config)
        assert psnr(pinhole, out, mask) > base + margin, config


def test_joint_on_york_at_sigma_15(york_root):
    from jdr.datasets import PairedDataset

    pair = PairedDataset(york_root).load("Teddy", "0001")
    bayer = awgn(mosaic(pair.fisheye), 15, seed=0, image_id="york/Teddy/0001")
    base = psnr(pair.pinhole, jdr.rectify(bayer, pair.map.map_x, pair.map.map_y, method="bilinear"))
    joint = psnr(pair.pinhole, jdr.rectify(bayer, pair.map.map_x, pair.map.map_y, method="joint", sigma=15))
    assert joint > base + 2.0


def test_guided_graph_beats_its_pilot_and_the_bayer_graph_on_york(york_root):
    """config="guided": the first graph from a non-local-means pilot. It must beat the
    pilot it is built on (nlm) and the Bayer-gradient graph (local) on frames it was not tuned on."""
    from jdr.datasets import PairedDataset

    data = PairedDataset(york_root)
    gains = []
    for scene in data.scenes:
        pair = data.load(scene, "0002")
        bayer = awgn(mosaic(pair.fisheye), 15, seed=0, image_id=f"york/{scene}/0002")
        mask = pair.map.mask()
        scores = {name: psnr(pair.pinhole, jdr.rectify(bayer, pair.map.map_x, pair.map.map_y, method=method,
                                                       sigma=15, **params), mask)
                  for name, method, params in (("nlm", "nlm", {}), ("local", "joint", {"config": "local"}),
                                               ("guided", "joint", {"config": "guided"}))}
        gains.append((scores["guided"] - scores["nlm"], scores["guided"] - scores["local"]))
    gains = np.array(gains)
    # on average clearly ahead of both; on no scene more than a little behind either
    assert gains.mean(axis=0).min() > 0.2 and gains.min() > -0.2, gains


@pytest.mark.parametrize("frame", ["0002", "0004"])
def test_default_on_york_beats_nlm_under_noise_and_menon_without(york_root, frame):
    """The default (config="auto") on frames it was not tuned on (tuning: 0006, 0010): above
    nlm at every sigma of the grid in PSNR and SSIM and with a lower CIEDE2000 colour error
    (scene mean), and at sigma = 0 above menon2007 in the mean and on no scene more than
    0.01 dB below it (without noise the default is Menon's data term under a nearly empty
    graph, so a scene may tie: Teddy 0004 differs by 0.005 dB at cg_tol 1e-3)."""
    from benchmark.bench import noisy_mosaic
    from jdr.datasets import PairedDataset
    from jdr.metrics import ciede2000, cielab, ssim

    data = PairedDataset(york_root)
    for sigma in (0, 5, 15):
        scores = []
        for scene in data.scenes:
            pair = data.load(scene, frame)
            bayer, mask = noisy_mosaic(pair, sigma, 0, "RGGB"), pair.map.mask()
            truth_lab = cielab(pair.pinhole)  # the bench's shortcut
            row = []
            for method in ("joint", "menon2007" if sigma == 0 else "nlm"):  # the rival of this sigma
                out = jdr.rectify(bayer, pair.map.map_x, pair.map.map_y, method=method, sigma=sigma)
                row += [psnr(pair.pinhole, out, mask), ssim(pair.pinhole, out, mask),
                        ciede2000(pair.pinhole, out, mask, ref_lab=truth_lab)]
            scores.append(row)
        scores = np.array(scores)
        joint, rival = scores[:, :3], scores[:, 3:6]
        if sigma == 0:
            assert (joint[:, 0] > rival[:, 0] - 0.01).all(), (frame, sigma, joint, rival)
        (j_psnr, j_ssim, j_de), (r_psnr, r_ssim, r_de) = joint.mean(axis=0), rival.mean(axis=0)
        assert j_psnr > r_psnr + (0.5 if sigma >= 15 else 0.0), (frame, sigma, joint, rival)
        assert j_ssim >= r_ssim - 1e-3 and j_de < r_de + 0.02, (frame, sigma, joint, rival)


def test_guided_graph_keeps_clean_images(textured_pair):
    fisheye, pinhole, rmap = textured_pair
    bayer = mosaic(fisheye)
    mask = rmap.mask()
    hql = psnr(pinhole, jdr.rectify(bayer, rmap.map_x, rmap.map_y, method="hql"), mask)
    guided = psnr(pinhole, jdr.rectify(bayer, rmap.map_x, rmap.map_y, method="joint", sigma=0, config="guided"), mask)
    assert guided > hql - 0.3


@pytest.mark.parametrize("sigma", [0, 2, 5, 10, 20])
def test_noise_estimator(sigma):
    fisheye, _, rmap = synthetic_pair(256, 180.0, texture_name="rocket")
    bayer = awgn(mosaic(fisheye), sigma, seed=1, image_id="est")
    estimate = estimate_noise_sigma(bayer, rmap.map_x, rmap.map_y)
    assert abs(estimate - sigma) < max(1.0, 0.1 * sigma)


def test_noise_estimator_errs_upwards_on_texture():
    fisheye, _, rmap = synthetic_pair(256, 180.0, texture_name="astronaut")
    for sigma in (0, 10):
        estimate = estimate_noise_sigma(awgn(mosaic(fisheye), sigma, seed=1, image_id="est"), rmap.map_x, rmap.map_y)
        assert sigma - 1 < estimate < sigma + 10


def test_noise_estimator_on_york(york_root):
    from jdr.datasets import PairedDataset

    data = PairedDataset(york_root)
    for scene in data.scenes:
        pair = data.load(scene, "0002")
        for sigma in (5, 10, 15, 20):
            bayer = awgn(mosaic(pair.fisheye), sigma, seed=0, image_id=scene)
            assert abs(estimate_noise_sigma(bayer, data.map.map_x, data.map.map_y) - sigma) < 0.1 * sigma + 1.5


@pytest.mark.parametrize("make", [auto_config, local_config])
def test_auto_config_follows_the_noise(make):
    configs = [make(s) for s in (0, 5, 10, 15, 20)]
    assert all(a.sigma_w < b.sigma_w and a.mu <= b.mu for a, b in zip(configs, configs[1:]))
    assert configs[0].sigma_w < 0.002  # sigma = 0: (almost) no smoothing


def test_auto_never_below_bilinear_without_noise(textured_pair):
    fisheye, pinhole, rmap = textured_pair
    bayer = mosaic(fisheye)
    mask = rmap.mask()
    base = psnr(pinhole, jdr.rectify(bayer, rmap.map_x, rmap.map_y, method="bilinear"), mask)
    joint = psnr(pinhole, jdr.rectify(bayer, rmap.map_x, rmap.map_y, method="joint", sigma=0), mask)
    assert joint > base


def test_joint_rejects_bad_parameters(small_noisy):
    bayer, _, rmap = small_noisy
    args = (bayer, rmap.map_x, rmap.map_y)
    for params, match in [(dict(mu=0.0), "mu"), (dict(mu=-1.0), "mu"), (dict(mu=float("nan")), "mu"),
                          (dict(sigma_w=float("inf")), "sigma_w"), (dict(iterations=0), "iterations"),
                          (dict(config="fast"), "unknown config"), (dict(rho="global"), "rho"),
                          (dict(backend="gpu"), "backend"), (dict(stride=40), "stride"),
                          (dict(guide="bm4d"), "guide"), (dict(config="thesis", guide="nlm"), "whole image"),
                          (dict(chroma_mu=0.0), "chroma_mu"), (dict(graph="per_channel"), "chroma_mu"),
                          (dict(pilot_search=10), "pilot_search"), (dict(tile_size=32), "tile_size"),
                          (dict(tile_overlap=-1), "tile_overlap"), (dict(chroma_tol_ratio=0), "chroma_tol_ratio"),
                          (dict(config="thesis", tile_size=128), "patch_size=None")]:
        with pytest.raises(JdrInputError, match=match):
            jdr.rectify(*args, method="joint", sigma=10, **params)


def test_cg_that_does_not_converge_warns_and_stays_finite(small_noisy):
    bayer, _, rmap = small_noisy
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = jdr.rectify(bayer, rmap.map_x, rmap.map_y, method="joint", sigma=10, cg_maxiter=1, cg_tol=1e-9,
                          iterations=2)
    assert any(issubclass(w.category, CGNotConverged) and "residual" in str(w.message) for w in caught)
    assert np.isfinite(out).all()


def test_describe_joint_fingerprints_what_a_config_name_resolves_to(monkeypatch):
    from jdr.methods import lan2020

    auto = lan2020.describe_joint({"config": "auto", "backend": "auto", "vst": True})
    assert auto == lan2020.describe_joint({"config": "auto"})  # backend and vst do not change the solve
    assert len({auto["resolved"], lan2020.describe_joint({"config": "guided"})["resolved"],
                lan2020.describe_joint({"config": "auto", "mu": 3})["resolved"],
                lan2020.describe_joint({"config": "thesis"})["resolved"]}) == 4
    # A default that changes only where the noise is high (sigma > 20) still changes the record.
    original = lan2020.auto_config
    monkeypatch.setitem(lan2020.NOISE_AWARE, "auto",
                        lambda s: replace(original(s), iterations=4) if s > 20 else original(s))
    assert lan2020.describe_joint({"config": "auto"}) != auto


def test_tiled_solve_matches_the_whole_image_solve():
    """Tiles with margins (tile_size) give the whole-image solve's result; a grid of one
    tile gives it exactly."""
    from jdr.synthetic import synthetic_pair

    fisheye, _, rmap = synthetic_pair(192, 180.0, texture_name="astronaut")
    bayer = awgn(mosaic(fisheye), 15, seed=3)
    whole = joint_rectify(bayer, rmap.map_x, rmap.map_y, sigma=15, cg_tol=1e-6, tile_size=None)
    tiled = joint_rectify(bayer, rmap.map_x, rmap.map_y, sigma=15, cg_tol=1e-6, tile_size=64, tile_overlap=16)
    assert psnr(whole.image, tiled.image) > 60.0 and np.abs(whole.image - tiled.image).max() < 0.03
    seams = joint_rectify(bayer, rmap.map_x, rmap.map_y, sigma=15, cg_tol=1e-6, tile_size=64, tile_overlap=0)
    assert psnr(whole.image, seams.image) < psnr(whole.image, tiled.image) - 5.0  # the margins matter
    one = joint_rectify(bayer, rmap.map_x, rmap.map_y, sigma=15, cg_tol=1e-6, tile_size=192)
    np.testing.assert_array_equal(one.image, whole.image)
    assert [e["iteration"] for e in tiled.trace] == [1, 2, 3]


def test_tiles_cover_the_grid_once():
    from jdr.methods.lan2020 import _tiles, _within

    cover = np.zeros((1000, 515), int)
    for outer, inner in _tiles(1000, 515, 512, 16):
        assert all(o.start <= i.start and i.stop <= o.stop and o.stop - o.start <= 512 + 32 for i, o in zip(inner, outer))
        cover[inner] += 1
        assert all(r.stop - r.start == i.stop - i.start for r, i in zip(_within(inner, outer), inner))
    assert (cover == 1).all() and len(_tiles(1000, 515, 512, 16)) == 4


def test_a_cold_kernel_cache_is_announced_once_and_the_bench_warms_each_method_once(tmp_path, monkeypatch):
    """numba's cache empty (a fresh environment): one line says the kernels compile; the bench warms before timing."""
    import subprocess
    import sys

    probe = ("from jdr.methods import _glr_kernels as k; print(k.kernels_cached()); k.announce_compile(); "
             "k.announce_compile()")
    cold = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120,
                          env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "empty")})
    assert cold.returncode == 0 and cold.stdout.strip() == "False"
    assert cold.stderr.count("compiling the joint solver's kernels") == 1
    # once the default solver has run in this environment, a new process says nothing (it said "compiling" on
    # every call: the default solver compiles only the kernels it calls, and every kernel was required). The
    # environment's own cache: compiled here once on a fresh clone, and kept for the rest of the suite
    env = dict(os.environ)
    subprocess.run([sys.executable, "-c", "from jdr.methods.lan2020 import warm_joint; warm_joint()"], check=True,
                   capture_output=True, timeout=300, env=env)
    warm = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, env=env)
    assert warm.returncode == 0 and warm.stdout.strip() == "True" and "compiling" not in warm.stderr
    from benchmark import _protocols
    from jdr.methods import lan2020

    calls = []
    monkeypatch.setattr(lan2020, "warm_joint", lambda: calls.append(1))
    monkeypatch.setitem(_protocols._WORKER, "warmed", set())
    for spec in ("joint", "joint[config=local]", "bilinear", "joint"):
        _protocols._warm(spec)
    assert calls == [1]  # joint once (any options), bilinear has nothing to warm


@pytest.mark.parametrize("sigma", [5, 15])  # the Menon and the Malvar data terms
def test_the_pilot_and_data_term_on_the_maps_part_of_the_mosaic_are_the_whole_mosaics(york_root, monkeypatch, sigma):
    """The default reads only the part of the fisheye its map reaches (40 % here): the same image, to the bit.

    Without the filters' margin the part's edge shows in the result, so the equality is not vacuous.
    """
    from jdr.datasets import PairedDataset
    from jdr.maps import source_box
    from jdr.methods import lan2020

    pair = PairedDataset(york_root).load("Skull", "0003")
    bayer = awgn(mosaic(pair.fisheye), sigma, seed=0, image_id="york/Skull/0003")
    rows, cols = source_box(pair.map.map_x, pair.map.map_y, bayer.shape, margin=0)
    assert (rows.stop - rows.start) * (cols.stop - cols.start) < 0.5 * bayer.size
    args = (bayer, pair.map.map_x, pair.map.map_y)
    part = jdr.rectify(*args, method="joint", sigma=sigma)
    monkeypatch.setattr(lan2020, "_source_part", lambda b, x, y, cfg: (b, x, y))
    whole = jdr.rectify(*args, method="joint", sigma=sigma)
    assert np.array_equal(part, whole)
    monkeypatch.undo()
    monkeypatch.setattr(lan2020, "_DATA_REACH", -lan2020._pilot_reach(lan2020.auto_config(sigma)))  # no margin
    assert not np.array_equal(jdr.rectify(*args, method="joint", sigma=sigma), whole)


def test_the_colour_differences_stop_at_their_own_tolerance(small_noisy):
    """``chroma_tol_ratio`` loosens the two colour-difference solves only: fewer CG steps, nearly the same image."""
    bayer, pinhole, rmap = small_noisy
    args = (bayer, rmap.map_x, rmap.map_y)
    tight = joint_rectify(*args, sigma=10, chroma_tol_ratio=1.0)
    loose = joint_rectify(*args, sigma=10, chroma_tol_ratio=5.0)
    assert tight.config.chroma_tol_ratio == 1.0 and auto_config(10).chroma_tol_ratio == 5.0
    steps = [sum(entry["cg_iterations"] for entry in r.trace) for r in (tight, loose)]
    assert steps[1] < steps[0]
    assert psnr(tight.image, loose.image) > 50 and abs(psnr(pinhole, tight.image) - psnr(pinhole, loose.image)) < 0.05
