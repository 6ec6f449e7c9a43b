"""What Tessera cannot draw as Blender would is said, once, where the user looks: an
unsupported shader (a Mix Shader, Glass, Refraction, Transparent, Glossy /
Anisotropic, a node group) is one WARNING report per material naming the
material and the node, and a volume-only material (a Volume shader, nothing in Surface) is left out with one
warning naming the objects, never drawn as an opaque black box."""
import bpy
import numpy as np
import pytest

from child_runs import multilayer_exr, exr_channels
from export_scenes import add_camera, clean, cube, export, mesh_named, plane, principled


def bare_material(name):
    """A material whose node tree holds only its Material Output."""
    mat = bpy.data.materials.new(name)
    if bpy.app.version < (5, 0, 0):
        mat.use_nodes = True
    mat.node_tree.nodes.remove(mat.node_tree.nodes["Principled BSDF"])
    return mat, mat.node_tree


def volume_material(name="Fog"):
    mat, tree = bare_material(name)
    volume = tree.nodes.new("ShaderNodeVolumePrincipled")
    tree.links.new(volume.outputs[0], tree.nodes["Material Output"].inputs["Volume"])
    return mat


def shader_material(name, kind):
    mat, tree = bare_material(name)
    if kind == "ShaderNodeGroup":
        node = tree.nodes.new(kind)
        node.node_tree = bpy.data.node_groups.new("Wrapped", "ShaderNodeTree")
        node.node_tree.interface.new_socket("Shader", in_out="OUTPUT", socket_type="NodeSocketShader")
    else:
        node = tree.nodes.new(kind)
    node.name = f"{name} node"
    tree.links.new(node.outputs[0], tree.nodes["Material Output"].inputs["Surface"])
    mat.diffuse_color = (0.2, 0.4, 0.6, 1)
    return mat


@pytest.fixture
def scene():
    s = clean(64, 48)
    add_camera(s)
    return s


def test_a_volume_only_object_is_left_out_with_one_warning_naming_it(scene):
    fog = cube(scene, "FogBox", size=3.0)
    fog.data.materials.append(volume_material())
    smoke = cube(scene, "Smoke", location=(4, 0, 0))
    smoke.data.materials.append(volume_material("Smoke"))
    solid = cube(scene, "Solid", location=(-4, 0, 0))
    solid.data.materials.append(principled("Red", Base_Color=(0.8, 0.1, 0.1, 1)))
    ex = export()
    assert [m.name for m in ex.scene.meshes] == ["Solid"]
    said = [w for w in ex.warnings if "volume-only" in w]
    assert len(said) == 1 and "'FogBox'" in said[0] and "'Smoke'" in said[0] and "2 objects" in said[0], ex.warnings


def test_the_faces_of_a_volume_only_slot_are_left_out_the_others_drawn(scene):
    obj = cube(scene, "Mixed")
    obj.data.materials.append(principled("Red", Base_Color=(0.8, 0.1, 0.1, 1)))
    obj.data.materials.append(volume_material())
    polygons = obj.data.polygons
    for i, p in enumerate(polygons):
        p.material_index = 1 if i < 2 else 0
    ex = export()
    mesh = mesh_named(ex, "Mixed")
    assert len(mesh.triangles) == 2 * (len(polygons) - 2)          # two quads of twelve triangles gone
    assert {ex.scene.materials[i].name for i in np.unique(mesh.material_indices)} == {"Red"}
    assert any("volume-only" in w and "'Mixed'" in w for w in ex.warnings)


def test_a_fog_box_around_the_camera_view_does_not_black_out_the_frame(scene, tmp_path):
    """A real file's fog cube filled the frame black; left out, the plane behind it shows."""
    scene.render.engine = "TESSERA"
    scene.view_settings.view_transform = "Standard"
    back = plane(scene, "Back", size=20.0, location=(0, 4, 0))
    back.rotation_euler = (np.pi / 2, 0, 0)
    back.data.materials.append(principled("Lit", Base_Color=(0.8, 0.8, 0.8, 1), Emission_Color=(1, 1, 1, 1),
                                          Emission_Strength=1.0))
    fog = cube(scene, "FogBox", size=6.0)
    fog.data.materials.append(volume_material())
    multilayer_exr(scene, tmp_path / "fog.exr")
    assert bpy.ops.render.render(write_still=True) == {"FINISHED"}
    red = exr_channels(tmp_path / "fog.exr")["ViewLayer.Combined.R"]
    assert red.min() > 0.5, red.min()           # the emissive plane everywhere, no black box


KINDS = ["ShaderNodeMixShader", "ShaderNodeBsdfGlass", "ShaderNodeBsdfRefraction", "ShaderNodeBsdfTransparent",
         "ShaderNodeBsdfAnisotropic", "ShaderNodeGroup"]


def test_each_unsupported_shader_is_one_warning_naming_material_and_node(scene):
    for i, kind in enumerate(KINDS):
        obj = cube(scene, f"C{i}", location=(3 * i, 0, 0))
        obj.data.materials.append(shader_material(f"M{i}", kind))
    more = cube(scene, "Again", location=(0, 3, 0))
    more.data.materials.append(bpy.data.materials["M1"])       # a second user of one material: still one warning
    ex = export()
    for i, kind in enumerate(KINDS):
        said = [w for w in ex.warnings if f"material 'M{i}'" in w]
        assert len(said) == 1, (kind, ex.warnings)
        assert f"'M{i} node'" in said[0] and "Viewport Display colour" in said[0]
        material = next(m for m in ex.scene.materials if m.name == f"M{i}")
        assert np.allclose(material.kd_value, (0.2, 0.4, 0.6))


def test_the_fallback_warning_reaches_blenders_reports_on_f12(scene, tmp_path, capfd):
    scene.render.engine = "TESSERA"
    obj = cube(scene, "Water")
    obj.data.materials.append(shader_material("Water", "ShaderNodeMixShader"))
    fog = cube(scene, "Fog", location=(3, 0, 0))
    fog.data.materials.append(volume_material())
    scene.render.filepath = str(tmp_path / "out.png")
    capfd.readouterr()
    assert bpy.ops.render.render(write_still=True) == {"FINISHED"}
    out = capfd.readouterr()
    lines = [line for line in (out.out + out.err).splitlines() if "WARNING" in line.upper()]
    assert sum("material 'Water'" in line and "Mix Shader" in line for line in lines) == 1, lines
    assert sum("volume-only" in line and "'Fog'" in line for line in lines) == 1, lines
