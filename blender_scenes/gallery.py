"""``gallery``: photographs on walls and plinths (natural image textures).

The thesis names its smooth synthetic scenes as a weakness; this scene puts the
photographs that ship inside scikit-image (astronaut, coffee, chelsea, rocket,
immunohistochemistry, ...) on the walls of a corridor and on cubes, so that
demosaicking meets natural high-frequency detail under the fisheye mapping.
"""

import bpy
import numpy as np

from . import _kit

__all__ = ["build"]

PICTURES = ["astronaut", "coffee", "chelsea", "rocket", "immunohistochemistry", "cat", "hubble_deep_field"]


def build(rng: np.random.Generator, frames: int) -> _kit.SceneSetup:
    """Build the scene; return its camera poses (``frames`` of them)."""
    _kit.reset()
    _kit.world((0.5, 0.5, 0.5), 0.5)
    _kit.add_plane((0, 0, 0), (4, 12), _kit.checker_material("floor", (0.15, 0.15, 0.15), (0.7, 0.7, 0.7), 40.0))
    _kit.add_plane((0, 0, 3), (4, 12), _kit.principled("ceiling", (0.9, 0.9, 0.9)), rotation=(3.1416, 0, 0))
    k = 0
    for side in (-1, 1):
        _kit.add_plane((side * 2.0, 0, 1.5), (3, 12), _kit.principled(f"wall{side}", (0.8, 0.78, 0.74)),
                       rotation=(0, side * -1.5708, 0))
        for y in (-4.0, -1.3, 1.3, 4.0):
            name = PICTURES[k % len(PICTURES)]
            _kit.add_plane((side * 1.98, y, 1.6), (1.6, 1.6), _kit.image_material(f"photo{k}", name),
                           rotation=(1.5708, 0, side * 1.5708))
            k += 1
    for j, y in enumerate((-2.5, 0.0, 2.5)):
        cube = _kit.add_box((rng.uniform(-0.4, 0.4), y, 0.5), (0.5, 0.5, 0.5),
                            _kit.image_material(f"cube{j}", PICTURES[(k + j) % len(PICTURES)]),
                            rotation=(0, 0, rng.uniform(0, 1.5)))
        bpy.context.view_layer.objects.active = cube
        bpy.ops.object.mode_set(mode="EDIT")
        bpy.ops.uv.cube_project(cube_size=0.5)
        bpy.ops.object.mode_set(mode="OBJECT")
    for y in (-4.0, 0.0, 4.0):
        _kit.area_light((0, y, 2.9), (0, y, 0), 60.0, 1.5)
    poses = []
    for f in range(frames):
        y = -4.5 + 9.0 * (f + 0.5 * rng.random()) / max(frames, 1)
        target = (rng.choice([-2.0, 2.0]), y + rng.uniform(-1.5, 1.5), rng.uniform(0.8, 1.8))
        poses.append(_kit.Pose((rng.uniform(-0.6, 0.6), y, rng.uniform(1.2, 1.7)), target, float(rng.normal(0, 2))))
    return _kit.SceneSetup("gallery", poses)
