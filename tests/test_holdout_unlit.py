"""Holdout materials (Blender's holdout collections) and the UNLIT rule for emission."""
import numpy as np
import pytest

import tessera
from tessera.reference import render_reference

from helpers import flat_mesh, pixel_camera


def _two_layers(front_holdout: bool, back_holdout: bool, W=24, H=16):
    """A back square (material 0) filling the frame and a front square (material 1) over its middle."""
    back = flat_mesh([[(0, 0), (W, 0), (W, H)], [(0, 0), (W, H), (0, H)]], name="back", z=0.0)
    back.material_indices = np.zeros(2, np.int32)
    front = flat_mesh([[(6, 4), (18, 4), (18, 12)], [(6, 4), (18, 12), (6, 12)]], name="front", z=1.0)
    front.material_indices = np.ones(2, np.int32)
    mats = [tessera.Material("back", kd=(0.2, 0.4, 0.6), holdout=back_holdout),
            tessera.Material("front", kd=(0.9, 0.1, 0.1), holdout=front_holdout)]
    return tessera.Scene([back, front], mats, [], pixel_camera(W, H))


@pytest.mark.parametrize("aa,samples", [("NONE", 1), ("MSAA", 4), ("MSAA", 16)])
def test_holdout_in_front_cuts_a_transparent_hole(aa, samples):
    scene = _two_layers(front_holdout=True, back_holdout=False)
    settings = tessera.RenderSettings(24, 16, lighting="UNLIT", aa=aa, aa_samples=samples, passes=("depth",),
                                      background=(0.5, 0.5, 0.5, 1.0))
    frame = tessera.render(scene, settings)
    hole = frame.color[5:11, 7:17]
    assert np.all(hole == 0), "colour and alpha are zero where the holdout is in front"
    assert np.allclose(frame.color[0, 0], (0.2, 0.4, 0.6, 1.0), atol=1e-6), "the rest is the surface behind"
    assert np.isfinite(frame.depth[8, 12]) and frame.depth[8, 12] < frame.depth[0, 0], \
        "the holdout still writes its depth"
    ref = render_reference(scene, settings)
    assert np.abs(frame.color - ref.color).max() < 1e-5


def test_holdout_behind_a_surface_is_hidden_and_without_effect():
    plain = tessera.render(_two_layers(False, False), tessera.RenderSettings(24, 16, lighting="UNLIT"))
    # a full-screen holdout behind: the front square shows, elsewhere is transparent like the background
    frame = tessera.render(_two_layers(False, True), tessera.RenderSettings(24, 16, lighting="UNLIT"))
    assert np.array_equal(frame.color[5:11, 7:17], plain.color[5:11, 7:17])
    assert np.all(frame.color[0:3, 0:3] == 0)


def test_holdout_must_be_a_bool():
    with pytest.raises(ValueError, match="holdout must be True or False"):
        tessera.Material("m", holdout="yes")


@pytest.mark.parametrize("lighting", ["UNLIT", "BLINN_PHONG"])
def test_emission_only_material_shows_its_emission(lighting):
    """UNLIT shows kd + emission: the Blinn-Phong sum under a white ambient light of 1 and no light."""
    W, H = 8, 8
    quad = flat_mesh([[(0, 0), (W, 0), (W, H)], [(0, 0), (W, H), (0, H)]])
    mats = [tessera.Material("emit", kd=(0.0, 0.0, 0.0), emission=(0.2, 0.6, 0.9))]
    scene = tessera.Scene([quad], mats, [], pixel_camera(W, H), ambient=(1.0, 1.0, 1.0))
    settings = tessera.RenderSettings(W, H, lighting=lighting)
    frame = tessera.render(scene, settings)
    assert np.allclose(frame.color[..., :3], (0.2, 0.6, 0.9), atol=1e-6)
    assert np.abs(frame.color - render_reference(scene, settings).color).max() < 1e-6


def test_unlit_equals_blinn_phong_under_unit_ambient_and_no_light():
    W, H = 8, 8
    quad = flat_mesh([[(0, 0), (W, 0), (W, H)], [(0, 0), (W, H), (0, H)]])
    mats = [tessera.Material("m", kd=(0.3, 0.5, 0.2), emission=(0.1, 0.0, 0.3))]
    scene = tessera.Scene([quad], mats, [], pixel_camera(W, H), ambient=(1.0, 1.0, 1.0))
    unlit = tessera.render(scene, tessera.RenderSettings(W, H, lighting="UNLIT"))
    lit = tessera.render(scene, tessera.RenderSettings(W, H, lighting="BLINN_PHONG"))
    assert np.allclose(unlit.color, lit.color, atol=1e-6)
    assert np.allclose(unlit.color[..., :3], (0.4, 0.5, 0.5), atol=1e-6)
