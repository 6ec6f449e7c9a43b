"""The Python-C kernel interface: constants defined once (kernels/limits.h,
records.h) and read from the compiled module, and every entry point checking
its buffers' element type, writability and size, naming the argument."""
import ast
import pathlib

import numpy as np
import pytest

import tessera
from tessera import _kernels, pipeline
from tessera import limits as L
from tessera.aa import sample_offsets
from tessera.demo import demo_scene, demo_settings
from tessera.passes import KERNEL_PASSES, SPECS

REPO = pathlib.Path(__file__).resolve().parents[1]
CODE_GROUPS = ("WRAP_CODES", "FILTER_CODES", "LIGHTING_CODES", "SHADING_CODES")


# ---- constants ---------------------------------------------------------------

def test_python_constants_are_the_modules():
    assert len(L.KERNEL_CONSTANTS) > 80
    for name, value in L.KERNEL_CONSTANTS.items():
        assert getattr(L, name) == getattr(_kernels, name), name
    for group in CODE_GROUPS:
        assert getattr(L, group) == getattr(_kernels, group), group
        prefix = group[:-len("CODES")]
        assert {prefix + k: v for k, v in getattr(L, group).items()} == \
            {k: v for k, v in L.KERNEL_CONSTANTS.items() if k.startswith(prefix)}, group
    # the names the rest of core uses
    for name in ("SUBPIXEL_BITS", "SUBPIXEL_ONE", "GUARD_BAND", "TILE_SIZE", "MAX_SAMPLES", "MAX_THREADS",
                 "LIGHT_MIN_DISTANCE", "COLOR_MAX", "MAX_ANISOTROPY", "MESH_NONE", "PIECE_WHOLE", "PIECE_SWAPPED",
                 "MATERIAL_STRIDE", "LIGHT_STRIDE", "INT_PARAMS", "FLOAT_PARAMS", "STATS_COUNT",
                 "LIGHT_POINT", "LIGHT_SUN", "LIGHT_SPOT", "P_PASS_MESH_INDEX", "F_LOD_BIAS", "S_TILES",
                 "P_PASS_SAMPLE_TRIANGLE", "TRIANGLE_NONE"):
        assert hasattr(L, name), name
    assert L.SUBPIXEL_ONE == 1 << L.SUBPIXEL_BITS
    assert np.float32(L.COLOR_MAX) == L.COLOR_MAX and np.isfinite(np.float32(L.COLOR_MAX))


def _group(prefix):
    return {k: v for k, v in L.KERNEL_CONSTANTS.items() if k.startswith(prefix)}


@pytest.mark.parametrize("prefix, count", [("P_", "INT_PARAMS"), ("S_", "STATS_COUNT")])
def test_sequential_lists_number_every_slot_once(prefix, count):
    assert sorted(_group(prefix).values()) == list(range(getattr(L, count)))


@pytest.mark.parametrize("layout, stride", [("MATERIAL_LAYOUT", "MATERIAL_STRIDE"), ("LIGHT_LAYOUT", "LIGHT_STRIDE"),
                                            ("FLOAT_PARAMS_LAYOUT", "FLOAT_PARAMS")])
def test_record_fields_neither_overlap_nor_leave_the_record(layout, stride):
    fields = dict(getattr(_kernels, layout))
    assert fields.pop(stride) == (getattr(L, stride), 0)
    end = 0
    for name, (at, width) in sorted(fields.items(), key=lambda item: item[1]):
        assert at >= end and width >= 1, name
        assert getattr(L, name) == at, name
        end = at + width
    assert end <= getattr(L, stride)
    prefix = {"MATERIAL_LAYOUT": "MAT_", "LIGHT_LAYOUT": "LIGHT_", "FLOAT_PARAMS_LAYOUT": "F_"}[layout]
    assert set(fields) <= set(_group(prefix))


@pytest.mark.parametrize("group", CODE_GROUPS + ("LIGHT_CODES",))
def test_codes_are_numbered_from_zero_in_order(group):
    assert list(getattr(_kernels, group).values()) == list(range(len(getattr(_kernels, group))))


def _exported():
    names = set(L.KERNEL_CONSTANTS) | set(CODE_GROUPS)
    return names


def _literal(node):
    """Whether an expression is made of literals only (a number, a tuple or dict
    of them, range(...) of them)."""
    if isinstance(node, ast.Constant):
        return isinstance(node.value, (int, float)) and not isinstance(node.value, bool)
    if isinstance(node, ast.UnaryOp):
        return _literal(node.operand)
    if isinstance(node, ast.BinOp):
        return _literal(node.left) and _literal(node.right)
    if isinstance(node, (ast.Tuple, ast.List)):
        return bool(node.elts) and all(_literal(e) for e in node.elts)
    if isinstance(node, ast.Dict):
        return bool(node.values) and all(_literal(v) for v in node.values)
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in ("range", "np.float32"):
        return all(_literal(a) for a in node.args)
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):   # np.float32(3e38)
        return all(_literal(a) for a in node.args) and bool(node.args)
    return False


def _targets(target):
    if isinstance(target, ast.Name):
        yield target.id
    elif isinstance(target, (ast.Tuple, ast.List)):
        for e in target.elts:
            yield from _targets(e)


def literal_copies(paths):
    """(file, line, name) of every assignment of literals to a kernel constant's
    name (or a name ending in _NAME, such as L_COLOR_MAX)."""
    exported = _exported()
    found = []
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, (ast.Assign, ast.AnnAssign)) and node.value is not None and _literal(node.value):
                for target in (node.targets if isinstance(node, ast.Assign) else [node.target]):
                    for name in _targets(target):
                        if name in exported or any(name.endswith("_" + e) for e in exported):
                            found.append((path.name, node.lineno, name))
    return found


def test_no_kernel_constant_is_typed_twice():
    paths = sorted((REPO / "core").glob("*.py")) + sorted((REPO / "tests").glob("*.py"))
    paths += sorted((REPO / "bench").rglob("*.py"))
    assert len(paths) > 30
    assert literal_copies(paths) == []


def test_the_copy_finder_finds_copies(tmp_path):
    copy = tmp_path / "old_limits.py"
    copy.write_text("TILE_SIZE = 64\nMAT_KA, MAT_KD = 0, 3\n(P_WIDTH, P_HEIGHT) = range(2)\n"
                    "WRAP_CODES = {'REPEAT': 0}\nL_COLOR_MAX = 3.0e38\nCOLOR_MAX = np.float32(3.0e38)\n"
                    "W = H = 64\nMESH_NONE = L.MESH_NONE\n")
    assert [name for _, _, name in literal_copies([copy])] == [
        "TILE_SIZE", "MAT_KA", "MAT_KD", "P_WIDTH", "P_HEIGHT", "WRAP_CODES", "L_COLOR_MAX", "COLOR_MAX"]


# ---- buffers -------------------------------------------------------------------

NUMPY_NAMES = {np.dtype(np.float32): "float32", np.dtype(np.float64): "float64", np.dtype(np.int32): "int32",
               np.dtype(np.int64): "int64", np.dtype(np.uint8): "uint8"}


def _wrong(array):
    """The same values in the wrong element type: float64, or float32 for a float64 buffer."""
    array = np.asarray(array)
    return array.astype(np.float32 if array.dtype == np.float64 else np.float64)


def _read_only(array):
    array = np.array(array)
    array.flags.writeable = False
    return array


@pytest.fixture(scope="module")
def frame_buffers():
    """render_tiles' buffers for a small demo frame with every pass."""
    scene = demo_scene(48, 32)
    settings = demo_settings(48, 32, aa="MSAA", aa_samples=4, shading="GOURAUD",
                             passes=("depth", "normal", "uv", "coverage", "mesh_index", "cryptomatte_object"))
    p = pipeline.prepare(scene, settings)
    W, H, S = settings.width, settings.height, settings.samples
    mesh = np.repeat(np.arange(len(scene.meshes), dtype=np.int32), [len(m.triangles) for m in scene.meshes])
    outputs = {f"out_{name}": np.zeros(SPECS[name].shape(H, W, S), SPECS[name].dtype) for name in KERNEL_PASSES}
    outputs["stats"] = np.zeros(L.STATS_COUNT, np.int64)
    buffers = pipeline.kernel_buffers(p, sample_offsets(S), mesh, outputs)
    return buffers, len(p.bins.tile_offsets) - 1


def test_render_tiles_takes_the_buffers_it_names(frame_buffers):
    buffers, ntiles = frame_buffers
    assert tuple(buffers) == _kernels.RENDER_BUFFERS
    out = {k: (np.zeros_like(v) if k.startswith("out_") or k == "stats" else v) for k, v in buffers.items()}
    _kernels.render_tiles(out, 0, ntiles)
    reference = tessera.render(demo_scene(48, 32), demo_settings(48, 32, aa="MSAA", aa_samples=4, shading="GOURAUD",
                                                                 passes=("depth",)))
    assert np.array_equal(out["out_color"], reference.color)
    assert np.array_equal(out["out_depth"], reference.depth)


@pytest.mark.parametrize("name", _kernels.RENDER_BUFFERS)
def test_render_tiles_refuses_a_wrong_element_type(frame_buffers, name):
    buffers, ntiles = frame_buffers
    want = NUMPY_NAMES[np.asarray(buffers[name]).dtype]
    got = "float32" if want == "float64" else "float64"
    with pytest.raises(TypeError, match=f"^render_tiles: '{name}' must be {want}, got {got}$"):
        _kernels.render_tiles({**buffers, name: _wrong(buffers[name])}, 0, ntiles)


@pytest.mark.parametrize("name", [n for n in _kernels.RENDER_BUFFERS if n.startswith("out_") or n == "stats"])
def test_render_tiles_refuses_a_read_only_output(frame_buffers, name):
    buffers, ntiles = frame_buffers
    with pytest.raises(TypeError, match=f"render_tiles: '{name}' is read-only"):
        _kernels.render_tiles({**buffers, name: _read_only(buffers[name])}, 0, ntiles)


@pytest.mark.parametrize("name", ["out_color", "out_depth", "out_coverage", "out_sample_triangle", "tri_xy",
                                  "corner_light", "materials", "sample_xy", "tile_offsets", "ip"])
def test_render_tiles_refuses_a_buffer_too_small(frame_buffers, name):
    buffers, ntiles = frame_buffers
    with pytest.raises(ValueError, match=f"render_tiles: '{name}' holds"):
        _kernels.render_tiles({**buffers, name: np.asarray(buffers[name]).ravel()[:1].copy()}, 0, ntiles)


def test_render_tiles_refuses_missing_unknown_and_positional_buffers(frame_buffers):
    buffers, ntiles = frame_buffers
    missing = {k: v for k, v in buffers.items() if k != "out_uv"}
    with pytest.raises(TypeError, match="render_tiles: missing buffer 'out_uv'"):
        _kernels.render_tiles(missing, 0, ntiles)
    with pytest.raises(TypeError, match="render_tiles: unknown buffer 'out_albedo'"):
        _kernels.render_tiles({**buffers, "out_albedo": buffers["out_color"]}, 0, ntiles)
    with pytest.raises(TypeError):
        _kernels.render_tiles(*buffers.values(), 0, ntiles)
    bad = buffers["tile_triangles"].copy()
    bad[0] = len(buffers["tri_orig"])
    with pytest.raises(ValueError, match="'tile_triangles' holds an index past 'tri_orig'"):
        _kernels.render_tiles({**buffers, "tile_triangles": bad}, 0, ntiles)


def _entry_points():
    """Each entry point but render_tiles: a valid call, and the names of its buffer arguments by position."""
    n = 4
    tris = np.array([[0, 1, 2], [1, 3, 2]], np.int32)
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], np.float32)
    m12, mvp = tuple(np.eye(4)[:3].ravel()), tuple(np.eye(4).ravel())
    world, clip = np.zeros((n, 3)), np.zeros((n, 4))
    clip_vertices = np.array([[0, 0, 0, 1], [0.5, 0, 0, 1], [0, 0.5, 0, 1], [0.5, 0.5, 0, 1]], np.float64)
    t = len(tris)
    ip, fp = np.zeros(L.INT_PARAMS, np.int32), np.zeros(L.FLOAT_PARAMS, np.float32)
    ip[L.P_N_LIGHTS] = 1
    lights = np.zeros((1, L.LIGHT_STRIDE), np.float32)
    lights[0, L.LIGHT_POSITION:L.LIGHT_POSITION + 3] = (0, 0, 2)
    lights[0, L.LIGHT_INTENSITY:L.LIGHT_INTENSITY + 3] = 1
    image = np.random.default_rng(1).random((8, 8, 4)).astype(np.float32)
    bbox = np.array([[0, 0, 8, 8], [4, 4, 80, 70]], np.int32)
    return {
        "transform_vertices": (lambda a: _kernels.transform_vertices(a[0], m12, mvp, a[1], a[2], 1),
                               [positions, world, clip], ["positions", "world", "clip"], {1, 2}),
        "assemble_mesh": (lambda a: _kernels.assemble_mesh(a[0], a[1], a[2], a[3], a[4], False, a[5],
                                                           tuple(np.eye(3).ravel()), (0, 1, 2), a[6], (0.0, 0.0, 5.0),
                                                           (0.0, 0.0, -1.0), False, 1),
                          [positions.astype(np.float64), tris, np.zeros((t, 9), np.float32), np.zeros((t, 3), np.float32),
                           np.zeros((t, 9), np.float32), np.ones((t, 9), np.float32), np.zeros(t, np.float32)],
                          ["world", "triangles", "corner_position", "face_normal", "corner_normal", "given_normals",
                           "facing"], {2, 3, 4, 6}),
        "setup_triangles": (lambda a: _kernels.setup_triangles(a[0], a[1], 16, 16, 0, 0, 16, 16, False, 2.0, 2.0,
                                                               *a[2:], 1),
                            [clip_vertices, tris, np.zeros((t, 6), np.int32), np.zeros((t, 6)), np.zeros((t, 4), np.int32),
                             np.zeros((t, 3), np.float32), np.zeros((t, 3), np.float32), np.zeros(t, np.int32),
                             np.zeros(t, np.int32), np.zeros(t, np.uint8),
                             np.zeros(n * _kernels.SCREEN_VERTEX_BYTES, np.uint8)],
                            ["clip_vertices", "corner_vertex", "xy", "screen", "bbox", "depth", "inv_w", "piece", "orig",
                             "needs_clip", "vertex_scratch"], set(range(2, 11))),
        "count_clipped_pieces": (lambda a: _kernels.count_clipped_pieces(*a, 16, 16, 0, 0, 16, 16, False, 2.0, 2.0, 0, 1),
                                 [clip_vertices, tris, np.zeros(t, np.uint8)],
                                 ["clip_vertices", "corner_vertex", "needs_clip"], {2}),
        "fill_clipped_pieces": (lambda a: _kernels.fill_clipped_pieces(*a[:3], 16, 16, 0, 0, 16, 16, False, 2.0, 2.0, 0,
                                                                       0, *a[3:], 1),
                                [clip_vertices, tris, np.zeros(t, np.uint8), np.zeros((t, 6), np.int32), np.zeros((t, 6)),
                                 np.zeros((t, 4), np.int32), np.zeros((t, 3), np.float32), np.zeros((t, 3), np.float32),
                                 np.zeros(t, np.int32), np.zeros(t, np.int32), np.zeros((1, 9))],
                                ["clip_vertices", "corner_vertex", "needs_clip", "xy", "screen", "bbox", "depth", "inv_w",
                                 "piece", "orig", "piece_bary"], set(range(2, 11))),
        "bin_triangles": (lambda a: _kernels.bin_triangles(a[0], 2, 2, a[1], a[2], a[3], True, 1),
                          [bbox, np.array([[1, 2, 1, 1]], np.int32), np.array([0, 1, 3, 4, 5], np.int32),
                           np.zeros(5, np.int32)],
                          ["bbox", "chunk_counts", "offsets", "tile_triangles"], {3}),
        "light_points": (lambda a: _kernels.light_points(*a),
                         [ip, fp, lights, positions, np.tile(np.float32([0, 0, 1]), (n, 1)), np.full(n, 8, np.float32),
                          np.zeros((n, 6), np.float32)],
                         ["ip", "fp", "lights", "positions", "normals", "shininess", "out"], {6}),
        "fxaa": (lambda a: _kernels.fxaa(a[0], a[1], a[2], 8, 8),
                 [image, np.zeros_like(image), np.zeros((8, 8), np.uint8)], ["image", "out", "changed"], {1, 2}),
    }


ENTRY_ARGS = [(fn, i) for fn, (_, args, _, _) in _entry_points().items() for i in range(len(args))]


@pytest.mark.parametrize("fn", list(_entry_points()))
def test_entry_points_accept_their_valid_call(fn):
    call, args, _, _ = _entry_points()[fn]
    call(args)


@pytest.mark.parametrize("fn, i", ENTRY_ARGS)
def test_entry_points_refuse_a_wrong_element_type(fn, i):
    call, args, names, _ = _entry_points()[fn]
    want = NUMPY_NAMES[args[i].dtype]
    got = "float32" if want == "float64" else "float64"
    args[i] = _wrong(args[i])
    with pytest.raises(TypeError, match=f"^{fn}: '{names[i]}' must be {want}, got {got}$"):
        call(args)


@pytest.mark.parametrize("fn, i", [(fn, i) for fn, (_, _, _, out) in _entry_points().items() for i in sorted(out)])
def test_entry_points_refuse_a_read_only_output(fn, i):
    call, args, names, _ = _entry_points()[fn]
    args[i] = _read_only(args[i])
    with pytest.raises(TypeError, match=f"^{fn}: '{names[i]}' is read-only"):
        call(args)


def test_fxaa_of_a_float64_image_raises_instead_of_reading_garbage():
    image = np.random.default_rng(2).random((8, 8, 4))
    out = np.zeros((8, 8, 4), np.float32)
    with pytest.raises(TypeError, match="fxaa: 'image' must be float32, got float64"):
        _kernels.fxaa(image, out, np.zeros((8, 8), np.uint8), 8, 8)
    assert not out.any()


def test_a_non_contiguous_buffer_is_refused_by_name():
    image = np.zeros((8, 16, 4), np.float32)[:, ::2]
    with pytest.raises(TypeError, match="fxaa: 'image' must be a C-contiguous float32 buffer, got ndarray"):
        _kernels.fxaa(image, np.zeros((8, 8, 4), np.float32), np.zeros((8, 8), np.uint8), 8, 8)
