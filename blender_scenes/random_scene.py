"""``random``: a fresh scene for every view, built with bpy from a :class:`~blender_scenes.random_spec.RandomScene`.

The training preset's scene (``jdr render --preset train``). Unlike the hand-built
scenes, which build once and give many poses, this one builds per view: view
``k`` of seed ``s`` is :func:`blender_scenes.random_spec.describe` of the generator
seeded by ``(s, stream, k)``, so each view is reproducible on its own, wherever it
renders. Lights use Blender's colour temperature (``Light.temperature``).
"""

from __future__ import annotations

import math

import bpy
import numpy as np

from . import _kit
from .random_spec import Material, RandomScene, Shape, describe

__all__ = ["build_view", "build"]

PER_VIEW = True


def build_view(rng: np.random.Generator, *, images=()) -> _kit.SceneSetup:
    """Draw a scene from ``rng`` and build it; return its one camera pose."""
    scene = describe(rng, **({"images": tuple(images)} if images else {}))
    build(scene)
    location, target, roll = scene.camera
    return _kit.SceneSetup("random", [_kit.Pose(location, target, roll)],
                           notes=f"{len(scene.shapes)} objects, {len(scene.lights)} lights, "
                                 f"{'room' if scene.room else 'ground'}, exposure {scene.exposure:+.2f}")


def build(scene: RandomScene) -> None:
    """Build ``scene`` in an empty Blender scene."""
    _kit.reset()
    world = _kit.world(scene.world_colour, scene.world_strength)
    if scene.sky is not None:
        _sky(world, scene.sky)
    _enclosure(scene)
    for k, shape in enumerate(scene.shapes):
        _shape(shape, _material(f"m{k}", shape.material), k)
    for light in scene.lights:
        _light(light)


def _enclosure(scene: RandomScene) -> None:
    floor = _material("floor", scene.surfaces[0])
    if scene.room is None:
        _kit.add_plane((0, 0, 0), (80, 80), floor)
        return
    w, d, h = scene.room
    ceiling, *walls = (_material(f"surface{k}", m) for k, m in enumerate(scene.surfaces[1:], 1))
    _kit.add_plane((0, 0, 0), (w, d), floor)
    _kit.add_plane((0, 0, h), (w, d), ceiling, rotation=(math.pi, 0, 0))
    half = math.pi / 2
    _kit.add_plane((0, d / 2, h / 2), (w, h), walls[0], rotation=(half, 0, 0))
    _kit.add_plane((0, -d / 2, h / 2), (w, h), walls[1], rotation=(-half, 0, 0))
    _kit.add_plane((w / 2, 0, h / 2), (h, d), walls[2], rotation=(0, -half, 0))
    _kit.add_plane((-w / 2, 0, h / 2), (h, d), walls[3], rotation=(0, half, 0))


def _sky(world, sky: Material) -> None:
    """The world's colour as a pattern over the view directions (Generated coordinates of a world)."""
    nt = world.node_tree
    coords = nt.nodes.new("ShaderNodeTexCoord")
    mapping = nt.nodes.new("ShaderNodeMapping")
    nt.links.new(coords.outputs["Generated"], mapping.inputs["Vector"])
    colour, _ = _pattern(nt, sky, mapping)
    nt.links.new(colour, nt.nodes["Background"].inputs["Color"])
    # Cycles' automatic importance map of a textured world is 1024 px, built for every render: 2.3x the render
    # time of these 256 px views (measured on four ground scenes); 64 px keeps the sampling for a tenth of that
    world.cycles.sampling_method = "MANUAL"
    world.cycles.sample_map_resolution = 64


def _shape(shape: Shape, material, index: int) -> None:
    location, size, rotation = shape.location, shape.size, shape.rotation
    if shape.kind == "shelf":
        _shelf(shape, material, index)
        return
    adders = {
        "cube": lambda: bpy.ops.mesh.primitive_cube_add(size=1.0),
        "bevel_box": lambda: bpy.ops.mesh.primitive_cube_add(size=1.0),
        "uv_sphere": lambda: bpy.ops.mesh.primitive_uv_sphere_add(radius=0.5, segments=32, ring_count=16),
        "ico_sphere": lambda: bpy.ops.mesh.primitive_ico_sphere_add(radius=0.5, subdivisions=3),
        "cylinder": lambda: bpy.ops.mesh.primitive_cylinder_add(radius=0.5, depth=1.0, vertices=32),
        "cone": lambda: bpy.ops.mesh.primitive_cone_add(radius1=0.5, depth=1.0, vertices=32),
        "torus": lambda: bpy.ops.mesh.primitive_torus_add(major_radius=0.35, minor_radius=0.15),
        "monkey": lambda: bpy.ops.mesh.primitive_monkey_add(size=1.0),
    }
    adders[shape.kind]()
    obj = bpy.context.active_object
    obj.location, obj.rotation_euler, obj.scale = location, rotation, size
    obj.data.materials.append(material)
    if shape.kind == "bevel_box":
        bevel = obj.modifiers.new("bevel", "BEVEL")
        bevel.width, bevel.segments = 0.1 * min(size), 3
    elif shape.kind != "cube":
        for polygon in obj.data.polygons:
            polygon.use_smooth = True


def _shelf(shape: Shape, material, index: int) -> None:
    """A kit part: a board with a row of books of the material's colours (the ``room`` scene's shelves)."""
    x, y, z = shape.location
    width = max(shape.size[0], 0.4)
    _kit.add_box((x, y, z), (width, 0.3, 0.03), material, rotation=(0, 0, shape.rotation[2]))
    count = max(3, int(width / 0.08))
    a, b = np.array(shape.material.colour_a), np.array(shape.material.colour_b)
    c, s = math.cos(shape.rotation[2]), math.sin(shape.rotation[2])
    for k in range(count):
        offset = -width / 2 + (k + 0.5) * width / count
        height = 0.2 + 0.12 * ((k * 7919) % 11) / 10
        colour = a + (b - a) * ((k * 0.37) % 1.0)
        _kit.add_box((x + c * offset, y + s * offset, z + 0.015 + height / 2), (0.9 * width / count, 0.22, height),
                     _kit.principled(f"book{index}_{k}", colour, 0.6), rotation=(0, 0, shape.rotation[2]))


def _material(name: str, m: Material):
    """A Principled BSDF whose base colour (and bump) is the material's pattern, in object coordinates."""
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    nt = mat.node_tree
    bsdf = nt.nodes["Principled BSDF"]
    bsdf.inputs["Roughness"].default_value = m.roughness
    bsdf.inputs["Metallic"].default_value = m.metallic
    coords = nt.nodes.new("ShaderNodeTexCoord")
    mapping = nt.nodes.new("ShaderNodeMapping")
    nt.links.new(coords.outputs["Object"], mapping.inputs["Vector"])
    colour, factor = _pattern(nt, m, mapping)
    nt.links.new(colour, bsdf.inputs["Base Color"])
    if factor is not None:
        bump = nt.nodes.new("ShaderNodeBump")
        bump.inputs["Strength"].default_value = 0.2
        nt.links.new(factor, bump.inputs["Height"])
        nt.links.new(bump.outputs["Normal"], bsdf.inputs["Normal"])
    return mat


def _pattern(nt, m: Material, mapping):
    """The pattern's colour output (and a factor for the bump, or None)."""
    a, b = (*m.colour_a, 1.0), (*m.colour_b, 1.0)
    if m.pattern == "image":
        tex = nt.nodes.new("ShaderNodeTexImage")
        tex.image = _image(m.image)
        tex.interpolation = "Cubic"
        mapping.inputs["Scale"].default_value = (m.scale / 10,) * 3
        nt.links.new(mapping.outputs["Vector"], tex.inputs["Vector"])
        return tex.outputs["Color"], None
    node_type = {"noise": "ShaderNodeTexNoise", "voronoi": "ShaderNodeTexVoronoi", "wave": "ShaderNodeTexWave",
                 "brick": "ShaderNodeTexBrick", "checker": "ShaderNodeTexChecker",
                 "gradient": "ShaderNodeTexGradient", "magic": "ShaderNodeTexMagic"}[m.pattern]
    tex = nt.nodes.new(node_type)
    nt.links.new(mapping.outputs["Vector"], tex.inputs["Vector"])
    if "Scale" in tex.inputs:
        tex.inputs["Scale"].default_value = m.scale
    else:  # the gradient has no scale: repeat it through the mapping
        mapping.inputs["Scale"].default_value = (m.scale / 4,) * 3
    if m.pattern in ("brick", "checker"):
        tex.inputs["Color1"].default_value, tex.inputs["Color2"].default_value = a, b
        if m.pattern == "brick":
            tex.inputs["Mortar"].default_value = tuple(0.5 * (x + y) for x, y in zip(a, b))
        return tex.outputs["Color"], tex.outputs["Fac"]
    if "Distortion" in tex.inputs:
        tex.inputs["Distortion"].default_value = m.distortion
    ramp = nt.nodes.new("ShaderNodeValToRGB")
    ramp.color_ramp.elements[0].color, ramp.color_ramp.elements[1].color = a, b
    factor = tex.outputs["Fac"] if "Fac" in tex.outputs else tex.outputs["Distance"]
    nt.links.new(factor, ramp.inputs["Fac"])
    return ramp.outputs["Color"], factor


def _image(name: str):
    """A texture image: a file of ``--textures``, or a scikit-image picture by name."""
    if "/" in name or "\\" in name:
        image = bpy.data.images.load(name, check_existing=True)
        image.colorspace_settings.name = "sRGB"
        return image
    return _kit.skimage_image(name)


def _light(light) -> None:
    data = bpy.data.lights.new(f"light_{light.kind.lower()}", light.kind)
    data.energy = light.power
    data.use_temperature = True
    data.temperature = light.temperature
    if light.kind == "AREA":
        data.size = light.size
    elif light.kind == "POINT":
        data.shadow_soft_size = 0.1 * light.size
    else:
        data.angle = math.radians(2.0 + 3.0 * light.size)
    obj = bpy.data.objects.new(data.name, data)
    bpy.context.scene.collection.objects.link(obj)
    obj.location = light.location
    from mathutils import Vector

    obj.rotation_euler = (Vector(light.target) - Vector(light.location)).to_track_quat("-Z", "Y").to_euler()
