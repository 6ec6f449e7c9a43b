"""TAA histories carried from one frame of an animation to the next.

Off by default (``scene.tessera.taa_carry_history``): every frame is then the
same image whether it is rendered alone or in sequence, as rendering an
animation's frames on many machines needs, and nothing is kept. On, the
history of the last frame is continued only if this frame follows it
(frame_current = last + frame_step) in the same file, the same scene datablock
and view layer, with the same camera object and every setting that shapes the
image unchanged; anything else starts afresh.

Blender may make a new RenderEngine for every frame, so the histories live
here, at module level: at most one per scene datablock and view layer in use.
Each render drops those whose scene or view layer is gone, and loading a file
drops them all.
"""
from __future__ import annotations

import contextlib
import dataclasses

import bpy
import numpy as np

import tessera

# (scene session uid, view layer name, view name) -> Carried; emptied on file load
HISTORIES: dict = {}


@dataclasses.dataclass
class Carried:
    frame: int
    state: tuple
    history: tessera.aa.TemporalHistory


@bpy.app.handlers.persistent
def forget_on_load(*_args):
    """load_pre handler: another file's scenes are other scenes, even under the same names."""
    HISTORIES.clear()


def _scene_uid(scene) -> int:
    # session_uid names the datablock (not its name) for the whole session; the
    # pointer stands in where a Blender lacks it
    scene = getattr(scene, "original", None) or scene
    uid = getattr(scene, "session_uid", None)
    return scene.as_pointer() if uid is None else uid


def prune() -> None:
    """Drop the histories of scenes or view layers that no longer exist."""
    alive = {(_scene_uid(s), layer.name) for s in bpy.data.scenes for layer in s.view_layers}
    for key in list(HISTORIES):
        if key[:2] not in alive:
            del HISTORIES[key]


# RenderSettings fields that do not change the rendered image.
IMAGE_NEUTRAL = ("threads", "skip_unused", "memory_budget")


def _plain(value):
    return tuple(np.asarray(value).ravel().tolist()) if isinstance(value, np.ndarray) else value


def image_state(scene, settings: tessera.RenderSettings, ambient: float) -> tuple:
    """Everything a history must share with the frame it continues into: the
    camera object (another one is a cut) and every render setting that shapes
    the image (size, border, lighting, shading, filter, background...): not the
    thread count, the stages left out, nor the memory budget (by default it
    follows the memory free at each frame)."""
    camera = scene.camera
    fields = tuple((f.name, _plain(getattr(settings, f.name)))
                   for f in dataclasses.fields(settings) if f.name not in IMAGE_NEUTRAL)
    return (None if camera is None else _scene_uid(camera), float(ambient), fields)


def forget(scene, view_layer) -> None:
    """Drop the histories of a scene's view layer (every view): its last frame failed."""
    uid = _scene_uid(scene)
    for key in [k for k in HISTORIES if k[:2] == (uid, view_layer.name)]:
        del HISTORIES[key]


@contextlib.contextmanager
def carried(scene, view_layer, settings: tessera.RenderSettings, props, view: str = ""):
    """The history this render of ``view`` (a stereo eye; "" without multi-view)
    continues (None when it carries nothing), kept for the next frame only if
    the render completes."""
    prune()
    key = (_scene_uid(scene), view_layer.name, view)
    if settings.aa != "TAA" or not props.taa_carry_history:
        HISTORIES.pop(key, None)
        yield None
        return
    state = image_state(scene, settings, props.ambient)
    last = HISTORIES.pop(key, None)
    follows = (last is not None and last.state == state
               and scene.frame_current == last.frame + scene.frame_step)
    history = last.history if follows else tessera.aa.TemporalHistory()
    yield history   # an exception (cancel, error) leaves nothing behind
    HISTORIES[key] = Carried(scene.frame_current, state, history)
