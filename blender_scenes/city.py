"""``city``: an urban canyon (the thesis's Multi-FoV "city" scene, Zhang et al. 2016, in spirit).

A narrow street between unbroken rows of tall buildings (15-45 m on an 10 m
wide street, so a wide lens sees facades on both sides and a strip of sky):
window grids in brick or plaster facades, shop fronts, parked cars as boxes,
road markings, under a sky and a low sun that leaves one side in shadow; the
camera rides along the street at car height, looking ahead or up the facades.
"""

import numpy as np

from . import _kit

__all__ = ["build"]


def build(rng: np.random.Generator, frames: int) -> _kit.SceneSetup:
    """Build the scene; return its camera poses (``frames`` of them)."""
    _kit.reset()
    _kit.world(sky=True, strength=0.05)
    _kit.add_plane((0, 0, 0), (10, 120), _kit.noise_material("asphalt", (0.07, 0.07, 0.08), (0.22, 0.22, 0.23),
                                                             60.0, 12.0, 0.9))
    paint = _kit.principled("paint", (0.92, 0.9, 0.8), 0.5)
    for k in range(-28, 29):
        _kit.add_plane((0, 2.0 * k, 0.005), (0.12, 1.1), paint)
    panes, pane_sizes = [], []
    for side in (-1, 1):
        _kit.add_plane((side * 4.9, 0, 0.006), (0.15, 120), paint)
        _kit.add_box((side * 6.0, 0, 0.08), (2.0, 120, 0.16),
                     _kit.brick_material(f"kerb{side}", (0.45, 0.44, 0.42), (0.28, 0.28, 0.28), 24.0))
        y = -58.0
        while y < 58.0:
            width = rng.uniform(6, 14)
            height = rng.uniform(15, 45)
            colour = rng.uniform(0.25, 0.75, 3)
            facade = (_kit.brick_material(f"facade{y:.0f}{side}", colour, (0.75, 0.74, 0.7), 3.0)
                      if rng.random() < 0.5 else
                      _kit.noise_material(f"plaster{y:.0f}{side}", colour, rng.uniform(0.5, 0.9, 3), 12.0, 6.0))
            _kit.add_box((side * 10.0, y + width / 2, height / 2), (6.0, width - 0.05, height), facade)
            shop = _kit.principled(f"shop{y:.0f}{side}", rng.uniform(0.2, 0.9, 3), 0.4)
            panes.append((side * 6.98, y + width / 2, 1.6))
            pane_sizes.append((0.06, width - 1.0, 2.6))
            _kit.add_box((side * 6.95, y + width / 2, 3.3), (0.12, width - 0.6, 0.6), shop)
            columns = max(1, int((width - 1.0) // 1.8))
            for floor in range(1, int(height // 3.2)):
                for col in range(columns):
                    panes.append((side * 6.98, y + 0.9 + (width - 1.8) * (col + 0.5) / columns, 1.8 + 3.2 * floor))
                    pane_sizes.append((0.05, 1.1, 1.6))
            y += width
        for k in range(-9, 10):
            if rng.random() < 0.6:
                car = _kit.principled(f"car{k}{side}", rng.uniform(0.05, 0.9, 3), 0.3, 0.6)
                _kit.add_box((side * 3.8, 6.0 * k + rng.uniform(-1, 1), 0.75), (1.8, 4.2, 1.2), car, bevel=0.15)
    _kit.add_boxes("windows", panes, pane_sizes, _kit.principled("glass", (0.08, 0.12, 0.18), 0.05, 0.7))
    _kit.sun((0.6, 0.2, -0.5), 1.2, 1.0)
    poses = []
    for k in range(frames):
        y = -40.0 + 80.0 * (k + rng.random() * 0.6) / max(frames, 1)
        x = rng.uniform(-2.5, 2.5)
        ahead = rng.choice([-1, 1])
        target = (x + rng.uniform(-6, 6), y + ahead * rng.uniform(8, 20), rng.uniform(1.0, 12.0))
        poses.append(_kit.Pose((x, y, rng.uniform(1.3, 2.2)), target, float(rng.normal(0, 2))))
    return _kit.SceneSetup("city", poses)
