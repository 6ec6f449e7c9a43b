"""Scene export, geometry: Blender's depsgraph -> tessera.Scene's meshes (triangles, normals, UVs,
modifiers, curves, NaN vertices), the sample files, instance ids."""
import math

import bpy
import numpy as np
import pytest

import tessera

from export_scenes import (
    PI, REPO, blender_loops, cube, evaluated, export, export_scene, image_material, mesh_named,
    mesh_object, xexport, xmesh
)
from export_scenes import png, scene, tmp  # noqa: F401 - fixtures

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
