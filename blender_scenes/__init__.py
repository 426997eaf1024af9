"""Procedural Blender scenes for the jdr dataset (thesis Chapter 4).

Each module builds one scene with bpy from a seeded RNG and returns a
:class:`blender_scenes._kit.SceneSetup` with its camera poses. Needs ``bpy``
(``pip install bpy==5.3.0``, Python 3.13); importing this package does not.

Analogues of the thesis's four in-house scenes: ``box``, ``chair``, ``skull``,
``teddy``. Scenes with fine detail and natural textures: ``room``, ``street``,
``gallery``.
"""

import importlib

__all__ = ["SCENES", "load"]

SCENES = ("box", "chair", "skull", "teddy", "room", "street", "gallery")


def load(name: str):
    """The builder module of scene ``name`` (imports bpy)."""
    if name not in SCENES:
        raise KeyError(name)
    return importlib.import_module(f"{__name__}.{name}")
