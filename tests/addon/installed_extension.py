"""The add-on under test, by one identity: the real extension, built by Blender's own builder
(scripts/build_extension.sh) and installed with package_install_files into a throw-away user
folder (so a test never touches the real one), as ``bl_ext.user_default.tessera``.

Importing this module points Blender at that folder, so it comes before ``import bpy``;
``addon_module`` gives a test module the add-on's modules at import time.
"""
import functools
import importlib
import os
import pathlib
import subprocess
import sys
import tempfile

REPO = pathlib.Path(__file__).resolve().parents[2]
USER = tempfile.mkdtemp(prefix="tessera-blender-user-")
os.environ["BLENDER_USER_RESOURCES"] = USER   # read when bpy starts: set before importing it
os.environ["XDG_CACHE_HOME"] = os.path.join(USER, "cache")   # caches written outside Blender's folders

import bpy  # noqa: E402

MODULE = "bl_ext.user_default.tessera"
# One zip for every Blender version, built by the main environment's Blender (5.3): 4.2's
# builder puts each wheel into the zip twice when the manifest lists [build] paths.
BUILDER_PYTHON = REPO / ".venv" / "bin" / "python"


@functools.lru_cache(maxsize=None)
def build_zip() -> pathlib.Path:
    python = BUILDER_PYTHON if BUILDER_PYTHON.exists() else pathlib.Path(sys.executable)
    out = subprocess.run(["bash", str(REPO / "scripts" / "build_extension.sh"), str(python)],
                         cwd=REPO, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout + out.stderr
    zips = sorted((REPO / "dist").glob("tessera-*.zip"))
    assert len(zips) == 1, zips
    return zips[0]


@functools.lru_cache(maxsize=None)
def install() -> str:
    """The extension, installed and enabled once per process; its module name."""
    result = bpy.ops.extensions.package_install_files(
        filepath=str(build_zip()), repo="user_default", enable_on_install=True)
    assert result == {"FINISHED"}, result
    assert MODULE in bpy.context.preferences.addons, list(bpy.context.preferences.addons.keys())
    return MODULE


def addon_module(name: str):
    """``bl_ext.user_default.tessera.addon.<name>`` of the installed extension."""
    return importlib.import_module(f"{install()}.addon.{name}")
