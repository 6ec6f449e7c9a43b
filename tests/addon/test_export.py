"""Scene export: Blender's depsgraph -> tessera.Scene, through the installed extension's export.

Run: .venv/bin/python -m pytest tests/addon/test_export.py -q
"""
import math
import os
import tempfile
from pathlib import Path

import bpy
import numpy as np
import OpenImageIO as oiio
import pytest
from bpy_extras.object_utils import world_to_camera_view
from mathutils import Vector

import tessera

from installed_extension import REPO, addon_module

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


# ---------------------------------------------------------------- geometry

def test_cube_geometry_counts_and_values(scene):
    obj = cube(scene, location=(1, 2, 3))
    ex = export()
    m = mesh_named(ex, "Cube")
    assert m.positions.shape == (8, 3) and m.triangles.shape == (12, 3)
    assert m.normals.shape == (12, 3, 3)
    assert np.allclose(np.abs(m.positions), 1.0)              # object space, +-1
    assert np.allclose(m.matrix[:3, 3], (1, 2, 3))             # the transform is the matrix
    assert np.allclose(m.matrix, np.array(obj.matrix_world))
    me = evaluated(obj)
    co = np.array([v.co for v in me.vertices])
    tri_verts = np.array([t.vertices[:] for t in me.loop_triangles])
    assert np.array_equal(m.triangles, tri_verts)
    assert np.allclose(m.positions, co)
    assert ex.scene.camera.name == "Camera"
    assert ex.width == 64 and ex.height == 48
    assert any("12 triangles" in n for n in ex.notes)


def test_export_does_not_keep_a_reference_to_the_reused_instance_matrix(scene):
    for i in range(3):
        cube(scene, name=f"C{i}", location=(3 * i, 0, 0))
    ex = export()
    xs = sorted(m.matrix[0, 3] for m in ex.scene.meshes)
    assert xs == [0, 3, 6]


def test_modifier_is_applied(scene):
    obj = cube(scene)
    mod = obj.modifiers.new("sub", "SUBSURF")
    mod.levels, mod.render_levels = 2, 3
    ex = export()
    m = mesh_named(ex, "Cube")
    # viewport depsgraph: level 2 -> 6 faces * 4^2 quads * 2 triangles
    assert len(m.triangles) == 6 * 16 * 2
    assert len(m.positions) == len(evaluated(obj).vertices) == 98
    assert len(obj.data.polygons) == 6                          # the original is untouched
    # the subdivided cube is rounder than the cube: corners pulled in
    assert np.linalg.norm(m.positions, axis=1).max() < math.sqrt(3) - 0.2


def test_flat_cube_has_face_normals_smooth_cube_vertex_normals(scene):
    flat = cube(scene, "Flat")
    smooth = cube(scene, "Smooth", location=(4, 0, 0))
    smooth.data.shade_smooth()
    ex = export()
    mf, ms = mesh_named(ex, "Flat"), mesh_named(ex, "Smooth")
    p = mf.positions[mf.triangles]                              # (T, 3, 3)
    face_n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    face_n /= np.linalg.norm(face_n, axis=1, keepdims=True)
    assert np.allclose(mf.normals, face_n[:, None, :], atol=1e-6)
    # smooth: every corner normal is its vertex's direction (1, 1, 1)/sqrt(3)-like
    ps = ms.positions[ms.triangles]
    assert np.allclose(ms.normals, ps / np.linalg.norm(ps, axis=-1, keepdims=True), atol=1e-5)
    assert not np.allclose(ms.normals, mf.normals)


def test_sharp_edge_and_custom_normals(scene):
    obj = cube(scene, "Sharp")
    me = obj.data
    me.shade_smooth()
    # mark the edges around the top face sharp: the top face becomes flat, the rest stays smooth
    top = [p for p in me.polygons if p.normal.z > 0.9][0]
    top_edges = set(top.edge_keys)
    for e in me.edges:
        e.use_edge_sharp = tuple(sorted(e.vertices)) in top_edges
    custom = cube(scene, "Custom", location=(4, 0, 0))
    custom.data.normals_split_custom_set_from_vertices([(0, 0, 1)] * len(custom.data.vertices))
    ex = export()
    m = mesh_named(ex, "Sharp")
    p = m.positions[m.triangles]
    n_face = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    on_top = n_face[:, 2] > 0.9
    assert on_top.sum() == 2
    assert np.allclose(m.normals[on_top], (0, 0, 1), atol=1e-6)          # split at the sharp edges
    side = ~on_top & (np.abs(n_face[:, 2]) < 1e-6)
    # side faces: corners on the top ring lost the top face's contribution but stay smooth
    # across the side faces, (+-1, +-1, 0)/sqrt 2; bottom corners still average three faces
    top_corner = p[side][..., 2] > 0
    n_top = m.normals[side][top_corner]
    assert np.allclose(n_top[:, 2], 0, atol=1e-6)
    assert np.allclose(np.abs(n_top[:, :2]), 1 / math.sqrt(2), atol=1e-5)
    assert np.allclose(m.normals[side][~top_corner][:, 2], -1 / math.sqrt(3), atol=1e-5)
    mc = mesh_named(ex, "Custom")
    assert np.allclose(mc.normals, (0, 0, 1), atol=1e-3)      # custom normals are stored quantized


def test_uvs_are_the_active_render_layer_per_corner(scene):
    obj = cube(scene, "Cube")
    me = obj.data
    second = me.uv_layers.new(name="second")
    for loop_uv in second.data:
        loop_uv.uv = (0.25, 0.75)
    me.uv_layers.active = second           # the active (edited) layer is not the render layer
    me.uv_layers["UVMap"].active_render = True
    ex = export(uvs=True)
    m = mesh_named(ex, "Cube")
    ev = evaluated(obj)
    loops = blender_loops(ev)
    uv = np.array([d.uv[:] for d in ev.uv_layers["UVMap"].data])
    assert m.uvs.shape == (12, 3, 2)
    assert np.allclose(m.uvs, uv[loops])
    assert not np.allclose(m.uvs, 0.25)
    # without a textured material and uvs=False, no UVs are exported
    assert mesh_named(export(uvs=False), "Cube").uvs is None


def test_uv_map_node_picks_its_layer_and_the_uv_pass_exports_uvs(scene, png):
    obj = cube(scene, "Cube")
    me = obj.data
    second = me.uv_layers.new(name="second")
    uv = np.tile(np.float32([0.25, 0.75]), len(me.loops))
    me.attributes["second"].data.foreach_set("vector", uv)
    mat = image_material("Tex", bpy.data.images.load(str(png)))
    tree = mat.node_tree
    node = tree.nodes.new("ShaderNodeUVMap")
    node.uv_map = "second"
    tree.links.new(node.outputs["UV"], [n for n in tree.nodes if n.bl_idname == "ShaderNodeTexImage"][0].inputs["Vector"])
    me.materials.append(mat)
    ex = export()
    assert np.allclose(mesh_named(ex, "Cube").uvs, (0.25, 0.75))
    assert second.active_render is False and ex.warnings == []
    # an untextured mesh gets UVs when the view layer's UV pass is on
    other = cube(scene, "Plain", location=(4, 0, 0))
    assert mesh_named(export(), "Plain").uvs is None
    bpy.context.view_layer.use_pass_uv = True
    assert mesh_named(export(), "Plain").uvs is not None
    assert other.data.uv_layers.active.name == "UVMap"


def test_mapping_node_into_the_image_vector_warns(scene, png):
    obj = cube(scene)
    mat = image_material("Mapped", bpy.data.images.load(str(png)))
    tree = mat.node_tree
    mapping = tree.nodes.new("ShaderNodeMapping")
    tree.links.new(mapping.outputs[0], [n for n in tree.nodes if n.bl_idname == "ShaderNodeTexImage"][0].inputs["Vector"])
    obj.data.materials.append(mat)
    ex = export()
    assert ex.scene.materials[0].texture is not None
    assert any("Mapped" in w and "Vector" in w for w in ex.warnings)


def _random_mesh(scene, name, n=12, jitter=0.45, ngons=0, seed=0, tris=True):
    rng = np.random.default_rng(seed)
    xs, ys = np.meshgrid(np.arange(n + 1, dtype=float), np.arange(n + 1, dtype=float))
    verts = np.stack([xs, ys, np.zeros_like(xs)], -1).reshape(-1, 3)
    verts[:, :2] += rng.uniform(-jitter, jitter, (len(verts), 2))
    verts[:, 2] = rng.uniform(-0.4, 0.4, len(verts))              # non-planar quads
    faces = []
    for j in range(n):
        for i in range(n):
            a, b, c, d = j * (n + 1) + i, j * (n + 1) + i + 1, (j + 1) * (n + 1) + i + 1, (j + 1) * (n + 1) + i
            if tris and (i + j) % 5 == 0:
                faces += [(a, b, c), (a, c, d)]
            else:
                faces.append((a, b, c, d))
    verts = list(map(tuple, verts))
    for k in range(ngons):                                       # separate n-gons, 5 to 9 sides
        sides = 5 + k % 5
        ang = np.linspace(0, 2 * PI, sides, endpoint=False) + rng.uniform(0, 0.3, sides)
        r = rng.uniform(0.5, 1.0, sides)
        start = len(verts)
        verts += [(n + 3 + 3 * (k % 10) + r[s] * np.cos(ang[s]), 3 * (k // 10) + r[s] * np.sin(ang[s]),
                   rng.uniform(-0.2, 0.2)) for s in range(sides)]
        faces.append(tuple(range(start, start + sides)))
    return mesh_object(scene, name, verts, faces)


@pytest.mark.parametrize("ngons,tris", [(0, False), (0, True), (3, True), (400, True)])
def test_triangulation_matches_blenders_loop_triangles(scene, ngons, tris):
    obj = _random_mesh(scene, "Rand", n=40, ngons=ngons, tris=tris)
    me = evaluated(obj)
    me.calc_loop_triangles()
    positions = xmesh.read_positions(me)
    corner_verts = xmesh.read_corner_verts(me)
    tri_face = np.empty(len(me.loop_triangles), np.int32)
    me.loop_triangle_polygons.foreach_get("value", tri_face)
    ours = xmesh.triangle_corners(me, tri_face, corner_verts, positions)
    assert np.array_equal(ours, blender_loops(me))
    counts = np.bincount(tri_face)
    starts = np.concatenate([[0], np.cumsum(counts + 2)[:-1]])
    flips = xmesh._quad_flips(positions, corner_verts, starts[counts == 2])
    assert flips.sum() > 10                 # the test does exercise the flipped split
    m = mesh_named(export(), "Rand")
    assert np.array_equal(m.triangles, corner_verts[blender_loops(me)])


def test_triangles_only_mesh(scene):
    obj = mesh_object(scene, "Tris", [(0, 0, 0), (1, 0, 0), (0, 1, 0), (1, 1, 0)], [(0, 1, 2), (1, 3, 2)])
    m = mesh_named(export(), "Tris")
    assert m.triangles.tolist() == [[0, 1, 2], [1, 3, 2]]
    assert np.array_equal(m.triangles, corner_verts_of(obj)[blender_loops(evaluated(obj))])


def test_triangles_only_mesh_reads_blenders_corner_normals_and_uvs(scene):
    # A Triangulate modifier makes the evaluated mesh triangles only: the export then takes
    # Blender's per-corner arrays as they are, without gathering them through the loops.
    obj = _random_mesh(scene, "TriGrid", n=16, tris=False)
    me = obj.data
    rng = np.random.default_rng(7)
    layer = me.uv_layers.new(name="UVMap")
    me.attributes[layer.name].data.foreach_set("vector", rng.uniform(0, 1, 2 * len(me.loops)).astype(np.float32))
    sharp = rng.uniform(size=len(me.edges)) < 0.3      # split corner normals: each corner its own
    me.edges.foreach_set("use_edge_sharp", sharp)
    me.shade_smooth()
    obj.modifiers.new("tri", "TRIANGULATE")
    ev = evaluated(obj)
    loops = blender_loops(ev)
    assert np.array_equal(loops.ravel(), np.arange(len(ev.loops)))   # the triangles-only layout
    normals = np.empty(3 * len(ev.loops), np.float32)
    ev.corner_normals.foreach_get("vector", normals)
    uv = np.empty(2 * len(ev.loops), np.float32)
    ev.attributes["UVMap"].data.foreach_get("vector", uv)
    m = mesh_named(export(uvs=True), "TriGrid")
    assert np.array_equal(m.triangles, corner_verts_of(obj)[loops])
    assert np.array_equal(m.normals, normals.reshape(-1, 3)[loops])
    assert np.array_equal(m.uvs, uv.reshape(-1, 2)[loops])
    assert len(np.unique(m.normals.reshape(-1, 3), axis=0)) > len(ev.vertices)   # normals were split


def test_blenders_deferred_mesh_evaluation_is_an_export_step_of_its_own(scene):
    obj = cube(scene, "Subdivided")
    obj.modifiers.new("subsurf", "SUBSURF").levels = 2     # last: Blender may defer it until obj.data
    ex = export()
    steps = ex.timings
    assert xexport.EVALUATION_STEP in steps
    assert all(seconds >= 0 for seconds in steps.values()), steps   # taken out of the walk's step, not twice
    assert sum(steps.values()) <= ex.seconds
    assert len(mesh_named(ex, "Subdivided").triangles) == 6 * 16 * 2


def corner_verts_of(obj):
    return xmesh.read_corner_verts(evaluated(obj))


def test_empty_mesh_is_skipped(scene):
    mesh_object(scene, "Empty", [], [])
    mesh_object(scene, "Loose", [(0, 0, 0), (1, 0, 0)], [])
    ex = export()
    assert ex.scene.meshes == []


def test_curve_and_text_objects_are_converted(scene):
    bpy.ops.curve.primitive_bezier_circle_add()
    circle = bpy.context.active_object
    circle.data.extrude = 0.2
    bpy.ops.object.text_add(location=(0, 0, 2))
    ex = export()
    names = sorted(m.name for m in ex.scene.meshes)
    assert names == [circle.name, "Text"]                     # each once (their geometry is an instance)
    assert all(len(m.triangles) > 10 for m in ex.scene.meshes)


def test_nan_vertices_drop_their_triangles_with_a_warning(scene):
    mesh_object(scene, "Broken", [(0, 0, 0), (1, 0, 0), (0, 1, 0), (1, 1, 0)], [(0, 1, 2), (1, 3, 2)])
    bpy.data.objects["Broken"].data.vertices[0].co = (float("nan"), 0, 0)
    ex = export()
    broken = mesh_named(ex, "Broken")
    assert broken.triangles.tolist() == [[1, 3, 2]]
    assert np.isfinite(broken.positions).all() and np.isfinite(broken.normals).all()
    assert any("mesh 'Broken': 1 of 2 triangles" in w for w in ex.warnings), ex.warnings
    bpy.data.objects["Broken"].data.vertices[3].co = (0, float("nan"), 0)   # RNA clamps inf to FLT_MAX
    bpy.data.objects["Broken"].data.update()
    ex = export()
    assert not [m for m in ex.scene.meshes if m.name == "Broken"], "nothing left: skipped"
    assert any("mesh 'Broken': 2 of 2 triangles" in w for w in ex.warnings), ex.warnings


def test_no_camera_raises(scene):
    scene.camera = None
    with pytest.raises(ValueError, match="no active camera"):
        export()


# ---------------------------------------------------------------- materials

def test_material_indices_across_objects_sharing_a_material(scene):
    red, blue, green = principled("Red"), principled("Blue"), principled("Green")
    a = cube(scene, "A")
    a.data.materials.append(red)
    a.data.materials.append(blue)
    for p in a.data.polygons:
        p.material_index = 1 if p.normal.z > 0.9 else 0         # top face blue
    b = cube(scene, "B", location=(4, 0, 0))
    b.data.materials.append(blue)
    c = cube(scene, "C", location=(8, 0, 0))                    # no material: default
    d = cube(scene, "D", location=(12, 0, 0))
    d.data.materials.append(None)                               # empty slot: default
    e = cube(scene, "E", location=(16, 0, 0))
    e.data.materials.append(red)
    e.material_slots[0].link = "OBJECT"                          # object-linked slot overrides
    e.material_slots[0].material = green
    ex = export()
    names = [m.name for m in ex.scene.materials]
    assert sorted(names) == ["Blue", "Green", "Red", "default"]    # each once
    idx = {n: i for i, n in enumerate(names)}
    ma = mesh_named(ex, "A")
    p = ma.positions[ma.triangles]
    top = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])[:, 2] > 0
    assert set(ma.material_indices[top]) == {idx["Blue"]}
    assert set(ma.material_indices[~top]) == {idx["Red"]}
    assert set(mesh_named(ex, "B").material_indices) == {idx["Blue"]}
    assert set(mesh_named(ex, "C").material_indices) == {idx["default"]}
    assert set(mesh_named(ex, "D").material_indices) == {idx["default"]}
    assert set(mesh_named(ex, "E").material_indices) == {idx["Green"]}
    default = ex.scene.materials[idx["default"]]
    assert np.allclose(default.kd_value, 0.8)


def test_out_of_range_material_index_uses_the_last_slot(scene):
    a = cube(scene, "A")
    a.data.materials.append(principled("M0"))
    a.data.materials.append(principled("M1"))
    a.data.polygons[0].material_index = 7
    ex = export()
    names = [m.name for m in ex.scene.materials]
    m = mesh_named(ex, "A")
    assert names[m.material_indices[0]] == "M1"


def test_principled_values_are_mapped(scene):
    obj = cube(scene)
    mat = principled("P", Base_Color=(0.2, 0.4, 0.6, 1), Roughness=0.5, Specular_IOR_Level=0.5, IOR=1.5,
                     Emission_Color=(1, 0.5, 0, 1), Emission_Strength=2.0)
    obj.data.materials.append(mat)
    ex = export()
    m = ex.scene.materials[0]
    assert np.allclose(m.kd_value, (0.2, 0.4, 0.6))
    # alpha = 0.25, p = 2/alpha^2 - 2 = 30, k_s = F0 (p+2)/8 = 0.04 * 4
    assert m.shininess == pytest.approx(30.0)
    assert np.allclose(m.ks, 0.16, atol=1e-6)
    assert np.allclose(m.emission, (2, 1, 0))
    assert ex.warnings == []


def test_metallic_tints_the_specular_and_removes_diffuse(scene):
    obj = cube(scene)
    obj.data.materials.append(principled("Gold", Base_Color=(1.0, 0.8, 0.3, 1), Metallic=1.0, Roughness=1.0))
    m = export().scene.materials[0]
    assert np.allclose(m.kd_value, 0)
    assert np.allclose(m.ks, np.array([1.0, 0.8, 0.3]) / 4)     # F0 = base, p = 0: k_s = F0 (0+2)/8


def test_specular_roughness_mapping_gives_dim_broad_and_sharp_bright_highlights():
    ks1, p1 = xmaterial.specular_from_principled(1.0, (0.04,) * 3)
    ks01, p01 = xmaterial.specular_from_principled(0.1, (0.04,) * 3)
    assert p1 == pytest.approx(0.0) and ks1[0] == pytest.approx(0.01)
    assert p01 == pytest.approx(19998.0) and ks01[0] == pytest.approx(100.0)
    assert xmaterial.specular_from_principled(0.0, (0.04,) * 3) == (ks01, p01)   # clamped
    # as lobes over the half-angle: the peak is 10^4 brighter, the width (where the lobe
    # falls to half its peak) ~100x narrower; roughness 1 is half-bright at 90 degrees
    theta = np.linspace(0, PI / 2, 200001)
    lobe1 = ks1[0] * np.cos(theta) ** p1
    lobe01 = ks01[0] * np.cos(theta) ** p01
    half = lambda lobe: theta[np.argmax(lobe < lobe[0] / 2)] if (lobe < lobe[0] / 2).any() else PI / 2  # noqa
    assert lobe01[0] / lobe1[0] == pytest.approx(1e4)
    assert half(lobe1) == PI / 2 and half(lobe01) < 0.01
    # energy: the normalized lobes reflect comparable totals (within 2x): sharp, not just brighter
    trapezoid = getattr(np, "trapezoid", None) or np.trapz        # NumPy 1.26 beside bpy 4.2
    e1 = trapezoid(lobe1 * np.sin(theta), theta)
    e01 = trapezoid(lobe01 * np.sin(theta), theta)
    assert 0.5 < e01 / e1 < 2


def test_specular_highlight_rendered_by_core(scene):
    """A plane under a point light, camera above: roughness 0.1 is a small bright spot, 1 a dim wash."""
    def peak_and_area(roughness):
        s = clean(64, 64)
        top_camera(s, height=3, ortho_scale=4)
        obj = plane(s, size=4)
        mesh = obj.data
        obj.modifiers.new("sub", "SUBSURF").levels = 4   # vertices for a smooth highlight in any mode
        obj.modifiers["sub"].subdivision_type = "SIMPLE"
        mesh.materials.append(principled("S", Base_Color=(0, 0, 0, 1), Roughness=roughness))
        add_light(s, "POINT", location=(0.3, 0, 2), energy=500)
        ex = export()
        f = tessera.render(ex.scene, tessera.RenderSettings(64, 64, background=ex.background))
        v = f.color[..., 0]
        return v.max(), (v > v.max() / 2).sum()
    p_sharp, a_sharp = peak_and_area(0.1)
    p_broad, a_broad = peak_and_area(1.0)
    assert p_sharp > 100 * p_broad
    assert a_sharp < 20 and a_broad > 2000


def test_non_principled_materials(scene):
    a = cube(scene, "A")
    diffuse = bpy.data.materials.new("Diffuse")
    if bpy.app.version < (5, 0, 0):
        diffuse.use_nodes = True
    tree = diffuse.node_tree
    tree.nodes.remove(tree.nodes["Principled BSDF"])
    d = tree.nodes.new("ShaderNodeBsdfDiffuse")
    d.inputs["Color"].default_value = (0.1, 0.2, 0.3, 1)
    tree.links.new(d.outputs[0], tree.nodes["Material Output"].inputs["Surface"])
    a.data.materials.append(diffuse)
    b = cube(scene, "B", location=(4, 0, 0))
    glass = bpy.data.materials.new("Glass")
    if bpy.app.version < (5, 0, 0):
        glass.use_nodes = True
    tree = glass.node_tree
    tree.nodes.remove(tree.nodes["Principled BSDF"])
    g = tree.nodes.new("ShaderNodeBsdfGlass")
    tree.links.new(g.outputs[0], tree.nodes["Material Output"].inputs["Surface"])
    glass.diffuse_color = (0.7, 0.6, 0.5, 1)
    b.data.materials.append(glass)
    c = cube(scene, "C", location=(8, 0, 0))
    emit = bpy.data.materials.new("Emit")
    if bpy.app.version < (5, 0, 0):
        emit.use_nodes = True
    tree = emit.node_tree
    e = tree.nodes.new("ShaderNodeEmission")
    e.inputs["Color"].default_value = (1, 0.5, 0.25, 1)
    e.inputs["Strength"].default_value = 4
    tree.links.new(e.outputs[0], tree.nodes["Material Output"].inputs["Surface"])
    c.data.materials.append(emit)
    ex = export()
    mats = {m.name: m for m in ex.scene.materials}
    assert np.allclose(mats["Diffuse"].kd_value, (0.1, 0.2, 0.3)) and np.allclose(mats["Diffuse"].ks, 0)
    assert np.allclose(mats["Glass"].kd_value, (0.7, 0.6, 0.5))
    assert any("Glass" in w and "Viewport Display" in w for w in ex.warnings)
    assert np.allclose(mats["Emit"].emission, (4, 2, 1)) and np.allclose(mats["Emit"].kd_value, 0)


def test_unsupported_link_into_base_color_warns_and_uses_the_value(scene):
    obj = cube(scene)
    mat = principled("Noisy", Base_Color=(0.3, 0.3, 0.3, 1))
    tree = mat.node_tree
    noise = tree.nodes.new("ShaderNodeTexNoise")
    tree.links.new(noise.outputs["Color"], tree.nodes["Principled BSDF"].inputs["Base Color"])
    obj.data.materials.append(mat)
    ex = export()
    assert np.allclose(ex.scene.materials[0].kd_value, 0.3)
    assert any("Noisy" in w and "Base Color" in w for w in ex.warnings)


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


def test_image_texture_from_file_in_srgb_and_non_color(scene, png):
    clear_caches()
    a, b = cube(scene, "A"), cube(scene, "B", location=(4, 0, 0))
    img = bpy.data.images.load(str(png))
    a.data.materials.append(image_material("Srgb", img, interpolation="Closest", extension="EXTEND"))
    img2 = bpy.data.images.load(str(png), check_existing=False)
    img2.colorspace_settings.name = "Non-Color"
    b.data.materials.append(image_material("Raw", img2, interpolation="Cubic", extension="MIRROR"))
    ex = export()
    mats = {m.name: m for m in ex.scene.materials}
    t = mats["Srgb"].texture
    assert (t.width, t.height) == (4, 2)
    # storage is bottom row first: the file's top-left texel is row 1
    assert np.allclose(t.levels[0][1, 0, :3], _srgb(np.array([128, 64, 255]) / 255), atol=1e-6)
    assert np.allclose(t.levels[0][0, 3, :3], _srgb(np.array([10, 20, 30]) / 255), atol=1e-6)
    raw = mats["Raw"].texture
    assert np.allclose(raw.levels[0][1, 0, :3], np.array([128, 64, 255]) / 255, atol=1e-6)
    assert mats["Srgb"].filter == "NEAREST" and mats["Srgb"].wrap == "EXTEND"
    assert mats["Raw"].filter is None and mats["Raw"].wrap == "MIRROR"
    assert any("Cubic" in n for n in ex.notes)
    # every mesh with a textured material gets its UVs
    assert mesh_named(ex, "A").uvs is not None


@pytest.mark.parametrize("interp,expected", [("Closest", "NEAREST"), ("Linear", None), ("Cubic", None),
                                             ("Smart", None)])
@pytest.mark.parametrize("ext", ["REPEAT", "EXTEND", "CLIP", "MIRROR"])
def test_interpolation_and_extension_mapping(scene, png, interp, expected, ext):
    obj = cube(scene)
    obj.data.materials.append(image_material("M", bpy.data.images.load(str(png)), interp, ext))
    m = export().scene.materials[0]
    assert m.filter == expected and m.wrap == ext


def test_generated_and_packed_images_go_through_pixels(scene, png):
    a, b = cube(scene, "A"), cube(scene, "B", location=(4, 0, 0))
    gen = bpy.data.images.new("gen", 2, 2)
    gen.generated_color = (0.5, 0.5, 0.5, 1)
    a.data.materials.append(image_material("Gen", gen))
    packed = bpy.data.images.load(str(png))
    packed.pack()
    b.data.materials.append(image_material("Packed", packed))
    ex = export()
    mats = {m.name: m for m in ex.scene.materials}
    # byte buffer 128/255, sRGB-encoded as stored: decoded to linear
    assert np.allclose(mats["Gen"].texture.levels[0][..., :3], _srgb(128 / 255), atol=1e-6)
    assert np.allclose(mats["Packed"].texture.levels[0][1, 0, :3], _srgb(np.array([128, 64, 255]) / 255),
                       atol=1e-6)


def test_float_image_pixels_are_linear(scene):
    obj = cube(scene)
    img = bpy.data.images.new("f", 2, 2, float_buffer=True)
    img.pixels.foreach_set(np.tile([0.25, 2.0, 0.5, 1.0], 4).astype(np.float32))
    img.pack()   # a float buffer that exists only in Blender
    obj.data.materials.append(image_material("F", img))
    m = export().scene.materials[0]
    assert np.allclose(m.texture.levels[0][0, 0, :3], (0.25, 2.0, 0.5))


def test_missing_image_renders_magenta_with_a_warning(scene, tmp):
    obj = cube(scene)
    img = bpy.data.images.new("gone", 4, 4)
    img.source = "FILE"
    img.filepath = str(tmp / "does_not_exist.png")
    obj.data.materials.append(image_material("Lost", img))
    no_image = cube(scene, "B", location=(4, 0, 0))
    no_image.data.materials.append(image_material("Empty", None))
    ex = export()
    mats = {m.name: m for m in ex.scene.materials}
    assert np.allclose(mats["Lost"].texture.levels[0][0, 0], (1, 0, 1, 1))
    assert any("Lost" in w and "does_not_exist.png" in w and "magenta" in w for w in ex.warnings)
    assert np.allclose(mats["Empty"].texture.levels[0][0, 0], (1, 0, 1, 1))
    f = tessera.render(ex.scene, tessera.RenderSettings(64, 48, lighting="UNLIT"))
    assert np.allclose(f.color[24, 32, :3], (1, 0, 1))


def test_texture_cache_hits_and_invalidates_on_file_change(scene, png):
    clear_caches()
    obj = cube(scene)
    img = bpy.data.images.load(str(png))
    obj.data.materials.append(image_material("M", img))
    t1 = export().scene.materials[0].texture
    ex2 = export()
    assert ex2.scene.materials[0].texture is t1
    assert any("1 from cache" in n for n in ex2.notes)
    a = np.full((2, 4, 3), 200, np.uint8)
    write_png(png, a)
    os.utime(png, ns=(os.stat(png).st_atime_ns, os.stat(png).st_mtime_ns + 10**9))
    t3 = export().scene.materials[0].texture
    assert t3 is not t1
    assert np.allclose(t3.levels[0][0, 0, :3], _srgb(200 / 255), atol=1e-6)


# ---------------------------------------------------------------- xatlas

def _textured_without_uvs(scene, png, name="Blob"):
    bpy.ops.mesh.primitive_uv_sphere_add(segments=16, ring_count=8)
    obj = bpy.context.active_object
    obj.name = name
    while obj.data.uv_layers:
        obj.data.uv_layers.remove(obj.data.uv_layers[0])
    obj.data.materials.append(image_material("Tex", bpy.data.images.load(str(png))))
    return obj


def _forget_unwraps():
    xuv.CACHE.clear()
    for path in Path(xuv.DISK.folder()).glob("*.tuv"):
        path.unlink()


def test_mesh_without_uvs_is_unwrapped_with_xatlas_and_cached(scene, png):
    _forget_unwraps()
    obj = _textured_without_uvs(scene, png)
    ex = export()
    m = mesh_named(ex, "Blob")
    assert m.uvs is not None and m.uvs.shape == (len(m.triangles), 3, 2)
    assert m.uvs.min() >= 0 and m.uvs.max() <= 1
    assert np.ptp(m.uvs) > 0.9                                   # a real atlas, not zeros
    # every triangle has a non-degenerate UV triangle (xatlas charts, no collapsed faces)
    e1, e2 = m.uvs[:, 1] - m.uvs[:, 0], m.uvs[:, 2] - m.uvs[:, 0]
    assert (np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]) > 1e-9).all()
    assert any("Blob" in n and "xatlas" in n and "cached" not in n for n in ex.notes)
    assert len(obj.data.uv_layers) == 0                          # the user's mesh is untouched
    ex2 = export()
    assert any("Blob" in n and "(cached)" in n for n in ex2.notes)
    assert np.array_equal(mesh_named(ex2, "Blob").uvs, m.uvs)
    obj.data.vertices[0].co.z += 0.3                             # an edit: a new key
    obj.data.update()
    ex3 = export()
    assert any("Blob" in n and "xatlas" in n and "cached" not in n for n in ex3.notes)
    assert len(xuv.CACHE) == 2


def test_untextured_mesh_without_uvs_is_not_unwrapped(scene):
    _forget_unwraps()
    obj = cube(scene)
    obj.data.uv_layers.remove(obj.data.uv_layers[0])
    ex = export()
    assert mesh_named(ex, "Cube").uvs is None
    assert len(xuv.CACHE) == 0 and not any("xatlas" in n for n in ex.notes)


def test_unwrap_operator_writes_a_uv_layer(scene):
    bpy.ops.mesh.primitive_cube_add()
    obj = bpy.context.active_object
    obj.data.uv_layers.remove(obj.data.uv_layers[0])
    assert TESSERA_OT_unwrap_xatlas.poll(bpy.context)
    unwrap_mesh_with_xatlas(obj.data)
    layer = obj.data.uv_layers["xatlas"]
    assert obj.data.uv_layers.active == layer and layer.active_render
    uv = np.empty(len(obj.data.loops) * 2, np.float32)
    obj.data.attributes["xatlas"].data.foreach_get("vector", uv)
    assert uv.min() >= 0 and uv.max() <= 1 and np.ptp(uv) > 0.5
    # and through the operator itself (a test-only id, so an installed add-on is left alone)
    test_op = type("TESSERA_OT_unwrap_xatlas_test", (TESSERA_OT_unwrap_xatlas,),
                   {"bl_idname": "tessera.unwrap_xatlas_test"})
    bpy.utils.register_class(test_op)
    try:
        obj.data.uv_layers.remove(obj.data.uv_layers["xatlas"])
        assert bpy.ops.tessera.unwrap_xatlas_test() == {"FINISHED"}
        assert "xatlas" in obj.data.uv_layers
    finally:
        bpy.utils.unregister_class(test_op)
    empty = bpy.data.objects.new("E", None)
    scene.collection.objects.link(empty)
    bpy.context.view_layer.objects.active = empty
    assert not TESSERA_OT_unwrap_xatlas.poll(bpy.context)


# ---------------------------------------------------------------- instances

def test_collection_instances_share_arrays(scene):
    coll = bpy.data.collections.new("Src")
    bpy.context.scene.collection.children.link(coll)
    bpy.context.view_layer.layer_collection.children["Src"].exclude = True
    me = bpy.data.meshes.new("tri")
    me.from_pydata([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [], [(0, 1, 2)])
    src = bpy.data.objects.new("Tri", me)
    coll.objects.link(src)
    for i in range(4):
        e = bpy.data.objects.new(f"Inst{i}", None)
        e.instance_type, e.instance_collection = "COLLECTION", coll
        e.location = (2 * i, 0, 0)
        scene.collection.objects.link(e)
    ex = export()
    assert len(ex.scene.meshes) == 4
    assert sorted(m.name for m in ex.scene.meshes) == [f"Inst{i}/Tri" for i in range(4)]
    first = ex.scene.meshes[0]
    assert all(m.positions is first.positions and m.normals is first.normals for m in ex.scene.meshes)
    assert sorted(m.matrix[0, 3] for m in ex.scene.meshes) == [0, 2, 4, 6]


def test_shared_mesh_with_object_linked_materials(scene):
    a = cube(scene, "A")
    b = bpy.data.objects.new("B", a.data)                       # the same mesh data block
    b.location = (4, 0, 0)
    scene.collection.objects.link(b)
    a.data.materials.append(principled("Data"))
    b.material_slots[0].link = "OBJECT"
    b.material_slots[0].material = principled("Override")
    ex = export()
    ma, mb = mesh_named(ex, "A"), mesh_named(ex, "B")
    assert ma.positions is mb.positions and ma.triangles is mb.triangles
    names = [m.name for m in ex.scene.materials]
    assert names[ma.material_indices[0]] == "Data" and names[mb.material_indices[0]] == "Override"


def test_geometry_node_instances(scene):
    bpy.ops.mesh.primitive_plane_add(size=2)
    pl = bpy.context.active_object
    src = cube(scene, "Src", location=(0, 0, -50))
    ng = bpy.data.node_groups.new("inst", "GeometryNodeTree")
    ng.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    ng.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    gi, go = ng.nodes.new("NodeGroupInput"), ng.nodes.new("NodeGroupOutput")
    iop = ng.nodes.new("GeometryNodeInstanceOnPoints")
    info = ng.nodes.new("GeometryNodeObjectInfo")
    info.inputs["Object"].default_value = src
    ng.links.new(gi.outputs[0], iop.inputs["Points"])
    ng.links.new(info.outputs["Geometry"], iop.inputs["Instance"])
    ng.links.new(iop.outputs[0], go.inputs[0])
    pl.modifiers.new("gn", "NODES").node_group = ng
    ex = export()
    inst = [m for m in ex.scene.meshes if m.name == "Plane"]     # geometry-node instances carry the instancer's name
    assert len(inst) == 4
    assert all(m.positions is inst[0].positions for m in inst)
    corners = sorted((round(m.matrix[0, 3]), round(m.matrix[1, 3])) for m in inst)
    assert corners == [(-1, -1), (-1, 1), (1, -1), (1, 1)]
    assert len(mesh_named(ex, "Src").triangles) == 12
    # the instancer's own (empty) mesh adds nothing
    assert len(ex.scene.meshes) == 5


def test_negative_scale_is_front_facing_and_lit():
    """A mirrored plane must survive backface culling and be lit like the original."""
    def render(scale_x):
        s = clean(32, 32)
        top_camera(s)
        obj = plane(s)
        obj.scale = (scale_x, 1, 1)
        obj.data.materials.append(principled("W", Base_Color=(1, 1, 1, 1), Specular_IOR_Level=0.0))
        add_light(s, "SUN", energy=PI)
        ex = export()
        m = mesh_named(ex, "Plane")
        f = tessera.render(ex.scene, tessera.RenderSettings(32, 32, backface_culling=True, two_sided=False))
        return np.linalg.det(m.matrix[:3, :3]), f.color[16, 16]
    det_plain, c_plain = render(1)
    det_mirror, c_mirror = render(-1)
    assert det_plain > 0 > det_mirror
    assert c_plain[3] == 1 and c_mirror[3] == 1                  # drawn, not culled
    assert np.allclose(c_mirror[:3], 1.0, atol=1e-5)             # lit from the front: E = S/pi = 1
    assert np.allclose(c_mirror, c_plain, atol=1e-6)


# ---------------------------------------------------------------- camera

def _project(ex, points):
    cam = ex.scene.camera
    clip = np.c_[points, np.ones(len(points))] @ (cam.projection @ cam.view).T
    ndc = clip[:, :3] / clip[:, 3:4]
    return np.c_[(ndc[:, 0] + 1) / 2 * ex.width, (ndc[:, 1] + 1) / 2 * ex.height]


CAMERAS = {
    "perspective": dict(),
    "lens_shift": dict(shift_x=0.2, shift_y=-0.15),
    "horizontal_fit": dict(sensor_fit="HORIZONTAL", lens=35),
    "vertical_fit": dict(sensor_fit="VERTICAL", sensor_height=20, lens=40),
    "ortho": dict(type="ORTHO", ortho_scale=7.0),
    "ortho_shift": dict(type="ORTHO", ortho_scale=5.0, shift_x=-0.1, shift_y=0.3),
}


@pytest.mark.parametrize("size,aspect", [((64, 48), (1, 1)), ((50, 90), (1, 1)), ((80, 40), (2, 1)),
                                         ((60, 60), (1, 3))])
@pytest.mark.parametrize("kind", sorted(CAMERAS))
def test_camera_projection_matches_world_to_camera_view(kind, size, aspect):
    s = clean(*size)
    s.render.pixel_aspect_x, s.render.pixel_aspect_y = aspect
    cam = add_camera(s, location=(1, -7, 2), rotation=(1.35, 0.1, 0.3), clip_start=0.05, clip_end=80,
                     **CAMERAS[kind])
    cam.scale = (2, 2, 2)    # the camera's scale does not change what it sees
    ex = export()
    rng = np.random.default_rng(1)
    pts = rng.uniform(-3, 3, (200, 3)) + (0.5, 0, 1)
    expected = np.array([world_to_camera_view(s, cam, Vector(p))[:] for p in pts])
    ours = _project(ex, pts)
    inside = (expected[:, 2] > 0.05)
    assert inside.sum() > 150
    assert np.allclose(ours[inside], expected[inside, :2] * size, atol=1e-3)
    proj = ex.scene.camera.projection
    if CAMERAS[kind].get("type") == "ORTHO":
        assert np.allclose(proj[3], (0, 0, 0, 1))
    else:
        assert np.allclose(proj[3], (0, 0, -1, 0))
    # near and far: clip start/end map to NDC z = -1 and +1 along the view axis
    view_pt = lambda d: np.linalg.inv(ex.scene.camera.view) @ np.array([0, 0, -d, 1])  # noqa: E731
    for d, z in ((0.05, -1), (80, 1)):
        c = proj @ ex.scene.camera.view @ view_pt(d)
        assert c[2] / c[3] == pytest.approx(z, abs=1e-6)


def test_resolution_percentage_and_region():
    s = clean(200, 100)
    add_camera(s)
    s.render.resolution_percentage = 50
    ex = export()
    assert (ex.width, ex.height) == (100, 50) and ex.region is None
    s.render.resolution_percentage = 100
    s.render.use_border = True
    s.render.border_min_x, s.render.border_max_x = 0.25, 0.75
    s.render.border_min_y, s.render.border_max_y = 0.5, 1.0
    ex = export()
    assert ex.region == (50, 50, 150, 100)
    s.render.border_min_x, s.render.border_max_x = 0.333, 0.6667
    s.render.border_min_y, s.render.border_max_y = 0.0, 0.2
    assert export().region == (66, 0, 133, 20)                    # truncated, as Blender does
    s.render.border_max_y = 0.001
    with pytest.raises(ValueError, match="border"):
        export()


def test_film_transparent_and_world_background(scene):
    world = new_world("W")
    scene.world = world
    bg = world.node_tree.nodes["Background"]
    bg.inputs["Color"].default_value = (0.2, 0.4, 0.1, 1)
    bg.inputs["Strength"].default_value = 2.0
    ex = export()
    assert np.allclose(ex.scene.ambient, (0.4, 0.8, 0.2))
    assert np.allclose(ex.background, (0.4, 0.8, 0.2, 1))
    scene.render.film_transparent = True
    ex = export()
    assert ex.background == (0, 0, 0, 0)
    assert np.allclose(ex.scene.ambient, (0.4, 0.8, 0.2))        # the world still lights
    scene.world = None
    ex = export()
    assert np.allclose(ex.scene.ambient, 0)


def test_world_with_linked_color_warns(scene):
    world = new_world("Sky")
    scene.world = world
    tree = world.node_tree
    sky = tree.nodes.new("ShaderNodeTexEnvironment")
    tree.links.new(sky.outputs["Color"], tree.nodes["Background"].inputs["Color"])
    tree.nodes["Background"].inputs["Color"].default_value = (0.1, 0.1, 0.1, 1)
    ex = export()
    assert np.allclose(ex.scene.ambient, 0.1)
    assert any("Sky" in w for w in ex.warnings)


def test_ambient_lights_a_white_surface_with_the_world_radiance():
    s = clean(16, 16)
    top_camera(s)
    obj = plane(s, size=4)
    obj.data.materials.append(principled("W", Base_Color=(0.5, 0.5, 0.5, 1), Specular_IOR_Level=0.0))
    world = new_world("W")
    s.world = world
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.3, 0.3, 0.3, 1)
    ex = export()
    f = tessera.render(ex.scene, tessera.RenderSettings(16, 16, background=ex.background))
    assert np.allclose(f.color[8, 8, :3], 0.5 * 0.3, atol=1e-6)     # albedo x L


# ---------------------------------------------------------------- lights

def test_light_conversion(scene):
    add_light(scene, "POINT", location=(1, 2, 3), energy=1000, color=(1, 0.5, 0.25))
    add_light(scene, "SUN", rotation=(PI / 2, 0, 0), energy=5)
    add_light(scene, "SPOT", location=(0, 0, 4), energy=800, spot_size=0.9, spot_blend=0.3)
    add_light(scene, "AREA", location=(0, 0, 3), energy=500, size=0.5)
    bright = add_light(scene, "POINT", energy=10, exposure=2.0)
    bright.name = "Exposed"
    ex = export()
    by_name = {light.name: light for light in ex.scene.lights}
    point, sun, spot, area = by_name["POINT"], by_name["SUN"], by_name["SPOT"], by_name["AREA"]
    assert isinstance(point, tessera.PointLight)
    assert point.intensity == pytest.approx(1000 / (4 * PI ** 2))
    assert np.allclose(point.position, (1, 2, 3)) and np.allclose(point.color, (1, 0.5, 0.25))
    assert isinstance(sun, tessera.SunLight) and sun.irradiance == pytest.approx(5 / PI)
    assert np.allclose(sun.direction, (0, 1, 0), atol=1e-7)       # -Z rotated 90 degrees about X
    assert isinstance(spot, tessera.SpotLight)
    assert spot.intensity == pytest.approx(800 / (4 * PI ** 2))
    assert spot.cone_angle == pytest.approx(0.9) and spot.blend == pytest.approx(0.3)
    assert np.allclose(spot.direction, (0, 0, -1))
    assert isinstance(area, tessera.SpotLight)
    assert area.intensity == pytest.approx(500 / PI ** 2) and area.cone_angle == pytest.approx(PI)
    assert any("AREA" in w and "approximated" in w for w in ex.warnings)
    assert by_name["Exposed"].intensity == pytest.approx(40 / (4 * PI ** 2))
    assert len([w for w in ex.warnings if "approximated" in w]) == 1


def test_lights_inside_collection_instances_use_the_instance_matrix(scene):
    coll = bpy.data.collections.new("Lamps")
    scene.collection.children.link(coll)
    bpy.context.view_layer.layer_collection.children["Lamps"].exclude = True
    lamp = bpy.data.objects.new("Lamp", bpy.data.lights.new("Lamp", "POINT"))
    lamp.location = (0, 0, 1)
    coll.objects.link(lamp)
    for i in range(3):
        e = bpy.data.objects.new(f"I{i}", None)
        e.instance_type, e.instance_collection = "COLLECTION", coll
        e.location = (5 * i, 0, 0)
        scene.collection.objects.link(e)
    ex = export()
    assert sorted(tuple(np.round(light.position, 6)) for light in ex.scene.lights) == \
        [(0, 0, 1), (5, 0, 1), (10, 0, 1)]


def test_zero_scale_instances_are_skipped(scene):
    cube(scene, "Kept")
    gone = cube(scene, "Gone", location=(4, 0, 0))
    gone.scale = (0, 0, 0)
    ex = export()
    assert [m.name for m in ex.scene.meshes] == ["Kept"]
    assert any("Gone" in n and "zero scale" in n for n in ex.notes)


def test_camera_invisible_objects_are_skipped(scene):
    a = cube(scene, "Seen")
    b = cube(scene, "Unseen", location=(4, 0, 0))
    b.visible_camera = False
    ex = export()
    assert [m.name for m in ex.scene.meshes] == [a.name]


# ---------------------------------------------------------------- sample blends

SAMPLES = REPO / "sample_blends"


@pytest.mark.parametrize("name,check", [
    ("instanced_grid", lambda ex: len(ex.scene.meshes) == 51          # 20 crates, 30 spheres, the floor
        and len([m for m in ex.scene.meshes if m.name == "SphereField"]) == 30
        and sum(np.linalg.det(m.matrix[:3, :3]) < 0 for m in ex.scene.meshes) == 1),
    ("suzanne_two_lights", lambda ex: sum(len(m.triangles) for m in ex.scene.meshes) == 15744
        and len(ex.scene.lights) == 2),
    ("no_uv_textured", lambda ex: mesh_named(ex, "Torus").uvs is not None
        and any("Torus" in n and "xatlas" in n for n in ex.notes)
        and all("Floor" not in n or "xatlas" not in n for n in ex.notes)),
    ("sun_spot", lambda ex: sorted(type(light).__name__ for light in ex.scene.lights)
        == ["SpotLight", "SunLight"]),
    ("horizon_plane", lambda ex: ex.scene.materials[0].texture is not None),
    ("camera_in_room", lambda ex: len(ex.scene.meshes) >= 5),
    ("thin_wires", lambda ex: len(ex.scene.meshes) >= 4),
])
def test_sample_blends_export(name, check):
    path = SAMPLES / f"{name}.blend"
    assert path.exists(), f"{path} missing: sample_blends/build_samples.py writes it"
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    ex = export_scene(bpy.context.evaluated_depsgraph_get())
    assert check(ex), (ex.warnings, ex.notes)
    assert not any("magenta" in w for w in ex.warnings), ex.warnings
    f = tessera.render(ex.scene, tessera.RenderSettings(ex.width // 4, ex.height // 4, background=ex.background))
    assert np.isfinite(f.color).all() and (f.color[..., 3] > 0).any()


# ---------------------------------------------------------------- photometry against Eevee

EEVEE_SIZE = (32, 24)


def _photometric_scene(kind):
    """A white Lambert plane (base colour 1, specular 0, roughness 1) under one light, black world."""
    s = clean(*EEVEE_SIZE)
    s.render.engine = "BLENDER_EEVEE_NEXT" if (4, 2, 0) <= bpy.app.version < (5, 0, 0) else "BLENDER_EEVEE"
    s.eevee.taa_render_samples = 4
    s.view_settings.view_transform = "Standard"
    world = new_world("Black")
    world.color = (0, 0, 0)
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0, 0, 0, 1)
    world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0
    s.world = world
    top_camera(s, height=5, ortho_scale=3)
    obj = plane(s, size=4)
    obj.data.materials.append(principled("White", Base_Color=(1, 1, 1, 1), Roughness=1.0,
                                         Specular_IOR_Level=0.0))
    if kind == "POINT":
        light = add_light(s, "POINT", location=(0, 0, 2), energy=1000, shadow_soft_size=0.0, use_shadow=False)
        # the centre pixel (row 12, column 16) is half a pixel off the light's axis in x and y
        px = 3.0 / EEVEE_SIZE[0]
        d2 = 2.0 ** 2 + 2 * (px / 2) ** 2
        expected = 1000 / (4 * PI ** 2) * (2.0 / math.sqrt(d2)) / d2
    else:
        light = add_light(s, "SUN", rotation=(0.4, 0, 0), energy=3, angle=0.0, use_shadow=False)
        expected = 3 / PI * math.cos(0.4)
    if hasattr(light.data, "use_soft_falloff"):
        light.data.use_soft_falloff = False
    return s, expected


@pytest.fixture(scope="module")
def eevee_results():
    """Eevee and Tessera centre values for a point and a sun (rendered once per session: ~5 s each)."""
    out = {}
    with tempfile.TemporaryDirectory() as d:
        for kind in ("POINT", "SUN"):
            s, expected = _photometric_scene(kind)
            ex = export()
            f = tessera.render(ex.scene, tessera.RenderSettings(*EEVEE_SIZE, lighting="BLINN_PHONG",
                                                                shading="PHONG", background=ex.background))
            s.render.image_settings.file_format = "OPEN_EXR"
            s.render.filepath = os.path.join(d, f"{kind}.exr")
            assert bpy.ops.render.render(write_still=True) == {"FINISHED"}
            inp = oiio.ImageInput.open(s.render.filepath)
            eevee = inp.read_image(format="float")
            inp.close()
            out[kind] = dict(eevee=eevee, tessera=f.color, expected=expected, ks=ex.scene.materials[0].ks)
    return out


@pytest.mark.slow      # its fixture renders with Eevee
@pytest.mark.parametrize("kind", ["POINT", "SUN"])
def test_white_diffuse_plane_matches_eevee(eevee_results, kind):
    r = eevee_results[kind]
    h, w = EEVEE_SIZE[1] // 2, EEVEE_SIZE[0] // 2
    eevee, ours = float(r["eevee"][h, w, 0]), float(r["tessera"][h, w, 0])
    print(f"{kind}: Eevee {eevee:.4f}, Tessera {ours:.4f}, formula {r['expected']:.4f}, "
          f"ratio {ours / eevee:.4f}")
    assert np.allclose(r["ks"], 0)                               # specular IOR level 0: no k_s
    assert ours == pytest.approx(r["expected"], rel=1e-4)
    assert ours == pytest.approx(eevee, rel=0.05)
    # and over the whole frame: the point light's falloff too
    ratio = r["tessera"][..., 0] / np.maximum(r["eevee"][..., 0], 1e-6)
    assert np.median(np.abs(ratio - 1)) < 0.05


def test_instance_ids_are_unique_for_seventy_thousand_instances(tessera_addon):
    import copy  # noqa: PLC0415
    import importlib  # noqa: PLC0415
    import tessera  # noqa: PLC0415
    result = importlib.import_module(tessera_addon + ".addon.result")
    base = tessera.Mesh(np.zeros((3, 3), np.float32), np.array([[0, 1, 2]], np.int32), name="tri")
    meshes = []
    for i in range(70_000):
        m = copy.copy(base)
        m.key = ("Scatter" if i % 2 else "", f"Object.{i % 300:03d}", (i, 0, 0))
        meshes.append(m)
    camera = tessera.Camera(np.eye(4), tessera.perspective(1.0, 1.0, 0.1, 10.0))
    scene = tessera.Scene(meshes, [tessera.Material("m")], [], camera)
    ids = result.instance_ids(scene)
    assert ids[-1] == 0 and len(np.unique(ids[:-1])) == 70_000 and ids[:-1].min() == 1
    assert ids[:-1].max() == 70_000 and float(ids[:-1].max()) == 70_000.0   # exact in float32
    shuffled = copy.copy(scene)
    shuffled.meshes = meshes[::-1]                       # the same instances in another order
    assert np.array_equal(result.instance_ids(shuffled)[:-1][::-1], ids[:-1])
