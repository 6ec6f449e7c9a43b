"""The data passes of one frame side by side: docs/passes.png (the README's picture).

    .venv/bin/python bench/passes_figure.py [--out docs/passes.png]

sample_blends/instanced_grid.blend (collection and geometry-nodes instances, textured
crates) with the camera keyed to move and the sphere field turning, so that the Vector
pass shows camera and object motion; frame 2 is rendered at 480x360, MSAA 8, through
tessera_tools.render_frames with every pass, and each pass drawn from its .npz array:
ids in colours hashed from the id, normals as 0.5 + 0.5 n, depth and distance on a log
scale, the Vector pass's backward motion as hue (direction) and value (length), and
Cryptomatte's rank-0 object with its coverage as brightness (the edges show the MSAA
fractions).
"""
import argparse
import colorsys
import os
import sys
import tempfile

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[:0] = [os.path.join(REPO, "tools"), REPO]

import bpy  # noqa: E402
import numpy as np  # noqa: E402

from tessera_addon.session import ensure_registered  # noqa: E402
from tessera_tools.render_frames import render_frames  # noqa: E402

PASSES = ("depth,distance,normal,normal_camera,uv,object_index,material_index,instance,alpha,vector,"
          "cryptomatte")


def animated_copy(folder):
    """instanced_grid with the camera moving and the sphere field turning over frames 1-3, and
    every object and material its own pass_index."""
    bpy.ops.wm.open_mainfile(filepath=os.path.join(REPO, "sample_blends", "instanced_grid.blend"))
    scene = bpy.context.scene
    cam = scene.camera
    for frame, dx in ((1, -0.15), (2, 0.0), (3, 0.15)):
        cam.location.x += dx
        cam.keyframe_insert("location", frame=frame)
        cam.location.x -= dx
    field = bpy.data.objects["SphereField"]
    for frame, angle in ((1, -0.06), (2, 0.0), (3, 0.06)):
        field.rotation_euler.z = angle
        field.keyframe_insert("rotation_euler", frame=frame)
    for i, obj in enumerate(sorted((o for o in bpy.data.objects if o.type == "MESH"), key=lambda o: o.name)):
        obj.pass_index = 1 + i                  # the file leaves them 0: give the index passes something to show
    for i, mat in enumerate(sorted(bpy.data.materials, key=lambda m: m.name)):
        mat.pass_index = 1 + i
    path = os.path.join(folder, "instanced_grid_moving.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path, copy=True)
    return path


def id_colours(ids, background=0):
    """Each id its own colour (golden-ratio hues), background black."""
    ids = np.asarray(ids, np.int64)
    hue = (ids * 0.6180339887) % 1.0
    rgb = np.stack([np.vectorize(lambda h, k=k: colorsys.hsv_to_rgb(h, 0.65, 0.95)[k])(hue) for k in range(3)], -1)
    rgb[ids == background] = 0
    return rgb


def log_scale(values):
    finite = np.isfinite(values) & (values < 1e9)
    out = np.zeros(values.shape)
    if finite.any():
        v = np.log(values[finite])
        out[finite] = 1 - (v - v.min()) / max(v.max() - v.min(), 1e-9)
    return out


def flow_colours(vector):
    dx, dy = vector[..., 0], vector[..., 1]
    length = np.hypot(dx, dy)
    hue = (np.arctan2(dy, dx) / (2 * np.pi)) % 1.0
    value = np.clip(length / max(np.percentile(length, 99), 1e-6), 0, 1)
    rgb = np.stack([np.vectorize(lambda h, v, k=k: colorsys.hsv_to_rgb(h, 0.9, v)[k])(hue, value) for k in range(3)], -1)
    return rgb


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=os.path.join(REPO, "docs", "passes.png"))
    args = ap.parse_args(argv)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ensure_registered()
    with tempfile.TemporaryDirectory() as folder:
        blend = animated_copy(folder)
        render_frames(blend, [2], os.path.join(folder, "frame_####.exr"), PASSES,
                      {"width": 480, "height": 360, "aa": "MSAA", "aa_samples": 8})
        a = dict(np.load(os.path.join(folder, "frame_0002.npz")))
    colour = np.clip(a["color"][..., :3], 0, 1) ** (1 / 2.2)
    names, rank0 = np.unique(a["CryptoObject_ids"][..., 0].view(np.uint32), return_inverse=True)
    crypto_rank0 = id_colours(rank0.reshape(a["color"].shape[:2]) * 7 + 3)   # each name its own colour
    crypto = crypto_rank0 * a["CryptoObject_coverage"][..., :1]
    panels = [
        ("Combined (MSAA 8)", colour),
        ("Depth (axial z, log)", log_scale(a["depth"])),
        ("Distance (to the camera centre, log)", log_scale(a["distance"])),
        ("Normal (world)", 0.5 + 0.5 * a["normal"]),
        ("NormalCamera", 0.5 + 0.5 * a["normal_camera"]),
        ("UV", np.concatenate([a["uv"] % 1.0, np.zeros(a["uv"].shape[:2] + (1,))], -1)),
        ("Object Index", id_colours(a["object_index"])),
        ("Material Index", id_colours(a["material_index"])),
        ("Instance ID", id_colours(a["instance"])),
        ("Vector (motion to the previous frame)", flow_colours(a["vector"])),
        ("CryptoObject (rank 0 x coverage)", crypto),
        ("Alpha", a["alpha"]),
    ]
    fig, axes = plt.subplots(3, 4, figsize=(16, 9.6))
    for ax, (title, image) in zip(axes.ravel(), panels):
        ax.imshow(image, cmap="gray" if np.ndim(image) == 2 else None, vmin=0, vmax=1, interpolation="nearest")
        ax.set_title(title, fontsize=11)
        ax.axis("off")
    fig.suptitle("Tessera's passes of one frame (instanced_grid, camera and sphere field moving), one rasterization",
                 fontsize=13)
    fig.tight_layout()
    fig.savefig(args.out, dpi=80)
    print(f"wrote {args.out}")
    sys.stdout.flush()
    os._exit(0)   # bpy 4.2 segfaults at exit once the add-on is registered; 5.x is fine either way


if __name__ == "__main__":
    main()
