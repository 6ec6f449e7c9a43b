"""The scenes and look-ups the export tests share: helpers to build a scene in Blender, the
installed extension's export modules, and the fixtures (a clean scene with a camera, a small PNG)."""
import math

import bpy
import numpy as np
import OpenImageIO as oiio
import pytest

from installed_extension import REPO, addon_module  # noqa: F401 - REPO: for the tests

xexport = addon_module("export")
Export, clear_caches, export_scene = xexport.Export, xexport.clear_caches, xexport.export_scene
unwrap_mesh_with_xatlas = xexport.unwrap_mesh_with_xatlas
xmaterial = addon_module("export.material")
xmesh = addon_module("export.mesh")
xuv = addon_module("export.uv_unwrap")
TESSERA_OT_unwrap_xatlas = xuv.TESSERA_OT_unwrap_xatlas

PI = math.pi


# ---------------------------------------------------------------- helpers

def clean(width=64, height=48):
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = width, height
    scene.render.resolution_percentage = 100
    return scene


def add_camera(scene, location=(0, -6, 0), rotation=(PI / 2, 0, 0), **data):
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    for k, v in data.items():
        setattr(cam.data, k, v)
    cam.location, cam.rotation_euler = location, rotation
    scene.collection.objects.link(cam)
    scene.camera = cam
    return cam


def top_camera(scene, height=5.0, ortho_scale=3.0):
    """Orthographic camera looking straight down at the origin."""
    return add_camera(scene, location=(0, 0, height), rotation=(0, 0, 0), type="ORTHO", ortho_scale=ortho_scale)


def mesh_object(scene, name, verts, faces, location=(0, 0, 0)):
    me = bpy.data.meshes.new(name)
    me.from_pydata([tuple(v) for v in verts], [], [tuple(f) for f in faces])
    me.update()
    obj = bpy.data.objects.new(name, me)
    obj.location = location
    scene.collection.objects.link(obj)
    return obj


def plane(scene, name="Plane", size=2.0, location=(0, 0, 0)):
    h = size / 2
    return mesh_object(scene, name, [(-h, -h, 0), (h, -h, 0), (h, h, 0), (-h, h, 0)], [(0, 1, 2, 3)], location)


def cube(scene, name="Cube", location=(0, 0, 0), size=2.0):
    bpy.ops.mesh.primitive_cube_add(size=size, location=location)
    obj = bpy.context.active_object
    obj.name = name
    return obj


def principled(name, **inputs):
    mat = bpy.data.materials.new(name)
    if bpy.app.version < (5, 0, 0):
        mat.use_nodes = True
    node = mat.node_tree.nodes["Principled BSDF"]
    for k, v in inputs.items():
        node.inputs[k.replace("_", " ")].default_value = v
    return mat


def image_material(name, image, interpolation="Linear", extension="REPEAT"):
    mat = principled(name)
    tree = mat.node_tree
    tex = tree.nodes.new("ShaderNodeTexImage")
    tex.image, tex.interpolation, tex.extension = image, interpolation, extension
    tree.links.new(tex.outputs["Color"], tree.nodes["Principled BSDF"].inputs["Base Color"])
    return mat


def add_light(scene, kind, location=(0, 0, 2), rotation=(0, 0, 0), energy=100.0, **data):
    light = bpy.data.lights.new(kind, kind)
    light.energy = energy
    for k, v in data.items():
        setattr(light, k, v)
    obj = bpy.data.objects.new(kind, light)
    obj.location, obj.rotation_euler = location, rotation
    scene.collection.objects.link(obj)
    return obj


def new_world(name):
    world = bpy.data.worlds.new(name)
    if bpy.app.version < (5, 0, 0):
        world.use_nodes = True
    return world


def export(**kw) -> Export:
    return export_scene(bpy.context.evaluated_depsgraph_get(), **kw)


def mesh_named(ex, name):
    found = [m for m in ex.scene.meshes if m.name == name]
    assert len(found) == 1, [m.name for m in ex.scene.meshes]
    return found[0]


def write_png(path, rgb_top_first):
    a = np.asarray(rgb_top_first, np.uint8)
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), oiio.ImageSpec(a.shape[1], a.shape[0], a.shape[2], "uint8"))
    out.write_image(a)
    out.close()


def blender_loops(me):
    me.calc_loop_triangles()
    out = np.empty(len(me.loop_triangles) * 3, np.int32)
    me.loop_triangles.foreach_get("loops", out)
    return out.reshape(-1, 3)


def evaluated(obj):
    return obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data


@pytest.fixture
def scene():
    s = clean()
    add_camera(s)
    return s


@pytest.fixture
def tmp(tmp_path):
    return tmp_path


# ---------------------------------------------------------------- textures

@pytest.fixture
def png(tmp):
    """A 4x2 sRGB PNG: top-left texel (128, 64, 255), bottom-right (10, 20, 30)."""
    a = np.zeros((2, 4, 3), np.uint8)
    a[0, 0] = (128, 64, 255)
    a[1, 3] = (10, 20, 30)
    path = tmp / "tex.png"
    write_png(path, a)
    return path


def _srgb(c):
    c = np.asarray(c, float)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
