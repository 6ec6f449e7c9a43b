"""Cryptomatte: Tessera's multilayer EXR keyed by Blender's own Cryptomatte node.

A script switches on view_layer.use_pass_cryptomatte_object / _material, renders with Tessera to a
multilayer EXR, and a second scene's compositor loads it in an Image-mode Cryptomatte node that picks
one object (or material) by name: the matte is 1 inside it, 0 on the other object and the background,
and on its edges the share of the pixel's MSAA samples it covers."""
import json

import bpy
import numpy as np
import OpenImageIO as oiio
import pytest

from child_runs import multilayer_exr
from tessera import cryptomatte as cm

W, H = 96, 72
BLENDER_5 = bpy.app.version >= (5, 0, 0)


def exr_channels(path) -> dict:
    """Every channel of a (multi-part, as Blender 5 writes, or single-part) EXR by name, and its header."""
    out, first = {}, oiio.ImageBuf(str(path))
    header = {}
    for part in range(max(1, first.nsubimages)):
        buf = oiio.ImageBuf(str(path), part, 0)
        pixels = buf.get_pixels(oiio.FLOAT)
        for i, name in enumerate(buf.spec().channelnames):
            out[name] = pixels[..., i]
        header.update({a.name: a.value for a in buf.spec().extra_attribs})
    return out, header


def two_cubes(scene, depth=6):
    """Cubes "Left" (material "Red") and "Right" ("Blue"), overlapping in the view, on the background."""
    layer = scene.view_layers[0]
    layer.use_pass_cryptomatte_object = layer.use_pass_cryptomatte_material = True
    layer.pass_cryptomatte_depth = depth
    for name, material, x, y in (("Left", "Red", -0.7, 0.0), ("Right", "Blue", 0.7, 1.0)):
        bpy.ops.mesh.primitive_cube_add(size=1.4, location=(x, y, 1))
        obj = bpy.context.object
        obj.name = name
        obj.data.materials.append(bpy.data.materials.new(material))
    scene.tessera.aa = "MSAA"
    scene.tessera.aa_samples = 8


def coverage_of(channels, type_name, name):
    """The matte of ``name`` summed from the EXR's own ranks (rows bottom first, as OIIO gives them top first)."""
    want = cm.name_id(name)
    total = np.zeros((H, W), np.float32)
    for i in range(8):
        ids = [v for n, v in channels.items() if n.endswith(f"{type_name}{i:02d}.r")]
        if not ids:
            break
        cov = lambda c: next(v for n, v in channels.items() if n.endswith(f"{type_name}{i:02d}.{c}"))  # noqa: E731
        total += np.where(ids[0] == want, cov("g"), 0) + np.where(cov("b") == want, cov("a"), 0)
    return total


def keyed_matte(exr_path, layer_name, matte_id, out_path):
    """Blender's Cryptomatte node in Image mode on ``exr_path``, picking ``matte_id``: its Matte output,
    composited by a scene of its own and written as a float EXR (top row first as read)."""
    keyer = bpy.data.scenes.new("keyer")
    keyer.render.resolution_x, keyer.render.resolution_y = W, H
    keyer.render.resolution_percentage = 100
    keyer.render.use_compositing = True
    keyer.view_settings.view_transform = "Standard"
    image = bpy.data.images.load(str(exr_path), check_existing=False)
    if BLENDER_5:   # the compositor is a node group: 5.3 holds it in an effect, 5.0-5.2 in the scene
        tree = bpy.data.node_groups.new("keyer", "CompositorNodeTree")
        tree.interface.new_socket("Image", in_out="OUTPUT", socket_type="NodeSocketColor")
        if hasattr(keyer, "compositor_effects"):
            keyer.compositor_effects.new(name="keyer").node_group = tree
        else:
            keyer.compositing_node_group = tree
        output = tree.nodes.new("NodeGroupOutput")
    else:           # 4.x: the scene's own node tree, into a Composite node
        keyer.use_nodes = True
        tree = keyer.node_tree
        tree.nodes.clear()
        output = tree.nodes.new("CompositorNodeComposite")
    node = tree.nodes.new("CompositorNodeCryptomatteV2")
    node.source = "IMAGE"
    node.image = image
    node.layer_name = layer_name
    node.matte_id = matte_id
    tree.links.new(node.outputs["Matte"], output.inputs[0])
    settings = keyer.render.image_settings
    if hasattr(settings, "media_type"):
        settings.media_type = "IMAGE"
    settings.file_format = "OPEN_EXR"
    settings.color_depth = "32"
    keyer.render.filepath = str(out_path)
    with bpy.context.temp_override(scene=keyer):
        bpy.ops.render.render(write_still=True, scene=keyer.name)
    matte = oiio.ImageBuf(str(out_path)).get_pixels(oiio.FLOAT)
    return matte[..., 0]


@pytest.fixture
def rendered(clean_scene, tmp_path):
    scene = clean_scene
    two_cubes(scene)
    multilayer_exr(scene, tmp_path / "crypto.exr")
    assert bpy.ops.render.render(write_still=True) == {"FINISHED"}
    return scene, tmp_path / "crypto.exr"


def test_the_exr_has_cycles_passes_and_metadata(rendered):
    scene, path = rendered
    channels, header = exr_channels(path)
    layer = scene.view_layers[0].name
    for type_name in ("CryptoObject", "CryptoMaterial"):
        for i in range(3):
            for c in "rgba":     # Cycles' lower-case channels
                assert f"{layer}.{type_name}{i:02d}.{c}" in channels
        assert f"{layer}.{type_name}03.r" not in channels
        meta = cm.metadata(f"{layer}.{type_name}", ["Left", "Right"] if type_name == "CryptoObject" else ["Blue", "Red"])
        for key, value in meta.items():
            assert header.get(key) == value, (key, sorted(header))
    left, right = coverage_of(channels, "CryptoObject", "Left"), coverage_of(channels, "CryptoObject", "Right")
    assert (left == 1).sum() > 200 and (right == 1).sum() > 200
    edge = (left > 0) & (left < 1)
    assert edge.sum() > 20
    assert np.all(np.isin(left[edge] * 8, np.arange(1, 8)))          # k of the pixel's 8 samples
    assert np.array_equal(coverage_of(channels, "CryptoMaterial", "Red"), left)
    assert np.all(left + right <= 1)


@pytest.mark.parametrize("type_name, name, other", [("CryptoObject", "Left", "Right"),
                                                    ("CryptoMaterial", "Blue", "Red")])
def test_blender_s_cryptomatte_node_keys_an_object_from_the_exr(rendered, tmp_path, type_name, name, other):
    scene, path = rendered
    channels, _ = exr_channels(path)
    matte = keyed_matte(path, f"{scene.view_layers[0].name}.{type_name}", name, tmp_path / "matte.exr")
    expected = coverage_of(channels, type_name, name)
    assert matte.shape == expected.shape
    inside, outside = expected == 1, coverage_of(channels, type_name, other) == 1
    assert inside.sum() > 200 and outside.sum() > 200
    assert np.all(matte[inside] == 1) and np.all(matte[outside] == 0)
    background = coverage_of(channels, type_name, name) + coverage_of(channels, type_name, other) == 0
    assert background.sum() > 1000 and np.all(matte[background] == 0)
    edge = (expected > 0) & (expected < 1)
    assert edge.sum() > 20
    assert np.allclose(matte[edge], expected[edge], rtol=0, atol=1e-6)


def test_instances_share_their_object_s_matte_as_in_cycles(clean_scene, tmp_path):
    """Cycles hashes an instance's object name: two collection instances of "Tree" are one matte;
    the instancers ("Left Tree", "Right Tree") are no names of their own."""
    scene = clean_scene
    scene.view_layers[0].use_pass_cryptomatte_object = True
    asset = bpy.data.collections.new("Asset")
    bpy.ops.mesh.primitive_cube_add(size=1.2, location=(0, 0, 0))
    tree = bpy.context.object
    tree.name = "Tree"
    for c in list(tree.users_collection):
        c.objects.unlink(tree)
    asset.objects.link(tree)
    for name, x in (("Left Tree", -1.3), ("Right Tree", 1.3)):
        empty = bpy.data.objects.new(name, None)
        empty.instance_type, empty.instance_collection = "COLLECTION", asset
        empty.location = (x, 0, 1)
        scene.collection.objects.link(empty)
    scene.tessera.aa = "MSAA"
    multilayer_exr(scene, tmp_path / "instances.exr")
    assert bpy.ops.render.render(write_still=True) == {"FINISHED"}
    channels, header = exr_channels(tmp_path / "instances.exr")
    matte = coverage_of(channels, "CryptoObject", "Tree")
    left, right = matte[:, : W // 2], matte[:, W // 2:]
    assert (left == 1).sum() > 100 and (right == 1).sum() > 100
    manifest = next(v for k, v in header.items() if k.startswith("cryptomatte/") and k.endswith("/manifest"))
    assert manifest == '{"Tree":"%s"}' % cm.manifest(["Tree"])["Tree"]


def test_crypto_asset_keys_the_top_level_parent_as_in_cycles(clean_scene, tmp_path):
    """Cycles' asset is the object's top-level parent (itself without one): "Arm", child of "Robot", and
    "Hand", child of Arm, are Robot's matte, the sum of the three objects' mattes; "Crate" is its own."""
    scene = clean_scene
    layer = scene.view_layers[0]
    layer.use_pass_cryptomatte_asset = layer.use_pass_cryptomatte_object = True
    made = {}
    for name, location in (("Robot", (-1.7, 0, 0.6)), ("Arm", (-0.5, 0, 0.6)), ("Hand", (-0.5, 0, 1.7)),
                           ("Crate", (1.6, 0, 0.6))):
        bpy.ops.mesh.primitive_cube_add(size=0.9, location=location)
        made[name] = bpy.context.object
        made[name].name = name
    for child, parent in (("Arm", "Robot"), ("Hand", "Arm")):
        world = made[child].matrix_world.copy()
        made[child].parent = made[parent]
        made[child].matrix_world = world                          # stays where it was
    scene.tessera.aa = "MSAA"
    multilayer_exr(scene, tmp_path / "assets.exr")
    assert bpy.ops.render.render(write_still=True) == {"FINISHED"}
    channels, header = exr_channels(tmp_path / "assets.exr")
    assert all(f"{layer.name}.CryptoAsset00.{c}" in channels for c in "rgba")
    objects = {name: coverage_of(channels, "CryptoObject", name) for name in made}
    assert all((matte == 1).sum() > 30 for matte in objects.values())
    robot = coverage_of(channels, "CryptoAsset", "Robot")
    assert np.array_equal(robot, objects["Robot"] + objects["Arm"] + objects["Hand"])
    assert np.array_equal(coverage_of(channels, "CryptoAsset", "Crate"), objects["Crate"])
    for name in ("Arm", "Hand"):
        assert coverage_of(channels, "CryptoAsset", name).max() == 0
    manifest = next(v for k, v in header.items() if k.startswith("cryptomatte/") and k.endswith("/manifest")
                    and header[k.replace("manifest", "name")].endswith("CryptoAsset"))
    assert manifest == json.dumps(cm.manifest(["Crate", "Robot"]), separators=(",", ":"))
