"""Fingerprints of rendered images, to show that a change leaves them bit-identical.

    .venv/bin/python scripts/image_fingerprints.py --save before.json
    ... change the code, rebuild ...
    .venv/bin/python scripts/image_fingerprints.py --compare before.json

Renders, with the installed extension (dist/tessera-0.1.0.zip), every sample
.blend at 160x120 in each AA mode and shading mode with the Depth, Normal and UV
passes, and core's demo scene through ``tessera.render``; the fingerprint of an
image is the SHA-256 of its float32 pixels (every layer and pass of a
multilayer EXR). --compare prints each image that differs and exits 1 if any.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import pathlib
import sys
import tempfile

REPO = pathlib.Path(__file__).resolve().parents[1]
os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="tessera-fingerprint-user-"))

import bpy  # noqa: E402
import numpy as np  # noqa: E402
import OpenImageIO as oiio  # noqa: E402

import tessera  # noqa: E402
from tessera.demo import demo_scene, demo_settings  # noqa: E402

MODES = (("NONE", 1, "PHONG"), ("MSAA", 4, "PHONG"), ("MSAA", 4, "GOURAUD"), ("MSAA", 4, "FLAT"),
         ("SSAA", 4, "PHONG"), ("FXAA", 1, "PHONG"), ("TAA", 4, "PHONG"))


def digest(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        if a is not None:
            h.update(np.ascontiguousarray(a, np.float32).tobytes())
    return h.hexdigest()


def exr_digest(path: str) -> str:
    inp = oiio.ImageInput.open(path)
    planes, part = [], 0
    try:
        while inp.seek_subimage(part, 0):
            planes.append(inp.read_image(part, 0, 0, inp.spec().nchannels, format="float"))
            part += 1
    finally:
        inp.close()
    return digest(*planes)


def blend_fingerprints(zip_path: str, out: pathlib.Path) -> dict:
    bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default", enable_on_install=True)
    prints = {}
    for blend in sorted((REPO / "sample_blends").glob("*.blend")):
        for aa, samples, shading in MODES:
            bpy.ops.wm.open_mainfile(filepath=str(blend))
            scene = bpy.context.scene
            scene.render.engine = "TESSERA"
            scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 160, 120, 100
            layer = scene.view_layers[0]
            layer.use_pass_z = layer.use_pass_normal = layer.use_pass_uv = True
            scene.tessera.aa, scene.tessera.aa_samples, scene.tessera.shading = aa, samples, shading
            settings = scene.render.image_settings
            if hasattr(settings, "media_type"):
                settings.media_type = "MULTI_LAYER_IMAGE"
            settings.file_format = "OPEN_EXR_MULTILAYER"
            settings.color_depth = "32"
            path = str(out / f"{blend.stem}_{aa}_{shading}.exr")
            scene.render.filepath = path
            bpy.ops.render.render(write_still=True)
            prints[f"{blend.stem} {aa} {samples} {shading}"] = exr_digest(path)
    return prints


def core_fingerprints() -> dict:
    prints = {}
    for aa, samples, shading in MODES:
        settings = demo_settings(320, 180, aa=aa, aa_samples=samples, shading=shading,
                                 passes=("depth", "normal", "uv"))
        frame = tessera.render(demo_scene(320, 180), settings)
        prints[f"demo {aa} {samples} {shading}"] = digest(frame.color, frame.depth, frame.normal, frame.uv)
    return prints


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    group = p.add_mutually_exclusive_group(required=True)
    group.add_argument("--save", metavar="JSON")
    group.add_argument("--compare", metavar="JSON")
    p.add_argument("--zip", default=str(REPO / "dist" / "tessera-0.1.0.zip"))
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="tessera-fingerprints-") as tmp:
        prints = {**core_fingerprints(), **blend_fingerprints(args.zip, pathlib.Path(tmp))}
    if args.save:
        pathlib.Path(args.save).write_text(json.dumps(prints, indent=1, sort_keys=True))
        print(f"fingerprints: {len(prints)} images saved to {args.save}")
        return 0
    before = json.loads(pathlib.Path(args.compare).read_text())
    changed = sorted(k for k in before.keys() | prints.keys() if before.get(k) != prints.get(k))
    for name in changed:
        print(f"  differs: {name}")
    print(f"fingerprints: {len(prints)} images, {len(prints) - len(changed)} bit-identical to {args.compare}, "
          f"{len(changed)} differ")
    return 1 if changed else 0


if __name__ == "__main__":
    sys.exit(main())
