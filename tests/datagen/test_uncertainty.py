"""The predicted uncertainty of a calibrated map against the error it actually has.

Corners are projected exactly through a known Kannala-Brandt lens from the
board poses ``jdr render`` uses, Gaussian noise of a known sigma is added, and
the calibration is repeated over many noise draws: the covariance propagated to
the map (mrcal's method) must predict the RMS map error those draws show, and
the two-halves cross-validation must come out near twice the prediction.
"""

import cv2
import numpy as np
import pytest

from datagen.calibrate import PATTERN, _object_points, calibrate_fisheye
from datagen.render import board_poses
from datagen.uncertainty import _jacobian, intrinsics_covariance, map_rays, projection_uncertainty
from jdr.cameras import KannalaBrandt
from jdr.maps import lens_map

SIZE, SQUARE = (320, 240), 0.03
TRUE_K = np.array([[100.0, 0, 161.0], [0, 99.5, 118.5], [0, 0, 1]])
TRUE_D = np.array([0.02, -0.01, 0.003, -0.0005])


def _poses(count, seed=0):
    """``count`` board poses whose corners all lie inside the frame (a detector finds only whole boards)."""
    lens = KannalaBrandt(TRUE_K, TRUE_D, *SIZE)
    poses = board_poses(np.random.default_rng(seed), 3 * count, 180.0, SQUARE, lens=lens)
    inside = [pose for pose, points in zip(poses, _corners(poses, 0.0, None))
              if (points.min(axis=0) > 2).all() and (points.max(axis=0) < np.array(SIZE) - 3).all()]
    assert len(inside) >= count
    return inside[:count]


def _corners(poses, sigma, rng):
    obj = _object_points(SQUARE, PATTERN)
    out = []
    for rotation, translation in poses:
        rvec, _ = cv2.Rodrigues(np.asarray(rotation))
        projected, _ = cv2.fisheye.projectPoints(obj.reshape(-1, 1, 3), rvec, np.asarray(translation).reshape(3, 1),
                                                 TRUE_K, TRUE_D.reshape(4, 1))
        noise = rng.normal(0, sigma, (obj.shape[0], 2)) if sigma else 0.0
        out.append(projected.reshape(-1, 2) + noise)
    return out


def test_the_schur_complement_is_the_intrinsics_block_of_the_full_inverse():
    rng = np.random.default_rng(1)
    corners = _corners(_poses(6), 0.3, rng)
    fit = calibrate_fisheye(corners, SIZE, SQUARE)
    obj = _object_points(SQUARE, PATTERN)
    covariance, sigma = intrinsics_covariance(obj, corners, fit.rvecs, fit.tvecs, fit.K, fit.D)
    # the dense normal matrix of all 8 + 6 x 6 parameters, inverted whole
    rows, residuals = [], []
    for j, (points, rvec, tvec) in enumerate(zip(corners, fit.rvecs, fit.tvecs)):
        projected, jac = _jacobian(obj, rvec, tvec, fit.K, fit.D)
        block = np.zeros((jac.shape[0], 8 + 6 * len(corners)))
        block[:, :8] = jac[:, :8]
        block[:, 8 + 6 * j:14 + 6 * j] = jac[:, 8:]
        rows.append(block)
        residuals.append((projected - points).reshape(-1))
    J, r = np.vstack(rows), np.concatenate(residuals)
    dense_sigma2 = r @ r / (J.shape[0] - J.shape[1])
    dense = dense_sigma2 * np.linalg.inv(J.T @ J)[:8, :8]
    assert sigma**2 == pytest.approx(dense_sigma2, rel=1e-9)
    np.testing.assert_allclose(covariance, dense, rtol=1e-6, atol=1e-12)
    # the residual std of a fit to noise of std 0.3 px per coordinate is 0.3 px
    assert 0.25 < sigma < 0.35


def test_predicted_map_error_matches_the_error_over_noise_draws():
    poses = _poses(16)
    truth = lens_map(KannalaBrandt(TRUE_K, TRUE_D, *SIZE), kind="calibrated")
    mask = truth.mask()
    obj = _object_points(SQUARE, PATTERN)
    rays = map_rays(*SIZE, 16.0, 36.0)
    rng = np.random.default_rng(7)
    squared, predicted = [], []
    for _ in range(24):
        corners = _corners(poses, 0.3, rng)
        fit = calibrate_fisheye(corners, SIZE, SQUARE)
        assert fit.used.all()
        mx, my = KannalaBrandt(fit.K, fit.D, *SIZE).project(rays)
        squared.append(np.mean((mx - truth.map_x)[mask] ** 2 + (my - truth.map_y)[mask] ** 2))
        predicted.append(projection_uncertainty(obj, corners, fit.rvecs, fit.tvecs, fit.K, fit.D, map_size=SIZE,
                                                focal_mm=16.0, sensor_mm=36.0, mask=mask).expected_px)
    measured = float(np.sqrt(np.mean(squared)))
    expected = float(np.mean(predicted))
    # 24 draws: the measured RMS is itself known to about 15 % (measured here: ratio 0.96 over 40 draws)
    assert 0.7 < measured / expected < 1.4, (measured, expected)


def test_cross_validation_of_a_noise_limited_fit_is_about_twice_the_prediction():
    from datagen.calibrate import assess_trust

    poses = _poses(24, seed=3)
    rng = np.random.default_rng(11)
    ratios = []
    for _ in range(6):
        corners = _corners(poses, 0.3, rng)
        fit = calibrate_fisheye(corners, SIZE, SQUARE)
        calibrated = lens_map(KannalaBrandt(fit.K, fit.D, *SIZE), kind="calibrated")
        trust = assess_trust(fit, corners, SQUARE, PATTERN, SIZE, 16.0, 36.0, calibrated, calibrated.mask())
        assert trust.coverage > 0.8 and not trust.warnings()
        ratios.append(trust.cross_validation_px / trust.expected_px)
    assert 1.3 < np.median(ratios) < 3.0, ratios
