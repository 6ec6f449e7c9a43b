"""Workbench's viewport drawing, timed headless: the peer of Tessera's Rendered mode.

    .venv/bin/python bench/viewport_workbench.py [--size 1280x720] [--frames 24] [--no-sphere]

Only Blender 5.2 and later can draw without a window (``gpu.init()``); this runs
under .venv (bpy 5.3). Each frame is
``GPUOffScreen.draw_view3d(scene, view_layer, view3d, region, view, projection,
do_color_management=True)``: the scene drawn as a 3D view in Solid shading
(Workbench) would draw it, with the Workbench settings F12 uses (scene.display.shading),
overlays off, into an offscreen of the frame's size.
The 3D view and its region come from the file's screens (``bpy.data.screens``),
which exist headless; only their settings are used, the offscreen sets the size.
``bpy.ops.render.opengl`` is no alternative: headless it refuses ("Cannot use
OpenGL render in background mode"), with or without a context override.

GPU work is asynchronous, so each frame ends with a read that waits for it:
one pixel (what a viewport's frame costs: it is drawn, never read back) or the
whole colour texture (``texture_color.read()``, as a render to memory would).
The view changes a little every frame (an orbit), as in a viewport being
navigated: redrawing an unchanged view costs a fraction of that (Blender reuses
what it drew), which is not what navigating costs. Workbench's viewport
anti-aliasing follows the user preference ``preferences.system.viewport_aa``
(not scene.display.viewport_aa, which made no difference here): interactively
one sample is drawn per redraw and accumulated while the view rests, but
offscreen every call draws all of them. Rows are timed with 'OFF' (one sample:
a redraw while navigating) and with '8' (Blender's default: a settled frame).
The first frames, which compile shaders and build the draw caches, are not
counted.

Importable: ``workbench_frame_times`` (bench/viewport.py uses it) and ``orbit_views``.
"""
from __future__ import annotations

import argparse
import glob
import math
import os
import statistics
import sys
import tempfile
import time

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="tessera-bench-user-"))

import bpy  # noqa: E402
from mathutils import Matrix  # noqa: E402

SAMPLES = sorted(glob.glob(os.path.join(REPO, "sample_blends", "*.blend")))
WARMUP_FRAMES = 2


def _gpu():
    import gpu  # noqa: PLC0415 - raises SystemError before Blender 5.2 without a window
    gpu.init()
    return gpu


def view3d_and_region():
    """A 3D view of the current file's screens and its WINDOW region (the active window's
    screen first)."""
    window = bpy.context.window
    screens = ([window.screen] if window is not None else []) + list(bpy.data.screens)
    for screen in screens:
        for area in screen.areas:
            if area.type == 'VIEW_3D':
                region = next(r for r in area.regions if r.type == 'WINDOW')
                return area.spaces.active, region
    raise RuntimeError("the file has no 3D view in any screen")


# The Workbench settings F12 uses (scene.display.shading) that also shape a Solid view, so the
# viewport draws what bench/blender_f12.py's Workbench renders (object outlines included or not).
SHADING_FROM_SCENE = ("light", "color_type", "single_color", "show_object_outline",
                      "show_cavity", "show_shadows", "show_specular_highlight", "show_xray",
                      "show_backface_culling", "use_dof")


def _use_solid_shading(view3d, scene):
    """Solid shading (Workbench) as a 3D view shows it by default, Studio lighting and material
    colours (the sample files' own F12 settings are Flat, for unlit comparisons), with the
    scene's other Workbench settings; no overlays."""
    shading = view3d.shading
    shading.type = 'SOLID'
    for name in SHADING_FROM_SCENE:
        setattr(shading, name, getattr(scene.display.shading, name))
    shading.light, shading.color_type = 'STUDIO', 'MATERIAL'
    view3d.overlay.show_overlays = False


def _camera_matrices(scene, width: int, height: int):
    depsgraph = bpy.context.evaluated_depsgraph_get()
    cam = scene.camera
    view = np.array(cam.matrix_world.inverted())
    projection = np.array(cam.calc_matrix_camera(depsgraph, x=width, y=height))
    return view, projection


def _scene_centre(scene) -> np.ndarray:
    corners = [np.array(obj.matrix_world) @ np.array((*c, 1.0))
               for obj in scene.objects if obj.type == 'MESH' for c in obj.bound_box]
    if not corners:
        return np.zeros(3)
    corners = np.array(corners)[:, :3]
    return (corners.min(axis=0) + corners.max(axis=0)) / 2


def orbit_views(view, projection, centre, count: int, step_degrees: float = 0.5):
    """``count`` views: ``view`` turned by ``step_degrees`` more each frame about the world's
    z axis through ``centre``, all with ``projection``."""
    to_centre, back = np.eye(4), np.eye(4)
    to_centre[:3, 3], back[:3, 3] = -np.asarray(centre), centre
    views = []
    for i in range(count):
        a = math.radians(step_degrees * i)
        turn = np.eye(4)
        turn[:2, :2] = ((math.cos(a), -math.sin(a)), (math.sin(a), math.cos(a)))
        views.append((view @ back @ turn @ to_centre, projection))
    return views


def camera_orbit(scene, width: int, height: int, count: int):
    """Views orbiting the scene's centre from its camera."""
    view, projection = _camera_matrices(scene, width, height)
    return orbit_views(view, projection, _scene_centre(scene), count)


def _load(blend_path, build):
    if blend_path is None:
        bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    else:
        bpy.ops.wm.open_mainfile(filepath=blend_path)
    if build is not None:
        build()


def workbench_frame_times(blend_path_or_None, width, height, views, build=None, read_back=False,
                          cpu_seconds=None, viewport_aa='OFF'):
    """Seconds per drawn frame, one per view after the warm-up frames.

    Opens ``blend_path_or_None`` (None: an empty file), calls ``build()`` if given, and draws
    every ``(view_matrix, projection_matrix)`` of ``views`` (4x4 arrays; a callable
    ``views(scene)`` is called once the scene is loaded, for views that depend on it) with
    Workbench at ``width`` x ``height``. Each frame waits for the GPU by reading one pixel, or
    the whole colour texture with ``read_back``. A list given as ``cpu_seconds`` receives each
    counted frame's process CPU time (llvmpipe's threads included: steadier than the wall clock
    on a shared machine). ``viewport_aa`` is the user preference Workbench's viewport
    anti-aliasing follows (preferences.system.viewport_aa, Blender's default '8'): offscreen,
    every sample is drawn in each call, so '8' costs about 4-5x 'OFF' (one sample, no filter,
    what a viewport draws on each redraw while it is navigated).
    """
    gpu = _gpu()
    _load(blend_path_or_None, build)
    scene, view_layer = bpy.context.scene, bpy.context.view_layer
    view3d, region = view3d_and_region()
    _use_solid_shading(view3d, scene)
    if callable(views):
        views = views(scene)
    system = bpy.context.preferences.system
    saved_aa, system.viewport_aa = system.viewport_aa, viewport_aa
    offscreen = gpu.types.GPUOffScreen(width, height)
    try:
        def draw(view, projection):
            offscreen.draw_view3d(scene, view_layer, view3d, region, Matrix(view.tolist()),
                                  Matrix(projection.tolist()), do_color_management=True)
            if read_back:
                offscreen.texture_color.read()
            else:
                with offscreen.bind():
                    gpu.state.active_framebuffer_get().read_color(0, 0, 1, 1, 4, 0, 'FLOAT')

        for view, projection in views[:WARMUP_FRAMES]:
            draw(view, projection)
        times = []
        for view, projection in views:
            start, cpu_start = time.perf_counter(), time.process_time()
            draw(view, projection)
            times.append(time.perf_counter() - start)
            if cpu_seconds is not None:
                cpu_seconds.append(time.process_time() - cpu_start)
        return times
    finally:
        offscreen.free()
        system.viewport_aa = saved_aa


def sphere_scene():
    """bench/blender_f12.py's 1M-triangle sphere, in the current file."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import blender_f12  # noqa: PLC0415 - imports tessera, only needed for this row
    blender_f12.build_scene("sphere")


def camera_only_scene():
    """Nothing to draw but the background: Workbench's floor, what any frame costs."""
    scene = bpy.context.scene
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    scene.camera = cam
    cam.location, cam.rotation_euler = (0.0, -6.0, 1.0), (1.4, 0.0, 0.0)


def rows(include_sphere: bool):
    """(label, blend path or None, build or None) of every row."""
    listed = [("empty (camera only)", None, camera_only_scene)]
    listed += [(os.path.basename(p), p, None) for p in SAMPLES]
    if include_sphere:
        listed.append(("1M-triangle sphere", None, sphere_scene))
    return listed


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", default="1280x720")
    parser.add_argument("--frames", type=int, default=24)
    parser.add_argument("--no-sphere", action="store_true")
    args = parser.parse_args(argv)
    width, height = map(int, args.size.split("x"))
    print(f"Workbench viewport (draw_view3d, Solid, no overlays) at {width}x{height}, {args.frames} frames "
          f"orbiting; median ms per frame, wall clock (process CPU); viewport_aa OFF and 8")
    print(f"{'row':<28} {'OFF, 1-pixel wait':>20} {'OFF, full read':>17} {'8, 1-pixel wait':>20}")
    for label, path, build in rows(not args.no_sphere):
        cells = []
        for aa, read_back in (('OFF', False), ('OFF', True), ('8', False)):
            cpu = []
            times = workbench_frame_times(
                path, width, height, lambda scene: camera_orbit(scene, width, height, args.frames),
                build=build, read_back=read_back, cpu_seconds=cpu, viewport_aa=aa)
            cells.append(f"{statistics.median(times) * 1e3:.1f} ({statistics.median(cpu) * 1e3:.0f})")
        print(f"{label:<28} {cells[0]:>20} {cells[1]:>17} {cells[2]:>20}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
