"""Headless Blender for the add-on tests: the real extension, built by Blender's
own builder and installed with package_install_files into a throw-away user
folder, so a test never touches the real one."""
import os
import pathlib
import subprocess
import sys
import tempfile

REPO = pathlib.Path(__file__).resolve().parents[2]
_USER = tempfile.mkdtemp(prefix="tessera-blender-user-")
os.environ["BLENDER_USER_RESOURCES"] = _USER   # read when bpy starts: set before importing it
os.environ["XDG_CACHE_HOME"] = os.path.join(_USER, "cache")   # caches written outside Blender's folders

import bpy  # noqa: E402
import pytest  # noqa: E402

MODULE = "bl_ext.user_default.tessera"


def _build_zip() -> pathlib.Path:
    out = subprocess.run(["bash", str(REPO / "scripts" / "build_extension.sh"), sys.executable],
                         cwd=REPO, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout + out.stderr
    zips = sorted((REPO / "dist").glob("tessera-*.zip"))
    assert len(zips) == 1, zips
    return zips[0]


@pytest.fixture(scope="session")
def extension_zip():
    return _build_zip()


@pytest.fixture(scope="session")
def tessera_addon(extension_zip):
    """The extension, installed and enabled once per session."""
    result = bpy.ops.extensions.package_install_files(
        filepath=str(extension_zip), repo="user_default", enable_on_install=True)
    assert result == {"FINISHED"}, result
    assert MODULE in bpy.context.preferences.addons, list(bpy.context.preferences.addons.keys())
    yield MODULE


@pytest.fixture
def clean_scene(tessera_addon):
    """An empty scene with the Tessera engine selected and a camera."""
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    scene = bpy.context.scene
    scene.render.engine = "TESSERA"
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    scene.camera = cam
    cam.location = (0.0, -6.0, 1.0)
    cam.rotation_euler = (1.4, 0.0, 0.0)
    scene.render.resolution_x, scene.render.resolution_y = 96, 72
    scene.render.resolution_percentage = 100
    scene.view_settings.view_transform = "Standard"
    return scene
