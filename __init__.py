"""Blender extension entry point: the repository root is the extension's source.

Blender imports this package as ``bl_ext.<repo>.tessera``; the add-on itself
lives in ``addon/`` and the renderer arrives as the bundled ``tessera`` wheel.
Imported any other way (pytest collecting the checkout imports this file, under
the checkout folder's name or as ``__init__``) it registers nothing and imports
nothing: the tests reach the add-on only as the installed extension.
"""
if __name__.startswith("bl_ext."):
    from .addon import register, unregister  # noqa: F401
