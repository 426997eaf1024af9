"""``joint[config=pnp]``: the exact noise of the data term, the splitting against a literal solve,
the identity prior, every prior on a real (small) pair, and bad options."""

import numpy as np
import pytest
import scipy.sparse as sp

import jdr
from jdr.cfa import mosaic
from jdr.errors import JdrInputError
from jdr.maps import valid_mask
from jdr.methods import _torch
from jdr.methods.dabov2007 import HAVE_BM3D
from jdr.methods.lan2020 import interpolate_same_colour, joint_citations
from jdr.methods.venkatakrishnan2013 import PnPConfig, data_term_std, pnp_rectify, sensor_operator
from jdr.methods.zhang2018 import WEIGHTS
from jdr.metrics import psnr
from jdr.synthetic import synthetic_pair


@pytest.fixture(scope="module")
def pair():
    fisheye, pinhole, rmap = synthetic_pair(64, 180.0, texture_name="astronaut", supersample=2)
    return mosaic(fisheye, "RGGB"), pinhole, rmap


def _noisy(bayer, sigma, seed=0):
    rng = np.random.default_rng(seed)
    return np.clip(bayer + rng.normal(0.0, sigma / 255.0, bayer.shape), 0.0, 1.0).astype(np.float32)


def test_the_data_terms_noise_std_is_exact(pair):
    """300 noisy mosaics: the std of H_c y at each pixel against the predicted map."""
    bayer, _, rmap = pair
    bayer = np.clip(bayer * 0.6 + 0.2, 0, 1)  # away from the clipping
    sigma = 10.0
    draws = np.stack([interpolate_same_colour(_noisy(bayer, sigma, seed), rmap.map_x, rmap.map_y)
                      for seed in range(300)])
    predicted = data_term_std(bayer, rmap.map_x, rmap.map_y, "RGGB", sigma)
    valid = valid_mask(rmap.map_x, rmap.map_y)
    ratio = draws.std(axis=0)[:, valid] / predicted[:, valid]
    assert 0.97 < np.median(ratio) < 1.03
    assert np.percentile(ratio, 5) > 0.85 and np.percentile(ratio, 95) < 1.15
    # the map varies with each mapped point's sub-pixel position, between half and all of sigma
    spread = predicted[:, valid] * 255.0 / sigma
    assert spread.min() < 0.6 and spread.max() > 0.95


def test_direct_with_an_identity_prior_is_the_data_term(pair):
    bayer, _, rmap = pair
    noisy = _noisy(bayer, 15.0)
    out = pnp_rectify(noisy, rmap.map_x, rmap.map_y, sigma=15.0,
                      config=PnPConfig(prior=lambda image, level: image, formulation="direct"))
    expected = np.moveaxis(interpolate_same_colour(noisy, rmap.map_x, rmap.map_y), 0, -1)
    np.testing.assert_array_equal(out, expected)


def _grid_laplacian(h, w):
    index = np.arange(h * w).reshape(h, w)
    pairs = [(index[:, :-1].ravel(), index[:, 1:].ravel()), (index[:-1].ravel(), index[1:].ravel())]
    rows = np.concatenate([a for a, b in pairs])
    cols = np.concatenate([b for a, b in pairs])
    adjacency = sp.coo_matrix((np.ones(rows.size), (rows, cols)), shape=(h * w, h * w))
    adjacency = adjacency + adjacency.T
    return sp.diags(np.asarray(adjacency.sum(axis=1)).ravel()) - adjacency


def test_admm_with_a_proximal_denoiser_reaches_the_literal_minimiser(pair):
    """D(v) = (I + tau level^2 L)^-1 v is the proximal step of R = tau/2 x^T L x: ADMM must converge
    to the solution of (A^T A + sigma^2 tau L) x = A^T y, solved here densely, colour by colour."""
    bayer, _, rmap = pair
    map_x, map_y = rmap.map_x[16:40, 16:40], rmap.map_y[16:40, 16:40]
    h, w = map_x.shape
    sigma, tau = 10.0, 30.0
    noisy = _noisy(bayer, sigma)
    lap = _grid_laplacian(h, w)

    def prox(image, level):
        solve = sp.linalg.factorized((sp.identity(h * w) + tau * level ** 2 * lap).tocsc())
        return np.stack([solve(image[..., c].ravel().astype(np.float64)).reshape(h, w) for c in range(3)], -1)

    config = PnPConfig(prior=prox, formulation="forward", start="data", splitting="admm", iterations=300,
                       cg_iterations=60)
    trace = []
    out = pnp_rectify(noisy, map_x, map_y, sigma=sigma, config=config, trace=trace)
    noise = sigma / 255.0
    expected = np.empty((h, w, 3))
    for c, (a, rows) in enumerate(sensor_operator(map_x, map_y, noisy.shape, "RGGB")):
        normal = (a.T @ a + noise ** 2 * tau * lap).toarray()
        expected[..., c] = np.linalg.solve(normal, a.T @ noisy.ravel()[rows]).reshape(h, w)
    assert len(trace) == 300
    assert np.abs(out - expected).max() < 2e-3, np.abs(out - expected).max()
    assert np.abs(out - expected).mean() < 2e-4


def test_hqs_at_a_fixed_level_reaches_its_literal_fixed_point(pair):
    """HQS with D = (I + tau level^2 L)^-1 at one level (sigma_start = sigma) alternates the data step
    (A^T A + alpha I) x = A^T y + alpha z with z = D(x); its fixed point solves
    (A^T A + alpha (I - D)) x = A^T y (D's Moreau envelope as the prior), solved here densely, and
    the result is z = D x."""
    bayer, _, rmap = pair
    map_x, map_y = rmap.map_x[16:40, 16:40], rmap.map_y[16:40, 16:40]
    h, w = map_x.shape
    sigma, tau, lam = 10.0, 30.0, 0.1
    noisy = _noisy(bayer, sigma)
    lap = _grid_laplacian(h, w)
    noise = sigma / 255.0
    smoother = sp.identity(h * w) + tau * noise ** 2 * lap

    def prox(image, level):
        assert level == pytest.approx(noise)
        solve = sp.linalg.factorized(smoother.tocsc())
        return np.stack([solve(image[..., c].ravel().astype(np.float64)).reshape(h, w) for c in range(3)], -1)

    config = PnPConfig(prior=prox, formulation="forward", start="data", splitting="hqs", sigma_start=sigma,
                       lam=lam, iterations=200, cg_iterations=60)
    out = pnp_rectify(noisy, map_x, map_y, sigma=sigma, config=config)
    d = np.linalg.inv(smoother.toarray())
    expected = np.empty((h, w, 3))
    for c, (a, rows) in enumerate(sensor_operator(map_x, map_y, noisy.shape, "RGGB")):
        normal = (a.T @ a).toarray() + lam * (np.eye(h * w) - d)
        expected[..., c] = (d @ np.linalg.solve(normal, a.T @ noisy.ravel()[rows])).reshape(h, w)
    assert np.abs(out - expected).max() < 1e-3, np.abs(out - expected).max()
    assert np.abs(out - expected).mean() < 5e-5


def test_forward_with_an_identity_prior_fits_the_samples(pair):
    """With D = identity the splitting is a proximal-point method on ||y - S W x||^2: the samples are fitted."""
    bayer, _, rmap = pair
    noisy = _noisy(bayer, 5.0)
    config = PnPConfig(prior=lambda image, level: image, formulation="forward", start="data", splitting="admm",
                       iterations=30, cg_iterations=30)
    out = pnp_rectify(noisy, rmap.map_x, rmap.map_y, sigma=5.0, config=config)
    start = np.moveaxis(interpolate_same_colour(noisy, rmap.map_x, rmap.map_y), 0, -1)
    for c, (a, rows) in enumerate(sensor_operator(rmap.map_x, rmap.map_y, noisy.shape, "RGGB")):
        y = noisy.ravel()[rows]
        before = np.linalg.norm(a @ start[..., c].ravel() - y)
        after = np.linalg.norm(a @ out[..., c].ravel() - y)
        assert after < 0.2 * before, (c, before, after)


PRIORS = [pytest.param("nlm"),
          pytest.param("ffdnet", marks=pytest.mark.skipif(bool(_torch.missing(WEIGHTS)),
                                                          reason=_torch.INSTALL_HINT)),
          pytest.param("bm3d", marks=pytest.mark.skipif(not HAVE_BM3D, reason="pip install -e '.[bm3d]'"))]


@pytest.mark.parametrize("prior", PRIORS)
@pytest.mark.parametrize("formulation", ["direct", "forward"])
def test_every_prior_denoises_through_the_registry(pair, prior, formulation):
    bayer, truth, rmap = pair
    noisy = _noisy(bayer, 15.0)
    valid = valid_mask(rmap.map_x, rmap.map_y)
    data = np.moveaxis(interpolate_same_colour(noisy, rmap.map_x, rmap.map_y), 0, -1)  # H_c y, where both start
    out = jdr.rectify(noisy, rmap.map_x, rmap.map_y, method="joint", sigma=15.0, config="pnp", prior=prior,
                      formulation=formulation, **({"iterations": 4} if formulation == "forward" else {}))
    assert out.shape == truth.shape and np.isfinite(out).all()
    gain = psnr(np.clip(out, 0, 1)[valid], truth[valid]) - psnr(np.clip(data, 0, 1)[valid], truth[valid])
    # Here (64 px, sigma 15, noise_factor 1): direct +0.55 (nlm), +0.15 (ffdnet), +0.06 dB (bm3d): H_c y's
    # noise is correlated, and a white-noise denoiser leaves most of it; forward +0.65 / +1.32 / +1.06 dB.
    assert gain > (0.03 if formulation == "direct" else 0.4), gain


@pytest.mark.parametrize("options, message", [
    (dict(prior="tv"), "prior must be one of nlm, bm3d, ffdnet"),
    (dict(prior="nlm", noise_level="map"), "noise_level=map needs prior=ffdnet"),
    (dict(prior="nlm", formulation="inverse"), "formulation must be one of direct, forward"),
    (dict(prior="nlm", iterations=0), "iterations must be an integer >= 1"),
    (dict(prior="nlm", lam=-1.0), "lam must be a finite number > 0"),
    (dict(prior="nlm", mu=2.0), "method 'joint' has no option mu"),
    # options the chosen solve never reads are refused, not ignored (issue 46, item 11)
    (dict(prior="nlm", formulation="direct", splitting="admm", iterations=7),
     "splitting, iterations have no effect with formulation=direct"),
    (dict(prior="nlm", splitting="admm", lam=0.2), "lam has no effect with formulation=forward, splitting=admm"),
])
def test_bad_options_are_refused_before_any_work(pair, options, message):
    bayer, _, rmap = pair
    with pytest.raises(JdrInputError, match=message):
        jdr.rectify(bayer, rmap.map_x, rmap.map_y, method="joint", sigma=5.0, config="pnp", **options)


def test_citations_name_the_splitting_and_the_prior():
    keys = jdr.get_method("pnp").citations({"prior": "bm3d"})
    assert {"venkatakrishnan2013", "zhang2021dpir", "dabov2007", "lan2020thesis"} <= set(keys)
    assert "zhang2018ffdnet" in jdr.get_method("pnp").citations({})
    # the alias cites what its target cites; the graph solver cites none of it
    assert jdr.get_method("joint").citations({"config": "pnp", "prior": "bm3d"}) == keys
    assert "venkatakrishnan2013" not in joint_citations({"config": "auto"})


def test_pnp_is_its_own_method_and_joint_lists_none_of_its_options():
    assert "pnp" in jdr.methods()
    glr, pnp = jdr.get_method("joint"), jdr.get_method("pnp")
    assert not set(glr.parameters()) & {"prior", "formulation", "splitting", "lam", "sigma_start", "device"}
    assert {"prior", "formulation", "splitting", "lam", "sigma_start", "device"} <= set(pnp.parameters())
    assert "mu" not in pnp.parameters()


def test_the_alias_is_the_same_rows_as_the_committed_results_and_the_same_image(pair):
    """``joint[config=pnp, ...]`` keeps the ``params`` its committed rows recorded
    (results/jointness_default_raw.csv: 0.2.0's rows, which hold no code digest, or a later release's, whose
    digest is today's code), and runs exactly what ``pnp[...]`` runs."""
    import csv
    from pathlib import Path

    from conftest import assert_params_current

    committed = Path(__file__).resolve().parents[3] / "results" / "jointness_default_raw.csv"
    with committed.open(newline="") as handle:
        rows = {r["method"]: r["params"] for r in csv.DictReader(handle) if "config=pnp" in r["method"]}
    assert {"joint[config=pnp,prior=nlm]", "joint[config=pnp,prior=ffdnet,iterations=1]"} <= set(rows)
    for method, params in rows.items():
        if "ffdnet" in method and _torch.missing(WEIGHTS) or "bm3d" in method and not HAVE_BM3D:
            continue
        assert_params_current(method, params)
    bayer, _, rmap = pair
    noisy = _noisy(bayer, 10.0)
    alias = jdr.rectify(noisy, rmap.map_x, rmap.map_y, method="joint", sigma=10.0, config="pnp", prior="nlm",
                        iterations=2)
    own = jdr.rectify(noisy, rmap.map_x, rmap.map_y, method="pnp", sigma=10.0, prior="nlm", iterations=2)
    assert np.array_equal(alias, own)


def test_bench_runs_it_like_any_method(tiny_dataset, tmp_path):
    from benchmark.bench import read_results
    from jdr.cli import main

    out = tmp_path / "pnp.csv"
    assert main(["bench", "--data", str(tiny_dataset), "--methods", "joint[config=pnp,prior=nlm,formulation=forward]",
                 "--scenes", "smooth", "--frames", "1", "--sigmas", "0,15", "--quiet", "--out", str(out)]) == 0
    rows = read_results(out)
    assert len(rows) == 2 and all(r["status"] == "ok" for r in rows), rows
    assert '"formulation": "forward"' in rows[0]["params"] and '"prior": "nlm"' in rows[0]["params"]


def test_one_iteration_runs_at_the_noise_level_and_a_warm_start_is_the_separate_pipeline(pair):
    """``iterations=1`` is the annealing's last step (the noise's level), not its first; ``start=separate``
    begins from the registered separate pipeline with the same prior."""
    bayer, truth, rmap = pair
    noisy = _noisy(bayer, 15.0)
    valid = valid_mask(rmap.map_x, rmap.map_y)
    trace = []
    config = PnPConfig(prior="nlm", formulation="forward", start="separate", iterations=1)
    out = pnp_rectify(noisy, rmap.map_x, rmap.map_y, sigma=15.0, config=config, trace=trace, reference=truth)
    assert [round(t["level"], 6) for t in trace] == [15.0]
    assert trace[0]["alpha"] == pytest.approx(config.lam)
    separate = jdr.rectify(noisy, rmap.map_x, rmap.map_y, method="nlm", sigma=15.0)
    # the data step from the separate image and one denoising at sigma: close to it, not the same
    assert 0 < np.abs(out - separate)[valid].mean() < 0.05
    assert psnr(np.clip(out, 0, 1)[valid], truth[valid]) > psnr(np.clip(separate, 0, 1)[valid], truth[valid]) - 1.0
    trace = []
    pnp_rectify(noisy, rmap.map_x, rmap.map_y, sigma=15.0, trace=trace,
                config=PnPConfig(prior="nlm", formulation="forward", iterations=3, sigma_start=30.0))
    assert [round(t["level"], 4) for t in trace] == [30.0, round(30.0 / 2 ** 0.5, 4), 15.0]


def test_a_warm_start_needs_a_named_prior(pair):
    bayer, _, rmap = pair
    with pytest.raises(JdrInputError, match="start=separate needs a named prior"):
        PnPConfig(prior=lambda image, level: image, start="separate").validate()
    with pytest.raises(JdrInputError, match="start must be one of data, separate"):
        jdr.rectify(bayer, rmap.map_x, rmap.map_y, method="joint", sigma=5.0, config="pnp", prior="nlm",
                    start="bm3d")
