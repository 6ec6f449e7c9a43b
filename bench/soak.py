"""Soak test: hundreds of frames of varied scenes in one Blender process.

    .venv/bin/python bench/soak.py [--frames 300] [--zip dist/tessera-0.1.0.zip] [--max-growth-mb 64]

Each round opens a file, renders and moves on, the way a long session or a
data-set script does: the sample .blend files; files written here with a
different 1024x1024 image texture each (the texture cache must let them go);
two view layers with a holdout collection; a TAA animation of a moving cube;
point clouds, volumes and hair (warned, not rendered); stereo; a mesh with NaN
vertices; and a render interrupted by Ctrl-C. The resident memory (RSS) is
read after every render. The files are rendered in rounds, each file once a
round; the first round warms up (Blender's and Python's own first-use
allocations), so the growth is measured from the median RSS of the second
round to that of the last round. It prints the frames, failures, time and
those figures, and exits 1 if a frame crashed or failed when it should not
have, or if RSS grew by more than --max-growth-mb.
"""
from __future__ import annotations

import argparse
import math
import os
import pathlib
import signal
import statistics
import sys
import tempfile
import threading
import time

REPO = pathlib.Path(__file__).resolve().parents[1]
os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="tessera-soak-user-"))

import bpy  # noqa: E402
import numpy as np  # noqa: E402
import OpenImageIO as oiio  # noqa: E402


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS"):
                return int(line.split()[1]) / 1024
    return float("nan")


def new_file(width=160, height=120):
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    scene = bpy.context.scene
    scene.render.engine = "TESSERA"
    scene.render.resolution_x, scene.render.resolution_y = width, height
    scene.render.resolution_percentage = 100
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    scene.camera = cam
    cam.location, cam.rotation_euler = (0, -7, 1), (math.pi / 2, 0, 0)
    light = bpy.data.objects.new("Light", bpy.data.lights.new("Light", "POINT"))
    light.data.energy = 1000
    light.location = (2, -4, 4)
    scene.collection.objects.link(light)
    return scene


def textured_cube(image):
    bpy.ops.mesh.primitive_cube_add(location=(0, 0, 1))
    mat = bpy.data.materials.new("Tex")
    if bpy.app.version < (5, 0, 0):
        mat.use_nodes = True
    nt = mat.node_tree
    node = nt.nodes.new("ShaderNodeTexImage")
    node.image = image
    nt.links.new(node.outputs["Color"], nt.nodes["Principled BSDF"].inputs["Base Color"])
    bpy.context.active_object.data.materials.append(mat)


def write_texture(path, seed):
    rng = np.random.default_rng(seed)
    out = oiio.ImageOutput.create(path)
    out.open(path, oiio.ImageSpec(1024, 1024, 3, "uint8"))
    out.write_image(rng.integers(0, 255, (1024, 1024, 3), dtype=np.uint8))
    out.close()


def build_files(folder: pathlib.Path) -> list:
    """(name, path, how to render) of the generated files."""
    files = []
    for i in range(6):
        tex = folder / f"tex{i}.png"
        write_texture(str(tex), i)
        new_file()
        textured_cube(bpy.data.images.load(str(tex)))
        files.append((f"textured{i}", folder / f"textured{i}.blend", "still"))
        bpy.ops.wm.save_as_mainfile(filepath=str(files[-1][1]))

    scene = new_file()
    bpy.ops.mesh.primitive_cube_add(location=(-1.5, 0, 1))
    coll = bpy.data.collections.new("Held")
    scene.collection.children.link(coll)
    bpy.ops.mesh.primitive_uv_sphere_add(location=(1.5, 0, 1))
    sphere = bpy.context.active_object
    for c in list(sphere.users_collection):
        c.objects.unlink(sphere)
    coll.objects.link(sphere)
    scene.view_layers.new("Second")
    scene.view_layers[0].layer_collection.children["Held"].holdout = True
    files.append(("layers+holdout", folder / "layers.blend", "still"))
    bpy.ops.wm.save_as_mainfile(filepath=str(files[-1][1]))

    scene = new_file()
    bpy.ops.mesh.primitive_cube_add()
    cube = bpy.context.active_object
    for frame, x in ((1, -2.0), (3, 2.0)):
        cube.location.x = x
        cube.keyframe_insert("location", frame=frame)
    scene.frame_start, scene.frame_end = 1, 3
    scene.tessera.aa, scene.tessera.aa_samples = "TAA", 4
    files.append(("taa animation", folder / "taa.blend", "animation"))
    bpy.ops.wm.save_as_mainfile(filepath=str(files[-1][1]))

    scene = new_file()
    bpy.ops.mesh.primitive_cube_add()
    hair = bpy.data.objects.new("Hair", bpy.data.hair_curves.new("Hair"))
    hair.data.add_curves([4])
    scene.collection.objects.link(hair)
    bpy.ops.object.volume_add()
    scene.render.use_multiview = True
    scene.render.views_format = "STEREO_3D"
    files.append(("hair, volume, stereo", folder / "unsupported.blend", "still"))
    bpy.ops.wm.save_as_mainfile(filepath=str(files[-1][1]))

    new_file()
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=8, y_subdivisions=8, size=3, rotation=(1.4, 0, 0))
    bpy.context.active_object.data.vertices[10].co = (float("nan"), 0, 0)
    files.append(("nan vertex", folder / "nan.blend", "still"))
    bpy.ops.wm.save_as_mainfile(filepath=str(files[-1][1]))

    new_file(1920, 1080)
    bpy.ops.mesh.primitive_uv_sphere_add(segments=256, ring_count=128, location=(0, 0, 1))
    # TAA's 16 sub-frames last about a second, so the Ctrl-C sent 0.1 s after render_pre always
    # lands inside the render: an MSAA frame of this sphere (0.15 s) sometimes ended first, and the
    # signal then reached Python only after the render, outside it
    bpy.context.scene.tessera.aa, bpy.context.scene.tessera.aa_samples = "TAA", 16
    files.append(("ctrl-c", folder / "interrupt.blend", "interrupt"))
    bpy.ops.wm.save_as_mainfile(filepath=str(files[-1][1]))

    for blend in sorted((REPO / "sample_blends").glob("*.blend")):
        files.append((blend.stem, blend, "still"))
    return files


def render(path: pathlib.Path, how: str, out: pathlib.Path) -> tuple:
    """(frames rendered, failed as expected?) for one file."""
    bpy.ops.wm.open_mainfile(filepath=str(path))
    scene = bpy.context.scene
    scene.render.engine = "TESSERA"
    scene.render.resolution_percentage = 50 if scene.render.resolution_x > 640 and how != "interrupt" else 100
    scene.render.filepath = str(out / "frame_")
    scene.render.image_settings.file_format = "PNG"
    if how == "animation":
        bpy.ops.render.render(animation=True)
        return scene.frame_end - scene.frame_start + 1, False
    if how == "interrupt":
        timers = []

        def interrupt_soon(*_args):
            timers.append(threading.Timer(0.1, lambda: os.kill(os.getpid(), signal.SIGINT)))
            timers[-1].start()

        bpy.app.handlers.render_pre.append(interrupt_soon)
        try:
            bpy.ops.render.render(write_still=True)
        except RuntimeError as e:
            return 1, "interrupted" in str(e)
        finally:
            bpy.app.handlers.render_pre.remove(interrupt_soon)
            for timer in timers:     # a render that finished first must not be interrupted afterwards
                timer.cancel()
        return 1, False
    bpy.ops.render.render(write_still=True)
    return 1, False


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--frames", type=int, default=300)
    p.add_argument("--zip", default=str(REPO / "dist" / "tessera-0.1.0.zip"))
    p.add_argument("--max-growth-mb", type=float, default=64.0)
    args = p.parse_args(argv)
    bpy.ops.extensions.package_install_files(filepath=args.zip, repo="user_default", enable_on_install=True)
    work = pathlib.Path(tempfile.mkdtemp(prefix="tessera-soak-"))
    files = build_files(work)
    rounds, failures, frames, interrupts = [], [], 0, 0
    start = time.perf_counter()
    i = 0
    while frames < args.frames or len(rounds) < 3 or len(rounds[-1]) < len(files):
        name, path, how = files[i % len(files)]
        if i % len(files) == 0:
            rounds.append([])
        i += 1
        try:
            n, interrupted = render(path, how, work)
            frames += n
            interrupts += interrupted
            if how == "interrupt" and not interrupted:
                failures.append(f"{name}: the Ctrl-C did not cancel the render")
        except RuntimeError as e:
            frames += 1
            failures.append(f"{name}: {str(e).strip()}")
        rounds[-1].append(rss_mb())
    seconds = time.perf_counter() - start
    second, last = statistics.median(rounds[1]), statistics.median(rounds[-1])
    print(f"soak: {frames} frames from {i} renders ({len(rounds)} rounds of {len(files)} files) in {seconds:.0f} s; "
          f"{interrupts} interrupted by Ctrl-C as planned; {len(failures)} unexpected failures")
    print(f"soak: RSS (MB) first render {rounds[0][0]:.0f}, median of round 1 {statistics.median(rounds[0]):.0f}, "
          f"round 2 {second:.0f}, last round {last:.0f} (growth from round 2 {last - second:+.0f}), "
          f"max {max(max(r) for r in rounds):.0f}")
    for f in failures[:10]:
        print("  failed:", f)
    ok = not failures and last - second <= args.max_growth_mb
    print("soak:", "PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
