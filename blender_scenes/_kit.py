"""Building blocks for procedural Blender scenes (bpy only; no downloads).

Every scene module in this package builds its objects with these helpers from a
seeded :class:`numpy.random.Generator` and returns a :class:`SceneSetup`.
Conventions: Blender world units are metres, +Z is up, the subject stands near
the origin; camera poses are (location, look-at target) pairs turned into
Blender rotations by :func:`look_at`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import bpy
import numpy as np
from mathutils import Vector

__all__ = ["SceneSetup", "Pose", "reset", "principled", "emission", "image_material", "checker_material",
           "brick_material", "noise_material", "add_box", "add_boxes", "add_sphere", "add_cylinder", "add_plane", "sun",
           "area_light", "world", "orbit_poses", "look_at", "skimage_image"]


@dataclass
class Pose:
    """A camera pose: location and the point it looks at (Blender world coordinates)."""

    location: tuple[float, float, float]
    target: tuple[float, float, float]
    roll_deg: float = 0.0

    def as_dict(self) -> dict:
        return {"location": list(self.location), "target": list(self.target), "roll_deg": self.roll_deg}


@dataclass
class SceneSetup:
    """What a scene builder returns."""

    name: str
    poses: list[Pose]
    focus_distance: float | None = None  # depth of field where the thesis had it
    aperture_fstop: float | None = None
    notes: str = ""
    objects: list = field(default_factory=list)


def reset() -> None:
    """An empty scene (factory settings, no default cube, camera or light)."""
    bpy.ops.wm.read_factory_settings(use_empty=True)


def _material(name):
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    return mat, mat.node_tree


def principled(name: str, colour, roughness: float = 0.5, metallic: float = 0.0, bump_noise: float = 0.0,
               scale: float = 20.0):
    """A Principled BSDF material, optionally with a procedural bump."""
    mat, nt = _material(name)
    bsdf = nt.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (*colour[:3], 1.0)
    bsdf.inputs["Roughness"].default_value = roughness
    bsdf.inputs["Metallic"].default_value = metallic
    if bump_noise > 0:
        noise = nt.nodes.new("ShaderNodeTexNoise")
        noise.inputs["Scale"].default_value = scale
        bump = nt.nodes.new("ShaderNodeBump")
        bump.inputs["Strength"].default_value = bump_noise
        nt.links.new(noise.outputs["Fac"], bump.inputs["Height"])
        nt.links.new(bump.outputs["Normal"], bsdf.inputs["Normal"])
    return mat


def noise_material(name: str, colour_a, colour_b, scale: float = 8.0, detail: float = 8.0, roughness: float = 0.6):
    """Two colours mixed by fractal noise: stone, wood grain, fur-like mottling."""
    mat, nt = _material(name)
    bsdf = nt.nodes["Principled BSDF"]
    noise = nt.nodes.new("ShaderNodeTexNoise")
    noise.inputs["Scale"].default_value = scale
    noise.inputs["Detail"].default_value = detail
    ramp = nt.nodes.new("ShaderNodeValToRGB")
    ramp.color_ramp.elements[0].color = (*colour_a[:3], 1.0)
    ramp.color_ramp.elements[1].color = (*colour_b[:3], 1.0)
    nt.links.new(noise.outputs["Fac"], ramp.inputs["Fac"])
    nt.links.new(ramp.outputs["Color"], bsdf.inputs["Base Color"])
    bsdf.inputs["Roughness"].default_value = roughness
    bump = nt.nodes.new("ShaderNodeBump")
    bump.inputs["Strength"].default_value = 0.3
    nt.links.new(noise.outputs["Fac"], bump.inputs["Height"])
    nt.links.new(bump.outputs["Normal"], bsdf.inputs["Normal"])
    return mat


def _texture_material(name: str, node_type: str, inputs: dict, roughness: float | None = None):
    """A Principled BSDF whose base colour comes from one procedural texture node."""
    mat, nt = _material(name)
    bsdf = nt.nodes["Principled BSDF"]
    tex = nt.nodes.new(node_type)
    for key, value in inputs.items():
        tex.inputs[key].default_value = value
    nt.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    if roughness is not None:
        bsdf.inputs["Roughness"].default_value = roughness
    return mat


def brick_material(name: str, brick, mortar, scale: float = 5.0):
    """Blender's procedural brick texture (walls, pavements)."""
    return _texture_material(name, "ShaderNodeTexBrick", {
        "Color1": (*brick[:3], 1.0), "Color2": (*[0.8 * c for c in brick[:3]], 1.0),
        "Mortar": (*mortar[:3], 1.0), "Scale": scale}, roughness=0.8)


def checker_material(name: str, colour_a, colour_b, scale: float = 10.0):
    """A procedural checker (floors, tiles)."""
    return _texture_material(name, "ShaderNodeTexChecker", {
        "Color1": (*colour_a[:3], 1.0), "Color2": (*colour_b[:3], 1.0), "Scale": scale})


def emission(name: str, colour, strength: float = 1.0):
    """An emission shader: exact, noise-free colour (chessboards)."""
    mat, nt = _material(name)
    out = nt.nodes["Material Output"]
    for node in list(nt.nodes):
        if node.type == "BSDF_PRINCIPLED":
            nt.nodes.remove(node)
    em = nt.nodes.new("ShaderNodeEmission")
    em.inputs["Color"].default_value = (*colour[:3], 1.0)
    em.inputs["Strength"].default_value = strength
    nt.links.new(em.outputs["Emission"], out.inputs["Surface"])
    return mat


_IMAGE_DIR = None


def skimage_image(name: str) -> "bpy.types.Image":
    """A picture that ships inside scikit-image, as a Blender image (sRGB).

    Written once per process to a temporary PNG and loaded from there: Cycles
    renders a generated image from its generator settings, not from pixels set in
    Python. The folder is removed when the process ends.
    """
    global _IMAGE_DIR
    import os
    import tempfile

    import cv2
    import skimage.data

    if _IMAGE_DIR is None:
        import atexit
        import shutil

        _IMAGE_DIR = tempfile.mkdtemp(prefix="jdr_textures_")
        # Blender reads the pixels when it renders, so the folder lives as long as the process; then it goes
        # (a training run of thousands of views, one process each, must not leave one behind per process).
        atexit.register(shutil.rmtree, _IMAGE_DIR, ignore_errors=True)
    path = os.path.join(_IMAGE_DIR, f"{name}.png")
    if not os.path.exists(path):
        pixels = getattr(skimage.data, name)()
        if pixels.ndim == 2:
            pixels = np.repeat(pixels[..., None], 3, axis=-1)
        cv2.imwrite(path, np.ascontiguousarray(pixels[..., :3][..., ::-1]))
    image = bpy.data.images.load(path, check_existing=True)
    image.colorspace_settings.name = "sRGB"
    return image


def image_material(name: str, image_name: str, roughness: float = 0.6):
    """A material showing a scikit-image picture (natural texture) through UV coordinates."""
    mat, nt = _material(name)
    bsdf = nt.nodes["Principled BSDF"]
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image = skimage_image(image_name)
    tex.interpolation = "Cubic"
    nt.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    bsdf.inputs["Roughness"].default_value = roughness
    return mat


def _finish(obj, material, bevel: float = 0.0, smooth: bool = False):
    if material is not None:
        obj.data.materials.append(material)
    if bevel > 0:
        mod = obj.modifiers.new("bevel", "BEVEL")
        mod.width = bevel
        mod.segments = 3
    if smooth:
        for poly in obj.data.polygons:
            poly.use_smooth = True
    return obj


def add_box(location, size, material=None, rotation=(0, 0, 0), bevel: float = 0.0):
    """A cuboid of ``size = (x, y, z)`` metres centred at ``location``."""
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=location, rotation=rotation)
    obj = bpy.context.active_object
    obj.scale = size
    bpy.ops.object.transform_apply(location=False, rotation=False, scale=True)
    return _finish(obj, material, bevel)


def add_boxes(name: str, centres, sizes, material=None):
    """Many axis-aligned cuboids as one mesh object (windows, panes).

    One bmesh, not one bpy operator a box, whose cost grows with the scene.
    """
    import bmesh

    mesh = bpy.data.meshes.new(name)
    bm = bmesh.new()
    for centre, size in zip(centres, sizes):
        cube = bmesh.ops.create_cube(bm, size=1.0)
        for vert in cube["verts"]:
            vert.co = Vector([c + v * d for c, v, d in zip(centre, vert.co, size)])
    bm.to_mesh(mesh)
    bm.free()
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    return _finish(obj, material)


def add_sphere(location, radius, material=None, scale=(1, 1, 1), subdivisions: int = 4):
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=subdivisions, radius=radius, location=location)
    obj = bpy.context.active_object
    obj.scale = scale
    return _finish(obj, material, smooth=True)


def add_cylinder(location, radius, depth, material=None, rotation=(0, 0, 0), vertices: int = 32):
    bpy.ops.mesh.primitive_cylinder_add(vertices=vertices, radius=radius, depth=depth, location=location,
                                        rotation=rotation)
    return _finish(bpy.context.active_object, material, smooth=True)


def add_plane(location, size, material=None, rotation=(0, 0, 0)):
    bpy.ops.mesh.primitive_plane_add(size=1.0, location=location, rotation=rotation)
    obj = bpy.context.active_object
    obj.scale = (size[0], size[1], 1.0)
    bpy.ops.object.transform_apply(location=False, rotation=False, scale=True)
    return _finish(obj, material)


def sun(direction=(0.4, -0.3, -1.0), strength: float = 3.0, angle_deg: float = 5.0):
    data = bpy.data.lights.new("sun", "SUN")
    data.energy = strength
    data.angle = math.radians(angle_deg)
    obj = bpy.data.objects.new("sun", data)
    bpy.context.scene.collection.objects.link(obj)
    obj.rotation_euler = Vector(direction).to_track_quat("-Z", "Y").to_euler()
    return obj


def area_light(location, target=(0, 0, 0), power: float = 300.0, size: float = 2.0):
    data = bpy.data.lights.new("area", "AREA")
    data.energy = power
    data.size = size
    obj = bpy.data.objects.new("area", data)
    bpy.context.scene.collection.objects.link(obj)
    obj.location = location
    obj.rotation_euler = (Vector(target) - Vector(location)).to_track_quat("-Z", "Y").to_euler()
    return obj


def world(colour=(0.05, 0.05, 0.06), strength: float = 1.0, sky: bool = False):
    """World background: a flat colour, or Blender's procedural sky."""
    scene = bpy.context.scene
    w = bpy.data.worlds.new("world")
    scene.world = w
    w.use_nodes = True
    nt = w.node_tree
    background = nt.nodes["Background"]
    if sky:
        tex = nt.nodes.new("ShaderNodeTexSky")
        nt.links.new(tex.outputs["Color"], background.inputs["Color"])
    else:
        background.inputs["Color"].default_value = (*colour[:3], 1.0)
    background.inputs["Strength"].default_value = strength
    return w


def orbit_poses(rng: np.random.Generator, count: int, target, radius: tuple[float, float],
                height: tuple[float, float], azimuth: tuple[float, float] = (0.0, 360.0)) -> list[Pose]:
    """``count`` poses on an orbit around ``target``, evenly spaced in azimuth with seeded jitter."""
    poses = []
    span = azimuth[1] - azimuth[0]
    for k in range(count):
        az = math.radians(azimuth[0] + span * (k + 0.5 * rng.random()) / max(count, 1))
        r = rng.uniform(*radius)
        z = rng.uniform(*height)
        location = (target[0] + r * math.cos(az), target[1] + r * math.sin(az), z)
        aim = tuple(t + d for t, d in zip(target, rng.normal(0.0, 0.05, 3)))
        poses.append(Pose(location, aim, float(rng.normal(0.0, 3.0))))
    return poses


def look_at(camera_object, pose: Pose) -> None:
    """Place a Blender camera at ``pose``: looking at the target, roll about the view axis."""
    from mathutils import Quaternion

    camera_object.location = pose.location
    direction = Vector(pose.target) - Vector(pose.location)
    aim = direction.to_track_quat("-Z", "Y")
    roll = Quaternion((0.0, 0.0, 1.0), math.radians(pose.roll_deg))
    camera_object.rotation_mode = "XYZ"
    camera_object.rotation_euler = (aim @ roll).to_euler()
