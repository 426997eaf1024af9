"""``teddy``: a plush bear (the thesis's "teddy" / York's Cyber Teddy).

Body, head, muzzle, ears, arms and legs from scaled spheres with a mottled,
bump-mapped fur-like material, button eyes, sitting on a patterned rug.
"""

import numpy as np

from . import _kit

__all__ = ["build"]


def build(rng: np.random.Generator, frames: int) -> _kit.SceneSetup:
    """Build the scene; return its camera poses (``frames`` of them)."""
    _kit.reset()
    _kit.world((0.35, 0.33, 0.3), 0.35)
    fur = _kit.noise_material("fur", (0.45, 0.28, 0.12), (0.62, 0.42, 0.22), 60.0, 15.0, 0.9)
    light_fur = _kit.noise_material("muzzle", (0.75, 0.6, 0.45), (0.85, 0.72, 0.56), 60.0, 15.0, 0.9)
    eye = _kit.principled("eye", (0.01, 0.01, 0.01), 0.1)
    _kit.add_sphere((0, 0, 0.2), 0.14, fur, scale=(1.0, 0.85, 1.15))
    _kit.add_sphere((0, 0, 0.43), 0.11, fur)
    _kit.add_sphere((0, -0.09, 0.41), 0.045, light_fur, scale=(1.2, 1.0, 0.9))
    for sx in (-1, 1):
        _kit.add_sphere((sx * 0.08, 0.0, 0.53), 0.04, fur, scale=(1.0, 0.5, 1.0))
        _kit.add_sphere((sx * 0.04, -0.095, 0.46), 0.012, eye)
        _kit.add_sphere((sx * 0.15, -0.03, 0.24), 0.05, fur, scale=(0.8, 0.8, 1.6))
        _kit.add_sphere((sx * 0.08, -0.1, 0.06), 0.055, fur, scale=(0.9, 1.4, 0.8))
    _kit.add_plane((0, 0, 0), (3, 3), _kit.checker_material("rug", (0.6, 0.15, 0.12), (0.9, 0.8, 0.55), 30.0))
    _kit.area_light((0.7, -0.9, 1.2), (0, 0, 0.3), 35.0, 1.5)
    _kit.sun((0.2, 0.3, -1.0), 0.5)
    poses = _kit.orbit_poses(rng, frames, (0, 0, 0.3), (0.6, 0.95), (0.3, 0.7), (-150, -30))
    return _kit.SceneSetup("teddy", poses)
