"""``chair``: a wooden chair on a tiled floor (the thesis's "chair").

Seat, four bevelled legs, back posts and slats built from cuboids with a
wood-grain noise material; a checker-tiled floor and a brick wall behind.
"""

import numpy as np

from . import _kit

__all__ = ["build"]


def build(rng: np.random.Generator, frames: int) -> _kit.SceneSetup:
    """Build the scene; return its camera poses (``frames`` of them)."""
    _kit.reset()
    _kit.world((0.25, 0.27, 0.3), 0.4)
    wood = _kit.noise_material("wood", (0.3, 0.15, 0.06), (0.5, 0.3, 0.15), 6.0, 14.0, 0.4)
    _kit.add_plane((0, 0, 0), (6, 6), _kit.checker_material("floor", (0.8, 0.8, 0.78), (0.2, 0.22, 0.25), 24.0))
    _kit.add_plane((0, 2.0, 1.5), (6, 3), _kit.brick_material("wall", (0.55, 0.2, 0.12), (0.75, 0.75, 0.7), 6.0),
                   rotation=(1.5708, 0, 0))
    seat_h, half = 0.45, 0.22
    _kit.add_box((0, 0, seat_h), (0.46, 0.46, 0.04), wood, bevel=0.005)
    for sx in (-1, 1):
        for sy in (-1, 1):
            _kit.add_box((sx * half, sy * half, seat_h / 2), (0.04, 0.04, seat_h), wood, bevel=0.004)
    for sx in (-1, 1):
        _kit.add_box((sx * half, half, seat_h + 0.25), (0.04, 0.04, 0.5), wood, bevel=0.004)
    for k in range(4):
        _kit.add_box((0, half, seat_h + 0.12 + 0.1 * k), (0.4, 0.02, 0.04), wood, bevel=0.003)
    _kit.area_light((1.5, -1.5, 2.5), (0, 0, 0.4), 150.0, 2.0)
    _kit.sun((-0.2, 0.4, -1.0), 0.4)
    poses = _kit.orbit_poses(rng, frames, (0, 0, 0.45), (1.1, 1.6), (0.6, 1.3), (-160, -20))
    return _kit.SceneSetup("chair", poses)
