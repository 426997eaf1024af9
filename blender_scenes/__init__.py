"""Procedural Blender scenes for the jdr dataset (thesis Chapter 4).

Each module builds one scene with bpy from a seeded RNG and returns a
:class:`blender_scenes._kit.SceneSetup` with its camera poses. Needs ``bpy``
(``pip install bpy==5.3.0``, Python 3.13); importing this package does not.

Analogues of the thesis's four in-house scenes: ``box``, ``chair``, ``skull``,
``teddy``. Scenes with fine detail and natural textures: ``room``, ``street``,
``gallery``; the urban canyon ``city`` (with ``room``, the Multi-FoV analogues).
``random`` is another kind (:data:`PER_VIEW`): every view a fresh scene drawn
from a distribution (:mod:`blender_scenes.random_spec`), for training data.
"""

import importlib

__all__ = ["SCENES", "PER_VIEW", "load", "scene_stream"]

SCENES = ("box", "chair", "skull", "teddy", "room", "street", "gallery", "city", "random")
#: Scenes built afresh for every view (``build_view(rng, images=...)``), not once for all their poses.
PER_VIEW = ("random",)

# Each scene's random stream index. The first seven are their places in the sorted list of the
# scenes that existed first; a new scene takes the next number, so no dataset already rendered changes.
_STREAMS = {name: k for k, name in enumerate(sorted(SCENES[:7]))} | {"city": 7, "random": 8}
_MODULES = {"random": "random_scene"}


def scene_stream(name: str) -> int:
    """The index that, with the dataset seed, seeds scene ``name``'s generator."""
    return _STREAMS[name]


def load(name: str):
    """The builder module of scene ``name`` (imports bpy)."""
    if name not in SCENES:
        raise KeyError(name)
    return importlib.import_module(f"{__name__}.{_MODULES.get(name, name)}")
