"""A Blender session driven from Python rather than from the UI: the add-on
registered when it is not (Blender as a module), a .blend file opened with a
clear error when it cannot be.

The engine never needs these; the measuring tools (``tessera_tools``) do, and
keep them here so that they open files and register exactly as the add-on does.
"""
import os

import bpy


class InputError(Exception):
    """The input cannot be used (a missing file, not a .blend, no camera): a usage error, not a crash."""


def ensure_registered():
    """The TESSERA engine and scene.tessera, registered once.

    Inside Blender, as an installed extension, they already are; in a Python
    that only imported bpy, this package registers itself.
    """
    if hasattr(bpy.types.Scene, "tessera") and registered_engine("TESSERA") is not None:
        return
    from . import register  # noqa: PLC0415 - the package imports this module
    register()


def registered_engine(idname):
    """The registered RenderEngine class of ``idname``, or None: the one Blender renders with,
    whichever copy of the add-on registered it (the installed extension, bl_ext.<repo>.tessera,
    or this checkout's, tessera_addon)."""
    def walk(cls):
        for sub in cls.__subclasses__():
            yield sub
            yield from walk(sub)
    live = [c for c in walk(bpy.types.RenderEngine) if getattr(c, "bl_idname", None) == idname
            and getattr(c, "is_registered", True)]
    return live[-1] if live else None


def open_blend(path):
    """Open ``path`` (never saved afterwards by anything here); its scene, which must have a camera."""
    if not os.path.isfile(path):
        raise InputError(f"{path!r}: no such file")
    if not path.lower().endswith(".blend"):
        raise InputError(f"{path!r} is not a .blend file")
    try:
        bpy.ops.wm.open_mainfile(filepath=os.path.abspath(path), load_ui=False)
    except RuntimeError as e:
        raise InputError(f"cannot open {path!r}: {str(e).strip()}") from None
    scene = bpy.context.scene
    if scene.camera is None:
        raise InputError(f"{path!r}: scene '{scene.name}' has no camera to render from")
    return scene
