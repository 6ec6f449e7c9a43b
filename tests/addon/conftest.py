"""Headless Blender for the add-on tests: the real extension, installed once into a throw-away
user folder (installed_extension.py), so a test never touches the real one."""
from installed_extension import build_zip, install  # first: it points Blender at the throw-away folder

import bpy  # noqa: E402
import pytest  # noqa: E402


@pytest.fixture(scope="session")
def extension_zip():
    return build_zip()


@pytest.fixture(scope="session")
def tessera_addon(extension_zip):
    """The extension, installed and enabled once per session."""
    return install()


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
