"""How far a calibrated reverse map can be trusted: projection uncertainty, cross-validation, coverage.

A chessboard calibration (``cv2.fisheye.calibrate``) is a least-squares fit of
the Kannala-Brandt intrinsics ``p = (fx, fy, cx, cy, k1..k4)`` and one pose per
board to the detected corners. Three figures say how well the map built from
``p`` is known:

- :func:`projection_uncertainty`: the fit's covariance propagated to every
  pixel of the map, the method of mrcal (Kogan, "Projection uncertainty",
  mrcal 2.x documentation, NASA JPL): with ``J`` the Jacobian of the corner
  residuals, ``Var(p) = s^2 (J^T J)^-1`` restricted to the intrinsics (the
  board poses eliminated by their Schur complement, so their freedom counts),
  ``s^2`` the residual variance of the fit; each map pixel ``m(p)`` then has
  ``Var(m) = J_m Var(p) J_m^T``. This is the spread from corner noise alone:
  a systematic corner bias or a lens the model cannot follow is not in it.
- :func:`compare_halves`: the boards split into two disjoint halves, each
  calibrated alone; the RMS difference of their two maps, over the whole view and
  where both halves have corners, the latter against the difference their own
  covariances predict (about 1 for a fit limited by noise alone); much more says
  the model or the corners carry errors the covariance does not know. Two splits
  (:data:`SPLITS`): alternate boards (photos of two cameras taken in turn) and the
  first against the second half in file order (two cameras' folders merged, or a
  zoom changed half-way), the worse one counting: a mix that one split shares
  out evenly between its halves stands out in the other.
- :func:`board_coverage`: which part of the image the used corners reach; a
  calibration with no corners in the periphery extrapolates the lens there.

The map here is the one :func:`jdr.maps.lens_map` builds: the pinhole target's
rays projected through the lens, in sensor pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from jdr.maps import target_rays as map_rays  # the rays lens_map projects

__all__ = ["ProjectionUncertainty", "projection_uncertainty", "map_rays", "board_coverage",
           "Coverage", "INTRINSICS", "plot_trust", "HalvesAgreement", "SPLITS", "compare_halves", "worst_halves",
           "covered_pixels"]

#: The fitted intrinsics, in the column order of ``cv2.fisheye.projectPoints``'s Jacobian.
INTRINSICS = ("fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4")


@dataclass
class ProjectionUncertainty:
    """The predicted error of a calibrated map (:func:`projection_uncertainty`).

    ``map_std_px`` is, per target pixel, the RMS length of the 2-D map error
    (``sqrt(trace Var(m))``, NaN outside the valid mask); ``expected_px`` its
    RMS over the valid pixels (the image circle); ``covariance`` the 8 x 8
    covariance of :data:`INTRINSICS`; ``sigma_px`` the residual standard
    deviation per coordinate the covariance is scaled by.
    """

    map_std_px: np.ndarray
    expected_px: float
    worst_px: float
    covariance: np.ndarray
    sigma_px: float


def _jacobian(points: np.ndarray, rvec, tvec, K, D) -> tuple[np.ndarray, np.ndarray]:
    """Projected points (N, 2) and the 2N x 14 Jacobian (intrinsics, rvec, tvec; skew dropped)."""
    projected, jac = cv2.fisheye.projectPoints(np.ascontiguousarray(points, np.float64).reshape(-1, 1, 3),
                                               np.asarray(rvec, np.float64).reshape(3, 1),
                                               np.asarray(tvec, np.float64).reshape(3, 1),
                                               np.asarray(K, np.float64), np.asarray(D, np.float64).reshape(4, 1),
                                               alpha=0.0)
    return projected.reshape(-1, 2), np.asarray(jac)[:, :14]


def intrinsics_covariance(object_points: np.ndarray, corners: list[np.ndarray], rvecs, tvecs, K, D
                          ) -> tuple[np.ndarray, float]:
    """``(Var(p), s)``: the 8 x 8 covariance of the intrinsics of a fit, and its residual std per coordinate.

    The normal matrix ``J^T J`` of the intrinsics and every board's pose is
    reduced to the intrinsics by the Schur complement of the pose blocks (each
    board's 6 x 6 block is independent of the others').
    """
    reduced = np.zeros((8, 8))
    squared, observations = 0.0, 0
    for points, rvec, tvec in zip(corners, rvecs, tvecs):
        projected, jac = _jacobian(object_points, rvec, tvec, K, D)
        residual = (projected - points).reshape(-1)
        squared += float(residual @ residual)
        observations += residual.size
        ji, je = jac[:, :8], jac[:, 8:]
        a, b, c = ji.T @ ji, ji.T @ je, je.T @ je
        reduced += a - b @ np.linalg.solve(c, b.T)
    dof = observations - 8 - 6 * len(corners)
    sigma = float(np.sqrt(squared / max(dof, 1)))
    return sigma**2 * np.linalg.pinv(reduced), sigma


def projection_uncertainty(object_points: np.ndarray, corners: list[np.ndarray], rvecs, tvecs, K, D, *,
                           map_size: tuple[int, int], focal_mm: float, sensor_mm: float, mask: np.ndarray,
                           chunk: int = 65536) -> ProjectionUncertainty:
    """The predicted error of the calibrated map, per target pixel (mrcal's projection uncertainty).

    Parameters
    ----------
    object_points : (N, 3) array
        The board's corners in its own frame (metres).
    corners, rvecs, tvecs : lists, one entry per board in the fit
        The detected corners ``(N, 2)`` and the fit's pose of each board.
    K, D : arrays
        The fitted Kannala-Brandt intrinsics.
    map_size : (W, H)
        The rectified target; ``focal_mm`` / ``sensor_mm`` its pinhole.
    mask : (H, W) bool
        The valid pixels of the calibrated map (its image circle).

    Returns
    -------
    ProjectionUncertainty
    """
    covariance, sigma = intrinsics_covariance(object_points, corners, rvecs, tvecs, K, D)
    width, height = map_size
    rays = map_rays(width, height, focal_mm, sensor_mm).reshape(-1, 3)
    std = np.full(rays.shape[0], np.nan)
    picked = np.nonzero(mask.reshape(-1))[0]
    zero = np.zeros(3)
    for start in range(0, picked.size, chunk):
        index = picked[start:start + chunk]
        _, jac = _jacobian(rays[index], zero, zero, K, D)
        jm = jac[:, :8].reshape(-1, 2, 8)
        # trace(J_m C J_m^T) per pixel: the mean squared length of the 2-D map error
        std[index] = np.sqrt(np.einsum("nij,jk,nik->n", jm, covariance, jm))
    std = std.reshape(height, width)
    inside = std[mask]
    return ProjectionUncertainty(std.astype(np.float32), float(np.sqrt(np.mean(inside**2))) if inside.size else np.nan,
                                 float(inside.max()) if inside.size else np.nan, covariance, sigma)


@dataclass
class HalvesAgreement:
    """How two disjoint halves of the boards agree on the map, judged like with like (:func:`compare_halves`).

    ``rms_px``: the maps' RMS difference over the whole valid mask (where a half's boards
    do not reach, its map is extrapolated). ``common_rms_px``: the same over the target
    pixels both halves' corners cover (their sensor point in a cell holding corners of
    each half); ``common_predicted_px``: the predicted RMS of that difference there, from
    each half's own covariance (``sqrt(mean(s1^2 + s2^2))``: the halves are independent);
    ``common_share``: the share of the mask they cover together.
    """

    rms_px: float
    common_rms_px: float
    common_predicted_px: float
    common_share: float
    #: how the boards were split (:data:`SPLITS`)
    split: str = "alternate"

    @property
    def common_ratio(self) -> float:
        """How many times the predicted difference the halves differ by where both have boards."""
        return self.common_rms_px / max(self.common_predicted_px, 1e-9)


#: The ways :func:`compare_halves` splits the boards: even / odd positions, first / second half (file order).
SPLITS = ("alternate", "in order")


def _halves(boards: np.ndarray, split: str) -> tuple[np.ndarray, np.ndarray]:
    if split == "alternate":
        return boards[0::2], boards[1::2]
    middle = (len(boards) + 1) // 2
    return boards[:middle], boards[middle:]


def worst_halves(fit_half, boards: np.ndarray, map_of, mask: np.ndarray, std_of, covered_of) -> HalvesAgreement:
    """:func:`compare_halves` for each split of :data:`SPLITS`; the one whose halves differ most for their prediction."""
    results = [compare_halves(fit_half, boards, map_of, mask, std_of, covered_of, split=split) for split in SPLITS]
    return max(results, key=lambda h: (np.nan_to_num(h.common_ratio, nan=-1.0), h.rms_px))


def compare_halves(fit_half, boards: np.ndarray, map_of, mask: np.ndarray, std_of, covered_of, *,
                   split: str = "alternate") -> HalvesAgreement:
    """Fit two disjoint halves of ``boards`` and compare their maps (:class:`HalvesAgreement`).

    ``split`` (:data:`SPLITS`): ``"alternate"`` halves are the even and the odd positions,
    ``"in order"`` the first and the second half.

    ``fit_half(indices)`` returns the half's fit (anything ``map_of``, ``std_of`` and
    ``covered_of`` take); ``map_of(fit)`` its ``(map_x, map_y)``; ``std_of(fit)`` its
    predicted per-pixel map std (px, NaN outside the mask); ``covered_of(fit)`` the target
    pixels its corners cover. A pixel one half's lens cannot image is as far apart as a
    map can be (infinite).
    """
    halves = [fit_half(half) for half in _halves(boards, split)]
    maps = [map_of(h) for h in halves]
    diff_sq = (maps[0][0] - maps[1][0]) ** 2 + (maps[0][1] - maps[1][1]) ** 2
    whole = diff_sq[mask]
    rms = float(np.sqrt(np.mean(whole))) if np.isfinite(whole).all() else float("inf")
    common = mask & covered_of(halves[0]) & covered_of(halves[1])
    if not common.any():
        return HalvesAgreement(rms, float("nan"), float("nan"), 0.0, split)
    predicted_sq = np.nan_to_num(std_of(halves[0]) ** 2 + std_of(halves[1]) ** 2, nan=np.inf)[common]
    inside = diff_sq[common]
    common_rms = float(np.sqrt(np.mean(inside))) if np.isfinite(inside).all() else float("inf")
    return HalvesAgreement(rms, common_rms, float(np.sqrt(np.mean(predicted_sq))), float(common.sum() / mask.sum()),
                           split)


def covered_pixels(corners: np.ndarray, map_x: np.ndarray, map_y: np.ndarray, sensor_size: tuple[int, int], *,
                   cells: int = 16) -> np.ndarray:
    """The target pixels whose sensor point lies in a ``cells`` x ``cells`` cell holding one of ``corners``."""
    width, height = sensor_size
    points = corners.reshape(-1, 2)
    points = points[np.isfinite(points).all(axis=1)]
    grid = np.zeros((cells, cells), bool)
    grid[np.clip((points[:, 1] / height * cells).astype(int), 0, cells - 1),
         np.clip((points[:, 0] / width * cells).astype(int), 0, cells - 1)] = True
    finite = np.isfinite(map_x) & np.isfinite(map_y)
    cx = np.clip((np.where(finite, map_x, 0) / width * cells).astype(int), 0, cells - 1)
    cy = np.clip((np.where(finite, map_y, 0) / height * cells).astype(int), 0, cells - 1)
    return finite & grid[cy, cx]


@dataclass
class Coverage:
    """Where the used corners are (:func:`board_coverage`).

    ``cells`` is the share of the grid cells the map samples from that hold a
    used corner; ``periphery`` the same over the cells beyond two thirds of the
    farthest sampled radius; ``grid`` the count per cell (rows x cols).
    """

    cells: float
    periphery: float
    grid: np.ndarray


def board_coverage(corners: np.ndarray, map_x: np.ndarray, map_y: np.ndarray, mask: np.ndarray,
                   sensor_size: tuple[int, int], *, cells: int = 16) -> Coverage:
    """How much of the image the map reads from is covered by used corners.

    The sensor is cut into ``cells`` x ``cells`` cells; only cells the valid
    map samples from count. The periphery is measured from the centre of the
    sampled region (the mean of the sampled positions).
    """
    width, height = sensor_size
    sx, sy = map_x[mask], map_y[mask]

    def cell(x, y):
        cx = np.clip((x / width * cells).astype(int), 0, cells - 1)
        cy = np.clip((y / height * cells).astype(int), 0, cells - 1)
        return cy, cx

    sampled = np.zeros((cells, cells), bool)
    sampled[cell(sx, sy)] = True
    points = corners.reshape(-1, 2)
    points = points[np.isfinite(points).all(axis=1)]
    grid = np.zeros((cells, cells), int)
    np.add.at(grid, cell(points[:, 0], points[:, 1]), 1)
    centre = np.array([sx.mean(), sy.mean()]) if sx.size else np.array([width / 2, height / 2])
    yy, xx = np.mgrid[0:cells, 0:cells]
    radius = np.hypot((xx + 0.5) * width / cells - centre[0], (yy + 0.5) * height / cells - centre[1])
    reach = radius[sampled].max() if sampled.any() else 0.0
    outer = sampled & (radius > 2 / 3 * reach)
    covered = grid > 0
    share = float((covered & sampled).sum() / max(sampled.sum(), 1))
    periphery = float((covered & outer).sum() / max(outer.sum(), 1))
    return Coverage(share, periphery, grid)


def plot_trust(path, corners: np.ndarray, used: np.ndarray, sensor_size: tuple[int, int], map_x: np.ndarray,
               map_y: np.ndarray, mask: np.ndarray, map_std_px: np.ndarray, *, title: str = "") -> None:
    """A PNG of where the corners are and how well the map is known (``jdr calibrate --plot``).

    Left: the sensor frame, each used board's corners in its own colour, dropped
    boards' as grey crosses, the outline of what the map samples. Right: the
    predicted map error (px) over the rectified target, with contours.
    Written to a temporary name and renamed.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from jdr.files import atomic_path

    width, height = sensor_size
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.6), constrained_layout=True)
    sampled = np.zeros((height, width), bool)
    xs = np.clip(np.round(map_x[mask]).astype(int), 0, width - 1)
    ys = np.clip(np.round(map_y[mask]).astype(int), 0, height - 1)
    sampled[ys, xs] = True
    left.contour(sampled.astype(float), levels=[0.5], colors="0.4", linewidths=1)
    colours = plt.get_cmap("tab20")
    for k, points in enumerate(corners):
        if np.isnan(points).any():
            continue
        if used[k]:
            left.plot(points[:, 0], points[:, 1], ".", ms=2.5, color=colours(k % 20))
        else:
            left.plot(points[:, 0], points[:, 1], "x", ms=3, color="0.6")
    left.set_xlim(-0.5, width - 0.5)
    left.set_ylim(height - 0.5, -0.5)
    left.set_aspect("equal")
    left.set_title(f"corners on the sensor: {int(used.sum())} boards used (grey x: dropped);\n"
                   "line: what the rectified image reads")
    shown = np.where(mask, map_std_px, np.nan)
    image = right.imshow(shown, cmap="viridis")
    finite = np.isfinite(shown)
    if finite.any() and np.nanmax(shown) > np.nanmin(shown):
        contours = right.contour(np.where(finite, shown, np.nanmax(shown)), levels=6, colors="white", linewidths=0.6)
        right.clabel(contours, fmt="%.3f", fontsize=7)
    fig.colorbar(image, ax=right, label="predicted map error (px, RMS length)")
    right.set_title("predicted error of the reverse map over the rectified image")
    right.set_axis_off()
    if title:
        import textwrap

        fig.suptitle("\n".join(textwrap.wrap(title, 120)), fontsize=10)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
