"""``street``: an outdoor street with buildings (the thesis's Multi-FoV "city" analogue).

Asphalt road with lane markings, pavements of brick, two rows of buildings with
window grids and brick or plaster facades, lamp posts, under a procedural sky
and the sun; the camera walks along the street at eye height.
"""

import numpy as np

from . import _kit

__all__ = ["build"]


def build(rng: np.random.Generator, frames: int) -> _kit.SceneSetup:
    """Build the scene; return its camera poses (``frames`` of them)."""
    _kit.reset()
    _kit.world(sky=True, strength=0.04)
    _kit.add_plane((0, 0, 0), (12, 60), _kit.noise_material("asphalt", (0.08, 0.08, 0.09), (0.2, 0.2, 0.21),
                                                            40.0, 12.0, 0.9))
    paint = _kit.principled("paint", (0.9, 0.9, 0.85), 0.5)
    for k in range(-14, 15):
        _kit.add_plane((0, 2.0 * k, 0.005), (0.12, 1.0), paint)
    pavement = _kit.brick_material("pavement", (0.5, 0.48, 0.45), (0.3, 0.3, 0.3), 20.0)
    window = _kit.principled("glass", (0.1, 0.15, 0.2), 0.05, 0.8)
    for side in (-1, 1):
        _kit.add_box((side * 7.0, 0, 0.08), (2.0, 60, 0.16), pavement)
        y = -28.0
        while y < 28.0:
            width = rng.uniform(5, 9)
            height = rng.uniform(6, 18)
            facade = (_kit.brick_material(f"facade{y:.0f}{side}", rng.uniform(0.3, 0.6, 3), (0.7, 0.7, 0.68), 4.0)
                      if rng.random() < 0.5 else
                      _kit.noise_material(f"plaster{y:.0f}{side}", rng.uniform(0.5, 0.8, 3),
                                          rng.uniform(0.5, 0.9, 3), 10.0, 4.0))
            _kit.add_box((side * 10.0, y + width / 2, height / 2), (4.0, width - 0.2, height), facade)
            for floor in range(int(height // 3)):
                for col in range(int(width // 2)):
                    _kit.add_box((side * 7.98, y + 1.0 + 2.0 * col, 1.8 + 3.0 * floor), (0.05, 1.0, 1.4), window)
            y += width
        for k in range(-6, 7):
            _kit.add_cylinder((side * 6.3, 4.5 * k, 2.0), 0.06, 4.0, _kit.principled("pole", (0.2, 0.2, 0.2), 0.4,
                                                                                      0.8))
    _kit.sun((0.5, 0.3, -0.8), 1.0, 1.0)
    poses = []
    for k in range(frames):
        y = -15.0 + 30.0 * (k + rng.random() * 0.5) / max(frames, 1)
        x = rng.uniform(-3.0, 3.0)
        target = (x + rng.uniform(-4, 4), y + rng.choice([-1, 1]) * 10.0, rng.uniform(1.0, 4.0))
        poses.append(_kit.Pose((x, y, rng.uniform(1.4, 1.8)), target, float(rng.normal(0, 2))))
    return _kit.SceneSetup("street", poses)
