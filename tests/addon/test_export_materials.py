"""Scene export, materials: Principled and the other shaders mapped to tessera.Material, image
textures (colour spaces, interpolation, packed and float images, the cache), xatlas unwraps."""
from pathlib import Path
import os

import bpy
import numpy as np
import pytest

import tessera

from export_scenes import (
    PI, TESSERA_OT_unwrap_xatlas, _srgb, add_light, clean, clear_caches, cube, export, image_material,
    mesh_named, plane, principled, top_camera, unwrap_mesh_with_xatlas, write_png, xmaterial, xuv
)
from export_scenes import png, scene, tmp  # noqa: F401 - fixtures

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
