"""``jdr map --fit``: the widest view with every pixel valid (balance 0), the narrowest that keeps every imaged
pixel (balance 1), each tight (a 2 % change of focal length breaks it), on a circular and a frame-limited lens."""

import numpy as np
import pytest

from jdr.cameras import Equidistant, Equisolid, Pinhole
from jdr.cli import main
from jdr.maps import FIT_MAX_ANGLE_DEG, fit_focal_mm, lens_map


def _valid_share(lens, focal_mm):
    return float(lens_map(lens, focal_mm=focal_mm).mask().mean())


def _kept_share(lens, focal_mm):
    """The share of the lens's imaged pixels (within the fit's angle) that the view shows."""
    py, px = np.mgrid[0:lens.height:2, 0:lens.width:2].astype(np.float64)
    rays = lens.unproject(px, py)
    theta = np.degrees(np.arccos(np.clip(rays[..., 2] / np.linalg.norm(rays, axis=-1), -1, 1)))
    imaged = np.isfinite(theta) & (theta <= FIT_MAX_ANGLE_DEG)
    if lens.radius_px is not None:
        imaged &= np.hypot(px - lens.centre[0], py - lens.centre[1]) <= lens.radius_px
    view = Pinhole(lens.width, focal_mm, 36.0, height=lens.height)
    x, y = view.project(rays[imaged])
    inside = (x >= -0.5) & (x <= lens.width - 0.5) & (y >= -0.5) & (y <= lens.height - 0.5)
    return float(inside.mean())


@pytest.mark.parametrize("lens", [Equidistant(256, 256, fov_deg=180.0), Equisolid(320, 240, fov_deg=150.0)],
                         ids=["circular-180", "frame-limited-150"])
def test_balance_0_is_the_widest_all_valid_view_and_1_the_narrowest_keeping_every_pixel(lens):
    f0, f_half, f1 = (fit_focal_mm(lens, balance=b) for b in (0.0, 0.5, 1.0))
    assert f0 >= f_half >= f1
    assert _valid_share(lens, f0) >= 0.999  # every pixel (up to the border's rounding)
    assert _kept_share(lens, f1) == 1.0
    if f0 > f1 * 1.05:  # a frame-limited lens: both ends are tight
        assert _valid_share(lens, f0 * 0.98) < 0.999
        assert _kept_share(lens, f1 * 1.02) < 1.0


def test_the_command_prints_the_chosen_view_and_refuses_bad_balances(tmp_path, capsys):
    assert main(["map", "--lens", "equisolid", "--size", "320x240", "--fov", "150", "--fit", "0", "--out",
                 str(tmp_path / "m.h5")]) == 0
    said = capsys.readouterr().out
    assert "fitted at balance 0" in said and "deg across" in said and "100.0% of it valid" in said
    for argv, message in ((["--fit", "1.5"], "must be in [0, 1]"), (["--fit", "0", "--focal-mm", "12"],
                                                                   "leave --focal-mm out")):
        assert main(["map", "--lens", "equidistant", "--size", "64", *argv, "--out", str(tmp_path / "x.h5")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0], err
    assert not (tmp_path / "x.h5").exists()
