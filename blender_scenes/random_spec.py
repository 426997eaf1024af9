"""The ``random`` scene's distribution: one fresh scene per view, as a plain description (no bpy).

:func:`describe` draws a :class:`RandomScene` from a seeded generator: a room (or
an open ground under a sky), a random number of objects (primitives and parts of
the scene kit) with random placement, scale and rotation, each with a procedural
or image material, random lights and a camera pose. :mod:`blender_scenes.random_scene`
builds it with bpy. Kept apart from the renderer (as Kubric keeps its scene
description), so the distribution can be drawn, inspected and tested without Blender.

The ranges (SI units: metres, watts, kelvin, stops):

- objects: 6-24, sizes log-uniform over 0.15-1.2 m, up to 4 m from the camera and never around it;
- materials: noise, Voronoi, wave, brick, checker, gradient, magic or an image,
  two colours of random hue, saturation and value, contrast 0.2-1, pattern scale
  log-uniform over 1-60 per metre, roughness 0.05-1, metallic one in seven;
- lights: 1-4 of sun, area and point, colour temperature 2700-7500 K, power over
  three stops; the exposure, a further -1 to +1 stop, scales every emitter
  (so the PNG and the linear render agree);
- sky (an open ground's): a noise, Voronoi, wave or magic pattern of the world colour
  and a random colour (40-100 % of the way to it), over the view directions;
- camera: 0.4-2.0 m above the floor, looking anywhere in azimuth and from 30 deg
  below to 60 deg above the horizon, rolled by a few degrees.

References
----------
- ``greff2022kubric``: K. Greff et al., "Kubric: a scalable dataset generator", CVPR 2022: the
  scene description apart from the renderer, a scene drawn per sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Material", "Shape", "Light", "RandomScene", "describe", "SHAPES", "PATTERNS", "LIGHTS",
           "SKY_PATTERNS", "BUILTIN_IMAGES"]

#: Object kinds: Blender primitives and parts of the scene kit (a bevelled box, a shelf of books).
SHAPES = ("cube", "uv_sphere", "ico_sphere", "cylinder", "cone", "torus", "monkey", "bevel_box", "shelf")
#: Procedural patterns of the materials (Blender's texture nodes), and "image".
PATTERNS = ("noise", "voronoi", "wave", "brick", "checker", "gradient", "magic")
LIGHTS = ("SUN", "AREA", "POINT")
#: The patterns an open ground's sky may take (over the view directions).
SKY_PATTERNS = ("noise", "voronoi", "wave", "magic")
#: Natural images that ship inside scikit-image, used when no ``--textures`` folder is given.
BUILTIN_IMAGES = ("astronaut", "coffee", "chelsea", "rocket")
#: Each light kind's middle power (W; a sun's W/m^2), measured to expose the Standard view transform well.
LEVELS = {"SUN": 1.5, "AREA": 150.0, "POINT": 150.0}


@dataclass(frozen=True)
class Material:
    """A surface: a pattern of two colours (linear RGB), or an image; roughness and metallic."""

    pattern: str
    colour_a: tuple[float, float, float]
    colour_b: tuple[float, float, float]
    scale: float
    roughness: float
    metallic: float = 0.0
    image: str | None = None  # a file path, or a scikit-image picture's name
    distortion: float = 0.0


@dataclass(frozen=True)
class Shape:
    """An object: its kind, centre (m), size (m, each axis), rotation (rad, XYZ Euler) and material."""

    kind: str
    location: tuple[float, float, float]
    size: tuple[float, float, float]
    rotation: tuple[float, float, float]
    material: Material


@dataclass(frozen=True)
class Light:
    """A light: type, position (m), the point it aims at, power (W; a sun's W/m^2), temperature (K), size (m)."""

    kind: str
    location: tuple[float, float, float]
    target: tuple[float, float, float]
    power: float
    temperature: float
    size: float = 0.5


@dataclass(frozen=True)
class RandomScene:
    """One view's scene: the enclosure, its surfaces, the objects, the lights, the world and the camera."""

    room: tuple[float, float, float] | None  # inner width, depth, height (m); None: open ground under a sky
    surfaces: tuple[Material, ...]           # floor, then (in a room) ceiling and four walls
    shapes: tuple[Shape, ...]
    lights: tuple[Light, ...]
    world_colour: tuple[float, float, float]
    world_strength: float
    exposure: float                          # stops; scales every emitter and the world
    camera: tuple[tuple[float, float, float], tuple[float, float, float], float]  # location, target, roll (deg)
    sky: Material | None = None              # the open ground's sky: a pattern over the view directions
    notes: dict = field(default_factory=dict, compare=False)


def _colour(rng: np.random.Generator) -> np.ndarray:
    """A random colour (linear RGB) from a hue, a saturation and a value."""
    import colorsys

    hue, saturation, value = rng.random(), rng.uniform(0.0, 1.0) ** 0.7, rng.uniform(0.05, 0.95)
    return np.array(colorsys.hsv_to_rgb(hue, saturation, value)) ** 2.2


def _material(rng: np.random.Generator, images: tuple[str, ...]) -> Material:
    pattern = PATTERNS[rng.integers(len(PATTERNS))] if rng.random() > 0.25 else "image"
    a = _colour(rng)
    contrast = rng.uniform(0.2, 1.0)
    b = np.clip(a + contrast * (_colour(rng) - a), 0.0, 1.0)
    image = images[rng.integers(len(images))] if pattern == "image" else None
    return Material(pattern, tuple(float(v) for v in a), tuple(float(v) for v in b),
                    scale=float(math.exp(rng.uniform(math.log(1.0), math.log(60.0)))),
                    roughness=float(rng.uniform(0.05, 1.0)), metallic=float(rng.random() < 1 / 7),
                    image=image, distortion=float(rng.uniform(0.0, 2.0)))


def _shapes(rng: np.random.Generator, images, floor_z: float, reach: float, camera) -> list[Shape]:
    """Objects around the camera, none within 0.3 m of it (an object around the lens would black it out)."""
    shapes = []
    for _ in range(int(rng.integers(6, 25))):
        kind = SHAPES[rng.integers(len(SHAPES))]
        side = math.exp(rng.uniform(math.log(0.15), math.log(1.2)))
        size = tuple(float(side * s) for s in rng.uniform(0.5, 1.5, 3))
        clearance = 0.3 + 0.9 * max(size)  # the half-diagonal of the object's box, and 0.3 m
        distance, azimuth = rng.uniform(0.0, 1.0), rng.uniform(0.0, 2 * math.pi)
        distance = clearance + distance * max(0.2, reach - clearance)
        height = floor_z + size[2] / 2 if rng.random() < 0.5 else rng.uniform(floor_z + 0.1, floor_z + 2.6)
        rotation = tuple(float(v) for v in rng.uniform(0.0, 2 * math.pi, 3))
        centre = (camera[0] + distance * math.cos(azimuth), camera[1] + distance * math.sin(azimuth), height)
        shapes.append(Shape(kind, tuple(float(c) for c in centre), size, rotation, _material(rng, images)))
    return shapes


def _lights(rng: np.random.Generator, room, exposure: float) -> list[Light]:
    lights = []
    ceiling = room[2] - 0.2 if room else 4.0
    count = int(rng.integers(1, 5))
    scale = 2.0**exposure / math.sqrt(count)  # more lights share the same total, roughly
    for _ in range(count):
        kind = LIGHTS[rng.integers(len(LIGHTS))] if room is None else LIGHTS[1 + rng.integers(2)]
        stops = rng.uniform(-1.5, 1.5)  # the power spans three stops around the kind's level, then the exposure
        location = (float(rng.uniform(-2, 2)), float(rng.uniform(-2, 2)), float(rng.uniform(1.5, ceiling)))
        target = (float(rng.uniform(-1, 1)), float(rng.uniform(-1, 1)), 0.0)
        lights.append(Light(kind, location, target, float(LEVELS[kind] * 2.0**stops * scale),
                            float(rng.uniform(2700.0, 7500.0)), float(rng.uniform(0.2, 2.0))))
    return lights


def _camera(rng: np.random.Generator, floor_z: float):
    location = (float(rng.uniform(-0.5, 0.5)), float(rng.uniform(-0.5, 0.5)), float(floor_z + rng.uniform(0.4, 2.0)))
    azimuth, elevation = rng.uniform(0.0, 2 * math.pi), math.radians(rng.uniform(-30.0, 60.0))
    direction = (math.cos(elevation) * math.cos(azimuth), math.cos(elevation) * math.sin(azimuth), math.sin(elevation))
    target = tuple(float(c + d) for c, d in zip(location, direction))
    return location, target, float(rng.normal(0.0, 4.0))


def describe(rng: np.random.Generator, *, images: tuple[str, ...] = BUILTIN_IMAGES) -> RandomScene:
    """Draw one scene from the distribution of the module docstring.

    ``images`` are the pictures image materials choose from: file paths (``--textures``) or
    scikit-image names. The same generator state gives the same scene.
    """
    images = tuple(images) or BUILTIN_IMAGES
    room = None
    if rng.random() < 0.6:
        room = tuple(float(v) for v in (rng.uniform(4.0, 10.0), rng.uniform(4.0, 10.0), rng.uniform(2.5, 4.5)))
    surfaces = tuple(_material(rng, images) for _ in range(6 if room else 1))
    exposure = float(rng.uniform(-1.0, 1.0))
    camera = _camera(rng, 0.0)
    reach = min(room[:2]) / 2 - 0.3 if room else 4.0
    shapes = _shapes(rng, images, 0.0, max(1.0, min(reach, 4.0)), camera[0])
    lights = _lights(rng, room, exposure)
    world = _colour(rng) * 0.5 + 0.3
    strength = float(rng.uniform(0.05, 0.3) if room else rng.uniform(0.2, 0.8)) * 2.0**exposure
    sky = None
    if room is None:  # a flat sky is half of an open view without an edge in it: give it clouds, bands or cells
        pattern = SKY_PATTERNS[rng.integers(len(SKY_PATTERNS))]
        other = np.clip(world + rng.uniform(0.4, 1.0) * (rng.uniform(0.0, 1.0, 3) - world), 0.0, 1.0)
        sky = Material(pattern, tuple(float(v) for v in world), tuple(float(v) for v in other),
                       scale=float(rng.uniform(1.0, 12.0)), roughness=1.0, distortion=float(rng.uniform(0.0, 3.0)))
    return RandomScene(room, surfaces, tuple(shapes), tuple(lights), tuple(float(v) for v in world), strength,
                       exposure, camera, sky)
