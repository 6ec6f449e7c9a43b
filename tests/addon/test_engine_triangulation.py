"""The triangulation of quads and n-gons kept between renders (addon/export/triangulation_cache.py):
used only while positions and faces are equal to those it was built from, and
every export, hit or miss, gives Blender's own loop triangles."""
import bpy
import numpy as np
import pytest

from installed_extension import addon_module

xexport = addon_module("export")
xmesh = addon_module("export.mesh")
xcache = addon_module("export.triangulation_cache")
CACHE = xcache.TRIANGULATIONS


def quad_grid(scene, n=12, seed=0):
    """(n x n) non-planar quads (the split test decides per quad) and two pentagons."""
    rng = np.random.default_rng(seed)
    xs, ys = np.meshgrid(np.arange(n + 1, dtype=float), np.arange(n + 1, dtype=float))
    verts = np.stack([xs, ys, rng.uniform(-0.4, 0.4, xs.shape)], -1).reshape(-1, 3)
    verts[:, :2] += rng.uniform(-0.3, 0.3, (len(verts), 2))
    faces = [(j * (n + 1) + i, j * (n + 1) + i + 1, (j + 1) * (n + 1) + i + 1, (j + 1) * (n + 1) + i)
             for j in range(n) for i in range(n)]
    verts = [tuple(v) for v in verts]
    for k in range(2):
        start = len(verts)
        verts += [(n + 2 + 3 * k + np.cos(a), np.sin(a), 0.1 * np.sin(3 * a))
                  for a in np.linspace(0, 2 * np.pi, 5, endpoint=False)]
        faces.append(tuple(range(start, start + 5)))
    me = bpy.data.meshes.new("Grid")
    me.from_pydata(verts, [], faces)
    obj = bpy.data.objects.new("Grid", me)
    scene.collection.objects.link(obj)
    return obj


def exported_triangles(obj):
    ex = xexport.export_scene(bpy.context.evaluated_depsgraph_get())
    (mesh,) = [m for m in ex.scene.meshes if m.name == obj.name]
    return mesh.triangles


def blenders_triangles(obj):
    me = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
    me.calc_loop_triangles()
    loops = np.empty(3 * len(me.loop_triangles), np.int32)
    me.loop_triangles.foreach_get("loops", loops)
    return xmesh.read_corner_verts(me)[loops].reshape(-1, 3)


def quad_flips(obj):
    me = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
    counts = np.array([p.loop_total for p in me.polygons])
    starts = np.array([p.loop_start for p in me.polygons])[counts == 4]
    return xmesh._quad_flips(xmesh.read_positions(me), xmesh.read_corner_verts(me), starts)


@pytest.fixture
def grid(clean_scene):
    xexport.clear_caches()
    return quad_grid(clean_scene)


def test_an_unchanged_mesh_reuses_its_triangulation(grid):
    hits, misses = CACHE.hits, CACHE.misses
    first = exported_triangles(grid)
    second = exported_triangles(grid)
    assert (CACHE.hits - hits, CACHE.misses - misses) == (1, 1)
    assert np.array_equal(first, blenders_triangles(grid)) and np.array_equal(second, first)
    assert CACHE.bytes > 0


def test_moved_vertices_rebuild_it(grid):
    exported_triangles(grid)
    flips_before = quad_flips(grid)
    rng = np.random.default_rng(5)
    for v in grid.data.vertices:                   # new heights: many quads now split the other way
        v.co.z = rng.uniform(-0.4, 0.4)
    grid.data.update()
    assert not np.array_equal(quad_flips(grid), flips_before)   # a stale triangulation would be wrong
    misses = CACHE.misses
    assert np.array_equal(exported_triangles(grid), blenders_triangles(grid))
    assert CACHE.misses == misses + 1


def test_changed_faces_rebuild_it(grid):
    before = exported_triangles(grid)
    grid.data.polygons[3].flip()                   # the same positions, that face's corners reversed
    grid.data.update()
    misses = CACHE.misses
    after = exported_triangles(grid)
    assert CACHE.misses == misses + 1
    assert np.array_equal(after, blenders_triangles(grid)) and not np.array_equal(after, before)


def test_a_triangles_only_mesh_is_not_stored(clean_scene):
    xexport.clear_caches()
    me = bpy.data.meshes.new("Tris")
    me.from_pydata([(0, 0, 0), (1, 0, 0), (0, 1, 0), (1, 1, 0)], [], [(0, 1, 2), (1, 3, 2)])
    obj = bpy.data.objects.new("Tris", me)
    clean_scene.collection.objects.link(obj)
    exported_triangles(obj)
    assert CACHE.bytes == 0


def test_loading_a_file_empties_it(grid):
    exported_triangles(grid)
    assert CACHE.bytes > 0
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    assert CACHE.bytes == 0


def test_it_is_bounded_and_hands_out_read_only_arrays():
    positions = np.zeros((4, 3), np.float32)
    maps = [np.arange(6, dtype=np.int32), np.arange(2, dtype=np.int32)]
    built = []

    def build():
        built.append(1)
        return np.arange(6, dtype=np.intp).reshape(2, 3)

    cache = xcache.TriangulationCache(max_bytes=200)   # room for one entry of these (128 bytes)
    a = cache.loops("a", positions, maps[0].copy(), maps[1].copy(), build)
    assert not a.flags.writeable
    cache.loops("b", positions, maps[0].copy(), maps[1].copy(), build)   # pushes "a" out
    cache.loops("a", positions, maps[0].copy(), maps[1].copy(), build)
    assert len(built) == 3 and cache.bytes <= 200
    cache.loops("a", positions, maps[0].copy(), maps[1].copy(), build)
    assert len(built) == 3                          # "a" was kept the second time
    nan = positions.copy()
    nan[0, 0] = np.nan
    cache.loops("n", nan, maps[0].copy(), maps[1].copy(), build)
    cache.loops("n", nan, maps[0].copy(), maps[1].copy(), build)
    assert len(built) == 5                          # NaN never equals: always rebuilt, never wrong
