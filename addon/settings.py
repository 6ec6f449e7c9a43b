"""What one frame renders with, from ``scene.tessera`` and the export: the one
place that turns the add-on's settings into core's, for F12, the 3D view
(addon/viewport/session.py) and the measuring tools alike (the same file
renders the same everywhere)."""
import copy

import tessera

from .export.world import world_mist
from .properties import samples_for


# The settings F12, the viewport and the tools take from scene.tessera alike, by the same name.
SHARED = ("lighting", "shading", "texture_filter", "backface_culling", "two_sided", "threads")


def core_settings(props, width, height, background, region, memory_budget, **more) -> tessera.RenderSettings:
    """``tessera.RenderSettings`` of ``props``' SHARED settings (``scene.tessera``, or the
    viewport's snapshot of it) at this size, background, region and budget; ``more`` are the
    settings the caller decides itself (anti-aliasing, passes)."""
    return tessera.RenderSettings(width=width, height=height, background=background, region=region,
                                  memory_budget=memory_budget, **{name: getattr(props, name) for name in SHARED},
                                  **more)


def scaled_scene(exported_scene, ambient: float):
    """A shallow copy of ``exported_scene`` with the world's ambient scaled by ``ambient``
    (``scene.tessera.ambient``): the export itself is left as it was, for the next frame."""
    scene = copy.copy(exported_scene)
    scene.ambient = exported_scene.ambient * ambient
    return scene


def render_settings(props, exported, passes=(), memory_budget=None):
    """(scene, settings, note) for ``props`` (a scene's ``scene.tessera``) and ``exported``
    (``export.export_scene``'s result).

    ``scene`` is the exported scene with the world's ambient scaled by ``props.ambient`` and
    the world's mist settings (a shallow copy: the export is left as it was); ``settings`` the
    ``tessera.RenderSettings`` at the export's size, border and background; ``note`` the
    warning of an ``aa_samples`` the mode does not take (rendered with the nearest), or None.
    """
    samples, note = samples_for(props.aa, props.aa_samples)
    scene = scaled_scene(exported.scene, props.ambient)
    scene.mist = world_mist(props.id_data.world)
    settings = core_settings(props, exported.width, exported.height, exported.background, exported.region,
                             memory_budget, aa=props.aa, aa_samples=samples, passes=tuple(passes),
                             color=not props.passes_only)
    return scene, settings, note
