"""``box``: a still life of packets on a table (the thesis's "box" / York's cigarette box).

Builder of cuboid packets with printed labels (scikit-image pictures and
procedural stripes), a wooden table and a plain backdrop, lit by an area light
and a soft sun; the camera orbits the group at 0.6-1.0 m.
"""

import numpy as np

from . import _kit

__all__ = ["build"]


def build(rng: np.random.Generator, frames: int) -> _kit.SceneSetup:
    """Build the scene; return its camera poses (``frames`` of them)."""
    _kit.reset()
    _kit.world((0.3, 0.3, 0.32), 0.3)
    _kit.add_plane((0, 0, 0), (4, 4), _kit.noise_material("table", (0.35, 0.2, 0.1), (0.55, 0.35, 0.2), 3, 12))
    _kit.add_plane((0, 1.5, 1.0), (4, 2), _kit.principled("backdrop", (0.7, 0.7, 0.68)), rotation=(1.5708, 0, 0))
    labels = ["coffee", "chelsea", "rocket", "astronaut"]
    for k in range(5):
        size = (rng.uniform(0.08, 0.14), rng.uniform(0.05, 0.09), rng.uniform(0.1, 0.2))
        location = (rng.uniform(-0.15, 0.15), rng.uniform(-0.15, 0.15), size[2] / 2)
        if k < len(labels):
            material = _kit.image_material(f"label{k}", labels[k])
        else:
            material = _kit.checker_material(f"stripes{k}", rng.random(3), rng.random(3), 25.0)
        box = _kit.add_box(location, size, material, rotation=(0, 0, rng.uniform(0, 3.14)), bevel=0.002)
        box.select_set(True)
        import bpy

        bpy.context.view_layer.objects.active = box
        bpy.ops.object.mode_set(mode="EDIT")
        bpy.ops.uv.cube_project(cube_size=0.2)
        bpy.ops.object.mode_set(mode="OBJECT")
    _kit.area_light((0.8, -0.8, 1.2), (0, 0, 0.05), 25.0, 1.0)
    _kit.sun((0.3, 0.5, -1.0), 0.5)
    poses = _kit.orbit_poses(rng, frames, (0, 0, 0.08), (0.3, 0.5), (0.15, 0.35), (-150, 150))
    return _kit.SceneSetup("box", poses, focus_distance=0.4, aperture_fstop=8.0)
