"""``skull``: an organic, bone-like form (the thesis's "skull").

A cranium from a displaced, subdivided sphere (procedural noise displacement),
a jaw, dark eye sockets and a nose cavity, on a stone plinth; strong side light
gives the shading gradients the thesis's skull scene has.
"""

import bpy
import numpy as np

from . import _kit

__all__ = ["build"]


def build(rng: np.random.Generator, frames: int) -> _kit.SceneSetup:
    """Build the scene; return its camera poses (``frames`` of them)."""
    _kit.reset()
    _kit.world((0.02, 0.02, 0.025), 1.0)
    bone = _kit.noise_material("bone", (0.75, 0.7, 0.6), (0.9, 0.86, 0.78), 12.0, 6.0, 0.5)
    cranium = _kit.add_sphere((0, 0, 0.3), 0.12, bone, scale=(1.0, 1.2, 1.0), subdivisions=5)
    texture = bpy.data.textures.new("bumps", "CLOUDS")
    texture.noise_scale = 0.05
    displace = cranium.modifiers.new("displace", "DISPLACE")
    displace.texture = texture
    displace.strength = 0.012
    _kit.add_sphere((0, -0.09, 0.2), 0.07, bone, scale=(1.0, 0.9, 0.6))
    dark = _kit.principled("socket", (0.02, 0.015, 0.01), 0.9)
    for sx in (-1, 1):
        _kit.add_sphere((sx * 0.045, -0.125, 0.31), 0.03, dark, scale=(1.0, 0.6, 0.9))
    _kit.add_sphere((0, -0.14, 0.26), 0.015, dark, scale=(0.7, 0.5, 1.2))
    stone = _kit.noise_material("stone", (0.2, 0.2, 0.22), (0.45, 0.45, 0.48), 20.0, 10.0, 0.8)
    _kit.add_box((0, 0, 0.08), (0.4, 0.4, 0.16), stone, bevel=0.01)
    _kit.add_plane((0, 0, 0), (5, 5), _kit.principled("floor", (0.1, 0.1, 0.1), 0.9))
    _kit.area_light((0.6, -0.5, 0.7), (0, 0, 0.3), 80.0, 0.5)
    _kit.area_light((-0.8, -0.3, 0.5), (0, 0, 0.3), 15.0, 1.5)
    poses = _kit.orbit_poses(rng, frames, (0, 0, 0.28), (0.45, 0.7), (0.25, 0.5), (-140, -40))
    return _kit.SceneSetup("skull", poses, focus_distance=0.55, aperture_fstop=5.6)
