"""Tessera's Blender glue: registration of the render engine, its settings and panels.

Import hierarchy (one direction only):
    __init__ -> engine, properties, panels, export
    engine   -> export (Blender data -> tessera.Scene), result (tessera.Frame -> RenderResult),
                cryptomatte (its passes and metadata; result uses it too)
    export   -> tessera (the core; never imports bpy)
Nothing in tessera imports from here.
"""
import bpy

from . import panels, properties, taa_history
from .engine import TesseraRenderEngine
from .export import texture_cache
from .export.triangulation_cache import TRIANGULATIONS
from .viewport import sync as viewport_sync


@bpy.app.handlers.persistent
def drop_triangulations_on_load(*_args):
    TRIANGULATIONS.clear()

_classes = (
    properties.TesseraSceneSettings,
    properties.TesseraViewLayerSettings,
    TesseraRenderEngine,
    *panels.classes,
)


def _operator_classes():
    # The xatlas operator lives with the exporter; registered only if it imports.
    try:
        from .export.uv_unwrap import TESSERA_OT_unwrap_xatlas
    except ImportError:
        return ()
    return (TESSERA_OT_unwrap_xatlas,)


def register():
    for cls in _classes + _operator_classes():
        bpy.utils.register_class(cls)
    bpy.types.Scene.tessera = bpy.props.PointerProperty(type=properties.TesseraSceneSettings)
    bpy.types.ViewLayer.tessera = bpy.props.PointerProperty(type=properties.TesseraViewLayerSettings)
    panels.add_compat_engine()
    texture_cache.register_handlers()
    viewport_sync.register_handlers()
    for handler in (taa_history.forget_on_load, drop_triangulations_on_load):
        if handler not in bpy.app.handlers.load_pre:
            bpy.app.handlers.load_pre.append(handler)


def unregister():
    for handler in (taa_history.forget_on_load, drop_triangulations_on_load):
        if handler in bpy.app.handlers.load_pre:
            bpy.app.handlers.load_pre.remove(handler)
    TRIANGULATIONS.clear()
    texture_cache.unregister_handlers()
    viewport_sync.unregister_handlers()
    panels.remove_compat_engine()
    del bpy.types.ViewLayer.tessera
    del bpy.types.Scene.tessera
    for cls in reversed(_classes + _operator_classes()):
        bpy.utils.unregister_class(cls)
