"""Missing UVs: xatlas runs in a child process, so a crash, a stall or Esc costs only
the unwrap; a box projection stands in when it fails; unwraps are cached in memory and on disk by the
mesh's topology and rest positions, so a deforming mesh keeps one unwrap for the whole animation."""
import glob
import importlib
import json
import os
import subprocess
import sys
import tempfile

import bpy
import numpy as np
import pytest

import tessera
from test_engine import add_light, read, render_to


@pytest.fixture
def ext(tessera_addon):
    """The installed extension's export package, its unwrap caches emptied (memory and disk)."""
    export = importlib.import_module(tessera_addon + ".addon.export")
    export.clear_caches()
    folder = export.uv_unwrap.DISK.folder()
    for path in glob.glob(os.path.join(folder, "*")):
        os.remove(path)
    return export


def _texture(name="Gradient", size=16):
    """An image whose colour is its UV: (u, v, 0.2)."""
    img = bpy.data.images.new(name, size, size)
    u, v = np.meshgrid((np.arange(size) + 0.5) / size, (np.arange(size) + 0.5) / size)
    img.pixels.foreach_set(np.stack([u, v, np.full_like(u, 0.2), np.ones_like(u)], -1).astype(np.float32).ravel())
    img.pack()
    return img


def textured_without_uvs(obj):
    while obj.data.uv_layers:
        obj.data.uv_layers.remove(obj.data.uv_layers[0])
    mat = bpy.data.materials.new("Tex")
    if bpy.app.version < (5, 0, 0):
        mat.use_nodes = True
    tex = mat.node_tree.nodes.new("ShaderNodeTexImage")
    tex.image = _texture()
    mat.node_tree.links.new(tex.outputs["Color"], mat.node_tree.nodes["Principled BSDF"].inputs["Base Color"])
    obj.data.materials.append(mat)
    return obj


def sphere(subdivisions=2):
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=subdivisions, location=(0, 0, 1))
    return textured_without_uvs(bpy.context.active_object)


def subdivided_suzanne(levels=2):
    """Suzanne with a Subdivision modifier: xatlas needs seconds on it (15,744 triangles at level 2)."""
    bpy.ops.mesh.primitive_monkey_add(location=(0, 0, 1))
    obj = bpy.context.active_object
    obj.modifiers.new("Subdivision", "SUBSURF").levels = levels
    return textured_without_uvs(obj)


def export_mesh(ext, name, **kw):
    ex = ext.export_scene(bpy.context.evaluated_depsgraph_get(), **kw)
    return ex, next(m for m in ex.scene.meshes if m.name == name)


def children_of_this_process():
    pids = []
    for path in glob.glob("/proc/self/task/*/children"):
        with open(path) as f:
            pids += [int(p) for p in f.read().split()]
    return pids


def test_r00_xatlas_crash_costs_only_the_unwrap(clean_scene, tmp_path, capfd):
    """The icosphere of r00 (subdivisions 7) segfaults xatlas: the render completes, box-projected."""
    obj = sphere(subdivisions=7)
    obj.location = (0, 0, 1)
    add_light(clean_scene)
    clean_scene.tessera.lighting = "UNLIT"
    clean_scene.render.film_transparent = True
    capfd.readouterr()
    assert render_to(clean_scene, tmp_path / "r00.exr", "OPEN_EXR") == {"FINISHED"}
    out = capfd.readouterr().out
    assert "'Icosphere'" in out and "xatlas crashed (SIGSEGV)" in out and "box projection" in out, out[-2000:]
    img, _ = read(tmp_path / "r00.exr")
    covered = img[..., 3] > 0.99
    assert covered.sum() > 500
    rgb = img[covered][:, :3]
    assert np.isfinite(img).all()
    assert not (np.abs(rgb - (1, 0, 1)) < 0.05).all(axis=1).any()      # no magenta
    assert rgb[:, 0].std() > 0.1 and rgb[:, 1].std() > 0.1             # UVs vary: not UV (0, 0) everywhere


def test_a_child_that_segfaults_gives_the_box_projection(clean_scene, ext, monkeypatch):
    obj = sphere()
    monkeypatch.setenv("TESSERA_UNWRAP_SELFTEST", "segv")       # the worker raises SIGSEGV on itself
    ex, mesh = export_mesh(ext, obj.name)
    assert any("'Icosphere'" in w and "xatlas crashed (SIGSEGV)" in w for w in ex.warnings), ex.warnings
    expected = ext.uv_unwrap.box_projection(mesh.positions, mesh.triangles)
    assert np.array_equal(mesh.uvs, expected)
    assert mesh.uvs.min() >= 0 and mesh.uvs.max() <= 1 and np.ptp(mesh.uvs) > 0.5


def test_unwritable_temporary_files_give_the_box_projection(clean_scene, ext, monkeypatch, tmp_path):
    """A full or missing temporary folder costs only the unwrap, like a crash."""
    obj = sphere()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "no such folder"))
    ex, mesh = export_mesh(ext, obj.name)
    assert any("'Icosphere'" in w and "temporary files cannot be written" in w for w in ex.warnings), ex.warnings
    assert np.array_equal(mesh.uvs, ext.uv_unwrap.box_projection(mesh.positions, mesh.triangles))


def test_box_projection_follows_the_dominant_axis(tessera_addon):
    uv_unwrap = importlib.import_module(tessera_addon + ".addon.export.uv_unwrap")
    # a 4 x 2 box's +Z face and -X face
    positions = np.array([[0, 0, 2], [4, 0, 2], [4, 2, 2], [0, 0, 0], [0, 2, 0], [0, 2, 2]], np.float32)
    triangles = np.array([[0, 1, 2], [3, 5, 4]])
    uvs = uv_unwrap.box_projection(positions, triangles)
    assert np.allclose(uvs[0], [[0, 0], [1, 0], [1, 0.5]])               # +Z: (x, y) / 4
    assert np.allclose(uvs[1], [[1, 0], [0.5, 0.5], [0.5, 0]])           # -X: (1 - y, z) / 4


def test_cancel_during_a_long_unwrap_kills_the_child(clean_scene, ext):
    subdivided_suzanne()
    seen = {"polls": 0, "children": [], "status": []}

    def cancel():
        seen["polls"] += 1
        if seen["polls"] < 4:
            return False
        seen["children"] = children_of_this_process()
        return True

    with pytest.raises(tessera.RenderCancelled):
        ext.export_scene(bpy.context.evaluated_depsgraph_get(), cancel=cancel, status=seen["status"].append)
    assert seen["polls"] == 4                                      # stopped at the first True
    assert seen["children"], "no child process was running during the unwrap"
    assert not any(os.path.exists(f"/proc/{pid}") for pid in seen["children"])   # killed and reaped
    assert seen["status"] and seen["status"][0] == "Tessera | unwrapping 'Suzanne' with xatlas (0 s)"
    with pytest.raises(tessera.RenderCancelled):                   # nothing half-done was cached
        export_mesh(ext, "Suzanne", cancel=lambda: True)


def test_the_time_limit_falls_back_with_a_warning(clean_scene, ext):
    subdivided_suzanne()
    clean_scene.tessera.unwrap_time_limit = 0.3
    status = []
    ex, mesh = export_mesh(ext, "Suzanne", status=status.append)
    warning = [w for w in ex.warnings if "'Suzanne'" in w]
    assert warning and "time limit of 0.3 s" in warning[0] and "box projection" in warning[0], ex.warnings
    assert status                                                  # a child ran
    assert np.array_equal(mesh.uvs, ext.uv_unwrap.box_projection(mesh.positions, mesh.triangles))
    status.clear()
    ex, again = export_mesh(ext, "Suzanne", status=status.append)  # the next frame does not wait again
    assert not status and np.array_equal(again.uvs, mesh.uvs)
    assert any("earlier in this session" in w for w in ex.warnings), ex.warnings
    clean_scene.tessera.unwrap_time_limit = 0.6                    # a higher limit is worth a new try
    ex, _ = export_mesh(ext, "Suzanne", status=status.append)
    assert status and any("time limit of 0.6 s" in w for w in ex.warnings), ex.warnings


_NEW_PROCESS = """
import json, sys, bpy
bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
bpy.ops.preferences.addon_enable(module=sys.argv[1])
sys.path.insert(0, sys.argv[2])
import test_engine_unwrap as t
scene = bpy.context.scene
cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
scene.collection.objects.link(cam)
scene.camera = cam
t.sphere()
import importlib
ext = importlib.import_module(sys.argv[1] + ".addon.export")
ex, mesh = t.export_mesh(ext, "Icosphere")
import numpy as np
np.save(sys.argv[3], mesh.uvs)
print("NOTES", json.dumps(ex.notes))
"""


def test_the_unwrap_is_cached_in_memory_and_on_disk(clean_scene, ext, tmp_path):
    sphere()
    status = []
    ex, first = export_mesh(ext, "Icosphere", status=status.append)
    assert status and any("unwrapped with xatlas (" in n and "cached" not in n for n in ex.notes), ex.notes
    assert np.ptp(first.uvs) > 0.9 and not np.array_equal(
        first.uvs, ext.uv_unwrap.box_projection(first.positions, first.triangles))   # xatlas, not the fallback
    status.clear()
    ex, second = export_mesh(ext, "Icosphere", status=status.append)
    assert not status and any("(cached)" in n for n in ex.notes), ex.notes      # no child this time
    assert np.array_equal(second.uvs, first.uvs)
    folder = ext.uv_unwrap.DISK.folder()
    assert folder.startswith(os.environ["BLENDER_USER_RESOURCES"]) and len(glob.glob(f"{folder}/*.tuv")) == 1
    # a new Blender session finds it on disk
    out = subprocess.run([sys.executable, "-c", _NEW_PROCESS, ext.__name__.rpartition(".addon")[0],
                          os.path.dirname(__file__), str(tmp_path / "uvs.npy")],
                         capture_output=True, text=True, timeout=300)
    notes = [json.loads(line[6:]) for line in out.stdout.splitlines() if line.startswith("NOTES ")]
    assert notes and any("(cached on disk)" in n for n in notes[0]), out.stdout[-3000:] + out.stderr[-3000:]
    assert np.array_equal(np.load(tmp_path / "uvs.npy"), first.uvs)


@pytest.mark.parametrize("damage", ["truncated", "garbled"])
def test_a_damaged_cache_file_is_ignored_and_written_again(clean_scene, ext, damage):
    sphere()
    _, first = export_mesh(ext, "Icosphere")
    (path,) = glob.glob(os.path.join(ext.uv_unwrap.DISK.folder(), "*.tuv"))
    with open(path, "rb") as f:
        data = f.read()
    with open(path, "wb") as f:
        f.write(data[:len(data) // 2] if damage == "truncated" else data[:32] + bytes(range(256)) * 8 + data[32 + 2048:])
    ext.clear_caches()
    status = []
    ex, again = export_mesh(ext, "Icosphere", status=status.append)
    assert any("damaged" in n and "ignored" in n for n in ex.notes), ex.notes
    assert status and np.array_equal(again.uvs, first.uvs)          # unwrapped again, same result
    with open(path, "rb") as f:
        assert f.read() == data                                     # and rewritten whole


@pytest.mark.parametrize("levels", [0, 1])
def test_a_shape_key_animation_keeps_one_unwrap(clean_scene, ext, tmp_path, levels):
    """As r13: a swelling mesh (shape key), with and without a topology-changing Subdivision."""
    obj = sphere()
    if levels:
        obj.modifiers.new("Subdivision", "SUBSURF").levels = levels
    obj.shape_key_add(name="Basis")
    key = obj.shape_key_add(name="Swell")
    for i, v in enumerate(obj.data.vertices):
        key.data[i].co = v.co * 1.02                               # a 2 % swell over 10 frames
    for frame, value in ((1, 0.0), (10, 1.0)):
        key.value = value
        key.keyframe_insert("value", frame=frame)
    clean_scene.view_layers[0].use_pass_uv = True
    clean_scene.tessera.aa = "NONE"
    clean_scene.render.film_transparent = True
    add_light(clean_scene)
    exported, passes = [], []
    for frame in (1, 2, 3):
        clean_scene.frame_set(frame)
        exported.append(export_mesh(ext, "Icosphere"))
        assert render_to(clean_scene, tmp_path / f"f{frame}.exr", "OPEN_EXR_MULTILAYER") == {"FINISHED"}
        img, channels = read(tmp_path / f"f{frame}.exr")
        uv = img[..., [i for i, c in enumerate(channels) if c.endswith(("UV.U", "UV.V"))]]
        passes.append((uv, img[..., channels.index(next(c for c in channels if c.endswith("Combined.A")))]))
    assert not np.allclose(exported[0][1].positions, exported[2][1].positions)    # the mesh does deform
    assert all(np.array_equal(m.uvs, exported[0][1].uvs) for _, m in exported)
    assert any("(cached)" in n for n in exported[2][0].notes)
    for uv, alpha in passes[1:]:
        both = (alpha > 0.99) & (passes[0][1] > 0.99)
        assert both.sum() > 200
        assert np.median(np.abs(uv[both] - passes[0][0][both]).max(-1)) < 0.01   # 0.35 when unwrapped again
    if not levels:                   # rest positions: the same unwrap whichever frame renders first
        ext.clear_caches()
        for path in glob.glob(os.path.join(ext.uv_unwrap.DISK.folder(), "*")):
            os.remove(path)
        _, mesh = export_mesh(ext, "Icosphere")
        assert np.array_equal(mesh.uvs, exported[0][1].uvs)


def test_the_operator_reports_a_crashing_unwrap(clean_scene, ext, monkeypatch):
    obj = sphere()
    bpy.context.view_layer.objects.active = obj
    monkeypatch.setenv("TESSERA_UNWRAP_SELFTEST", "segv")
    with pytest.raises(RuntimeError, match=r"xatlas crashed \(SIGSEGV\); no UV layer written"):
        bpy.ops.tessera.unwrap_xatlas()
    assert len(obj.data.uv_layers) == 0
    monkeypatch.delenv("TESSERA_UNWRAP_SELFTEST")
    ext.clear_caches()
    assert bpy.ops.tessera.unwrap_xatlas() == {"FINISHED"}
    assert "xatlas" in obj.data.uv_layers


def test_the_caches_are_bounded_in_bytes(tessera_addon, tmp_path):
    store = importlib.import_module(tessera_addon + ".addon.export.uv_store")
    uvs = [np.full((100, 3, 2), i / 10, np.float32) for i in range(5)]       # 2,400 bytes each
    memory = store.MemoryStore(max_bytes=5000)
    for i, u in enumerate(uvs):
        memory.put(i, (u, None))
    assert len(memory) == 2 and memory.bytes == 4800 and memory.get(4) is not None and memory.get(0) is None
    disk = store.DiskStore(lambda: str(tmp_path), max_bytes=5000)
    for i, u in enumerate(uvs):
        assert disk.store(f"k{i}", u) is None
        os.utime(tmp_path / f"k{i}.tuv", ns=(i * 10**9, i * 10**9))        # written in order
    assert sorted(p.name for p in tmp_path.iterdir()) == ["k3.tuv", "k4.tuv"]
    loaded, problem = disk.load("k4", 100)
    assert problem is None and np.array_equal(loaded, uvs[4])
