"""A passes-only render (RenderSettings.color = False) and a data-set sample's EXR header:
the same data passes as a full render, no light, texture or
vertex colour evaluated, the report naming what ran and what was left out; the
conventions of the sidecar in the EXR's header."""
import json

import numpy as np
import OpenImageIO as oiio
import pytest

import tessera
from tessera.camera import camera_conventions
from tessera.dataset import write_sample

W, H = 64, 48
DATA = ("depth", "distance", "normal", "uv", "triangle", "mesh")


def lit_textured_scene():
    """A textured quad with vertex colours and a lit sphere, under a point light."""
    from tessera.shapes import uv_sphere
    s = 3.0
    quad = tessera.Mesh(np.array([(-s, -s, 0), (s, -s, 0), (s, s, 0), (-s, s, 0)], np.float32),
                        np.array([(0, 1, 2), (0, 2, 3)], np.int32),
                        uvs=np.array([[(0, 0), (4, 0), (4, 4)], [(0, 0), (4, 4), (0, 4)]], np.float32),
                        colors=np.full((2, 3, 3), 0.5, np.float32), name="quad")
    p, t, _ = uv_sphere(24, 12)
    sphere = tessera.Mesh(np.asarray(p, np.float32) * 0.8 + np.float32([0, 0, 1]), t,
                          material_indices=np.ones(len(t), np.int32), name="sphere")
    checker = np.indices((16, 16)).sum(axis=0) % 2
    texture = tessera.Texture.from_array(np.repeat(checker[..., None], 3, axis=2).astype(np.float32))
    materials = [tessera.Material("tex", kd=texture), tessera.Material("red", kd=(0.8, 0.1, 0.1), ks=(0.5,) * 3)]
    camera = tessera.Camera(tessera.look_at((1.0, -5.0, 3.0), (0, 0, 0.5)), tessera.perspective(0.9, W / H, 0.1, 50))
    return tessera.Scene([quad, sphere], materials, [tessera.PointLight((2, -2, 4), 30.0)], camera)


@pytest.mark.parametrize("aa,samples", [("NONE", 4), ("MSAA", 4)])
def test_passes_only_gives_the_full_render_s_data_passes_bit_for_bit(aa, samples):
    scene = lit_textured_scene()
    full = tessera.render(scene, tessera.RenderSettings(width=W, height=H, aa=aa, aa_samples=samples, passes=DATA))
    only = tessera.render(scene, tessera.RenderSettings(width=W, height=H, aa=aa, aa_samples=samples, passes=DATA,
                                                        color=False))
    for name in DATA:
        assert np.array_equal(getattr(full, name), getattr(only, name)), name
    assert np.array_equal(full.color[..., 3], only.color[..., 3])      # alpha: the same coverage
    assert not np.array_equal(full.color, only.color)                  # but no light or texture in Combined


def test_passes_only_combined_is_the_flat_base_colour_and_the_report_says_what_was_left_out():
    scene = lit_textured_scene()
    frame = tessera.render(scene, tessera.RenderSettings(width=W, height=H, passes=("mesh",), color=False))
    report = frame.report
    for stage in ("lighting", "texture", "vertex colours"):
        assert report.skipped(stage), stage
    assert report.ran("passes only") and not report.ran("texture")
    assert report.plan.facts("passes only")["passes"] == ("mesh",)
    # the sphere's pixels hold its kd exactly (no light), the quad's the material's plain kd (1 for a texture)
    sphere = frame.mesh == 1
    assert sphere.any() and np.allclose(frame.color[sphere][:, :3], (0.8, 0.1, 0.1))
    quad = frame.mesh == 0
    assert quad.any() and np.allclose(frame.color[quad][:, :3], 1.0)


def test_a_full_render_reports_no_passes_only_stage():
    frame = tessera.render(lit_textured_scene(), tessera.RenderSettings(width=W, height=H))
    assert not frame.report.ran("passes only") and frame.report.ran("texture")


def test_color_setting_must_be_a_boolean():
    with pytest.raises(ValueError, match="color"):
        tessera.RenderSettings(color="no")


def header(path) -> dict:
    inp = oiio.ImageInput.open(str(path))
    try:
        spec = inp.spec()
        return {a.name: spec.getattribute(a.name) for a in spec.extra_attribs}
    finally:
        inp.close()


def test_the_sample_exr_header_states_the_conventions(tmp_path):
    scene = lit_textured_scene()
    frame = tessera.render(scene, tessera.RenderSettings(width=W, height=H, passes=("depth", "distance", "normal")))
    ids = np.where(np.isfinite(frame.depth), 7.0, 0.0).astype(np.float32)
    extra = {"instance": (ids, {"meaning": "an id", "background": 0})}
    exr, npz, sidecar = write_sample(tmp_path / "f_0001", frame, scene.camera, extra=extra)
    got = header(exr)
    record = json.loads(open(sidecar).read())
    assert got["tessera/version"] == tessera.__version__
    assert "axial" in got["tessera/depth/meaning"] and "Euclidean" in got["tessera/distance/meaning"]
    assert got["tessera/normal/space"] == "world" and got["tessera/instance/background"] == "0"
    assert got["tessera/depth/background"] == "inf" and "metres" in got["tessera/units"]
    c = camera_conventions(scene.camera, W, H)
    np.testing.assert_allclose(np.reshape(got["tessera/K_opencv"], (3, 3)), c["K"], rtol=1e-6)
    np.testing.assert_allclose(np.reshape(got["tessera/camera_to_world_blender"], (4, 4)),
                               c["camera_to_world_opengl"], atol=1e-6)
    np.testing.assert_allclose(np.reshape(got["tessera/camera_to_world_opencv"], (4, 4)),
                               c["camera_to_world_opencv"], atol=1e-6)
    assert "OpenCV" in got["tessera/K_convention"] and "y down" in got["tessera/camera_axes_opencv"]
    assert json.loads(got["tessera/conventions"]) == record
    # the extra pass is a channel of the EXR and an array of the npz
    assert "instance" in tessera.post.channel_names(exr)
    assert np.array_equal(np.load(npz)["instance"], ids)
    assert set(record["passes"]) == {"depth", "distance", "normal", "instance"}


def test_a_sample_writes_only_the_core_passes_asked_for(tmp_path):
    scene = lit_textured_scene()
    frame = tessera.render(scene, tessera.RenderSettings(width=W, height=H, passes=("depth", "mesh")))
    exr, npz, sidecar = write_sample(tmp_path / "f", frame, scene.camera, only=("depth",))
    assert "mesh" not in tessera.post.channel_names(exr) and "mesh" not in np.load(npz)
    assert set(json.loads(open(sidecar).read())["passes"]) == {"depth"}
