"""The viewport's sync and camera layers (no drawing: these run on 4.2 too).

Offscreen drawing never calls an add-on engine's view_update/view_draw and a
RenderEngine cannot be made from Python, so the tests drive the plain classes
the engine methods call: ``depsgraph_update_post`` hands them the same
``depsgraph.updates`` that view_update sees."""
import copy
import math
import types

import bpy
import mathutils
import numpy as np
import pytest

import tessera
from installed_extension import addon_module

session_mod = addon_module("viewport.session")
camera_mod = addon_module("viewport.camera")
export = addon_module("export")


class Driven:
    """A ViewportSession fed by depsgraph_update_post, as view_update would feed it."""

    def __init__(self):
        self.session = session_mod.ViewportSession()
        self.stats = []

        @bpy.app.handlers.persistent        # kept across the file loads of a test
        def handler(_scene, depsgraph):
            self.session.update(depsgraph)
            self.stats.append(self.session.sync.stats)
        self._handler = handler
        bpy.app.handlers.depsgraph_update_post.append(handler)
        bpy.app.handlers.frame_change_post.append(handler)   # a frame change's updates come here

    def sync(self):
        """Evaluate the pending edits; the handler syncs; the last stats."""
        self.stats.clear()
        bpy.context.view_layer.update()
        return self.stats[-1] if self.stats else None

    def close(self):
        for handlers in (bpy.app.handlers.depsgraph_update_post, bpy.app.handlers.frame_change_post):
            if self._handler in handlers:
                handlers.remove(self._handler)
        self.session.close()


@pytest.fixture
def driven(clean_scene):
    d = Driven()
    yield d
    d.close()


def cube(name, location, size=1.0):
    me = bpy.data.meshes.new(name)
    s = size / 2
    verts = [(x, y, z) for x in (-s, s) for y in (-s, s) for z in (-s, s)]
    faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    me.from_pydata(verts, [], faces)
    obj = bpy.data.objects.new(name, me)
    obj.location = location
    bpy.context.scene.collection.objects.link(obj)
    return obj


def set_base_color(mat, rgba):
    mat.diffuse_color = rgba
    nodes = mat.node_tree.nodes if mat.node_tree is not None else ()
    for node in nodes:
        if node.type == "BSDF_PRINCIPLED":
            node.inputs["Base Color"].default_value = rgba


def scene_meshes(session):
    return {m.name: m for m in session.sync.scene.meshes}


def test_incremental_sync_reads_only_what_changed(driven):
    a, b, c = cube("A", (-2, 0, 0)), cube("B", (0, 0, 0)), cube("C", (2, 0, 0))
    mat = bpy.data.materials.new("Red")
    set_base_color(mat, (0.8, 0.1, 0.1, 1.0))
    b.data.materials.append(mat)
    light = bpy.data.objects.new("Lamp", bpy.data.lights.new("Lamp", "POINT"))
    light.location = (0, -3, 3)
    bpy.context.scene.collection.objects.link(light)
    first = driven.sync()
    assert first.path == "full" and set(first.meshes_read) == {"A", "B", "C"}
    generation = driven.session.sync.generation

    a.location.x = -3.0                                     # a moved object costs its matrix
    stats = driven.sync()
    assert stats.path == "moved" and stats.matrices == 1 and stats.meshes_read == ()
    assert scene_meshes(driven.session)["A"].matrix[0, 3] == pytest.approx(-3.0)
    assert driven.session.sync.generation == generation + 1

    b.data.vertices[0].co.x -= 0.5                          # a geometry edit reads that mesh only
    b.data.update()
    stats = driven.sync()
    assert stats.path == "walk" and stats.meshes_read == ("B",)
    assert scene_meshes(driven.session)["B"].positions.min() == pytest.approx(-1.0)

    set_base_color(mat, (0.1, 0.8, 0.1, 1.0))               # a material edit converts it, reads no mesh
    stats = driven.sync()
    assert stats.meshes_read == () and stats.materials_converted >= 1
    assert any(np.allclose(m.kd, (0.1, 0.8, 0.1), atol=1e-6) for m in driven.session.sync.scene.materials)

    energy = [li.intensity for li in driven.session.sync.scene.lights]
    light.data.energy *= 4                                  # a light edit is seen
    stats = driven.sync()
    assert stats.meshes_read == ()
    assert [li.intensity for li in driven.session.sync.scene.lights] == pytest.approx([e * 4 for e in energy])

    world = bpy.data.worlds.new("W")
    bpy.context.scene.world = world
    world.color = (0.3, 0.2, 0.1)                           # the world gives ambient and background
    for node in (world.node_tree.nodes if world.node_tree is not None else ()):
        if node.type == "BACKGROUND":
            node.inputs["Color"].default_value = (0.3, 0.2, 0.1, 1.0)
            node.inputs["Strength"].default_value = 1.0
    driven.sync()
    assert driven.session.sync.scene.ambient == pytest.approx((0.3, 0.2, 0.1), abs=1e-6)
    assert driven.session.sync.background[:3] == pytest.approx((0.3, 0.2, 0.1), abs=1e-6)

    bpy.data.objects.remove(c)                              # a deleted object is gone
    stats = driven.sync()
    assert set(scene_meshes(driven.session)) == {"A", "B"} and stats.meshes_read == ()


def test_snapshots_given_to_the_worker_are_never_changed(driven):
    a = cube("A", (0, 0, 0))
    driven.sync()
    before = driven.session.sync.scene
    matrix = before.meshes[0].matrix.copy()
    a.location.z = 5.0
    driven.sync()
    assert driven.session.sync.scene is not before
    assert np.array_equal(before.meshes[0].matrix, matrix)


def test_animation_frames_take_the_moved_path(driven):
    a = cube("A", (0, 0, 0))
    a.keyframe_insert("location", frame=1)
    a.location.x = 4.0
    a.keyframe_insert("location", frame=10)
    driven.sync()
    paths = []
    for frame in range(2, 6):
        driven.stats.clear()
        bpy.context.scene.frame_set(frame)
        paths.append(driven.stats[-1].path if driven.stats else None)
        assert scene_meshes(driven.session)["A"].matrix[0, 3] == pytest.approx(a.matrix_world[0][3], abs=1e-6)
    assert set(paths) == {"moved"}, paths


# --- the camera ---------------------------------------------------------------------------------

def fake_region(width, height):
    return types.SimpleNamespace(width=width, height=height)


def fake_view(view, window, perspective="PERSP"):
    view, window = np.asarray(view, np.float64), np.asarray(window, np.float64)
    return types.SimpleNamespace(view_matrix=view, window_matrix=window, perspective_matrix=window @ view,
                                 view_perspective=perspective, is_perspective=window[3, 3] == 0)


def viewport_image(driven, region, region_data, space=None):
    space = space or types.SimpleNamespace(use_render_border=False)
    scene = bpy.context.scene
    deps = bpy.context.evaluated_depsgraph_get()
    view = camera_mod.view_state(region, region_data, space, scene, deps, 1.0)
    assert driven.session.request_view(view)
    frame = driven.session.worker.wait(timeout=120)
    assert frame is not None and frame.final, driven.session.worker.error()
    return frame, view


def f12_image(scene):
    """What the engine's F12 path renders: its export and settings, no AA."""
    deps = bpy.context.evaluated_depsgraph_get()
    exported = export.export_scene(deps)
    settings_mod = addon_module("settings")
    tscene, settings, _ = settings_mod.render_settings(scene.tessera, exported)
    settings = tessera.RenderSettings(**{**settings.__dict__, "aa": "NONE", "aa_samples": 1})
    return tessera.render(tscene, settings).color


@pytest.fixture
def startup_view(driven):
    # the factory startup file (cube, light, camera, and screens with 3D views), readable by every Blender
    bpy.ops.wm.read_homefile(use_factory_startup=True)
    scene = bpy.context.scene
    scene.view_settings.view_transform = "Standard"
    scene.render.engine = "TESSERA"
    scene.tessera.viewport_samples = 1
    driven.session.close()
    driven.session = session_mod.ViewportSession()
    driven.session.update(bpy.context.evaluated_depsgraph_get())    # what the first view_update does
    assert driven.session.sync.scene is not None and len(driven.session.sync.scene.meshes) == 1
    return driven, scene


def matched_camera(scene, view, window, width, height):
    """A Blender camera whose F12 image is the view's: same matrices."""
    cam = scene.camera
    cam.matrix_world = mathutils.Matrix(np.linalg.inv(view).tolist())   # rows (a nested list is taken as columns)
    n = window[2, 3] / (window[2, 2] - 1)
    f = window[2, 3] / (window[2, 2] + 1)
    data = cam.data
    data.sensor_fit, data.sensor_width = "HORIZONTAL", 36.0
    data.shift_x = data.shift_y = 0.0
    if window[3, 3] == 0:
        data.type, data.lens = "PERSP", window[0, 0] * 36.0 / 2
    else:
        data.type, data.ortho_scale = "ORTHO", 2.0 / window[0, 0]
        n, f = (window[2, 3] + 1) / window[2, 2], (window[2, 3] - 1) / window[2, 2]
    data.clip_start, data.clip_end = n, f
    scene.render.resolution_x, scene.render.resolution_y = width, height
    scene.render.resolution_percentage = 100
    scene.render.pixel_aspect_x = scene.render.pixel_aspect_y = 1.0


def assert_same_image(a, b):
    assert a.shape == b.shape
    close = np.abs(a - b).max(axis=-1) <= 2e-3
    assert close.mean() > 0.995, close.mean()


def test_perspective_view_from_a_screens_region_data_is_the_f12_image(startup_view):
    driven, scene = startup_view
    area = next(a for s in bpy.data.screens for a in s.areas if a.type == "VIEW_3D")
    region = next(r for r in area.regions if r.type == "WINDOW")
    rd = area.spaces.active.region_3d
    assert rd.is_perspective
    width, height = 160, int(round(160 * region.height / region.width))
    window = np.array(rd.window_matrix, np.float64)
    window[1, 1] = window[0, 0] * width / height        # the window matrix of a region of this size
    region_data = fake_view(np.array(rd.view_matrix, np.float64), window)
    frame, _view = viewport_image(driven, fake_region(width, height), region_data)
    matched_camera(scene, region_data.view_matrix, window, width, height)
    assert_same_image(frame.color, f12_image(scene))


def test_orthographic_view_is_the_f12_image(startup_view):
    driven, scene = startup_view
    width, height, scale, n, f = 120, 90, 5.0, 0.1, 40.0
    window = np.array([[2 / scale, 0, 0, 0], [0, 2 / scale * width / height, 0, 0],
                       [0, 0, -2 / (f - n), -(f + n) / (f - n)], [0, 0, 0, 1]])
    view = np.array(tessera.look_at((3.0, -6.0, 2.0), (0.0, 0.0, 0.0)), np.float64)
    region_data = fake_view(view, window, "ORTHO")
    frame, state = viewport_image(driven, fake_region(width, height), region_data)
    assert not state.perspective
    matched_camera(scene, view, window, width, height)
    assert_same_image(frame.color, f12_image(scene))


def test_camera_view_with_zoom_and_offset_shows_the_f12_frame_and_border(startup_view):
    """Through the camera, Blender's window matrix is the camera's projection
    scaled and moved (view_camera_zoom, view_camera_offset) so that the camera
    frame lands on a rectangle of the region: here 96x72 pixels at (40, 30) of
    a 180x150 region."""
    driven, scene = startup_view
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 96, 72, 100
    deps = bpy.context.evaluated_depsgraph_get()
    cam = scene.camera.evaluated_get(deps)
    projection = np.array(cam.calc_matrix_camera(deps, x=96, y=72), np.float64)
    view = np.linalg.inv(np.array(cam.matrix_world.normalized(), np.float64))
    rw, rh, (x0, y0) = 180, 150, (40, 30)
    zoom = np.array([[96 / rw, 0, 0, (2 * x0 + 96) / rw - 1], [0, 72 / rh, 0, (2 * y0 + 72) / rh - 1],
                     [0, 0, 1, 0], [0, 0, 0, 1]])
    region_data = fake_view(view, zoom @ projection, "CAMERA")
    frame_rect = camera_mod.camera_frame(scene, deps, region_data.perspective_matrix, rw, rh)
    assert frame_rect == pytest.approx((40, 30, 136, 102), abs=1e-3)
    frame, state = viewport_image(driven, fake_region(rw, rh), region_data)
    crop = frame.color[rh - 102:rh - 30, 40:136]
    assert_same_image(crop, f12_image(scene))

    scene.render.use_border = True                          # the scene's border, inside the camera frame
    scene.render.border_min_x, scene.render.border_max_x = 0.25, 0.75
    scene.render.border_min_y, scene.render.border_max_y = 0.5, 1.0
    driven.sync()
    frame, state = viewport_image(driven, fake_region(rw, rh), region_data)
    assert state.border == (64, 66, 112, 102) and frame.region == (64, 66, 112, 102)
    assert frame.color.shape == (36, 48, 4)
    assert_same_image(frame.color, f12_image(scene)[0:36, 24:72])


def test_viewport_border_outside_the_camera_and_one_that_covers_nothing(startup_view):
    driven, scene = startup_view
    window = np.array(tessera.perspective(0.9, 4 / 3, 0.1, 100.0))
    view = np.array(tessera.look_at((0.0, -7.0, 1.0), (0.0, 0.0, 0.0)))
    space = types.SimpleNamespace(use_render_border=True, render_border_min_x=0.5, render_border_max_x=1.0,
                                  render_border_min_y=0.0, render_border_max_y=0.5)
    frame, state = viewport_image(driven, fake_region(80, 60), fake_view(view, window), space)
    assert state.border == (40, 0, 80, 30) and frame.color.shape == (30, 40, 4)
    space.render_border_max_x = 0.5
    deps = bpy.context.evaluated_depsgraph_get()
    state = camera_mod.view_state(fake_region(80, 60), fake_view(view, window), space, scene, deps, 1.0)
    assert state.border == ()
    assert not driven.session.request_view(state) and driven.session.frame() is None


def test_preview_divisor_and_resolution_scale(startup_view):
    driven, scene = startup_view
    scene.tessera.viewport_resolution_scale = 0.5
    driven.session.read_settings(scene)                      # what every view_draw does
    assert driven.session.divisor(1) == 2.0 and driven.session.divisor(2) == 4.0
    assert camera_mod.render_size(1280, 720, 2.0) == (640, 360)
    assert camera_mod.render_size(1279, 719, 2.0) == (640, 360)
    window = np.array(tessera.perspective(0.9, 16 / 9, 0.1, 100.0))
    view = np.array(tessera.look_at((0.0, -7.0, 1.0), (0.0, 0.0, 0.0)))
    session = driven.session
    deps = bpy.context.evaluated_depsgraph_get()
    space = types.SimpleNamespace(use_render_border=False)
    first = camera_mod.view_state(fake_region(128, 72), fake_view(view, window), space, scene, deps, 2.0)
    assert first.size == (64, 36)
    assert session.request_view(first, now=100.0)
    assert not session.request_view(first, now=100.01)       # the same view: no new request
    moved = camera_mod.view_state(fake_region(128, 72), fake_view(view @ np.diag([1, 1, 1.01, 1]), window),
                                  space, scene, deps, 2.0)
    seen = []
    session.worker._on_frame = seen.append
    assert session.request_view(moved, now=100.05)           # moving: a coarse frame first
    session.worker.wait(timeout=60)
    assert seen and seen[0].samples == 0 and seen[0].size == (32, 18)


def test_closing_before_the_first_image_and_many_resizes(startup_view):
    driven, scene = startup_view
    window = np.array(tessera.perspective(0.9, 4 / 3, 0.1, 100.0))
    view = np.array(tessera.look_at((0.0, -7.0, 1.0), (0.0, 0.0, 0.0)))
    deps = bpy.context.evaluated_depsgraph_get()
    space = types.SimpleNamespace(use_render_border=False)
    session = driven.session
    for i in range(100):                                     # resizing the area again and again
        w, h = 40 + (i * 37) % 300, 30 + (i * 53) % 200
        window = window.copy()
        window[0, 0] = window[1, 1] * h / w
        session.request_view(camera_mod.view_state(fake_region(w, h), fake_view(view, window), space, scene,
                                                   deps, 1.0))
    last = session.worker.wait(timeout=120)
    assert last.generation == session.worker.generation and last.size == (w, h)
    assert session.worker.dropped + session.worker.cancelled >= 50
    session.request_view(camera_mod.view_state(fake_region(640, 480), fake_view(view @ tessera.look_at((0.0, -0.1, 0.0), (0.0, 1.0, 0.0)), window),
                                               space, scene, deps, 1.0))
    worker = session.worker
    session.close()                                          # leaving Rendered mode mid-render
    worker._thread.join(30)
    assert not worker.alive


def test_deleting_an_object_the_worker_is_drawing(driven):
    big = cube("Big", (0, 0, 0), size=2.0)
    mod = big.modifiers.new("sub", "SUBSURF")
    mod.levels = mod.render_levels = 6
    small = cube("Small", (0, 0, 0), size=0.2)
    bpy.context.scene.render.film_transparent = True
    driven.sync()
    scene = bpy.context.scene
    window = np.array(tessera.perspective(0.9, 4 / 3, 0.1, 100.0))
    view = np.array(tessera.look_at((0.0, -7.0, 1.0), (0.0, 0.0, 0.0)))
    deps = bpy.context.evaluated_depsgraph_get()
    space = types.SimpleNamespace(use_render_border=False)
    state = camera_mod.view_state(fake_region(320, 240), fake_view(view, window), space, scene, deps, 1.0)
    driven.session.request_view(state)
    bpy.data.objects.remove(big)                             # while the worker renders it
    driven.sync()
    assert set(scene_meshes(driven.session)) == {"Small"}
    driven.session.request_view(state)
    frame = driven.session.worker.wait(timeout=120)
    assert frame.generation == driven.session.worker.generation
    covered = frame.color[..., 3] > 0
    assert 0 < covered.mean() < 0.05                         # only the small cube is left
    del small


def test_f12_while_the_viewport_renders_gives_the_f12_image(startup_view, tmp_path):
    driven, scene = startup_view
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 120, 90, 100
    scene.tessera.aa = "NONE"
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.image_settings.color_depth = "32"
    alone = f12_image(scene)
    window = np.array(tessera.perspective(0.9, 4 / 3, 0.1, 100.0))
    view = np.array(tessera.look_at((0.0, -7.0, 1.0), (0.0, 0.0, 0.0)))
    deps = bpy.context.evaluated_depsgraph_get()
    space = types.SimpleNamespace(use_render_border=False)
    scene.tessera.viewport_samples = 64
    driven.session.read_settings(scene)
    state = camera_mod.view_state(fake_region(640, 480), fake_view(view, window), space, scene, deps, 1.0)
    driven.session.request_view(state)
    scene.render.filepath = str(tmp_path / "f12.exr")
    bpy.ops.render.render(write_still=True)                  # F12 on the main thread, the worker busy beside it
    assert driven.session.worker.busy()
    import OpenImageIO as oiio  # noqa: PLC0415
    written = oiio.ImageBuf(str(tmp_path / "f12.exr")).get_pixels(oiio.FLOAT)
    assert np.allclose(written, alone, atol=1e-6)            # what F12 wrote is the image rendered alone
    driven.session.worker.wait(timeout=300)
    assert driven.session.worker.error() is None
    assert math.isfinite(float(driven.session.worker.latest().color.sum()))


def test_undo_rebuilds_the_scene(startup_view):
    driven, scene = startup_view
    bpy.ops.ed.undo_push(message="before the move")
    bpy.data.objects["Cube"].location.x = 3.0
    bpy.ops.ed.undo_push(message="moved")
    driven.sync()
    assert scene_meshes(driven.session)["Cube"].matrix[0, 3] == pytest.approx(3.0)
    before = driven.session.sync.generation
    driven.stats.clear()
    assert bpy.ops.ed.undo() == {"FINISHED"}                # every datablock is replaced
    driven.session.update(bpy.context.evaluated_depsgraph_get())
    paths = [s.path for s in driven.stats] + [driven.session.sync.stats.path]
    assert "full" in paths and driven.session.sync.generation > before, paths
    assert scene_meshes(driven.session)["Cube"].matrix[0, 3] == pytest.approx(0.0)


def test_quad_view_regions_render_each_their_own_view(startup_view):
    driven, scene = startup_view
    window = np.array(tessera.perspective(0.9, 4 / 3, 0.1, 100.0))
    deps = bpy.context.evaluated_depsgraph_get()
    space = types.SimpleNamespace(use_render_border=False)
    eyes = [(0.0, -7.0, 1.0), (7.0, 0.0, 1.0), (0.0, 0.1, 8.0), (-5.0, -5.0, 3.0)]
    states = [camera_mod.view_state(fake_region(64, 48), fake_view(tessera.look_at(e, (0, 0, 0)), window), space,
                                    scene, deps, 1.0) for e in eyes]
    for _ in range(3):                                       # Blender draws the four regions in turn, again and again
        for key, state in enumerate(states):
            driven.session.request_view(state, region=key)
    frames = [driven.session.region(key).worker.wait(timeout=120) for key in range(4)]
    assert len(driven.session.regions) == 4
    for key, (frame, state) in enumerate(zip(frames, states)):
        assert frame.final and driven.session.region(key).worker.generation == 1   # asked once each
        tscene = copy.copy(driven.session.sync.scene)
        tscene.camera = state.camera()
        alone = tessera.render(tscene, tessera.RenderSettings(width=64, height=48,
                                                              background=driven.session.sync.background))
        assert np.array_equal(frame.color, alone.color)
    assert not np.array_equal(frames[0].color, frames[1].color)


def test_hiding_an_object_and_film_transparent_are_seen(driven):
    a, b = cube("A", (-1, 0, 0)), cube("B", (1, 0, 0))
    driven.sync()
    a.hide_set(True)                                         # the eye icon: a bare Scene update
    driven.sync()
    assert set(scene_meshes(driven.session)) == {"B"}
    a.hide_set(False)
    driven.sync()
    assert set(scene_meshes(driven.session)) == {"A", "B"}
    bpy.context.scene.render.film_transparent = not bpy.context.scene.render.film_transparent
    driven.sync()
    assert driven.session.sync.background[3] == (0.0 if bpy.context.scene.render.film_transparent else 1.0)
    del b


def geometry_nodes(obj, name):
    """A Geometry Nodes modifier on ``obj`` with an empty tree: (tree, group input, group output)."""
    tree = bpy.data.node_groups.new(name, "GeometryNodeTree")
    tree.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    tree.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    obj.modifiers.new("gn", "NODES").node_group = tree
    return tree, tree.nodes.new("NodeGroupInput"), tree.nodes.new("NodeGroupOutput")


def test_a_geometry_nodes_edit_beside_a_material_edit_reads_the_mesh(driven):
    a = cube("A", (0, 0, 0))
    tree, inp, out = geometry_nodes(a, "Move")
    move = tree.nodes.new("GeometryNodeTransform")
    tree.links.new(inp.outputs[0], move.inputs[0])
    tree.links.new(move.outputs[0], out.inputs[0])
    mat = bpy.data.materials.new("M")
    a.data.materials.append(mat)
    driven.sync()
    move.inputs["Translation"].default_value = (0.0, 0.0, 5.0)
    set_base_color(mat, (0.2, 0.4, 0.6, 1.0))               # in the same batch
    stats = driven.sync()
    assert "A" in stats.meshes_read
    assert scene_meshes(driven.session)["A"].positions[:, 2].min() == pytest.approx(4.5)


def test_moving_an_object_moves_its_geometry_nodes_instances(driven):
    b = cube("B", (0, 0, 0))
    point = cube("Point", (0, 5, 0), size=0.2)
    tree, inp, out = geometry_nodes(b, "Inst")
    info = tree.nodes.new("GeometryNodeObjectInfo")
    info.inputs["Object"].default_value = point
    on_points = tree.nodes.new("GeometryNodeInstanceOnPoints")
    tree.links.new(inp.outputs[0], on_points.inputs["Points"])
    tree.links.new(info.outputs["Geometry"], on_points.inputs["Instance"])
    tree.links.new(on_points.outputs[0], out.inputs[0])
    driven.sync()
    instances = [m for m in driven.session.sync.scene.meshes if m.key[0] == "B"]
    assert len(instances) == 8
    before = sorted(m.matrix[0, 3] for m in instances)
    b.location.x += 7.0
    stats = driven.sync()
    assert stats.path == "walk"
    after = sorted(m.matrix[0, 3] for m in driven.session.sync.scene.meshes if m.key[0] == "B")
    assert after == pytest.approx([x + 7.0 for x in before])


def test_a_failed_sync_is_not_forgotten_by_the_next_move(driven, monkeypatch):
    a, b = cube("A", (0, 0, 0)), cube("B", (3, 0, 0))
    driven.sync()
    real = export.build_meshes

    def failing(*args, **kwargs):
        raise ValueError("simulated: a mesh core rejects")
    monkeypatch.setattr(export, "build_meshes", failing)
    a.data.vertices[0].co.z += 2.0
    a.data.update()
    driven.sync()
    assert driven.session.error == "simulated: a mesh core rejects"
    monkeypatch.setattr(export, "build_meshes", real)
    b.location.x = 4.0                                       # a move alone, after the failure
    driven.sync()
    assert driven.session.error is None
    assert scene_meshes(driven.session)["A"].positions[:, 2].max() == pytest.approx(1.5)   # 0.5 before the edit
    assert scene_meshes(driven.session)["B"].matrix[0, 3] == pytest.approx(4.0)


def test_the_material_s_uv_map_is_followed(driven):
    a = cube("A", (0, 0, 0))
    me = a.data
    for name, value in (("U1", 0.25), ("U2", 0.75)):
        layer = me.uv_layers.new(name=name)
        for loop in layer.data:
            loop.uv = (value, value)
    mat = bpy.data.materials.new("Tex")
    if mat.node_tree is None:                                # 4.2: a new material has no node tree yet
        mat.use_nodes = True
    a.data.materials.append(mat)
    tree = mat.node_tree
    bsdf = next(n for n in tree.nodes if n.type == "BSDF_PRINCIPLED")
    image = bpy.data.images.new("checker", 4, 4)
    tex = tree.nodes.new("ShaderNodeTexImage")
    tex.image = image
    uvmap = tree.nodes.new("ShaderNodeUVMap")
    uvmap.uv_map = "U1"
    tree.links.new(uvmap.outputs["UV"], tex.inputs["Vector"])
    tree.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    driven.sync()
    assert scene_meshes(driven.session)["A"].uvs.max() == pytest.approx(0.25)
    uvmap.uv_map = "U2"
    driven.sync()
    assert scene_meshes(driven.session)["A"].uvs.max() == pytest.approx(0.75)
