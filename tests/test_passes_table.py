"""The pass table (tessera.passes.PASS_TABLE) is the one definition of every pass: the
kernel's outputs, the frame parameters, the allocation, the byte counts, Frame and the docs'
table all follow from it."""
import pathlib

import numpy as np
import pytest

import tessera
from tessera import _kernels, limits as L, passes
from tessera.demo import demo_scene, demo_settings
from tessera.passes import PASS_TABLE, PER_SAMPLE, SPECS
from tessera.shapes import uv_sphere

DOCS = pathlib.Path(__file__).resolve().parents[1] / "docs" / "architecture.md"


def test_the_kernels_outputs_are_the_tables_kernel_passes_in_order():
    outputs = tuple(name for name in _kernels.RENDER_BUFFERS if name.startswith("out_"))
    assert outputs == tuple(f"out_{name}" for name in passes.KERNEL_PASSES)


def test_every_kernel_pass_has_a_frame_parameter_and_every_other_pass_has_none():
    for spec in PASS_TABLE:
        if spec.in_kernel and spec.name != "color":
            assert spec.kernel_flag in L.KERNEL_CONSTANTS, spec.name
        else:
            assert not spec.kernel_flag, spec.name


def test_every_pass_is_made_from_passes_of_the_table_defined_before_it():
    order = [spec.name for spec in PASS_TABLE]
    for spec in PASS_TABLE:
        for need in spec.needs:
            assert order.index(need) < order.index(spec.name), (spec.name, need)
        if spec.stage == passes.POST and not spec.alias_of:
            assert spec.needs and spec.post, spec.name


def test_the_pixel_id_buffer_holds_triangles_exactly_when_a_pass_reads_triangles():
    assert passes.pixel_ids(("mesh",)) == "mesh" and passes.pixel_ids(("mesh_index", "depth")) == "mesh"
    assert passes.pixel_ids(("mesh", "triangle")) == "triangle" and passes.pixel_ids(("vector",)) == "triangle"
    flags = passes.kernel_flags(("distance",))
    assert set(flags) == {spec.kernel_flag for spec in PASS_TABLE if spec.kernel_flag}
    assert {flag for flag, on in flags.items() if on} == {"P_PASS_DEPTH"}      # the depth it is made from


ALL = tuple(n for n in passes.PASSES if n not in passes.MATERIAL_PASSES) + passes.INTERNAL_PASSES


def _sphere():
    p, t, uv = uv_sphere(24, 12)
    camera = tessera.Camera(tessera.look_at((0, -4, 1), (0, 0, 0)), tessera.perspective(0.8, 1.5, 0.1, 20))
    return tessera.Scene([tessera.Mesh(p, t, uvs=uv)], [tessera.Material("red", kd=(0.7, 0.2, 0.2))],
                         [tessera.PointLight((2, -3, 3), intensity=20)], camera)


def test_each_pass_has_its_rows_shape_type_and_background():
    W, H = 48, 32
    settings = tessera.RenderSettings(W, H, aa="MSAA", aa_samples=4, passes=ALL)
    frame = tessera.render(_sphere(), settings)
    background = frame.color[..., 3] == 0
    assert background.any()
    for name in ALL:
        spec = SPECS[name]
        if spec.post == "cryptomatte":
            assert frame.cryptomatte is not None
            continue
        values = frame.passes[name]
        assert getattr(frame, name) is values, name
        assert values.shape == spec.shape(H, W, settings.samples) and values.dtype == spec.dtype, name
        if spec.channels != PER_SAMPLE:
            assert np.all(values[background] == spec.clear), name


def test_the_frames_bytes_are_what_the_budget_counts():
    W, H = 40, 24
    for asked in (("depth",), ("distance", "mesh"), ("triangle", "mesh"), ("coverage", "mist"), ALL):
        settings = demo_settings(W, H, aa="MSAA", aa_samples=4, passes=asked)
        frame = tessera.render(demo_scene(W, H), settings)
        arrays = {id(a): a for a in (frame.color, *frame.passes.values())}
        if frame.cryptomatte is not None or "distance" in asked or "mist" in asked:
            # a buffer they are made from, or the samples Cryptomatte keeps
            assert sum(a.nbytes for a in arrays.values()) < W * H * passes.frame_bytes_per_pixel(asked, 4)
        else:
            assert sum(a.nbytes for a in arrays.values()) == W * H * passes.frame_bytes_per_pixel(asked, 4), asked


def test_frame_reads_and_sets_its_passes_as_attributes():
    frame = tessera.render(demo_scene(16, 16), demo_settings(16, 16, passes=("depth",)))
    assert frame.depth is frame.passes["depth"] and frame.normal is None
    frame.depth = None
    assert "depth" not in frame.passes
    with pytest.raises(AttributeError):
        frame.no_such_pass
    with pytest.raises(TypeError, match="unknown pass 'no_such_pass'"):
        tessera.Frame(frame.color, frame.report, no_such_pass=frame.color)


def test_the_docs_pass_table_is_the_tables_rendering():
    text = DOCS.read_text()
    assert passes.markdown_table() in text, ("docs/architecture.md's pass table differs from "
                                             "tessera.passes.markdown_table(): paste its output there")
