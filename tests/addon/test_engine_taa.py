"""TAA across the frames of an animation in headless Blender: a frame is the
same image alone or in sequence unless scene.tessera.taa_carry_history asks
for history; carried history follows moving objects, restarts at every
discontinuity, and is kept only for the scenes in use."""
import importlib

import bpy
import numpy as np
import OpenImageIO as oiio
import pytest

MODULE = "bl_ext.user_default.tessera"


def engine_state():
    return importlib.import_module(MODULE + ".addon.engine")


def read(path):
    buf = oiio.ImageBuf(str(path))
    spec = buf.spec()
    return np.asarray(buf.get_pixels(oiio.FLOAT)).reshape(spec.height, spec.width, spec.nchannels)


def render(scene, path):
    """F12 of the current frame into a float EXR; the pixels."""
    scene.render.filepath = str(path)
    scene.render.image_settings.file_format = "OPEN_EXR"
    assert bpy.ops.render.render(write_still=True, scene=scene.name) == {"FINISHED"}
    return read(path)


def psnr(a, b):
    return 10 * np.log10(1 / np.mean((np.clip(a, 0, 1) - np.clip(b, 0, 1)) ** 2))


def setup(scene, width=96, height=72, samples=4):
    scene.render.resolution_x, scene.render.resolution_y = width, height
    scene.render.film_transparent = True
    scene.tessera.aa, scene.tessera.aa_samples = "TAA", samples
    light = bpy.data.objects.new("Light", bpy.data.lights.new("Light", "POINT"))
    light.data.energy, light.location = 1000, (2, -3, 3)
    scene.collection.objects.link(light)


def sliding_cube(scene, z=1.0):
    """A unit cube sliding across the view, keyed at frames 1 and 60 (as in repro r03)."""
    bpy.ops.mesh.primitive_cube_add(size=1.0)
    cube = bpy.context.active_object
    for frame, x in ((1, -2.5), (60, 2.5)):
        cube.location = (x, 0.0, z)
        cube.keyframe_insert("location", frame=frame)
    return cube


def test_default_an_animation_frame_is_the_same_image_alone_or_in_sequence(clean_scene, tmp_path):
    assert clean_scene.tessera.taa_carry_history is False
    setup(clean_scene)
    sliding_cube(clean_scene)
    clean_scene.frame_start, clean_scene.frame_end = 1, 4
    clean_scene.render.filepath = str(tmp_path / "seq_")
    clean_scene.render.image_settings.file_format = "OPEN_EXR"
    assert bpy.ops.render.render(animation=True) == {"FINISHED"}
    clean_scene.frame_set(4)
    alone = render(clean_scene, tmp_path / "alone.exr")
    in_sequence = read(tmp_path / "seq_0004.exr")
    assert alone[..., 3].sum() > 100                     # the cube is there
    assert np.array_equal(in_sequence, alone)
    assert len(engine_state()._taa_histories) == 0       # and nothing was kept


def test_a_new_file_with_a_scene_of_the_same_name_shows_no_ghost(clean_scene, tmp_path):
    """Repro r03 (a), with history carried: frame 2 of another file follows
    frame 1 of this one by number and scene name only."""
    setup(clean_scene)
    clean_scene.tessera.taa_carry_history = True
    bpy.ops.mesh.primitive_cube_add(location=(-1.5, 0, 1))
    clean_scene.frame_set(1)
    render(clean_scene, tmp_path / "first_file.exr")
    assert len(engine_state()._taa_histories) == 1
    name = clean_scene.name

    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)   # another file
    assert len(engine_state()._taa_histories) == 0
    scene = bpy.context.scene
    assert scene.name == name
    scene.render.engine = "TESSERA"
    camera = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(camera)
    scene.camera, camera.location, camera.rotation_euler = camera, (0.0, -6.0, 1.0), (1.4, 0.0, 0.0)
    setup(scene)
    scene.tessera.taa_carry_history = True
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.8, location=(1.5, 0, 1))
    scene.frame_set(2)
    after_other_file = render(scene, tmp_path / "second_file.exr")
    fresh = render(scene, tmp_path / "fresh.exr")          # frame 2 again: does not follow frame 2
    assert fresh[..., 3].sum() > 100
    assert np.array_equal(after_other_file, fresh)


def test_carried_history_follows_the_moving_cube(clean_scene, tmp_path):
    """Repro r03 (b): with the option on, 10 frames in sequence. Reprojected for
    the camera alone (the old code) the cube smeared: 34.7 dB against MSAA 16
    here; per object, 52.7 dB."""
    setup(clean_scene, 128, 96, samples=8)
    clean_scene.camera.location, clean_scene.camera.rotation_euler = (0.0, -6.0, 0.0), (1.5707963, 0.0, 0.0)
    sliding_cube(clean_scene, z=0.0)
    clean_scene.tessera.taa_carry_history = True
    for frame in range(1, 11):
        clean_scene.frame_set(frame)
        carried = render(clean_scene, tmp_path / "carried.exr")
    clean_scene.tessera.taa_carry_history = False
    alone = render(clean_scene, tmp_path / "alone.exr")
    clean_scene.tessera.aa, clean_scene.tessera.aa_samples = "MSAA", 16
    reference = render(clean_scene, tmp_path / "msaa16.exr")
    assert not np.array_equal(carried, alone)              # the history was used
    assert psnr(carried, reference) > 45.0, (psnr(carried, reference), psnr(alone, reference))


@pytest.mark.parametrize("change", ["jump", "camera", "setting", "resolution", "none", "budget", "threads"])
def test_carried_history_restarts_at_every_discontinuity(clean_scene, tmp_path, change):
    """Frame 2 after frame 1 with one thing changed between them is the frame
    rendered alone; with nothing changed it is not (the history blends in), nor
    with a change that does not shape the image (the memory budget, which by
    default follows the memory free at each frame, or the thread count)."""
    setup(clean_scene)
    sliding_cube(clean_scene)
    clean_scene.tessera.taa_carry_history = True
    clean_scene.frame_set(1)
    render(clean_scene, tmp_path / "f1.exr")
    frame = 2
    if change == "jump":
        frame = 3
    elif change == "camera":
        other = bpy.data.objects.new("Camera 2", clean_scene.camera.data)
        other.matrix_world = clean_scene.camera.matrix_world
        clean_scene.collection.objects.link(other)
        clean_scene.camera = other       # a cut to another camera object, even one seeing the same view
    elif change == "setting":
        clean_scene.tessera.texture_filter = "NEAREST"
    elif change == "resolution":
        clean_scene.render.resolution_x = 80
    elif change == "budget":
        clean_scene.tessera.memory_budget = 7.5
    elif change == "threads":
        clean_scene.tessera.threads = 1
    clean_scene.frame_set(frame)
    continued = render(clean_scene, tmp_path / "f2.exr")
    clean_scene.tessera.taa_carry_history = False
    alone = render(clean_scene, tmp_path / "alone.exr")
    assert alone[..., 3].sum() > 100
    assert np.array_equal(continued, alone) == (change not in ("none", "budget", "threads"))


def test_histories_are_kept_only_when_asked_and_dropped_with_their_scene(clean_scene):
    """Repro r11: by default no history is kept; with the option, one per scene
    and view layer in use, gone once its scene is deleted."""
    setup(clean_scene, 64, 48)
    bpy.ops.mesh.primitive_cube_add(location=(0, 0, 1))
    histories = engine_state()._taa_histories
    for carry in (False, True):
        for i in range(3):
            copy = clean_scene.copy()
            copy.name = f"S{i}"
            copy.tessera.taa_carry_history = carry
            assert bpy.ops.render.render(scene=copy.name) == {"FINISHED"}
            assert len(histories) == int(carry)          # the last deleted scene's is gone
            bpy.data.scenes.remove(copy)
    assert bpy.ops.render.render(scene=clean_scene.name) == {"FINISHED"}
    assert len(histories) == 0
    # two view layers of one scene: one history each, until the layer goes
    clean_scene.tessera.taa_carry_history = True
    second = clean_scene.view_layers.new("Second")
    assert bpy.ops.render.render(scene=clean_scene.name) == {"FINISHED"}
    assert sorted(key[1] for key in histories) == sorted(layer.name for layer in clean_scene.view_layers)
    clean_scene.view_layers.remove(second)
    assert bpy.ops.render.render(scene=clean_scene.name) == {"FINISHED"}
    assert [key[1] for key in histories] == [clean_scene.view_layers[0].name]
    # switching the option off drops the scene's history at its next render
    clean_scene.tessera.taa_carry_history = False
    assert bpy.ops.render.render(scene=clean_scene.name) == {"FINISHED"}
    assert len(histories) == 0


def test_a_failed_render_keeps_no_history(clean_scene):
    setup(clean_scene, 64, 48)
    bpy.ops.mesh.primitive_cube_add(location=(0, 0, 1))
    clean_scene.tessera.taa_carry_history = True
    assert bpy.ops.render.render() == {"FINISHED"}
    histories = engine_state()._taa_histories
    assert len(histories) == 1
    clean_scene.render.resolution_x = clean_scene.render.resolution_y = 40000   # over the memory budget
    clean_scene.frame_set(clean_scene.frame_current + 1)
    with pytest.raises(RuntimeError, match="memory budget"):
        bpy.ops.render.render()
    assert len(histories) == 0


def test_another_scene_datablock_of_the_same_name_starts_afresh(clean_scene, tmp_path):
    setup(clean_scene)
    sliding_cube(clean_scene)
    images = []
    for frame, carry in ((1, True), (2, True), (2, False)):
        shot = clean_scene.copy()
        shot.name = "Shot"                  # the same name every time, another datablock
        shot.tessera.taa_carry_history = carry
        clean_scene.frame_set(frame)      # Blender renders another scene at the window scene's frame
        images.append(render(shot, tmp_path / f"shot{len(images)}.exr"))
        bpy.data.scenes.remove(shot)
    after_the_other, alone = images[1:]
    assert alone[..., 3].sum() > 100 and np.array_equal(after_the_other, alone)
