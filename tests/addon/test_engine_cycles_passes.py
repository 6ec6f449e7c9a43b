"""Tessera's data passes against Cycles' on a sample blend, a script written for Cycles run
unchanged with Tessera, and bit-identical passes across runs and thread counts.

Cycles renders with 1 sample and a 0.01-pixel filter, so each of its pixels is one ray through
(nearly) the pixel centre: the same one-surface sample Tessera's passes take. The two agree
wherever a pixel's 3 x 3 neighbourhood shows one surface; at silhouettes and creases a ray
0.005 px off the centre may hit the other surface, so those pixels are left out of the exact
comparisons and only counted.
"""
import importlib.util
import pathlib

import bpy
import numpy as np
import pytest
from child_runs import exr_channels, multilayer_exr

REPO = pathlib.Path(__file__).resolve().parents[2]
SAMPLES = REPO / "sample_blends"
NEW_NAMES = bpy.app.version >= (5, 0, 0)          # Blender 5 renamed IndexOB and IndexMA
OBJECT_INDEX, MATERIAL_INDEX = ("Object Index", "Material Index") if NEW_NAMES else ("IndexOB", "IndexMA")


def sample_blend(name: str, tmp_path) -> pathlib.Path:
    """The committed sample file; Blender 4.2 cannot read files saved by 5.x, so there the
    same builder (sample_blends/build_samples.py) makes it afresh."""
    if NEW_NAMES:
        return SAMPLES / f"{name}.blend"
    spec = importlib.util.spec_from_file_location("build_samples", SAMPLES / "build_samples.py")
    builder = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(builder)
    builder.write_textures(str(tmp_path))
    return pathlib.Path(builder.SCENES[name](str(tmp_path)))


def open_with_indices(path):
    """Open the file and give every mesh object and material its own pass_index (above 255 too)."""
    bpy.ops.wm.open_mainfile(filepath=str(path))
    scene = bpy.context.scene
    for i, obj in enumerate(sorted((o for o in bpy.data.objects if o.type == "MESH"), key=lambda o: o.name)):
        obj.pass_index = 250 + 7 * i
    for i, mat in enumerate(sorted(bpy.data.materials, key=lambda m: m.name)):
        mat.pass_index = 3 + i
    return scene


def one_ray_per_pixel_cycles(scene):
    scene.cycles.samples = 1
    scene.cycles.filter_width = 0.01
    scene.cycles.use_denoising = False
    scene.cycles.device = "CPU"


def channel(channels: dict, pass_name: str, axis: str) -> np.ndarray:
    return channels[f"ViewLayer.{pass_name}.{axis}"]


def one_surface(index: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Pixels whose 3 x 3 neighbourhood shows one object with one normal (no silhouette, no crease)."""
    h, w = index.shape
    keep = np.zeros((h, w), bool)
    inner = (slice(1, h - 1), slice(1, w - 1))
    keep[inner] = True
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            shifted = (slice(1 + dy, h - 1 + dy), slice(1 + dx, w - 1 + dx))
            keep[inner] &= index[shifted] == index[inner]
            keep[inner] &= np.abs(normal[shifted] - normal[inner]).max(-1) < 0.1
    return keep


def test_data_passes_agree_with_cycles_on_a_sample_blend(tessera_addon, tmp_path):
    """sun_spot: Depth (axial, 1e10 for background), Normal (world), Object Index and Material Index
    from Tessera equal Cycles' on every one-surface pixel; the rest are edge pixels, a few per cent."""
    blend = sample_blend("sun_spot", tmp_path)
    passes = {}
    for engine in ("CYCLES", "TESSERA"):
        scene = open_with_indices(blend)
        scene.render.engine = engine
        one_ray_per_pixel_cycles(scene)
        scene.render.resolution_x, scene.render.resolution_y = 240, 180
        layer = scene.view_layers["ViewLayer"]
        layer.use_pass_z = layer.use_pass_normal = True
        layer.use_pass_object_index = layer.use_pass_material_index = True
        multilayer_exr(scene, tmp_path / f"{engine}.exr")
        assert bpy.ops.render.render(write_still=True) == {"FINISHED"}
        passes[engine] = exr_channels(tmp_path / f"{engine}.exr")
    cycles, tessera = passes["CYCLES"], passes["TESSERA"]
    wanted = {f"ViewLayer.{p}.{a}" for p, axes in (("Depth", "Z"), ("Normal", "XYZ"), (OBJECT_INDEX, "X"),
                                                   (MATERIAL_INDEX, "X")) for a in axes}
    assert wanted <= set(cycles) and wanted <= set(tessera)      # the same names as Cycles'

    ob_c, ob_t = channel(cycles, OBJECT_INDEX, "X"), channel(tessera, OBJECT_INDEX, "X")
    ma_c, ma_t = channel(cycles, MATERIAL_INDEX, "X"), channel(tessera, MATERIAL_INDEX, "X")
    depth_c, depth_t = channel(cycles, "Depth", "Z"), channel(tessera, "Depth", "Z")
    normal_c = np.stack([channel(cycles, "Normal", a) for a in "XYZ"], -1)
    normal_t = np.stack([channel(tessera, "Normal", a) for a in "XYZ"], -1)
    assert len(np.unique(ob_t)) == 6 and set(np.unique(ob_t)) == set(np.unique(ob_c))   # 5 objects + background

    inside = one_surface(ob_t, normal_t)
    assert inside.mean() > 0.85
    assert (ob_c[inside] == ob_t[inside]).all() and (ma_c[inside] == ma_t[inside]).all()
    assert (ob_c == ob_t).mean() > 0.99                            # edge pixels are the only others
    background = inside & (ob_t == 0)
    assert background.sum() > 1000
    assert (depth_t[background] == 1e10).all() and (depth_c[background] == 1e10).all()
    assert (normal_t[background] == 0).all() and (normal_c[background] == 0).all()
    hit = inside & (ob_t > 0)
    # Exact but where a pixel's centre lies in a triangle none of its 4 samples hit (at vertices of
    # small far triangles): there the nearest point of the pixel's main triangle stands in.
    relative = np.abs(depth_t[hit] - depth_c[hit]) / depth_c[hit]
    assert np.median(relative) < 1e-6 and (relative < 1e-4).mean() > 0.998 and relative.max() < 5e-3
    cosine = (normal_t[hit] * normal_c[hit]).sum(-1)
    assert np.median(cosine) > 0.99999 and cosine.min() > 0.999


# A script written for Cycles, the way data-set tools write them: the passes are switched on with the
# view-layer flags, written by the compositor's File Output node (BlenderProc's way) and in the
# multilayer EXR of the render (write_still), and read back by name. Only ENGINE differs between runs.
CYCLES_SCRIPT = '''
import bpy
scene = bpy.context.scene
scene.render.engine = ENGINE
scene.cycles.samples = 1
scene.cycles.filter_width = 0.01
scene.cycles.use_denoising = False
scene.render.resolution_x, scene.render.resolution_y = 160, 120
layer = scene.view_layers["ViewLayer"]
layer.use_pass_z = layer.use_pass_normal = True
layer.use_pass_object_index = layer.use_pass_material_index = True
new = bpy.app.version >= (5, 0, 0)
index_name = "Object Index" if new else "IndexOB"
if new:
    tree = bpy.data.node_groups.new("Data passes", "CompositorNodeTree")
    scene.compositing_node_group = tree
else:
    scene.use_nodes = True
    tree = scene.node_tree
    tree.nodes.clear()
render_layers = tree.nodes.new("CompositorNodeRLayers")
file_output = tree.nodes.new("CompositorNodeOutputFile")
if new:
    file_output.directory = OUT_DIR
    file_output.file_name = "index_"
    file_output.format.media_type = "IMAGE"
    file_output.format.file_format = "OPEN_EXR"
    file_output.file_output_items.new("FLOAT", "index")
    tree.links.new(render_layers.outputs[index_name], file_output.inputs["index"])
    group_output = tree.nodes.new("NodeGroupOutput")
    tree.interface.new_socket("Image", in_out="OUTPUT", socket_type="NodeSocketColor")
    tree.links.new(render_layers.outputs["Image"], group_output.inputs[0])
else:
    file_output.base_path = OUT_DIR
    file_output.format.file_format = "OPEN_EXR"
    file_output.file_slots.clear()
    file_output.file_slots.new("index_")
    tree.links.new(render_layers.outputs[index_name], file_output.inputs[0])
settings = scene.render.image_settings
if new:
    settings.media_type = "MULTI_LAYER_IMAGE"
settings.file_format = "OPEN_EXR_MULTILAYER"
settings.color_depth = "32"
scene.render.filepath = OUT_DIR + "/render.exr"
bpy.ops.render.render(write_still=True)
'''


def test_a_cycles_script_runs_unchanged_with_tessera(tessera_addon, tmp_path):
    """The same script, ENGINE = "CYCLES" or "TESSERA": the same files with the same channel names,
    and the index written through the compositor equals Cycles' on the one-surface pixels."""
    blend = sample_blend("sun_spot", tmp_path / "blend")
    written = {}
    for engine in ("CYCLES", "TESSERA"):
        out = tmp_path / engine
        out.mkdir()
        open_with_indices(blend)
        exec(compile(CYCLES_SCRIPT, "cycles_script.py", "exec"), {"ENGINE": engine, "OUT_DIR": str(out)})
        files = sorted(p.name for p in out.iterdir())
        written[engine] = (files, {f: exr_channels(out / f) for f in files})
    files_c, cycles = written["CYCLES"]
    files_t, tessera = written["TESSERA"]
    assert files_t == files_c and len(files_c) == 2                   # index_*.exr and render.exr
    index_file = next(f for f in files_c if f.startswith("index_"))
    render_c, render_t = cycles["render.exr"], tessera["render.exr"]
    assert set(render_t) == set(render_c) - {f"ViewLayer.Noisy Image.{c}" for c in "RGBA"}
    index_c = next(iter(cycles[index_file].values()))
    index_t = next(iter(tessera[index_file].values()))
    normal_t = np.stack([channel(render_t, "Normal", a) for a in "XYZ"], -1)
    inside = one_surface(channel(render_t, OBJECT_INDEX, "X"), normal_t)
    assert (index_t == channel(render_t, OBJECT_INDEX, "X")).all()   # the compositor passed it through
    assert inside.mean() > 0.85 and (index_t[inside] == index_c[inside]).all()
    assert len(np.unique(index_t)) == 6


ALL_BLENDER_PASSES = ("use_pass_z", "use_pass_normal", "use_pass_uv", "use_pass_object_index",
                      "use_pass_material_index")
ALL_TESSERA_PASSES = ("use_pass_distance", "use_pass_normal_camera", "use_pass_instance")


def test_passes_are_bit_identical_across_runs_and_thread_counts(tessera_addon, tmp_path):
    """instanced_grid (collection and geometry-nodes instances, a mirrored one) with every pass on,
    MSAA 4: 1 thread, 2 threads and 2 threads again write the same bits in every channel."""
    blend = sample_blend("instanced_grid", tmp_path)
    runs = []
    for i, threads in enumerate((1, 2, 2)):
        bpy.ops.wm.open_mainfile(filepath=str(blend))
        scene = bpy.context.scene
        scene.render.engine = "TESSERA"
        scene.tessera.aa, scene.tessera.aa_samples, scene.tessera.threads = "MSAA", 4, threads
        layer = scene.view_layers["ViewLayer"]
        for flag in ALL_BLENDER_PASSES:
            setattr(layer, flag, True)
        for flag in ALL_TESSERA_PASSES:
            setattr(layer.tessera, flag, True)
        multilayer_exr(scene, tmp_path / f"run{i}.exr")
        assert bpy.ops.render.render(write_still=True) == {"FINISHED"}
        runs.append(exr_channels(tmp_path / f"run{i}.exr"))
    names = set(runs[0])
    for p in ("Depth", "Normal", "UV", OBJECT_INDEX, MATERIAL_INDEX, "Distance", "NormalCamera", "InstanceID"):
        assert any(n.startswith(f"ViewLayer.{p}.") for n in names), p
    instance = next(v for n, v in runs[0].items() if n.endswith(".InstanceID.X"))
    assert len(np.unique(instance)) > 40                              # most of the 50 instances show
    for other in runs[1:]:
        assert set(other) == names
        for name in names:
            assert runs[0][name].tobytes() == other[name].tobytes(), name
