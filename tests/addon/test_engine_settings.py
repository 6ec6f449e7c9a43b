"""One function turns scene.tessera and the export into what a frame renders with
(addon/settings.py): the engine renders exactly that, and the measuring tools use the same
function, so a .blend renders the same in Blender and in ``tessera report``."""
import bpy
import numpy as np
import tessera

from installed_extension import addon_module
from test_engine import add_cube, read, render_to


def _world(scene, color=(0.4, 0.5, 0.6)):
    world = bpy.data.worlds.new("World")
    scene.world = world
    if bpy.app.version < (5, 0, 0):
        world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (*color, 1)


def _export(scene):
    return addon_module("export").export_scene(bpy.context.evaluated_depsgraph_get())


def test_render_settings_follow_scene_tessera_and_scale_the_ambient(clean_scene):
    add_cube(clean_scene)
    _world(clean_scene)
    props = clean_scene.tessera
    props.lighting, props.shading, props.texture_filter = "BLINN_PHONG", "FLAT", "NEAREST"
    props.aa, props.aa_samples = "MSAA", 8
    props.two_sided, props.backface_culling, props.threads, props.ambient = False, True, 1, 0.25
    exported = _export(clean_scene)
    world_ambient = np.array(exported.scene.ambient, copy=True)
    scene, settings, note = addon_module("settings").render_settings(props, exported, passes=("depth",),
                                                                     memory_budget=2**30)
    assert note is None
    assert np.all(world_ambient > 0)
    assert np.allclose(scene.ambient, 0.25 * world_ambient)
    assert np.array_equal(exported.scene.ambient, world_ambient)      # the export is left as it was
    assert (settings.width, settings.height) == (96, 72)
    assert (settings.lighting, settings.shading, settings.texture_filter) == ("BLINN_PHONG", "FLAT", "NEAREST")
    assert (settings.aa, settings.aa_samples, settings.two_sided, settings.backface_culling) == ("MSAA", 8, False, True)
    assert (settings.threads, settings.passes, settings.memory_budget) == (1, ("depth",), 2**30)
    assert tuple(settings.background) == tuple(exported.background)


def test_the_engine_renders_what_render_settings_describe(clean_scene, tmp_path):
    add_cube(clean_scene)                 # no light: the cube shows the world's ambient alone
    _world(clean_scene)
    props = clean_scene.tessera
    props.aa, props.ambient, props.threads = "NONE", 0.25, 1
    assert render_to(clean_scene, tmp_path / "engine.exr", "OPEN_EXR") == {"FINISHED"}
    engine, _ = read(tmp_path / "engine.exr")
    scene, settings, _ = addon_module("settings").render_settings(props, _export(clean_scene))
    direct = tessera.render(scene, settings).color
    assert engine.shape == direct.shape
    assert np.allclose(engine, direct, atol=1e-6)
    full = tessera.render(_export(clean_scene).scene, settings).color     # the ambient left unscaled
    assert np.abs(full - direct).max() > 0.01
