"""What the tests that run Tessera as a user does share: a build script run in a child
process of this interpreter, ``python -m tessera ...`` from the repository, and an EXR's
channels and header read back with OpenImageIO (Blender 5 writes multi-part EXRs)."""
import pathlib
import subprocess
import sys

import OpenImageIO as oiio

REPO = pathlib.Path(__file__).resolve().parents[2]


def build_in_child(script: str, out, timeout=300) -> None:
    """Run ``script`` with ``out`` as its argument; the test fails with its output if it does."""
    done = subprocess.run([sys.executable, "-c", script, str(out)], capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]


def tessera(*argv, timeout=300, env=None):
    return subprocess.run([sys.executable, "-m", "tessera", *map(str, argv)], cwd=REPO,
                          capture_output=True, text=True, timeout=timeout, env=env)


def multilayer_exr(scene, path) -> None:
    """F12 (write_still) to a 32-bit multilayer EXR at ``path``; Blender 5 makes multilayer a media type."""
    settings = scene.render.image_settings
    if hasattr(settings, "media_type"):
        settings.media_type = "MULTI_LAYER_IMAGE"
    settings.file_format, settings.color_depth = "OPEN_EXR_MULTILAYER", "32"
    scene.render.filepath = str(path)


def exr_channels(path) -> dict:
    """Every channel of a (multi-part, as Blender 5 writes, or single-part) EXR by name."""
    out, first = {}, oiio.ImageBuf(str(path))
    for part in range(max(1, first.nsubimages)):
        buf = oiio.ImageBuf(str(path), part, 0)
        pixels = buf.get_pixels(oiio.FLOAT)
        for i, name in enumerate(buf.spec().channelnames):
            out[name] = pixels[..., i]
    return out


def exr_header(path) -> dict:
    """The first part's header attributes by name."""
    inp = oiio.ImageInput.open(str(path))
    assert inp is not None, oiio.geterror()
    try:
        spec = inp.spec()
        return {a.name: spec.getattribute(a.name) for a in spec.extra_attribs}
    finally:
        inp.close()
