"""Blender extension entry point: the repository root is the extension's source.

Blender imports this package (as ``bl_ext.<repo>.tessera``); the add-on itself
lives in ``addon/`` and the renderer arrives as the bundled ``tessera`` wheel.
Outside Blender (pytest collecting the repository imports this file too)
there is nothing to register.
"""
try:
    import bpy  # noqa: F401
except ImportError:
    pass
else:
    from .addon import register, unregister  # noqa: F401
