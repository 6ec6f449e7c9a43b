"""The Vector pass in Blender: Tessera's against Cycles' on an animated scene (a moving and
turning camera, a moving and turning cube, a mesh deformed by a shape key, a still ground),
and what switching it on and off costs."""
import bpy
import numpy as np

from child_runs import exr_channels, multilayer_exr
from test_engine import scatter_cubes

# Cycles' first sample of a pixel, with its pixel filter 0.01 pixels wide, looks through the
# pixel's centre, as Tessera's one sample does: Cycles' Vector is then the motion of the same
# surface point, and what is left is its float32 arithmetic (raster positions of about 100
# pixels carry about 1e-5 pixels each; measured: at most 2.3e-4 px, 1.5e-5 px on average over
# 10,000 interior pixels, on 5.3 and 4.2). 2e-3 px leaves ten times that, while a wrong sign, a
# swapped pair, y down or a missing motion (camera, object or deformation) is off by pixels.
# (A second Cycles sample lands up to a few tenths of a pixel away, whatever the filter width:
# where the motion changes by 0.8 px per pixel, its blend is 0.17 px off the centre's.)
TOLERANCE_PX = 2e-3


def keyed(thing, path, frames):
    for frame, value in frames:
        setattr(thing, path, value)
        thing.keyframe_insert(path, frame=frame)


def animated_scene(scene):
    """Frames 1-3, rendered at 2; each object's pass_index names it (1 ground, 2 cube, 3 cloth)."""
    camera = scene.camera
    keyed(camera, "location", [(1, (-0.4, -6.3, 1.15)), (2, (0.0, -6.0, 1.0)), (3, (0.6, -5.6, 0.8))])
    keyed(camera, "rotation_euler", [(1, (1.42, 0.0, -0.04)), (2, (1.40, 0.0, 0.0)), (3, (1.37, 0.02, 0.06))])
    bpy.ops.mesh.primitive_plane_add(size=30, location=(0, 0, 0))
    ground = bpy.context.object
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=(-1.3, 0, 0.9))
    cube = bpy.context.object
    keyed(cube, "location", [(1, (-1.6, 0.2, 0.8)), (2, (-1.3, 0.0, 0.9)), (3, (-0.9, -0.3, 1.1))])
    keyed(cube, "rotation_euler", [(1, (0.0, 0.0, -0.2)), (2, (0.1, 0.0, 0.3)), (3, (0.3, 0.1, 0.9))])
    cloth = triangle_grid("Cloth", 14, size=1.8)
    scene.collection.objects.link(cloth)
    cloth.location, cloth.rotation_euler = (1.3, 0.3, 1.0), (1.5708, 0, 0)
    cloth.shape_key_add(name="Basis")
    wave = cloth.shape_key_add(name="Wave")
    for v in wave.data:
        x, y, _ = v.co
        v.co.z += 0.35 * np.sin(3.0 * x) * np.cos(2.0 * y)       # not affine: each triangle moves its own way
        v.co.x += 0.15 * y * y
    keyed(wave, "value", [(1, 0.0), (2, 0.4), (3, 1.0)])
    for index, obj in enumerate((ground, cube, cloth), start=1):
        obj.pass_index = index
    scene.frame_set(2)
    return ground, cube, cloth


def triangle_grid(name, n, size):
    """An n x n grid already made of triangles, so that both engines draw the same surface."""
    s = np.linspace(-size / 2, size / 2, n + 1)
    verts = [(x, y, 0.0) for y in s for x in s]
    faces = []
    for j in range(n):
        for i in range(n):
            a, b, c, d = j * (n + 1) + i, j * (n + 1) + i + 1, (j + 1) * (n + 1) + i + 1, (j + 1) * (n + 1) + i
            faces += [(a, b, c), (a, c, d)]
    me = bpy.data.meshes.new(name)
    me.from_pydata(verts, [], faces)
    return bpy.data.objects.new(name, me)


def render_passes(scene, path, engine):
    scene.render.engine = engine
    layer = scene.view_layers[0]
    layer.use_pass_vector = layer.use_pass_z = layer.use_pass_object_index = True
    multilayer_exr(scene, path)
    bpy.ops.render.render(write_still=True)
    channels = exr_channels(path)
    pick = lambda *suffixes: next(v for n, v in channels.items() if n.endswith(suffixes))  # noqa: E731
    # Cycles 5.x names its object index "Object Index" in the file, 4.2 "IndexOB"
    return (np.stack([pick(f"Vector.{c}") for c in "XYZW"], axis=-1), pick("IndexOB.X", "Object Index.X"),
            pick("Depth.Z"))


def use_cycles_like_a_data_set_script(scene):
    cycles = scene.cycles
    cycles.device = "CPU"
    cycles.samples = 1                # the first sample is the filter's centre; a second lands elsewhere
    cycles.use_adaptive_sampling = False
    cycles.use_denoising = False
    cycles.max_bounces = 0
    cycles.filter_width = 0.01        # every sample near the pixel centre
    scene.render.use_motion_blur = False


def interior(index, other_index):
    """Pixels of an object whose 8 neighbours show the same object, in both renders."""
    same = index == other_index
    H, W = index.shape
    inside = np.zeros_like(same)
    core = index[1:-1, 1:-1]
    ok = same[1:-1, 1:-1] & (core > 0)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            ok &= index[1 + dy:H - 1 + dy, 1 + dx:W - 1 + dx] == core
    inside[1:-1, 1:-1] = ok
    return inside


def test_vector_matches_cycles_on_camera_object_and_shape_key_motion(clean_scene, tmp_path):
    scene = clean_scene
    scene.render.resolution_x, scene.render.resolution_y = 128, 96
    animated_scene(scene)
    use_cycles_like_a_data_set_script(scene)
    cycles_vector, cycles_index, _ = render_passes(scene, tmp_path / "cycles.exr", "CYCLES")
    scene.tessera.aa = "NONE"
    vector, index, depth = render_passes(scene, tmp_path / "tessera.exr", "TESSERA")
    assert scene.frame_current == 2
    inside = interior(index, cycles_index)
    diff = np.abs(vector - cycles_vector)[inside]
    print(f"Vector vs Cycles ({bpy.app.version_string}): {inside.sum()} interior pixels, "
          f"max {diff.max():.2e} px, mean {diff.mean():.2e} px, largest motion {np.abs(cycles_vector).max():.1f} px")
    for obj in (1, 2, 3):                   # every kind of motion is seen, and moves by pixels
        mine = inside & (index == obj)
        assert mine.sum() > 150, obj
        assert np.abs(cycles_vector[mine]).max() > 2, obj
    assert diff.max() < TOLERANCE_PX
    background = depth > 1e9
    assert background.any() and (vector[background] == 0).all()


def test_switched_off_no_frame_is_evaluated_and_on_the_frame_is_restored(clean_scene, tmp_path):
    scene = clean_scene
    _, cube, _ = animated_scene(scene)
    seen = []

    def on_frame(scene_, *args):
        seen.append(scene_.frame_current)
    bpy.app.handlers.frame_change_post.append(on_frame)
    try:
        scene.tessera.aa = "NONE"
        scene.render.engine = "TESSERA"
        layer = scene.view_layers[0]
        layer.use_pass_z = True
        layer.use_pass_vector = False
        render_to = tmp_path / "off.exr"
        scene.render.filepath = str(render_to)
        bpy.ops.render.render(write_still=False)
        assert seen and set(seen) == {2}   # F12 without Vector evaluates no other frame (2: Blender's own)
        seen.clear()
        vector, _, _ = render_passes(scene, tmp_path / "on.exr", "TESSERA")
        assert set(seen) == {1, 2, 3} and seen[-1] == 2
    finally:
        bpy.app.handlers.frame_change_post.remove(on_frame)
    assert scene.frame_current == 2
    assert tuple(round(v, 6) for v in cube.matrix_world.translation) == (-1.3, 0.0, 0.9)
    assert np.abs(vector).max() > 1


def test_an_instance_whose_vertex_count_changes_moves_rigidly(clean_scene, tmp_path):
    """A Build-like change of topology between frames (a Decimate ratio keyed), as Cycles
    does: the object's motion is kept, the deformation (vertex counts differ) is not."""
    scene = clean_scene
    scene.render.resolution_x, scene.render.resolution_y = 64, 48
    scene.camera.location, scene.camera.rotation_euler = (0, -6, 1), (1.5708, 0, 0)
    bpy.ops.mesh.primitive_uv_sphere_add(radius=1.0, location=(0, 0, 1))
    ball = bpy.context.object
    decimate = ball.modifiers.new("fewer", "DECIMATE")
    keyed(decimate, "ratio", [(1, 0.3), (2, 1.0), (3, 0.3)])
    keyed(ball, "location", [(1, (-0.3, 0, 1)), (2, (0, 0, 1)), (3, (0.3, 0, 1))])
    scene.frame_set(2)
    scene.tessera.aa = "NONE"
    vector, index, depth = render_passes(scene, tmp_path / "ball.exr", "TESSERA")
    covered = depth < 1e9
    assert covered.sum() > 300
    # a sideways move of 0.3 units is 0.3 f / depth pixels, before and after (pinhole)
    focal = scene.camera.data.lens / scene.camera.data.sensor_width * 64
    expected = -0.3 * focal / depth[covered]
    np.testing.assert_allclose(vector[covered][:, 0], expected, atol=2e-3)
    np.testing.assert_allclose(vector[covered][:, 2], expected, atol=2e-3)
    np.testing.assert_allclose(vector[covered][:, 1::2], 0, atol=2e-3)


def test_geometry_node_instances_turn_with_their_instancer_as_in_cycles(clean_scene, tmp_path):
    """Each instance is found again at the other frames by its persistent id, as Cycles finds it."""
    scene = clean_scene
    scene.render.resolution_x, scene.render.resolution_y = 128, 96
    camera = scene.camera
    keyed(camera, "location", [(1, (-0.2, -6.1, 1.0)), (2, (0.0, -6.0, 1.0)), (3, (0.3, -5.8, 1.1))])
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=4, y_subdivisions=3, size=3.0, location=(0, 0, 1),
                                    rotation=(1.5708, 0, 0))
    grid = bpy.context.object
    scatter_cubes(grid, 0.5)
    keyed(grid, "rotation_euler", [(1, (1.5708, 0, -0.1)), (2, (1.5708, 0, 0)), (3, (1.5708, 0, 0.15))])
    grid.pass_index = 1
    scene.frame_set(2)
    use_cycles_like_a_data_set_script(scene)
    cycles_vector, cycles_index, _ = render_passes(scene, tmp_path / "cycles.exr", "CYCLES")
    scene.tessera.aa = "NONE"
    vector, index, _ = render_passes(scene, tmp_path / "tessera.exr", "TESSERA")
    inside = interior(index, cycles_index)
    assert inside.sum() > 1000 and np.abs(cycles_vector[inside]).max() > 5
    assert np.abs(vector - cycles_vector)[inside].max() < TOLERANCE_PX
