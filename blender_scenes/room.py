"""``room``: an interior with fine detail (the thesis's Multi-FoV "room" analogue).

Brick and plaster walls, a wooden floor, framed pictures (scikit-image
photographs), shelves with books, a table and a window light; the camera stands
inside and looks around, so the fisheye sees walls, floor and ceiling.
"""

import numpy as np

from . import _kit

__all__ = ["build"]


def build(rng: np.random.Generator, frames: int) -> _kit.SceneSetup:
    """Build the scene; return its camera poses (``frames`` of them)."""
    _kit.reset()
    _kit.world((0.6, 0.7, 0.9), 0.1)
    floor = _kit.noise_material("floor", (0.3, 0.18, 0.08), (0.5, 0.32, 0.16), 2.0, 14.0, 0.35)
    _kit.add_plane((0, 0, 0), (5, 5), floor)
    _kit.add_plane((0, 0, 2.6), (5, 5), _kit.principled("ceiling", (0.85, 0.85, 0.82)), rotation=(3.1416, 0, 0))
    _kit.add_plane((0, 2.5, 1.3), (5, 2.6), _kit.brick_material("brick", (0.5, 0.2, 0.1), (0.7, 0.7, 0.65), 8.0),
                   rotation=(1.5708, 0, 0))
    plaster = _kit.noise_material("plaster", (0.75, 0.72, 0.65), (0.85, 0.82, 0.75), 30.0, 4.0, 0.9)
    _kit.add_plane((0, -2.5, 1.3), (5, 2.6), plaster, rotation=(-1.5708, 0, 0))
    _kit.add_plane((2.5, 0, 1.3), (2.6, 5), plaster, rotation=(0, -1.5708, 0))
    _kit.add_plane((-2.5, 0, 1.3), (2.6, 5), plaster, rotation=(0, 1.5708, 0))
    for k, picture in enumerate(["astronaut", "coffee", "chelsea"]):
        _kit.add_plane((-1.2 + 1.2 * k, 2.48, 1.5), (0.8, 0.6), _kit.image_material(f"pic{k}", picture),
                       rotation=(1.5708, 0, 3.1416))
    wood = _kit.noise_material("shelf", (0.25, 0.12, 0.05), (0.4, 0.22, 0.1), 5.0)
    for level in range(3):
        _kit.add_box((2.3, 0, 0.5 + 0.5 * level), (0.3, 1.6, 0.03), wood)
        for b in range(12):
            colour = rng.random(3) * 0.7 + 0.1
            height = rng.uniform(0.2, 0.32)
            _kit.add_box((2.3, -0.7 + 0.12 * b, 0.5 + 0.5 * level + height / 2 + 0.015), (0.22, 0.08, height),
                         _kit.principled(f"book{level}{b}", colour, 0.6))
    _kit.add_box((0, 0, 0.72), (1.2, 0.7, 0.04), wood, bevel=0.01)
    for sx in (-1, 1):
        for sy in (-1, 1):
            _kit.add_box((sx * 0.55, sy * 0.3, 0.36), (0.05, 0.05, 0.72), wood)
    _kit.add_box((0.1, 0.05, 0.79), (0.3, 0.2, 0.1), _kit.image_material("tablebox", "rocket"))
    _kit.area_light((0, 0, 2.5), (0, 0, 0), 40.0, 2.0)
    _kit.area_light((-2.4, 0, 1.5), (0, 0, 1.0), 25.0, 1.0)
    poses = _kit.orbit_poses(rng, frames, (0, 0, 1.1), (0.3, 1.2), (1.2, 1.7), (0, 360))
    return _kit.SceneSetup("room", poses)
