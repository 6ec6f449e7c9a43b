"""Memory across renders in one Blender process: the texture cache is bounded in
bytes, emptied when a file is loaded, forgets deleted images and keeps nothing
a failed render read; rendering many files one after the other keeps RSS flat."""
import gc
import importlib
import math

import bpy
import numpy as np
import OpenImageIO as oiio
import pytest

TEXTURE_SIZE = 1024          # a 1024² texture is about 22 MB in core (float32 RGBA and its mip pyramid)
MiB = 2 ** 20


@pytest.fixture
def cache_module(tessera_addon):
    """The installed extension's texture cache module (the one the engine and its handlers use)."""
    return importlib.import_module(tessera_addon + ".addon.export.texture_cache")


def rss_bytes():
    gc.collect()
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    raise AssertionError("no VmRSS in /proc/self/status")


def write_texture(path, seed, size=TEXTURE_SIZE):
    """A size² RGB PNG, different for every seed."""
    y, x = np.mgrid[0:size, 0:size].astype(np.float32) / size
    rgb = np.stack([(x + 0.13 * seed) % 1.0, (y + 0.29 * seed) % 1.0, ((x + y) * 0.5 + 0.37 * seed) % 1.0], -1)
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), oiio.ImageSpec(size, size, 3, "uint8")), out.geterror()
    assert out.write_image(np.ascontiguousarray(rgb)), out.geterror()
    out.close()
    return path


def textured_planes(scene, images, name="P"):
    """A row of planes facing the camera of build_scene, one image each (linked into Base Color)."""
    objects = []
    for k, image in enumerate(images):
        x = (k - (len(images) - 1) / 2) * 1.5
        bpy.ops.mesh.primitive_plane_add(size=1.4, location=(x, 0, 0), rotation=(math.pi / 2, 0, 0))
        obj = bpy.context.active_object
        obj.name = f"{name}{k}"
        mat = bpy.data.materials.new(f"{name}{k}")
        if mat.node_tree is None:   # Blender 4.x: nodes are opt-in
            mat.use_nodes = True
        node = mat.node_tree.nodes.new("ShaderNodeTexImage")
        node.image = image
        mat.node_tree.links.new(node.outputs["Color"], mat.node_tree.nodes["Principled BSDF"].inputs["Base Color"])
        obj.data.materials.append(mat)
        objects.append(obj)
    return objects


def build_scene():
    """An empty scene with the Tessera engine, an orthographic camera on the planes, 64x48, UNLIT."""
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    scene = bpy.context.scene
    scene.render.engine = "TESSERA"
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    cam.data.type, cam.data.ortho_scale = "ORTHO", 5.0
    cam.location, cam.rotation_euler = (0, -6, 0), (math.pi / 2, 0, 0)
    scene.collection.objects.link(cam)
    scene.camera = cam
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 64, 48, 100
    scene.tessera.lighting, scene.tessera.aa = "UNLIT", "NONE"
    return scene


def render(scene, path):
    scene.render.filepath = str(path)
    scene.render.image_settings.file_format = "PNG"
    return bpy.ops.render.render(write_still=True)


@pytest.mark.slow
def test_rendering_many_files_keeps_memory_flat(tessera_addon, tmp_path):
    """Ten files of three textures each, opened and rendered (two frames) one after the other:
    the textures of a file are dropped when the next one loads (before: +65 MB a file)."""
    files = []
    for i in range(10):
        scene = build_scene()
        images = [bpy.data.images.load(str(write_texture(tmp_path / f"t{i}_{k}.png", 3 * i + k)))
                  for k in range(3)]
        textured_planes(scene, images)
        files.append(tmp_path / f"scene{i}.blend")
        bpy.ops.wm.save_as_mainfile(filepath=str(files[-1]))
    rss = []
    for i, path in enumerate(files):
        bpy.ops.wm.open_mainfile(filepath=str(path))
        scene = bpy.context.scene
        for frame in (1, 2):
            scene.frame_set(frame)
            assert render(scene, tmp_path / f"r{i}_{frame}.png") == {"FINISHED"}
        rss.append(rss_bytes())
    growth = max(rss[3:]) - rss[2]
    print("RSS after each file (MB):", [round(r / MiB) for r in rss])
    # one file's textures are ~66 MB: the old cache grew by that much per file (~460 MB here)
    assert growth < 120 * MiB, [round(r / MiB) for r in rss]


def test_loading_a_file_empties_the_cache(clean_scene, tmp_path, cache_module):
    image = bpy.data.images.load(str(write_texture(tmp_path / "a.png", 1, 64)))
    textured_planes(clean_scene, [image])
    assert render(clean_scene, tmp_path / "a_out.png") == {"FINISHED"}
    cache = cache_module.TEXTURES
    assert len(cache) == 1 and cache.nbytes > 64 * 64 * 16
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    assert len(cache) == 0 and cache.nbytes == 0


def test_a_deleted_image_drops_its_texture(clean_scene, tmp_path, cache_module):
    images = [bpy.data.images.load(str(write_texture(tmp_path / f"{n}.png", k, 64))) for k, n in enumerate("abc")]
    objects = textured_planes(clean_scene, images)
    assert render(clean_scene, tmp_path / "out.png") == {"FINISHED"}
    cache = cache_module.TEXTURES
    assert len(cache) == 3
    one = cache.nbytes // 3
    # deleted with its users: gone at the next depsgraph update (the UI makes one at once)
    bpy.data.objects.remove(objects[0])
    bpy.data.images.remove(images[0])
    bpy.context.view_layer.update()
    assert len(cache) == 2 and cache.nbytes == 2 * one
    # deleted without any update: gone when the next render starts, before it reads anything
    objects[1].data.materials[0].node_tree.nodes["Image Texture"].image = None
    bpy.data.images.remove(images[1])
    cache_module.TEXTURES.misses = 0
    render(clean_scene, tmp_path / "out2.png")
    assert len(cache) == 1 and cache.nbytes == one and cache.misses == 0
    # a new image under a deleted one's name and file is a new image: read, not taken from the cache
    again = bpy.data.images.load(str(tmp_path / "b.png"))
    assert again.name == "b.png"
    objects[1].data.materials[0].node_tree.nodes["Image Texture"].image = again
    render(clean_scene, tmp_path / "out3.png")
    assert len(cache) == 2 and cache.misses == 1


def test_a_failed_render_keeps_nothing_it_read(clean_scene, tmp_path, cache_module):
    first = bpy.data.images.load(str(write_texture(tmp_path / "kept.png", 1, 64)))
    (plane,) = textured_planes(clean_scene, [first])
    assert render(clean_scene, tmp_path / "ok.png") == {"FINISHED"}
    cache = cache_module.TEXTURES
    kept = cache.nbytes
    assert len(cache) == 1
    # a second textured object whose next material slot cannot be exported: its emission
    # (1e38 x 1e6) overflows float32, an error raised after the texture was read
    second = bpy.data.images.load(str(write_texture(tmp_path / "read.png", 2, 64)))
    (other,) = textured_planes(clean_scene, [second], name="Q")
    bad = bpy.data.materials.new("Overflow")
    if bad.node_tree is None:
        bad.use_nodes = True
    bsdf = bad.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Emission Color"].default_value = (1e38, 1e38, 1e38, 1)
    bsdf.inputs["Emission Strength"].default_value = 1e6
    other.data.materials.append(bad)
    with pytest.raises(RuntimeError, match="Overflow"):
        render(clean_scene, tmp_path / "failed.png")
    assert len(cache) == 1 and cache.nbytes == kept     # the first image's texture, reused, stays
    other.data.materials.pop()
    cache.misses = 0
    assert render(clean_scene, tmp_path / "ok2.png") == {"FINISHED"}
    assert len(cache) == 2 and cache.misses == 1        # the second image is read again, then kept


def test_the_cache_is_bounded_in_bytes(clean_scene, tmp_path, cache_module):
    cache = cache_module.TEXTURES
    with open("/proc/meminfo") as f:
        ram = next(int(line.split()[1]) * 1024 for line in f if line.startswith("MemTotal:"))
    assert cache.budget == cache_module.default_budget() == min(4 * 2**30, ram // 8)
    images = [bpy.data.images.load(str(write_texture(tmp_path / f"{k}.png", k, 64))) for k in range(4)]
    textured_planes(clean_scene, images)
    try:
        assert render(clean_scene, tmp_path / "a.png") == {"FINISHED"}
        one = cache.nbytes // 4
        assert len(cache) == 4
        cache_module.set_texture_budget(2 * one + one // 2)     # trims at once, least recently used first
        assert len(cache) == 2 and cache.nbytes == 2 * one
        assert render(clean_scene, tmp_path / "b.png") == {"FINISHED"}
        assert len(cache) == 2 and cache.nbytes <= cache.budget
        cache_module.set_texture_budget(one // 2)               # no texture fits: nothing is kept
        assert render(clean_scene, tmp_path / "c.png") == {"FINISHED"}
        assert len(cache) == 0
    finally:
        cache_module.set_texture_budget(None)
    assert cache.budget == cache_module.default_budget()


def test_render_scope_commits_or_rolls_back(cache_module):
    cache = cache_module.TextureCache(budget=100)
    cache.put("before", "t0", 10, "img0")
    with cache.render_scope():
        cache.put("ok", "t1", 10, "img1")
    assert "ok" in cache
    with pytest.raises(KeyError):
        with cache.render_scope():
            assert cache.get("before") == "t0"
            cache.put("failed", "t2", 10, "img2")
            raise KeyError("the render failed")
    assert "failed" not in cache and "before" in cache and cache.nbytes == 20
    scope = cache.begin()
    cache.put("cancelled", "t3", 10, "img3")
    scope.close()                                   # never committed: rolled back
    assert "cancelled" not in cache
    scope = cache.begin()
    cache.put("finished", "t4", 10, "img4")
    scope.commit()
    scope.close()
    assert "finished" in cache
    cache.keep_owners({"img0", "img4"})
    assert sorted(k for k in ("before", "ok", "finished") if k in cache) == ["before", "finished"]
    assert not cache.put("huge", "t5", 101, "img5") and "huge" not in cache
