"""Build Tessera's sample .blend files from nothing.

    .venv/bin/python sample_blends/build_samples.py [--out sample_blends] [--only NAME ...]
    blender -b --factory-startup -P sample_blends/build_samples.py -- --out sample_blends

Every scene starts from an empty file and is made with bpy.data, bmesh and NumPy
(no operators that need a window). The textures are generated here too, with
deterministic content, and written to OUT/textures/ as PNG; the .blend files
refer to them by relative path (//textures/NAME.png) and never pack them.

Common to every scene: a camera, a world colour, at least one light (shadows
off, since Tessera draws none), Principled BSDF materials whose Base Color is a
value or an Image Texture node (the node is also the material's active node, so
Workbench's Texture colour shows it, and material.diffuse_color repeats the base
colour for Workbench's Material colour), view transform Standard, 100 %
resolution, and the render engine left at Workbench with Flat lighting and
Texture colour: the comparison setup. The add-on is not registered while this
runs, so the engine cannot be set to TESSERA here.
"""
import argparse
import math
import os
import sys

import numpy as np

import bpy  # first: with bpy as a module, bmesh and mathutils exist only after it
import bmesh
from mathutils import Euler, Matrix, Vector

HERE = os.path.dirname(os.path.abspath(__file__))
TEXTURE_DIR = "textures"


# --------------------------------------------------------------------------
# textures (NumPy arrays, top row first, uint8 sRGB)
# --------------------------------------------------------------------------

def checker_pixels(size=1024, squares=32):
    """Black and white checker, `squares` x `squares` cells."""
    cell = np.arange(size) * squares // size
    on = (cell[:, None] + cell[None, :]) % 2 == 0
    px = np.where(on, 255, 0).astype(np.uint8)
    return np.repeat(px[:, :, None], 3, axis=2)


def uv_grid_pixels(size=512, cells=8):
    """Coloured cells (hue across, value down), dark grid lines, and a white marker
    in the upper-left corner of every cell, so that a mirrored or rotated mapping
    shows."""
    n = size // cells
    y, x = np.mgrid[0:size, 0:size]
    cx, cy = x // n, y // n
    fx, fy = x % n, y % n
    hue = (cx + 0.5) / cells
    val = 0.95 - 0.5 * cy / (cells - 1)
    # hue -> rgb (saturation 0.7)
    h6 = hue * 6.0
    rgb = np.stack([np.clip(np.abs(h6 - 3.0) - 1.0, 0, 1),
                    np.clip(2.0 - np.abs(h6 - 2.0), 0, 1),
                    np.clip(2.0 - np.abs(h6 - 4.0), 0, 1)], axis=-1)
    rgb = val[..., None] * (1.0 - 0.7 + 0.7 * rgb)
    line = (fx < 2) | (fy < 2)
    rgb[line] = 0.08
    marker = (fx >= n // 8) & (fx < n // 8 + n // 4) & (fy >= n // 8) & (fy < n // 8 + n // 8)
    rgb[marker] = 1.0
    return np.round(rgb * 255).astype(np.uint8)


def tiles_pixels(size=256, tiles=8):
    """Floor tiles: two warm tones in a checker, with light grout lines."""
    n = size // tiles
    y, x = np.mgrid[0:size, 0:size]
    on = ((x // n) + (y // n)) % 2 == 0
    rgb = np.where(on[..., None], np.array([0.78, 0.62, 0.45]), np.array([0.45, 0.30, 0.20]))
    grout = ((x % n) < 3) | ((y % n) < 3)
    rgb[grout] = (0.92, 0.90, 0.86)
    return np.round(rgb * 255).astype(np.uint8)


TEXTURES = {
    "checker.png": checker_pixels,
    "uv_grid.png": uv_grid_pixels,
    "tiles.png": tiles_pixels,
}


def read_png(path):
    import OpenImageIO as oiio
    inp = oiio.ImageInput.open(path)
    if inp is None:
        return None
    try:
        return inp.read_image(format="uint8")
    finally:
        inp.close()


def write_textures(out_dir):
    """Write the textures; a file whose pixels are already right is left untouched,
    so reruns change nothing on disk."""
    import OpenImageIO as oiio
    tex_dir = os.path.join(out_dir, TEXTURE_DIR)
    os.makedirs(tex_dir, exist_ok=True)
    for name, make in TEXTURES.items():
        px = make()
        path = os.path.join(tex_dir, name)
        if os.path.exists(path):
            old = read_png(path)
            if old is not None and old.shape == px.shape and np.array_equal(old, px):
                continue
        spec = oiio.ImageSpec(px.shape[1], px.shape[0], px.shape[2], "uint8")
        spec.attribute("png:compressionLevel", 9)
        tmp = path + ".tmp.png"
        out = oiio.ImageOutput.create(tmp)
        if out is None or not out.open(tmp, spec):
            raise RuntimeError(f"cannot write {tmp}: {oiio.geterror()}")
        if not out.write_image(px):
            raise RuntimeError(f"cannot write {tmp}: {out.geterror()}")
        out.close()
        os.replace(tmp, path)


# --------------------------------------------------------------------------
# scene helpers
# --------------------------------------------------------------------------

def new_scene(world_color, resolution=(320, 240)):
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    scene = bpy.context.scene
    r = scene.render
    r.engine = "BLENDER_WORKBENCH"
    r.resolution_x, r.resolution_y = resolution
    r.resolution_percentage = 100
    r.pixel_aspect_x = r.pixel_aspect_y = 1.0
    r.film_transparent = False
    r.image_settings.file_format = "PNG"
    scene.frame_start = scene.frame_end = scene.frame_current = 1
    vs = scene.view_settings
    vs.view_transform = "Standard"
    vs.look = "None"
    vs.exposure = 0.0
    vs.gamma = 1.0
    scene.display_settings.display_device = "sRGB"
    shading = scene.display.shading
    shading.light = "FLAT"
    shading.color_type = "TEXTURE"
    scene.display.render_aa = "8"
    scene.eevee.taa_render_samples = 16  # for the Eevee comparison, not the default 64

    world = bpy.data.worlds.new("World")
    world.color = world_color
    if world.node_tree is None:   # Blender 4.x makes node trees on request only
        world.use_nodes = True
    bg = world.node_tree.nodes.get("Background")
    bg.inputs["Color"].default_value = (*world_color, 1.0)
    bg.inputs["Strength"].default_value = 1.0
    scene.world = world
    return scene


def load_image(name, out_dir):
    path = os.path.join(out_dir, TEXTURE_DIR, name)
    img = bpy.data.images.load(path, check_existing=True)
    img.name = os.path.splitext(name)[0]
    img.colorspace_settings.name = "sRGB"
    return img


def material(name, color, roughness=0.5, specular=0.5, image=None,
             interpolation="Linear", extension="REPEAT"):
    mat = bpy.data.materials.new(name)
    if mat.node_tree is None:   # Blender 4.x makes node trees on request only
        mat.use_nodes = True
    nt = mat.node_tree
    bsdf = nt.nodes.get("Principled BSDF")
    bsdf.inputs["Base Color"].default_value = (*color, 1.0)
    bsdf.inputs["Roughness"].default_value = roughness
    bsdf.inputs["Specular IOR Level"].default_value = specular
    bsdf.inputs["Metallic"].default_value = 0.0
    mat.diffuse_color = (*color, 1.0)  # Workbench's Material colour
    mat.roughness = roughness
    mat.metallic = 0.0
    mat.use_backface_culling = False
    if image is not None:
        tex = nt.nodes.new("ShaderNodeTexImage")
        tex.name = tex.label = "Base Color Texture"
        tex.image = image
        tex.interpolation = interpolation
        tex.extension = extension
        tex.location = (-400, 300)
        nt.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
        nt.nodes.active = tex  # what Workbench's Texture colour shows
    return mat


def link(obj, collection=None):
    (collection or bpy.context.scene.collection).objects.link(obj)
    return obj


def mesh_object(name, bm, materials=(), smooth=False, collection=None):
    me = bpy.data.meshes.new(name)
    bm.to_mesh(me)
    bm.free()
    for m in materials:
        me.materials.append(m)
    if smooth:
        me.shade_smooth()
    else:
        me.shade_flat()
    return link(bpy.data.objects.new(name, me), collection)


def pydata_object(name, verts, faces, materials=(), smooth=False, uvs=None,
                  material_index=None, collection=None):
    """Mesh from arrays; `uvs` per face corner in face order (None: no UV layer)."""
    me = bpy.data.meshes.new(name)
    me.from_pydata(np.asarray(verts, float).tolist(), [], np.asarray(faces).tolist())
    if uvs is not None:
        layer = me.uv_layers.new(name="UVMap")
        layer.uv.foreach_set("vector", np.asarray(uvs, np.float32).ravel())
    if material_index is not None:
        me.polygons.foreach_set("material_index", np.asarray(material_index, np.int32))
    for m in materials:
        me.materials.append(m)
    me.validate()
    me.update()
    if smooth:
        me.shade_smooth()
    else:
        me.shade_flat()
    return link(bpy.data.objects.new(name, me), collection)


def new_bm(uvs=True):
    bm = bmesh.new()
    if uvs:
        bm.loops.layers.uv.new("UVMap")
    return bm


def add_box(bm, center, size, uvs=True):
    m = Matrix.Translation(center) @ Matrix.Diagonal((*size, 1.0))
    bmesh.ops.create_cube(bm, size=1.0, matrix=m, calc_uvs=uvs)


def add_cylinder(bm, start, end, radius, segments=8):
    """Open cylinder (no caps) from `start` to `end`."""
    a, b = Vector(start), Vector(end)
    axis = b - a
    rot = axis.to_track_quat("Z", "Y").to_matrix().to_4x4()
    m = Matrix.Translation((a + b) / 2) @ rot
    bmesh.ops.create_cone(bm, cap_ends=False, segments=segments, radius1=radius,
                          radius2=radius, depth=axis.length, matrix=m)


def scale_uvs(bm, factor):
    uv = bm.loops.layers.uv.active
    for f in bm.faces:
        for loop in f.loops:
            loop[uv].uv *= factor


def look_at(obj, target, roll_up="Y"):
    direction = Vector(target) - obj.location
    obj.rotation_euler = direction.to_track_quat("-Z", roll_up).to_euler()


def add_camera(location, target, lens=50.0, clip_start=0.1, clip_end=100.0, name="Camera"):
    cam = bpy.data.cameras.new(name)
    cam.lens = lens
    cam.sensor_fit = "AUTO"
    cam.sensor_width = 36.0
    cam.clip_start = clip_start
    cam.clip_end = clip_end
    obj = link(bpy.data.objects.new(name, cam))
    obj.location = location
    if target is not None:
        look_at(obj, target)
    bpy.context.scene.camera = obj
    return obj


def add_light(name, kind, location, color=(1.0, 1.0, 1.0), energy=100.0, target=None, **props):
    light = bpy.data.lights.new(name, kind)
    light.color = color
    light.energy = energy
    light.use_shadow = False  # Tessera draws no shadows; Eevee compares with shadows off
    if kind in ("POINT", "SPOT"):
        light.shadow_soft_size = 0.0
    for k, v in props.items():
        setattr(light, k, v)
    obj = link(bpy.data.objects.new(name, light))
    obj.location = location
    if target is not None:
        look_at(obj, target)
    return obj


def grid_patch(origin, u, v, nu, nv):
    """Quad grid over origin + s*u + t*v, s, t in [0, 1]; faces wound so that the
    normal is u x v. Returns verts (N, 3), faces (F, 4), corner coords (F, 4, 2)
    in the patch's own metres (for planar UVs)."""
    origin, u, v = (np.asarray(a, float) for a in (origin, u, v))
    s = np.linspace(0.0, 1.0, nu + 1)
    t = np.linspace(0.0, 1.0, nv + 1)
    S, T = np.meshgrid(s, t, indexing="ij")
    verts = origin + S[..., None] * u + T[..., None] * v
    idx = np.arange((nu + 1) * (nv + 1)).reshape(nu + 1, nv + 1)
    faces = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], axis=-1).reshape(-1, 4)
    st = np.stack([S * np.linalg.norm(u), T * np.linalg.norm(v)], axis=-1).reshape(-1, 2)
    return verts.reshape(-1, 3), faces, st[faces]


def save(scene_name, out_dir):
    path = os.path.join(out_dir, scene_name + ".blend")
    tmp = path + ".tmp.blend"
    # Images are loaded by absolute path; the first save gives '//' a meaning,
    # then every path is made relative and the file saved again.
    bpy.ops.wm.save_as_mainfile(filepath=tmp, compress=True, copy=False)
    for img in bpy.data.images:
        if img.source == "FILE":
            img.filepath = bpy.path.relpath(bpy.path.abspath(img.filepath), start=out_dir)
    bpy.ops.wm.save_as_mainfile(filepath=path, compress=True, copy=False, relative_remap=False)
    os.remove(tmp)
    for leftover in (tmp + "1", path + "1"):  # Blender's backup copies
        if os.path.exists(leftover):
            os.remove(leftover)
    return path


# --------------------------------------------------------------------------
# the scenes
# --------------------------------------------------------------------------

def build_horizon_plane(out):
    """Checker plane to the horizon, low rolled camera: the mipmap / texture-filter scene,
    with one long slanted edge (the horizon)."""
    new_scene(world_color=(0.40, 0.58, 0.85))
    checker = material("Checker", (0.8, 0.8, 0.8), roughness=0.8, specular=0.2,
                       image=load_image("checker.png", out))
    bm = new_bm()
    bmesh.ops.create_grid(bm, x_segments=16, y_segments=16, size=400.0, calc_uvs=True)
    scale_uvs(bm, 200.0)  # 800 m across, one texture repeat per 4 m: 12.5 cm squares
    mesh_object("CheckerPlane", bm, [checker])
    add_camera((0.0, 0.0, 1.0), target=None, lens=35.0, clip_start=0.1, clip_end=1000.0)
    cam = bpy.context.scene.camera
    # rolled 2 degrees: a horizon along the pixel rows leaves no pixel partly
    # covered, so it would show no edge aliasing for anti-aliasing to remove
    cam.rotation_euler = Euler((math.radians(84.0), math.radians(2.0), math.radians(-20.0)), "XYZ")
    add_light("Sun", "SUN", (0.0, 0.0, 10.0), energy=3.0, target=(0.3, 0.6, 0.0))
    return save("horizon_plane", out)


def build_suzanne_two_lights(out):
    """Smooth subdivided Suzanne, warm and cool point lights: shading frequencies."""
    new_scene(world_color=(0.04, 0.04, 0.05))
    mat = material("Suzanne", (0.8, 0.8, 0.8), roughness=0.25, specular=0.6)
    bm = new_bm()
    bmesh.ops.create_monkey(bm, calc_uvs=True)
    obj = mesh_object("Suzanne", bm, [mat], smooth=True)
    mod = obj.modifiers.new("Subdivision", "SUBSURF")
    mod.levels = mod.render_levels = 2
    obj.rotation_euler = (math.radians(-10.0), 0.0, math.radians(15.0))
    add_camera((0.0, -5.2, 0.5), (0.0, 0.0, 0.0), lens=50.0)
    add_light("Light_Warm", "POINT", (-3.0, -3.0, 2.5), color=(1.0, 0.45, 0.15), energy=800.0)
    add_light("Light_Cool", "POINT", (3.2, -2.0, -0.5), color=(0.15, 0.35, 1.0), energy=500.0)
    return save("suzanne_two_lights", out)


def torus(major=1.0, minor=0.38, nu=64, nv=32):
    u = np.arange(nu) * 2 * np.pi / nu
    v = np.arange(nv) * 2 * np.pi / nv
    U, V = np.meshgrid(u, v, indexing="ij")
    r = major + minor * np.cos(V)
    verts = np.stack([r * np.cos(U), r * np.sin(U), minor * np.sin(V)], axis=-1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a = i * nv + j
    b = ((i + 1) % nu) * nv + j
    c = ((i + 1) % nu) * nv + (j + 1) % nv
    d = i * nv + (j + 1) % nv
    faces = np.stack([a, b, c, d], axis=-1).reshape(-1, 4)
    return verts, faces


def build_no_uv_textured(out):
    """A torus with an image texture but no UV layer: the xatlas case. The floor has
    neither texture nor UVs (nothing to unwrap there)."""
    new_scene(world_color=(0.20, 0.22, 0.25))
    tex = material("UVGrid", (0.8, 0.8, 0.8), roughness=0.5, specular=0.5,
                   image=load_image("uv_grid.png", out))
    floor = material("Floor", (0.35, 0.35, 0.35), roughness=0.9, specular=0.2)
    verts, faces = torus()
    obj = pydata_object("Torus", verts, faces, [tex], smooth=True, uvs=None)
    obj.location = (0.0, 0.0, 0.9)
    obj.rotation_euler = (math.radians(60.0), 0.0, math.radians(25.0))
    bm = new_bm(uvs=False)
    bmesh.ops.create_grid(bm, x_segments=1, y_segments=1, size=6.0)
    mesh_object("Floor", bm, [floor])
    for me in bpy.data.meshes:
        while me.uv_layers:
            me.uv_layers.remove(me.uv_layers[0])
    add_camera((0.0, -4.8, 2.6), (0.0, 0.0, 0.7), lens=38.0)
    add_light("Key", "POINT", (-2.5, -3.0, 4.0), energy=900.0)
    add_light("Fill", "SUN", (0.0, 0.0, 10.0), energy=1.0, target=(1.0, -0.5, 0.0))
    return save("no_uv_textured", out)


CRATE_ROWS, CRATE_COLS = 4, 5
SPHERE_GRID = (6, 5)


def sphere_grid_group(sphere_mat):
    ng = bpy.data.node_groups.new("SphereGrid", "GeometryNodeTree")
    ng.is_modifier = True
    ng.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    ng.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    n = ng.nodes
    gin = n.new("NodeGroupInput")
    gin.location = (-600, 0)
    gout = n.new("NodeGroupOutput")
    gout.location = (400, 0)
    grid = n.new("GeometryNodeMeshGrid")
    grid.location = (-400, 150)
    grid.inputs["Size X"].default_value = 4.5
    grid.inputs["Size Y"].default_value = 3.6
    grid.inputs["Vertices X"].default_value = SPHERE_GRID[0]
    grid.inputs["Vertices Y"].default_value = SPHERE_GRID[1]
    ico = n.new("GeometryNodeMeshIcoSphere")
    ico.location = (-400, -150)
    ico.inputs["Radius"].default_value = 0.3
    ico.inputs["Subdivisions"].default_value = 2
    setmat = n.new("GeometryNodeSetMaterial")
    setmat.location = (-200, -150)
    setmat.inputs["Material"].default_value = sphere_mat
    inst = n.new("GeometryNodeInstanceOnPoints")
    inst.location = (100, 0)
    ng.links.new(grid.outputs["Mesh"], inst.inputs["Points"])
    ng.links.new(ico.outputs["Mesh"], setmat.inputs["Geometry"])
    ng.links.new(setmat.outputs["Geometry"], inst.inputs["Instance"])
    ng.links.new(inst.outputs["Instances"], gout.inputs["Geometry"])  # no Realize Instances
    return ng


def build_instanced_grid(out):
    """Collection instances (one of them mirrored) and geometry-nodes instances."""
    scene = new_scene(world_color=(0.30, 0.32, 0.36))
    crate_mat = material("Crate", (0.8, 0.8, 0.8), roughness=0.6, specular=0.4,
                         image=load_image("uv_grid.png", out))
    sphere_mat = material("Sphere", (0.85, 0.30, 0.15), roughness=0.3, specular=0.6)
    floor_mat = material("Floor", (0.5, 0.5, 0.5), roughness=0.9, specular=0.2)

    # The source: an asymmetric crate (a box with a smaller box on its +x side, so
    # a mirrored instance looks different), in a collection excluded from the
    # view layer so that only its instances render.
    source = bpy.data.collections.new("CrateSource")
    scene.collection.children.link(source)
    bm = new_bm()
    add_box(bm, (0.0, 0.0, 0.3), (0.6, 0.6, 0.6))
    add_box(bm, (0.4, 0.0, 0.15), (0.2, 0.3, 0.3))
    mesh_object("Crate", bm, [crate_mat], collection=source)
    bpy.context.view_layer.layer_collection.children["CrateSource"].exclude = True

    crates = bpy.data.collections.new("CrateInstances")
    scene.collection.children.link(crates)
    for row in range(CRATE_ROWS):
        for col in range(CRATE_COLS):
            mirrored = (row, col) == (1, 2)
            name = "CrateMirrored" if mirrored else f"Crate.{row}.{col}"
            e = link(bpy.data.objects.new(name, None), crates)
            e.instance_type = "COLLECTION"
            e.instance_collection = source
            e.empty_display_size = 0.3
            e.location = (-5.6 + 1.15 * col, -1.7 + 1.15 * row, 0.0)
            e.rotation_euler = (0.0, 0.0, math.radians(15.0 * ((row * CRATE_COLS + col) % 5) - 30.0))
            if mirrored:
                e.scale = (-1.0, 1.0, 1.0)

    field = pydata_object("SphereField", np.zeros((0, 3)), np.zeros((0, 4), int), [sphere_mat])
    field.location = (2.6, 0.0, 0.3)
    mod = field.modifiers.new("InstanceGrid", "NODES")
    mod.node_group = sphere_grid_group(sphere_mat)

    bm = new_bm(uvs=False)
    bmesh.ops.create_grid(bm, x_segments=1, y_segments=1, size=20.0)
    mesh_object("Floor", bm, [floor_mat])
    add_camera((-0.6, -8.5, 8.0), (-0.6, 0.0, 0.0), lens=30.0)
    add_light("Sun", "SUN", (0.0, 0.0, 10.0), energy=3.0, target=(0.5, 0.8, 0.0))
    return save("instanced_grid", out)


def build_thin_wires(out):
    """Thin black wires and planks in front of a white wall: the anti-aliasing scene.
    The camera is 5 m from the wires, where one pixel is about 1.1 cm wide."""
    new_scene(world_color=(0.5, 0.5, 0.5))
    wall_mat = material("Wall", (0.9, 0.9, 0.9), roughness=0.9, specular=0.1)
    wire_mat = material("Wire", (0.02, 0.02, 0.02), roughness=0.4, specular=0.3)
    px = 2 * 5.0 * math.tan(math.atan(18.0 / 50.0)) / 320  # metres per pixel at 5 m

    verts, faces, st = grid_patch((-6.0, 1.0, -4.0), (12.0, 0.0, 0.0), (0.0, 0.0, 8.0), 1, 1)
    # normal u x v = x x z = -y: towards the camera
    pydata_object("Wall", verts, faces, [wall_mat], uvs=(st / 8.0).reshape(-1, 2))

    bm = new_bm(uvs=False)  # vertical wires, diameter 0.1 px ... 2 px
    for k, d in enumerate(np.geomspace(0.1, 2.0, 16)):
        x = -1.65 + 0.09 * k
        add_cylinder(bm, (x, 0.0, -2.0), (x, 0.0, 2.0), d * px / 2)
    mesh_object("Wires_Vertical", bm, [wire_mat])

    bm = new_bm(uvs=False)  # a fan of 1 px wires
    for k in range(24):
        a = math.radians(6.0 + k * (168.0 / 23.0))
        add_cylinder(bm, (0.9, 0.0, -1.25), (0.9 + 3.0 * math.cos(a), 0.0, -1.25 + 3.0 * math.sin(a)), px / 2)
    mesh_object("Wires_Fan", bm, [wire_mat])

    bm = new_bm(uvs=False)  # almost horizontal 0.5 px wires: long stair steps
    for k in range(8):
        z = 0.55 + 0.07 * k
        tilt = math.radians(0.4 + 0.5 * k)
        add_cylinder(bm, (-0.3, 0.0, z), (2.2, 0.0, z + 2.5 * math.tan(tilt)), px / 4)
    mesh_object("Wires_Horizontal", bm, [wire_mat])

    bm = new_bm(uvs=False)  # planks 0.5 to 3 px wide, tilted a few degrees, nearer the wall
    for k, w in enumerate((0.5, 1.0, 1.5, 2.0, 3.0)):
        m = Matrix.Translation((-0.15 + 0.18 * k, 0.5, 0.0)) @ Matrix.Rotation(math.radians(2.0 + 3.0 * k), 4, "Y")
        bmesh.ops.create_cube(bm, size=1.0, matrix=m @ Matrix.Diagonal((w * px * 1.1, 0.02, 3.0, 1.0)))
    mesh_object("Planks", bm, [wire_mat])

    add_camera((0.0, -5.0, 0.0), (0.0, 0.0, 0.0), lens=50.0)
    add_light("Sun", "SUN", (0.0, -5.0, 5.0), energy=3.0, target=(0.2, 0.0, 0.0))
    return save("thin_wires", out)


def build_sun_spot(out):
    """A sun and a spot light (cone and blend) over a floor with a few objects."""
    new_scene(world_color=(0.03, 0.03, 0.04))
    floor = material("Floor", (0.6, 0.6, 0.6), roughness=0.7, specular=0.3)
    mats = [material(n, c, roughness=0.4, specular=0.5) for n, c in (
        ("Red", (0.8, 0.1, 0.08)), ("Green", (0.15, 0.65, 0.2)),
        ("Blue", (0.1, 0.25, 0.8)), ("Yellow", (0.85, 0.7, 0.1)))]

    bm = new_bm(uvs=False)
    bmesh.ops.create_grid(bm, x_segments=20, y_segments=20, size=10.0)
    mesh_object("Floor", bm, [floor])
    bm = new_bm()
    add_box(bm, (0.0, 0.0, 0.0), (1.0, 1.0, 1.0))
    cube = mesh_object("Cube", bm, [mats[0]])
    cube.location = (-1.4, 0.6, 0.5)
    cube.rotation_euler = (0.0, 0.0, math.radians(25.0))
    bm = new_bm()
    bmesh.ops.create_uvsphere(bm, u_segments=48, v_segments=24, radius=0.6, calc_uvs=True)
    sphere = mesh_object("Sphere", bm, [mats[1]], smooth=True)
    sphere.location = (0.6, 0.2, 0.6)
    bm = new_bm()
    bmesh.ops.create_cone(bm, cap_ends=True, segments=40, radius1=0.55, radius2=0.0, depth=1.3, calc_uvs=True)
    cone = mesh_object("Cone", bm, [mats[2]])
    cone.location = (2.1, 1.6, 0.65)
    bm = new_bm()
    bmesh.ops.create_cone(bm, cap_ends=True, segments=40, radius1=0.4, radius2=0.4, depth=0.9, calc_uvs=True)
    cyl = mesh_object("Cylinder", bm, [mats[3]])
    cyl.location = (-0.2, 2.3, 0.45)

    add_camera((4.2, -5.4, 3.6), (0.3, 0.8, 0.4), lens=38.0)
    add_light("Sun", "SUN", (0.0, 0.0, 10.0), color=(1.0, 0.95, 0.85), energy=1.5,
              target=(0.4, 0.3, 0.0), angle=math.radians(0.5))
    add_light("Spot", "SPOT", (1.5, -1.5, 4.5), color=(0.75, 0.85, 1.0), energy=600.0,
              target=(0.3, 0.6, 0.0), spot_size=math.radians(45.0), spot_blend=0.3)
    return save("sun_spot", out)


ROOM_MIN = (-3.0, -2.5, 0.0)
ROOM_MAX = (3.0, 2.5, 2.8)


def room_mesh(cell=0.25):
    """Closed box room, faces wound to face inwards, subdivided into `cell` quads
    so that many triangles cross the camera's near plane. Material 0 floor,
    1 walls, 2 ceiling; UVs are planar, one unit per metre."""
    (x0, y0, z0), (x1, y1, z1) = ROOM_MIN, ROOM_MAX
    dx, dy, dz = x1 - x0, y1 - y0, z1 - z0
    nx, ny, nz = (round(d / cell) for d in (dx, dy, dz))
    patches = [  # origin, u, v (inward normal u x v), counts, material
        ((x0, y0, z0), (dx, 0, 0), (0, dy, 0), nx, ny, 0),   # floor, normal +z
        ((x0, y0, z1), (0, dy, 0), (dx, 0, 0), ny, nx, 2),   # ceiling, normal -z
        ((x0, y0, z0), (0, 0, dz), (dx, 0, 0), nz, nx, 1),   # wall y0, normal +y
        ((x0, y1, z0), (dx, 0, 0), (0, 0, dz), nx, nz, 1),   # wall y1, normal -y
        ((x0, y0, z0), (0, dy, 0), (0, 0, dz), ny, nz, 1),   # wall x0, normal +x
        ((x1, y0, z0), (0, 0, dz), (0, dy, 0), nz, ny, 1),   # wall x1, normal -x
    ]
    verts, faces, uvs, mats = [], [], [], []
    base = 0
    for origin, u, v, nu, nv, m in patches:
        pv, pf, st = grid_patch(origin, u, v, nu, nv)
        if m == 0:  # floor: world x, y so the tiles line up with the room
            st = pv[pf][..., :2] - np.array([x0, y0])
        verts.append(pv)
        faces.append(pf + base)
        uvs.append(st)
        mats.append(np.full(len(pf), m))
        base += len(pv)
    return (np.concatenate(verts), np.concatenate(faces),
            np.concatenate(uvs).reshape(-1, 2), np.concatenate(mats))


def build_camera_in_room(out):
    """Camera inside a closed room, clip_start 0.01: near-plane clipping."""
    new_scene(world_color=(0.1, 0.1, 0.1))
    floor = material("Tiles", (0.7, 0.6, 0.5), roughness=0.6, specular=0.3,
                     image=load_image("tiles.png", out))
    walls = material("Walls", (0.75, 0.70, 0.60), roughness=0.9, specular=0.1)
    ceiling = material("Ceiling", (0.9, 0.9, 0.9), roughness=0.9, specular=0.1)
    wood = material("Wood", (0.45, 0.28, 0.14), roughness=0.5, specular=0.4)
    fabric = material("Fabric", (0.2, 0.35, 0.6), roughness=0.9, specular=0.2)

    verts, faces, uvs, mat_idx = room_mesh()
    room = pydata_object("Room", verts, faces, [floor, walls, ceiling], uvs=uvs, material_index=mat_idx)
    bm = bmesh.new()
    bm.from_mesh(room.data)
    bmesh.ops.remove_doubles(bm, verts=bm.verts, dist=1e-5)  # one closed surface
    bm.to_mesh(room.data)
    bm.free()

    bm = new_bm()  # table: top and four legs
    add_box(bm, (0.0, 0.0, 0.74), (1.6, 0.9, 0.06))
    for sx in (-0.72, 0.72):
        for sy in (-0.38, 0.38):
            add_box(bm, (sx, sy, 0.355), (0.06, 0.06, 0.71))
    table = mesh_object("Table", bm, [wood])
    table.location = (0.6, 0.4, 0.0)
    table.rotation_euler = (0.0, 0.0, math.radians(10.0))
    bm = new_bm()
    add_box(bm, (0.0, 0.0, 0.9), (0.5, 1.4, 1.8))
    cab = mesh_object("Cabinet", bm, [wood])
    cab.location = (2.72, -0.6, 0.0)
    bm = new_bm()  # sofa: seat, back, arms
    add_box(bm, (0.0, 0.0, 0.22), (2.0, 0.85, 0.44))
    add_box(bm, (0.0, 0.33, 0.6), (2.0, 0.2, 0.5))
    add_box(bm, (-0.9, 0.0, 0.5), (0.2, 0.85, 0.3))
    add_box(bm, (0.9, 0.0, 0.5), (0.2, 0.85, 0.3))
    sofa = mesh_object("Sofa", bm, [fabric])
    sofa.location = (0.3, 2.0, 0.0)
    bm = new_bm()  # right beside the camera, reaching behind it: crosses the near plane
    add_box(bm, (0.0, 0.0, 0.6), (0.6, 0.6, 1.2))
    shelf = mesh_object("Shelf", bm, [wood])
    shelf.location = (-1.69, -1.83, 0.0)
    shelf.rotation_euler = (0.0, 0.0, math.radians(-39.0))

    add_camera((-2.2, -1.6, 1.55), (1.0, 1.0, 0.9), lens=16.0, clip_start=0.01, clip_end=50.0)
    add_light("CeilingLight", "POINT", (0.0, 0.0, 2.1), color=(1.0, 0.92, 0.8), energy=120.0)
    add_light("CornerLight", "POINT", (2.2, 1.8, 2.0), color=(0.8, 0.9, 1.0), energy=60.0)
    return save("camera_in_room", out)


TURNTABLE_FRAMES = 24


def keyframes(obj, path, values):
    """Keys of ``obj.<path>`` at the given frames, interpolated linearly between them."""
    for frame, value in values:
        setattr(obj, path, value)
        obj.keyframe_insert(path, frame=frame)
    for curve in _fcurves(obj):
        if curve.data_path == path:
            for key in curve.keyframe_points:
                key.interpolation = "LINEAR"


def _fcurves(obj):
    anim = obj.animation_data
    if hasattr(anim.action, "fcurves"):        # Blender 4.x: the action's own F-curves
        return anim.action.fcurves
    return anim.action.layers[0].strips[0].channelbag(anim.action_slot).fcurves   # 5.x: layered actions


def build_turntable(out):
    """24 frames: the camera circles Suzanne on a tiled floor while a cube slides and turns
    past: the animation of the farm's tests and benchmark."""
    new_scene(world_color=(0.05, 0.06, 0.08))
    tiles = material("Tiles", (0.8, 0.8, 0.8), roughness=0.7, specular=0.3, image=load_image("tiles.png", out))
    bm = new_bm()
    bmesh.ops.create_grid(bm, x_segments=16, y_segments=16, size=4.0, calc_uvs=True)
    scale_uvs(bm, 8.0)
    mesh_object("Floor", bm, [tiles])
    bm = new_bm()
    bmesh.ops.create_monkey(bm, calc_uvs=True)
    suzanne = mesh_object("Suzanne", bm, [material("Suzanne", (0.75, 0.7, 0.65), roughness=0.3, specular=0.6)],
                          smooth=True)
    mod = suzanne.modifiers.new("Subdivision", "SUBSURF")
    mod.levels = mod.render_levels = 2
    suzanne.location = (0.0, 0.0, 1.0)
    bm = new_bm()
    add_box(bm, (0.0, 0.0, 0.0), (0.7, 0.7, 0.7))
    cube = mesh_object("Cube", bm, [material("Red", (0.8, 0.12, 0.08), roughness=0.4, specular=0.5)])
    last = TURNTABLE_FRAMES
    keyframes(cube, "location", [(1, (-2.2, 1.4, 0.35)), (last, (2.2, 1.4, 0.35))])
    keyframes(cube, "rotation_euler", [(1, (0.0, 0.0, 0.0)), (last, (0.0, 0.0, math.radians(180.0)))])
    pivot = link(bpy.data.objects.new("CameraPivot", None))
    cam = add_camera((0.0, -6.0, 2.6), (0.0, 0.0, 0.9), lens=40.0)
    cam.parent = pivot
    # a whole turn spread over the frames, so frame 1 and frame last + 1 would be the same view
    keyframes(pivot, "rotation_euler", [(1, (0.0, 0.0, 0.0)),
                                        (last, (0.0, 0.0, math.radians(360.0 * (last - 1) / last)))])
    add_light("Sun", "SUN", (0.0, 0.0, 10.0), color=(1.0, 0.95, 0.88), energy=2.0, target=(0.5, 0.8, 0.0))
    add_light("Fill", "POINT", (-3.0, -3.0, 3.0), color=(0.6, 0.75, 1.0), energy=300.0)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, last
    scene.frame_set(1)
    return save("turntable", out)


SCENES = {
    "horizon_plane": build_horizon_plane,
    "suzanne_two_lights": build_suzanne_two_lights,
    "no_uv_textured": build_no_uv_textured,
    "instanced_grid": build_instanced_grid,
    "thin_wires": build_thin_wires,
    "sun_spot": build_sun_spot,
    "camera_in_room": build_camera_in_room,
    "turntable": build_turntable,
}


def main(argv=None):
    if argv is None:
        argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=HERE, help="output folder (default: this script's folder)")
    ap.add_argument("--only", nargs="+", choices=sorted(SCENES), help="build only these scenes")
    args = ap.parse_args(argv)
    out = os.path.abspath(args.out)
    os.makedirs(out, exist_ok=True)
    write_textures(out)
    for name in args.only or SCENES:
        path = SCENES[name](out)
        print(f"{os.path.relpath(path)}  {os.path.getsize(path) / 1024:.0f} KiB")
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)


if __name__ == "__main__":
    main()
