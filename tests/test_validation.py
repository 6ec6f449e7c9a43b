"""Bad scene input fails at construction with a ValueError naming the object and the element.

Every ``match`` checks two things: which object is wrong (``mesh 'floor'``,
``material 'steel'``, ...) and where (an index, a field, a component), so a
vague message fails the test. Warnings are errors here: a NumPy overflow or
complex-cast warning would mean the value reached NumPy unchecked.
"""
import math
import re

import numpy as np
import pytest

import tessera
from tessera import (Camera, Material, Mesh, PointLight, RenderSettings, Scene, SpotLight,
                     SunLight, Texture)

pytestmark = pytest.mark.filterwarnings("error")

NAN, INF = float("nan"), float("inf")


def msg(*parts: str) -> str:
    """A pattern requiring every literal part, in order."""
    return ".*".join(re.escape(p) for p in parts)


# A 4-vertex, 3-triangle mesh, so that indices like (3, 1) and [2, 0] exist.
POSITIONS = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], np.float64)
TRIANGLES = np.array([[0, 1, 2], [1, 3, 2], [0, 1, 3]], np.int64)
N_TRI = len(TRIANGLES)


def mesh(**kw) -> Mesh:
    args = dict(positions=POSITIONS.copy(), triangles=TRIANGLES.copy(), name="floor")
    args.update(kw)
    return Mesh(**args)


def corners(k: int, value: float = 0.5) -> np.ndarray:
    return np.full((N_TRI, 3, k), value)


def with_bad(arr: np.ndarray, index: tuple, value) -> np.ndarray:
    arr = np.array(arr, dtype=np.float64)
    arr[index] = value
    return arr


def camera(**kw) -> Camera:
    args = dict(view=tessera.look_at((0.5, 0.5, 3.0), (0.5, 0.5, 0.0), (0.0, 1.0, 0.0)),
                projection=tessera.perspective(0.8, 1.0, 0.1, 10.0), name="cam")
    args.update(kw)
    return Camera(**args)


def scene(**kw) -> Scene:
    args = dict(meshes=[mesh()], materials=[], lights=[], camera=camera(), name="shot")
    args.update(kw)
    return Scene(**args)


# --- the valid case ------------------------------------------------------------

def test_minimal_scene_renders_without_nan():
    one = Mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], name="tri")
    cam = Camera(tessera.look_at((0.3, 0.3, 3.0), (0.3, 0.3, 0.0), (0.0, 1.0, 0.0)),
                 tessera.perspective(0.8, 1.0, 0.1, 10.0))
    s = Scene([one], [], [], cam, ambient=0.2)
    frame = tessera.render(s, RenderSettings(width=16, height=16))
    assert frame.color.shape == (16, 16, 4)
    assert not np.isnan(frame.color).any()
    assert (frame.color[..., 3] > 0).any(), "the triangle should cover some pixels"


def test_valid_values_at_the_edges_are_accepted():
    Material(name="m", kd=0, ks=0, shininess=0, emission=0)
    SpotLight((0, 0, 1), (0, 0, -1), cone_angle=math.pi, blend=0)
    SpotLight((0, 0, 1), (0, 0, -1), blend=1)
    RenderSettings(width=1, height=65536, threads=0, aa="MSAA", aa_samples=16)
    RenderSettings(width=np.int64(8), height=np.int32(8))
    Camera(np.eye(4), tessera.orthographic(1, 1, 0.1, 10))
    mesh(triangles=TRIANGLES.astype(np.float64))  # integral floats are fine


@pytest.mark.parametrize("dtype", [np.float16, np.float32, np.float64, np.longdouble,
                                   np.int8, np.uint8, np.int64, np.uint64])
def test_mesh_accepts_any_real_dtype(dtype):
    m = mesh(positions=POSITIONS.astype(dtype), triangles=TRIANGLES.astype(dtype),
             uvs=corners(2, 0).astype(dtype), colors=corners(3, 1).astype(dtype),
             material_indices=np.zeros(N_TRI, dtype))
    assert (m.positions.dtype, m.triangles.dtype, m.uvs.dtype) == (np.float32, np.int32, np.float32)
    assert m.material_indices.dtype == np.int32


def test_empty_mesh_renders():
    empty = Mesh(np.zeros((0, 3)), np.zeros((0, 3), int), name="empty")
    frame = tessera.render(scene(meshes=[empty]), RenderSettings(width=8, height=8))
    assert not np.isnan(frame.color).any()


def test_light_direction_is_normalised_whatever_its_scale():
    for scale in (1e-200, 1.0, 1e200):
        d = SunLight((0.0, scale, -scale)).direction
        np.testing.assert_allclose(d, (0.0, 2 ** -0.5, -(2 ** -0.5)))
        d = SpotLight((0, 0, 0), (scale, 0.0, 0.0)).direction
        np.testing.assert_allclose(d, (1.0, 0.0, 0.0))


# --- Mesh: positions -----------------------------------------------------------

@pytest.mark.parametrize("positions, shape", [
    (np.zeros((4, 2)), "(4, 2)"),
    (np.zeros((4, 3, 1)), "(4, 3, 1)"),
    (np.zeros(12), "(12,)"),
    (np.zeros(()), "()"),
])
def test_positions_wrong_shape(positions, shape):
    with pytest.raises(ValueError, match=msg("mesh 'floor'", "positions", "(N, 3)", shape)):
        mesh(positions=positions)


@pytest.mark.parametrize("positions, dtype", [
    (np.array([["0", "0", "0"]] * 4), "<U1"),
    (np.zeros((4, 3), complex), "complex128"),
    (np.zeros((4, 3), object), "object"),
    (np.zeros((4, 3), bool), "bool"),
    (None, "object"),
])
def test_positions_wrong_dtype(positions, dtype):
    with pytest.raises(ValueError, match=msg("mesh 'floor'", "positions", "dtype", dtype)):
        mesh(positions=positions)


def test_positions_ragged_list():
    with pytest.raises(ValueError, match=msg("mesh 'floor'", "positions", "numbers")):
        mesh(positions=[[0, 0, 0], [1, 0], [0, 1, 0]])


@pytest.mark.parametrize("bad, shown", [(NAN, "nan"), (INF, "inf"), (-INF, "-inf")])
def test_positions_non_finite_names_first_bad_element(bad, shown):
    positions = with_bad(with_bad(POSITIONS, (3, 1), bad), (3, 2), bad)
    with pytest.raises(ValueError, match=msg("mesh 'floor'", "positions", "(3, 1)", shown)):
        mesh(positions=positions)


def test_positions_too_large_for_float32():
    with pytest.raises(ValueError, match=msg("mesh 'floor'", "positions", "(2, 0)", "1e+39", "float32")):
        mesh(positions=with_bad(POSITIONS, (2, 0), 1e39))


# --- Mesh: triangles -----------------------------------------------------------

@pytest.mark.parametrize("value", [-1, 4, 1000])
def test_triangles_out_of_range(value):
    triangles = TRIANGLES.copy()
    triangles[2, 0] = value
    with pytest.raises(ValueError, match=msg("mesh 'floor'", f"triangles[2, 0] = {value}",
                                             "out of range", "4 vertices")):
        mesh(triangles=triangles)


@pytest.mark.parametrize("value", [2 ** 32, 2 ** 32 + 1, -(2 ** 40)])
def test_triangles_beyond_int32_are_not_wrapped_into_range(value):
    triangles = TRIANGLES.copy()
    triangles[1, 2] = value
    with pytest.raises(ValueError, match=msg("mesh 'floor'", "triangles", f"(1, 2) = {value}", "out of range")):
        mesh(triangles=triangles)


def test_triangles_unsigned_beyond_int32():
    triangles = TRIANGLES.astype(np.uint64)
    triangles[0, 1] = 2 ** 63
    with pytest.raises(ValueError, match=msg("mesh 'floor'", "triangles", f"(0, 1) = {2 ** 63}", "out of range")):
        mesh(triangles=triangles)


@pytest.mark.parametrize("value, shown", [(1.5, "1.5"), (NAN, "nan"), (INF, "inf")])
def test_triangles_non_integral_floats(value, shown):
    triangles = with_bad(TRIANGLES, (1, 2), value)
    with pytest.raises(ValueError, match=msg("mesh 'floor'", "triangles", "integers", "(1, 2)", shown)):
        mesh(triangles=triangles)


@pytest.mark.parametrize("triangles, shape", [
    (np.zeros((3, 4), int), "(3, 4)"),
    (np.zeros(9, int), "(9,)"),
    (np.zeros((3, 3, 1), int), "(3, 3, 1)"),
])
def test_triangles_wrong_shape(triangles, shape):
    with pytest.raises(ValueError, match=msg("mesh 'floor'", "triangles", "(N, 3)", shape)):
        mesh(triangles=triangles)


@pytest.mark.parametrize("triangles, dtype", [
    (np.array([["0", "1", "2"]]), "<U1"),
    (np.zeros((3, 3), complex), "complex128"),
    (np.zeros((3, 3), bool), "bool"),
])
def test_triangles_wrong_dtype(triangles, dtype):
    with pytest.raises(ValueError, match=msg("mesh 'floor'", "triangles", "dtype", dtype)):
        mesh(triangles=triangles)


# --- Mesh: per-corner attributes -------------------------------------------------

ATTRS = [("normals", 3), ("uvs", 2), ("colors", 3)]


@pytest.mark.parametrize("attr, k", ATTRS)
@pytest.mark.parametrize("shape", [
    lambda k: (N_TRI, k),            # per triangle, not per corner
    lambda k: (4, k),                # per vertex
    lambda k: (N_TRI, 3, k + 1),     # wrong width
    lambda k: (N_TRI + 1, 3, k),     # wrong count
    lambda k: (N_TRI * 3 * k,),      # flat
])
def test_corner_attribute_wrong_shape(attr, k, shape):
    value = np.full(shape(k), 0.5)
    with pytest.raises(ValueError, match=msg("mesh 'floor'", attr, f"({N_TRI}, 3, {k})",
                                             str(value.shape))):
        mesh(**{attr: value})


@pytest.mark.parametrize("attr, k", ATTRS)
@pytest.mark.parametrize("bad, shown", [(NAN, "nan"), (INF, "inf"), (-INF, "-inf")])
def test_corner_attribute_non_finite(attr, k, bad, shown):
    value = with_bad(corners(k), (1, 2, 1), bad)
    with pytest.raises(ValueError, match=msg("mesh 'floor'", attr, "(1, 2, 1)", shown)):
        mesh(**{attr: value})


@pytest.mark.parametrize("attr, k", ATTRS)
@pytest.mark.parametrize("dtype", [complex, object, "U3"])
def test_corner_attribute_wrong_dtype(attr, k, dtype):
    value = corners(k).astype(dtype)
    with pytest.raises(ValueError, match=msg("mesh 'floor'", attr, "dtype")):
        mesh(**{attr: value})


def test_negative_colors():
    colors = with_bad(corners(3), (2, 1, 0), -0.25)
    with pytest.raises(ValueError, match=msg("mesh 'floor'", "colors", "(2, 1, 0)", "-0.25", ">= 0")):
        mesh(colors=colors)


# --- Mesh: material indices ------------------------------------------------------

@pytest.mark.parametrize("n", [0, N_TRI - 1, N_TRI + 1])
def test_material_indices_wrong_length(n):
    with pytest.raises(ValueError, match=msg("mesh 'floor'", "material_indices",
                                             f"{n} entries", f"{N_TRI} triangles")):
        mesh(material_indices=np.zeros(n, int))


def test_material_indices_wrong_shape():
    with pytest.raises(ValueError, match=msg("mesh 'floor'", "material_indices", "(N,)", f"({N_TRI}, 1)")):
        mesh(material_indices=np.zeros((N_TRI, 1), int))


@pytest.mark.parametrize("indices, shown", [([0, 0.5, 0], "0.5"), ([0, 0, NAN], "nan")])
def test_material_indices_non_integer(indices, shown):
    with pytest.raises(ValueError, match=msg("mesh 'floor'", "material_indices", "integers", shown)):
        mesh(material_indices=indices)


def test_material_indices_strings():
    with pytest.raises(ValueError, match=msg("mesh 'floor'", "material_indices", "dtype")):
        mesh(material_indices=["steel", "steel", "steel"])


@pytest.mark.parametrize("value", [2 ** 31, -(2 ** 31) - 1, 2 ** 40])
def test_material_indices_beyond_int32(value):
    with pytest.raises(ValueError, match=msg("mesh 'floor'", "material_indices", f"(1,) = {value}", "out of range")):
        mesh(material_indices=np.array([0, value, 0], np.int64))


@pytest.mark.parametrize("value", [2, 5, -1])
def test_material_indices_out_of_range_against_scene(value):
    m = mesh(material_indices=[0, value, 1])
    with pytest.raises(ValueError, match=msg("mesh 'floor'", f"material_indices[1] = {value}",
                                             "out of range", "2 materials")):
        scene(meshes=[m], materials=[Material("a"), Material("b")])


def test_material_indices_checked_against_the_default_material():
    m = mesh(material_indices=[0, 0, 1])
    with pytest.raises(ValueError, match=msg("mesh 'floor'", "material_indices[2] = 1", "1 materials")):
        scene(meshes=[m], materials=[])


# --- Mesh: matrix ----------------------------------------------------------------

@pytest.mark.parametrize("matrix, shape", [
    (np.eye(3), "(3, 3)"), (np.eye(4)[:3], "(3, 4)"), (np.eye(4).ravel(), "(16,)"), (np.float64(1), "()"),
])
def test_matrix_wrong_shape(matrix, shape):
    with pytest.raises(ValueError, match=msg("mesh 'floor'", "matrix", "4x4", shape)):
        mesh(matrix=matrix)


@pytest.mark.parametrize("bad, shown", [(NAN, "nan"), (INF, "inf"), (-INF, "-inf")])
def test_matrix_non_finite(bad, shown):
    with pytest.raises(ValueError, match=msg("mesh 'floor'", "matrix", "(0, 3)", shown)):
        mesh(matrix=with_bad(np.eye(4), (0, 3), bad))


@pytest.mark.parametrize("matrix", [np.zeros((4, 4)), np.diag([1.0, 0.0, 1.0, 1.0]),
                                    np.array([[1, 2, 0, 0], [2, 4, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])])
def test_matrix_singular(matrix):
    with pytest.raises(ValueError, match=msg("mesh 'floor'", "matrix", "singular")):
        mesh(matrix=matrix)


@pytest.mark.parametrize("matrix", ["eye", [["a"] * 4] * 4, np.eye(4, dtype=complex), [[1, 0, 0, 0]] * 3 + [[1, 0]]])
def test_matrix_not_numbers(matrix):
    with pytest.raises(ValueError, match=msg("mesh 'floor'", "matrix")):
        mesh(matrix=matrix)


# --- Material --------------------------------------------------------------------

COLOUR_FIELDS = ["kd", "ks", "ka", "emission"]


@pytest.mark.parametrize("field", COLOUR_FIELDS)
def test_material_negative_component(field):
    with pytest.raises(ValueError, match=msg("material 'steel'", field, "component 1", "-0.5", ">= 0")):
        Material(name="steel", **{field: (0.2, -0.5, 0.2)})


@pytest.mark.parametrize("field", COLOUR_FIELDS)
@pytest.mark.parametrize("bad, shown", [(NAN, "nan"), (INF, "inf"), (-INF, "-inf")])
def test_material_non_finite_component(field, bad, shown):
    with pytest.raises(ValueError, match=msg("material 'steel'", field, "component 2", shown)):
        Material(name="steel", **{field: (0.2, 0.2, bad)})


@pytest.mark.parametrize("field", COLOUR_FIELDS)
@pytest.mark.parametrize("value, shape", [((0.1, 0.2), "(2,)"), ((0.1, 0.2, 0.3, 1.0), "(4,)"),
                                          (np.zeros((3, 1)), "(3, 1)"), ((), "(0,)")])
def test_material_wrong_length_triple(field, value, shape):
    with pytest.raises(ValueError, match=msg("material 'steel'", field, "RGB", shape)):
        Material(name="steel", **{field: value})


@pytest.mark.parametrize("field", COLOUR_FIELDS)
@pytest.mark.parametrize("value", ["red", ("0.1", "0.2", "0.3"), (0.1, "x", 0.3), (1j, 0, 0),
                                   {"r": 1}, (True, False, True), [(1, 2), 3]])
def test_material_colour_not_numbers(field, value):
    with pytest.raises(ValueError, match=msg("material 'steel'", field, "number")):
        Material(name="steel", **{field: value})


def test_material_colour_too_large_for_float32():
    with pytest.raises(ValueError, match=msg("material 'steel'", "kd", "component 0", "float32")):
        Material(name="steel", kd=(1e39, 0, 0))


@pytest.mark.parametrize("value, shown", [(-1, "-1"), (NAN, "nan"), (INF, "inf"), (-INF, "-inf"), (1e39, "1e+39")])
def test_shininess_bad_number(value, shown):
    with pytest.raises(ValueError, match=msg("material 'steel'", "shininess", shown)):
        Material(name="steel", shininess=value)


@pytest.mark.parametrize("value", ["shiny", "32", None, [32], (1, 2), 1j, True, {"x": 1}])
def test_shininess_not_a_number(value):
    with pytest.raises(ValueError, match=msg("material 'steel'", "shininess", "expected a number")):
        Material(name="steel", shininess=value)


@pytest.mark.parametrize("value", ["TILE", "repeat", "", None, 3, ("REPEAT",)])
def test_unknown_wrap(value):
    with pytest.raises(ValueError, match=msg("material 'steel'", "wrap", repr(value), "REPEAT")):
        Material(name="steel", wrap=value)


@pytest.mark.parametrize("value", ["CUBIC", "nearest", "", 1, ["NEAREST"]])
def test_unknown_filter(value):
    with pytest.raises(ValueError, match=msg("material 'steel'", "filter", repr(value), "NEAREST")):
        Material(name="steel", filter=value)


def test_material_texture_is_kept():
    tex = Texture(np.ones((4, 4, 4), np.float32))
    m = Material(name="steel", kd=tex)
    assert m.texture is tex and m.kd_value.shape == (3,)


# --- Lights ----------------------------------------------------------------------

def point(**kw):
    return PointLight(**{"position": (0, 0, 3), "name": "key", **kw})


def sun(**kw):
    return SunLight(**{"direction": (0, 0, -1), "name": "key", **kw})


def spot(**kw):
    return SpotLight(**{"position": (0, 0, 3), "direction": (0, 0, -1), "name": "key", **kw})


@pytest.mark.parametrize("make", [point, spot])
@pytest.mark.parametrize("bad, shown", [(NAN, "nan"), (INF, "inf"), (-INF, "-inf")])
def test_light_position_non_finite(make, bad, shown):
    with pytest.raises(ValueError, match=msg("light 'key'", "position", "component 1", shown)):
        make(position=(0, bad, 3))


@pytest.mark.parametrize("make", [point, spot])
@pytest.mark.parametrize("value, shape", [((0, 3), "(2,)"), (3.0, "()"), ((0, 0, 3, 1), "(4,)")])
def test_light_position_wrong_shape(make, value, shape):
    with pytest.raises(ValueError, match=msg("light 'key'", "position", shape)):
        make(position=value)


@pytest.mark.parametrize("make", [sun, spot])
@pytest.mark.parametrize("direction", [(0, 0, 0), (0.0, -0.0, 0.0), np.zeros(3)])
def test_light_zero_direction(make, direction):
    with pytest.raises(ValueError, match=msg("light 'key'", "direction", "zero")):
        make(direction=direction)


@pytest.mark.parametrize("make", [sun, spot])
@pytest.mark.parametrize("bad, shown", [(NAN, "nan"), (INF, "inf")])
def test_light_direction_non_finite(make, bad, shown):
    with pytest.raises(ValueError, match=msg("light 'key'", "direction", "component 0", shown)):
        make(direction=(bad, 0, -1))


@pytest.mark.parametrize("make", [sun, spot])
def test_light_direction_scalar(make):
    with pytest.raises(ValueError, match=msg("light 'key'", "direction", "()")):
        make(direction=1.0)


@pytest.mark.parametrize("make, field", [(point, "intensity"), (spot, "intensity"), (sun, "irradiance")])
@pytest.mark.parametrize("value, shown", [(-1.0, "-1.0"), (NAN, "nan"), (INF, "inf"), (1e39, "1e+39")])
def test_light_strength_bad(make, field, value, shown):
    with pytest.raises(ValueError, match=msg("light 'key'", field, shown)):
        make(**{field: value})


@pytest.mark.parametrize("make, field", [(point, "intensity"), (spot, "intensity"), (sun, "irradiance")])
@pytest.mark.parametrize("value", ["x", "10", None, (1, 2), True])
def test_light_strength_not_a_number(make, field, value):
    with pytest.raises(ValueError, match=msg("light 'key'", field, "expected a number")):
        make(**{field: value})


@pytest.mark.parametrize("angle", [0.0, -0.1, math.pi + 1e-6, 4.0, NAN, INF])
def test_spot_cone_angle_out_of_range(angle):
    with pytest.raises(ValueError, match=msg("light 'key'", "cone_angle", str(angle))):
        spot(cone_angle=angle)


def test_spot_cone_angle_not_a_number():
    with pytest.raises(ValueError, match=msg("light 'key'", "cone_angle", "expected a number", "'wide'")):
        spot(cone_angle="wide")


@pytest.mark.parametrize("blend", [-0.1, 1.5, NAN, INF])
def test_spot_blend_out_of_range(blend):
    with pytest.raises(ValueError, match=msg("light 'key'", "blend", str(blend))):
        spot(blend=blend)


@pytest.mark.parametrize("make", [point, sun, spot])
@pytest.mark.parametrize("color, where", [((1, -0.5, 1), "component 1"), ((1, 1, NAN), "component 2"),
                                          ((1, 1), "(2,)"), ("white", "number")])
def test_light_bad_color(make, color, where):
    with pytest.raises(ValueError, match=msg("light 'key'", "color", where)):
        make(color=color)


# --- Camera ----------------------------------------------------------------------

@pytest.mark.parametrize("field", ["view", "projection"])
@pytest.mark.parametrize("bad, shown", [(NAN, "nan"), (INF, "inf")])
def test_camera_non_finite(field, bad, shown):
    good = camera()
    with pytest.raises(ValueError, match=msg("camera 'cam'", field, "(1, 2)", shown)):
        camera(**{field: with_bad(getattr(good, field), (1, 2), bad)})


@pytest.mark.parametrize("field", ["view", "projection"])
@pytest.mark.parametrize("value, shape", [(np.eye(3), "(3, 3)"), (np.eye(4)[:, :3], "(4, 3)"),
                                          (np.eye(4)[None], "(1, 4, 4)")])
def test_camera_wrong_shape(field, value, shape):
    with pytest.raises(ValueError, match=msg("camera 'cam'", field, "4x4", shape)):
        camera(**{field: value})


@pytest.mark.parametrize("field", ["view", "projection"])
@pytest.mark.parametrize("value", ["identity", None, np.eye(4, dtype=complex)])
def test_camera_matrix_not_numbers(field, value):
    with pytest.raises(ValueError, match=msg("camera 'cam'", field)):
        camera(**{field: value})


@pytest.mark.parametrize("view", [np.zeros((4, 4)), np.diag([1.0, 1.0, 0.0, 1.0])])
def test_camera_singular_view(view):
    with pytest.raises(ValueError, match=msg("camera 'cam'", "view", "singular")):
        camera(view=view)


@pytest.mark.parametrize("last_row", [(0, 0, 0, 0), (0, 0, 1, 0), (1, 0, 0, 1), (0, 0, -1, 1)])
def test_camera_projection_neither_perspective_nor_orthographic(last_row):
    p = tessera.perspective(0.8, 1.0, 0.1, 10.0)
    p[3] = last_row
    with pytest.raises(ValueError, match=msg("camera 'cam'", "projection", "last row",
                                             "neither perspective", "nor orthographic")):
        camera(projection=p)


@pytest.mark.parametrize("row, make", [
    (0, lambda: tessera.perspective(0.8, 1.0, 0.1, 10.0)),
    (2, lambda: tessera.perspective(0.8, 1.0, 0.1, 10.0)),
    (1, lambda: tessera.orthographic(1, 1, 0.1, 10)),
])
def test_camera_singular_projection(row, make):
    p = make()
    p[row] = 0
    with pytest.raises(ValueError, match=msg("camera 'cam'", "projection", "singular")):
        camera(projection=p)


def test_camera_kinds():
    assert not camera().orthographic
    assert camera(projection=tessera.orthographic(1, 1, 0.1, 10)).orthographic


# --- RenderSettings --------------------------------------------------------------

@pytest.mark.parametrize("field", ["width", "height"])
@pytest.mark.parametrize("value", [0, -1, 16.0, 65537, 10 ** 9, True, False, "640", None, np.float64(16)])
def test_render_size_bad(field, value):
    with pytest.raises(ValueError, match=msg("render settings", field, repr(value), "[1, 65536]")):
        RenderSettings(**{field: value})


@pytest.mark.parametrize("field, value", [
    ("lighting", "PBR"), ("lighting", "blinn_phong"), ("shading", "SMOOTH"), ("aa", "SMAA"),
    ("aa", None), ("texture_filter", "CUBIC"), ("shading", ["PHONG"]), ("lighting", np.array(["UNLIT"])),
])
def test_render_unknown_mode(field, value):
    with pytest.raises(ValueError, match=msg("render settings", field, "is not one of")):
        RenderSettings(**{field: value})


@pytest.mark.parametrize("samples", [3, 0, 32, -4, 4.0, "4", True])
def test_msaa_bad_sample_count(samples):
    with pytest.raises(ValueError, match=msg("render settings", "aa_samples", repr(samples))):
        RenderSettings(aa="MSAA", aa_samples=samples)


@pytest.mark.parametrize("samples", ["4", 4.5, None])
def test_aa_samples_not_an_integer_even_without_msaa(samples):
    with pytest.raises(ValueError, match=msg("render settings", "aa_samples", repr(samples))):
        RenderSettings(aa="NONE", aa_samples=samples)


@pytest.mark.parametrize("background, where", [
    ((0, 0, 0), "(3,)"), ((0, 0, 0, 0, 0), "(5,)"), (0.0, "()"),
    ((0, 0, NAN, 1), "component 2"), ((0, 0, 0, INF), "component 3"),
    ((-0.1, 0, 0, 1), "component 0"), ("black", "number"), ((0, "x", 0, 1), "number"),
])
def test_render_bad_background(background, where):
    with pytest.raises(ValueError, match=msg("render settings", "background", where)):
        RenderSettings(background=background)


@pytest.mark.parametrize("passes, where", [
    (("depth", "albedo"), "passes[1] 'albedo'"), (["Depth"], "passes[0] 'Depth'"),
    (("uv", 3), "passes[1] 3"), ("depth", "sequence"), (None, "sequence"), (([],), "passes[0] []"),
])
def test_render_unknown_passes(passes, where):
    with pytest.raises(ValueError, match=msg("render settings", where)):
        RenderSettings(passes=passes)


@pytest.mark.parametrize("threads", [-1, 2.0, "4", True, None])
def test_render_bad_threads(threads):
    with pytest.raises(ValueError, match=msg("render settings", "threads", repr(threads))):
        RenderSettings(threads=threads)


@pytest.mark.parametrize("budget, shown", [(NAN, "nan"), (-1, "-1"), (INF, "inf"), ("lots", "'lots'"),
                                           ("1e9", "'1e9'")])
def test_render_bad_memory_budget(budget, shown):
    with pytest.raises(ValueError, match=msg("render settings", "memory_budget", shown)):
        RenderSettings(memory_budget=budget)


@pytest.mark.parametrize("field", ["backface_culling", "two_sided", "skip_unused"])
@pytest.mark.parametrize("value", ["no", 2, None, 0.5])
def test_render_flags_must_be_bools(field, value):
    with pytest.raises(ValueError, match=msg("render settings", field, repr(value))):
        RenderSettings(**{field: value})


def test_render_settings_keep_their_api():
    s = RenderSettings(aa="MSAA", aa_samples=8, passes=("depth",), background=(0, 0, 0, 1))
    assert s.samples == 8 and RenderSettings().samples == 1
    assert isinstance(s.background, np.ndarray) and s.background.shape == (4,)
    flags = RenderSettings(backface_culling=1, two_sided=np.bool_(False))
    assert flags.backface_culling is True and flags.two_sided is False
    assert RenderSettings(passes=["depth", "uv"]).passes == ("depth", "uv")


# --- Scene -----------------------------------------------------------------------

@pytest.mark.parametrize("bad", ["floor", None, np.zeros((3, 3)), Material("x")])
def test_scene_non_mesh(bad):
    with pytest.raises(ValueError, match=msg("scene 'shot'", "meshes[1]", "Mesh", type(bad).__name__)):
        scene(meshes=[mesh(), bad])


def test_scene_meshes_not_a_list():
    with pytest.raises(ValueError, match=msg("scene 'shot'", "meshes", "Mesh")):
        scene(meshes=mesh())


@pytest.mark.parametrize("bad", ["steel", None, (0.8, 0.8, 0.8)])
def test_scene_non_material(bad):
    with pytest.raises(ValueError, match=msg("scene 'shot'", "materials[0]", "Material", type(bad).__name__)):
        scene(materials=[bad])


@pytest.mark.parametrize("bad", [{"type": "POINT"}, "sun", None, mesh()])
def test_scene_unknown_light_type(bad):
    with pytest.raises(ValueError, match=msg("scene 'shot'", "lights[1]", "unknown light type", type(bad).__name__)):
        scene(lights=[point(), bad])


@pytest.mark.parametrize("bad", [np.eye(4), None, "cam", (np.eye(4), np.eye(4))])
def test_scene_camera_not_a_camera(bad):
    with pytest.raises(ValueError, match=msg("scene 'shot'", "camera", "Camera", type(bad).__name__)):
        scene(camera=bad)


@pytest.mark.parametrize("ambient, where", [((0.1, NAN, 0.1), "component 1"), ((0.1, 0.1, -1), "component 2"),
                                            (-0.5, "component 0"), ((0.1, 0.1), "(2,)"), ("dim", "number")])
def test_scene_bad_ambient(ambient, where):
    with pytest.raises(ValueError, match=msg("scene 'shot'", "ambient", where)):
        scene(ambient=ambient)


# --- rendering -------------------------------------------------------------------

def test_render_over_memory_budget():
    # both figures in readable units: small ones are not rounded to "0.00 GiB"
    with pytest.raises(ValueError, match=r"needs about \d+\.\d\d KiB, over the memory budget of 1000 bytes"):
        tessera.render(scene(), RenderSettings(width=16, height=16, memory_budget=1000))
    with pytest.raises(ValueError, match=r"needs about \d+\.\d\d GiB, over the memory budget of 1.00 GiB"):
        tessera.render(scene(), RenderSettings(width=16384, height=16384, memory_budget=2**30))


def test_render_rejects_non_scene():
    with pytest.raises(ValueError, match=msg("render", "Scene", "dict")):
        tessera.render({}, RenderSettings(width=16, height=16))


@pytest.mark.parametrize("aa, samples, where", [("SSAA", 8, "SSAA"), ("SSAA", 2, "SSAA"), ("TAA", 0, "integer >= 1"),
                                                ("TAA", 5000, "TAA")])
def test_render_bad_sample_counts_per_mode(aa, samples, where):
    with pytest.raises(ValueError, match=msg("render settings", "aa_samples", where)):
        RenderSettings(aa=aa, aa_samples=samples)
