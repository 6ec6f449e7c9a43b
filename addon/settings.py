"""What one frame renders with, from ``scene.tessera`` and the export: the one
place that turns the add-on's settings into core's, for the engine and for the
measuring tools alike (the same file renders the same everywhere)."""
import copy

import tessera

from .export.world import world_mist
from .properties import samples_for


def render_settings(props, exported, passes=(), memory_budget=None):
    """(scene, settings, note) for ``props`` (a scene's ``scene.tessera``) and ``exported``
    (``export.export_scene``'s result).

    ``scene`` is the exported scene with the world's ambient scaled by ``props.ambient`` and
    the world's mist settings (a shallow copy: the export is left as it was); ``settings`` the
    ``tessera.RenderSettings`` at the export's size, border and background; ``note`` the
    warning of an ``aa_samples`` the mode does not take (rendered with the nearest), or None.
    """
    samples, note = samples_for(props.aa, props.aa_samples)
    scene = copy.copy(exported.scene)
    scene.ambient = exported.scene.ambient * props.ambient
    scene.mist = world_mist(props.id_data.world)
    settings = tessera.RenderSettings(
        width=exported.width, height=exported.height,
        lighting=props.lighting, shading=props.shading,
        aa=props.aa, aa_samples=samples,
        texture_filter=props.texture_filter, backface_culling=props.backface_culling,
        two_sided=props.two_sided, background=exported.background, passes=tuple(passes),
        threads=props.threads, region=exported.region, memory_budget=memory_budget,
        color=not props.passes_only)
    return scene, settings, note
