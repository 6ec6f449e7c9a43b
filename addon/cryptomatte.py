"""Cryptomatte in Blender's render result, as Cycles writes it.

``view_layer.use_pass_cryptomatte_object`` / ``_material`` / ``_asset`` switch
the layers on, ``pass_cryptomatte_depth`` is the ranks kept (two per RGBA
pass): the passes are Cycles' ``CryptoObject00``, ``CryptoObject01``, ...,
``CryptoMaterial00``, ... and ``CryptoAsset00``, ..., with Cycles' lower-case
channels ``r, g, b, a`` (so an EXR's channels are
``<layer>.CryptoObject00.r``, as Cycles writes them). The ids hash the names
Cycles hashes: the object's name (an instance's: the instanced object's, so
instances share one matte), the material's name (``ID.name``, not
``name_full``, as Blender's own Cryptomatte does) and the asset's: the name of
the object's top-level parent, or its own without a parent (Cycles'
blender/object.cpp). The type names are ``<view layer>.CryptoObject`` and so
on, and the result's metadata carries each one's
``cryptomatte/<key>/name|hash|conversion|manifest``, which Blender writes into
a multilayer EXR's header and its Cryptomatte node reads back.

A pixel's coverages come from its MSAA samples (SSAA: its sub-samples; one
sample without AA), exact (see tessera.cryptomatte). TAA is refused: its
frame is a blend of jittered sub-frames and a history, no one sample set.
"""
import bpy

from tessera import cryptomatte as _cm

# view-layer switch -> core pass
_SWITCHES = (("use_pass_cryptomatte_object", "cryptomatte_object"),
             ("use_pass_cryptomatte_material", "cryptomatte_material"),
             ("use_pass_cryptomatte_asset", "cryptomatte_asset"))


def layer_count(view_layer) -> int:
    """RGBA passes per type: two ranks each."""
    return (view_layer.pass_cryptomatte_depth + 1) // 2


def core_passes(view_layer) -> tuple:
    return tuple(kind for switch, kind in _SWITCHES if getattr(view_layer, switch, False))


def register_passes(engine, scene, view_layer):
    for kind in core_passes(view_layer):
        for i in range(layer_count(view_layer)):
            engine.register_pass(scene, view_layer, f"{_cm.TYPES[kind]}{i:02d}", 4, "rgba", 'COLOR')


def blender_names(kind, scene, exported) -> tuple:
    """The names Cycles hashes for the core pass ``kind``: each core mesh's object name or asset
    name, or each material's name."""
    if kind == "cryptomatte_object":
        return tuple(exported.object_names.get(m.key, m.name) for m in scene.meshes)
    if kind == "cryptomatte_asset":
        return asset_names(scene, exported)
    return tuple(exported.material_names)


def asset_names(scene, exported) -> tuple:
    """Each core mesh's asset: the top-level parent of its object (the instanced object's, for an
    instance), or the object itself. Mesh.key names the object by ``name_full``."""
    objects = {o.name_full: o for o in bpy.data.objects}
    out = []
    for m in scene.meshes:
        obj = objects.get(m.key[1]) if isinstance(m.key, tuple) and len(m.key) > 1 else None
        if obj is None:
            out.append(exported.object_names.get(m.key, m.name))
            continue
        while obj.parent is not None:
            obj = obj.parent
        out.append(obj.name)
    return tuple(out)


def name_as_blender(frame, scene, exported):
    """Make the frame's Cryptomatte layers (tessera.dataset's files) hash Blender's names."""
    if frame.cryptomatte is not None:
        samples = frame.cryptomatte
        samples.mesh_names = blender_names("cryptomatte_object", scene, exported)
        samples.material_names = blender_names("cryptomatte_material", scene, exported)
        if "cryptomatte_asset" in samples.types:
            samples.asset_names = blender_names("cryptomatte_asset", scene, exported)


def planes(frame, scene, exported, view_layer) -> tuple:
    """(write_frame's extra planes for the Crypto passes, the metadata to stamp on the result)."""
    if frame.cryptomatte is None:
        return {}, {}
    out, header = {}, {}
    for kind in core_passes(view_layer):
        names = blender_names(kind, scene, exported)
        type_name = f"{view_layer.name}.{_cm.TYPES[kind]}"
        layer = frame.cryptomatte.layer(kind, names, levels=view_layer.pass_cryptomatte_depth, type_name=type_name)
        for i in range(layer_count(view_layer)):
            out[f"{_cm.TYPES[kind]}{i:02d}"] = (4, _band_copier(layer, i))
        header.update(_cm.metadata(type_name, layer.names))
    return out, header


def _band_copier(layer, index):
    rgba = []

    def copy(out, rows, cols):
        if not rgba:
            rgba.append(layer.rgba(index))
        out[...] = rgba[0][rows][::-1, cols]
    return copy


def stamp(engine, header: dict):
    """The metadata onto the render result, where Blender keeps it for the EXR header (as Cycles does)."""
    if not header:
        return
    result = engine.get_result()
    for key, value in header.items():
        result.stamp_data_add_field(key, value)
