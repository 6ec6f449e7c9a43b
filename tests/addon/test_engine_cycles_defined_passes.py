"""Mist, Position, Emission, Diffuse Color and Crypto Asset against Cycles' own passes, the
Cryptomatte channel names against a Cycles EXR, and the one warning naming the passes Tessera
does not make.

Cycles renders with 1 sample and a 0.01-pixel filter, so each of its pixels is one ray through
(nearly) the pixel centre, as in test_engine_cycles_passes; Tessera renders without
anti-aliasing, one sample at the centre. On an opaque scene whose materials have no specular
layer (Specular IOR Level 0) the two agree on every pixel whose 3 x 3 neighbourhood shows one
surface; silhouette pixels are left out (a ray 0.005 px off the centre may hit the other surface).
"""
import bpy
import numpy as np
import pytest
from child_runs import exr_channels, multilayer_exr
from test_engine_cycles_passes import one_surface

from tessera import cryptomatte as cm

BLENDER_5 = bpy.app.version >= (5, 0, 0)
OBJECT_INDEX = "Object Index" if BLENDER_5 else "IndexOB"
EMISSION, DIFFUSE_COLOR = ("Emission", "Diffuse Color") if BLENDER_5 else ("Emit", "DiffCol")
W, H = 160, 120


def principled(name, base, metallic=0.0, emission=(0, 0, 0), strength=0.0):
    material = bpy.data.materials.new(name)
    if material.node_tree is None:
        material.use_nodes = True
    node = material.node_tree.nodes["Principled BSDF"]
    node.inputs["Base Color"].default_value = (*base, 1)
    node.inputs["Metallic"].default_value = metallic
    node.inputs["Specular IOR Level"].default_value = 0.0          # no specular layer over the diffuse
    node.inputs["Emission Color"].default_value = (*emission, 1)
    node.inputs["Emission Strength"].default_value = strength
    return material


def build(scene):
    """A floor, a cube parented to an empty (its asset) and a lone emissive cube, under a camera
    looking down at them; the world's mist ramps over the objects."""
    layer = scene.view_layers[0]
    for flag in ("use_pass_mist", "use_pass_position", "use_pass_emit", "use_pass_diffuse_color",
                 "use_pass_object_index", "use_pass_normal", "use_pass_cryptomatte_object",
                 "use_pass_cryptomatte_material", "use_pass_cryptomatte_asset"):
        setattr(layer, flag, True)
    layer.pass_cryptomatte_depth = 2
    bpy.ops.mesh.primitive_plane_add(size=8, location=(0, 0, 0))
    bpy.context.object.data.materials.append(principled("Floor", (0.5, 0.45, 0.4), metallic=0.3))
    rig = bpy.data.objects.new("Rig", None)
    scene.collection.objects.link(rig)
    bpy.ops.mesh.primitive_cube_add(size=1.2, location=(-1.1, 0.3, 0.6))
    bpy.context.object.name = "Body"
    bpy.context.object.parent = rig
    bpy.context.object.data.materials.append(principled("Paint", (0.1, 0.3, 0.8), metallic=0.6))
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=(1.2, -0.2, 0.5))
    bpy.context.object.name = "Lamp"
    bpy.context.object.data.materials.append(principled("Glow", (0.7, 0.7, 0.2), emission=(1.0, 0.5, 0.25),
                                                        strength=3.0))
    light = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    scene.collection.objects.link(light)
    for i, obj in enumerate(o for o in scene.objects if o.type == "MESH"):
        obj.pass_index = i + 1
    world = bpy.data.worlds.new("World")
    scene.world = world
    world.mist_settings.start, world.mist_settings.depth, world.mist_settings.falloff = 4.5, 4.0, "LINEAR"
    scene.camera.location, scene.camera.rotation_euler = (0.5, -5.0, 3.5), (0.95, 0.0, 0.08)
    scene.render.resolution_x, scene.render.resolution_y = W, H
    scene.cycles.samples = 1
    scene.cycles.filter_width = 0.01
    scene.cycles.use_denoising = False
    scene.cycles.device = "CPU"
    scene.tessera.aa = "NONE"


def rendered_both(clean_scene, tmp_path, build_scene=True):
    out = {}
    if build_scene:
        build(clean_scene)
    for engine in ("CYCLES", "TESSERA"):
        clean_scene.render.engine = engine
        multilayer_exr(clean_scene, tmp_path / f"{engine}.exr")
        assert bpy.ops.render.render(write_still=True) == {"FINISHED"}
        out[engine] = exr_channels(tmp_path / f"{engine}.exr")
    return out["CYCLES"], out["TESSERA"]


def stacked(channels, name, axes):
    return np.stack([channels[f"ViewLayer.{name}.{a}"] for a in axes], -1)


@pytest.fixture
def both(clean_scene, tmp_path):
    return rendered_both(clean_scene, tmp_path)


def test_mist_and_position_equal_cycles(both):
    cycles, tessera = both
    index = tessera[f"ViewLayer.{OBJECT_INDEX}.X"]
    inside = one_surface(index, stacked(tessera, "Normal", "XYZ"))
    hit, background = inside & (index > 0), inside & (index == 0)
    assert hit.sum() > 5000 and background.sum() > 100
    assert set(np.unique(index)) == set(np.unique(cycles[f"ViewLayer.{OBJECT_INDEX}.X"]))
    mist_c, mist_t = cycles["ViewLayer.Mist.Z"], tessera["ViewLayer.Mist.Z"]
    assert np.ptp(mist_c[hit]) > 0.5                                # the ramp crosses the scene
    assert np.abs(mist_t[hit] - mist_c[hit]).max() < 1e-5
    assert (mist_t[background] == 1).all() and (mist_c[background] == 1).all()
    position_c, position_t = stacked(cycles, "Position", "XYZ"), stacked(tessera, "Position", "XYZ")
    error = np.linalg.norm(position_t[hit] - position_c[hit], axis=-1)
    assert np.median(error) < 5e-6 and error.max() < 5e-5
    assert (position_t[background] == 0).all() and (position_c[background] == 0).all()


def test_emission_and_diffuse_color_equal_cycles(both):
    cycles, tessera = both
    index = tessera[f"ViewLayer.{OBJECT_INDEX}.X"]
    inside = one_surface(index, stacked(tessera, "Normal", "XYZ"))
    for name in (EMISSION, DIFFUSE_COLOR):
        ours, theirs = stacked(tessera, name, "RGB"), stacked(cycles, name, "RGB")
        assert len(np.unique(theirs[inside].round(5), axis=0)) >= (2 if name == EMISSION else 4)
        np.testing.assert_allclose(ours[inside], theirs[inside], rtol=1e-5, atol=1e-6)
    floor = inside & (index == index[-2, W // 2])
    assert np.allclose(stacked(tessera, DIFFUSE_COLOR, "RGB")[floor], np.array([0.5, 0.45, 0.4]) * 0.7, rtol=1e-5)


def test_cryptomatte_channels_and_asset_ids_are_cycles(both):
    """Tessera's Crypto channels carry Cycles' exact names (lower-case r, g, b, a), and its ids at each
    one-surface pixel are Cycles': the object, the material and the asset (the top-level parent)."""
    cycles, tessera = both
    crypto_c = sorted(n for n in cycles if ".Crypto" in n)
    crypto_t = sorted(n for n in tessera if ".Crypto" in n)
    assert crypto_t == crypto_c and "ViewLayer.CryptoAsset00.r" in crypto_c
    index = tessera[f"ViewLayer.{OBJECT_INDEX}.X"]
    inside = one_surface(index, stacked(tessera, "Normal", "XYZ")) & (index > 0)
    for kind in ("CryptoObject", "CryptoMaterial", "CryptoAsset"):
        ids_c, ids_t = cycles[f"ViewLayer.{kind}00.r"], tessera[f"ViewLayer.{kind}00.r"]
        assert np.array_equal(ids_t[inside].view(np.uint32), ids_c[inside].view(np.uint32)), kind
    asset = tessera["ViewLayer.CryptoAsset00.r"]
    assert (asset[inside] == cm.name_id("Rig")).sum() > 300          # Body's asset is its parent
    assert not (asset == cm.name_id("Body")).any()


def test_orthographic_mist_equals_cycles(clean_scene, tmp_path):
    """An orthographic camera's mist distance is the axial depth from the camera (Cycles'
    camera_distance), not from its clip start, where its rays begin."""
    build(clean_scene)
    camera = clean_scene.camera.data
    camera.type, camera.ortho_scale, camera.clip_start = "ORTHO", 7.0, 0.7
    clean_scene.world.mist_settings.falloff = "QUADRATIC"
    cycles, tessera = rendered_both(clean_scene, tmp_path, build_scene=False)
    index = tessera[f"ViewLayer.{OBJECT_INDEX}.X"]
    hit = one_surface(index, stacked(tessera, "Normal", "XYZ")) & (index > 0)
    mist_c, mist_t = cycles["ViewLayer.Mist.Z"], tessera["ViewLayer.Mist.Z"]
    assert hit.sum() > 5000 and np.ptp(mist_c[hit]) > 0.5
    assert np.abs(mist_t[hit] - mist_c[hit]).max() < 1e-5


def test_crypto_asset_of_collection_instances_is_cycles(clean_scene, tmp_path):
    """Three instances of a collection holding "Leg", child of the empty "Chair" (one instancer
    itself parented): Cycles' asset is the instanced object's top-level parent, Chair, whatever
    parents the instancer; its object is Leg. Tessera's ids equal Cycles' on every one-surface pixel."""
    scene = clean_scene
    layer = scene.view_layers[0]
    for flag in ("use_pass_cryptomatte_asset", "use_pass_cryptomatte_object", "use_pass_object_index",
                 "use_pass_normal"):
        setattr(layer, flag, True)
    props = bpy.data.collections.new("Props")
    leg = bpy.data.objects.new("Leg", bpy.data.meshes.new("Leg"))
    chair = bpy.data.objects.new("Chair", None)
    bpy.ops.mesh.primitive_cube_add(size=0.8, location=(0, 0, 0.4))
    leg.data = bpy.context.object.data
    bpy.data.objects.remove(bpy.context.object)
    leg.location, leg.parent, leg.pass_index = (0, 0, 0.4), chair, 1
    props.objects.link(leg)
    props.objects.link(chair)
    top = bpy.data.objects.new("Top", None)
    scene.collection.objects.link(top)
    for i, x in enumerate((-1.5, 0.0, 1.5)):
        instancer = bpy.data.objects.new(f"Instancer{i}", None)
        instancer.instance_type, instancer.instance_collection = "COLLECTION", props
        instancer.location, instancer.parent = (x, 0, 0), top if i == 2 else None
        scene.collection.objects.link(instancer)
    scene.camera.location, scene.camera.rotation_euler = (0, -6, 2), (1.25, 0, 0)
    scene.render.resolution_x, scene.render.resolution_y = W, H
    scene.cycles.samples, scene.cycles.filter_width, scene.cycles.device = 1, 0.01, "CPU"
    scene.tessera.aa = "NONE"
    cycles, tessera = rendered_both(scene, tmp_path, build_scene=False)
    index = tessera[f"ViewLayer.{OBJECT_INDEX}.X"]
    inside = one_surface(index, stacked(tessera, "Normal", "XYZ"))
    assert inside.sum() > 5000 and (index[inside] > 0).sum() > 1000
    for kind, name in (("CryptoAsset", "Chair"), ("CryptoObject", "Leg")):
        ids_c, ids_t = (channels[f"ViewLayer.{kind}00.r"][inside].view(np.uint32) for channels in (cycles, tessera))
        assert np.array_equal(ids_t, ids_c), kind
        named = ids_t == np.float32(cm.name_id(name)).view(np.uint32)
        assert np.array_equal(named, index[inside] > 0), kind


def test_every_pass_switch_of_blender_is_made_or_named(tessera_addon):
    """Each view-layer switch of the running Blender with "pass" in its name (Cycles' and Eevee's
    groups too) is a pass Tessera makes, one it names in its warning, or a setting of another pass:
    a pass a later Blender adds fails here until it is one of them."""
    from installed_extension import addon_module
    passes, crypto = addon_module("passes"), addon_module("cryptomatte")
    known = ({row.flag for row in passes.PASSES} | {flag for flag, _ in passes.NOT_MADE}
             | {switch for switch, _ in crypto._SWITCHES} | set(passes.PASS_OPTIONS))
    layer = bpy.context.scene.view_layers[0]
    switches = []
    for prefix, holder in (("", layer), ("cycles.", getattr(layer, "cycles", None)),
                           ("eevee.", getattr(layer, "eevee", None))):
        if holder is not None:
            switches += [prefix + p.identifier for p in holder.bl_rna.properties
                         if p.type == "BOOLEAN" and "pass" in p.identifier]
    assert len(switches) > 30 and "use_pass_mist" in switches
    assert sorted(set(switches) - known) == []
    own = [p.identifier for p in layer.tessera.bl_rna.properties if p.identifier.startswith("use_pass")]
    assert own and all(f"tessera.{name}" in known for name in own)


def test_one_warning_names_every_pass_tessera_does_not_make(clean_scene, tmp_path, capfd):
    layer = clean_scene.view_layers[0]
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=(0, 0, 1))
    for flag in ("use_pass_ambient_occlusion", "use_pass_shadow", "use_pass_environment",
                 "use_pass_diffuse_direct", "use_pass_glossy_color", "use_pass_mist", "use_pass_position"):
        setattr(layer, flag, True)
    layer.aovs.add().name = "dirt"
    multilayer_exr(clean_scene, tmp_path / "warned.exr")
    capfd.readouterr()
    assert bpy.ops.render.render(write_still=True) == {"FINISHED"}
    out = capfd.readouterr()
    lines = [line for line in (out.out + out.err).splitlines() if "does not make" in line]
    assert len(lines) == 1 and "WARNING" in lines[0].upper(), lines
    for name in ("Ambient Occlusion", "Shadow", "Environment", "Diffuse Direct", "Glossy Color", "AOV 'dirt'"):
        assert name in lines[0], (name, lines[0])
    assert "Mist" not in lines[0] and "Position" not in lines[0] and "6 passes" in lines[0]
    channels = exr_channels(tmp_path / "warned.exr")
    assert "ViewLayer.Mist.Z" in channels and "ViewLayer.Position.X" in channels
    assert not any("Ambient Occlusion" in n or ".AO." in n for n in channels)
    capfd.readouterr()
    layer.aovs.remove(layer.aovs[0])
    for flag in ("use_pass_ambient_occlusion", "use_pass_shadow", "use_pass_environment",
                 "use_pass_diffuse_direct", "use_pass_glossy_color"):
        setattr(layer, flag, False)
    assert bpy.ops.render.render(write_still=True) == {"FINISHED"}
    out = capfd.readouterr()
    assert "does not make" not in out.out + out.err


def test_every_blender_pass_is_keyed_to_a_core_pass_and_a_plain_copy_has_its_channels(tessera_addon):
    from installed_extension import addon_module
    from tessera.passes import SPECS
    passes = addon_module("passes")
    for row in passes.PASSES:
        assert row.core in SPECS and SPECS[row.core].public, row.flag
        if row.copy in (passes._plain, passes._far):
            assert row.channels == SPECS[row.core].channels, row.flag
    names = {row.flag: row.name for row in passes.PASSES}
    blender_5 = bpy.app.version >= (5, 0, 0)
    assert names["use_pass_object_index"] == ("Object Index" if blender_5 else "IndexOB")
    assert names["use_pass_emit"] == ("Emission" if blender_5 else "Emit")
