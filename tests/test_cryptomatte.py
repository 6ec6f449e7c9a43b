"""Cryptomatte: MurmurHash3 and the float conversion against published values,
coverage exactly the share of each pixel's samples on an analytic edge, ranks and levels,
the EXR's channels and header, and bit-identity across threads and raster paths."""
import json

import numpy as np
import pytest

import tessera
from tessera import cryptomatte as cm
from tessera.samples import sample_offsets

W, H = 16, 8
EDGE = 8.4     # the two quads meet at x = 8.4: 0.4 into pixel column 8, on no sample (multiples of 1/16)


def quad(x0, x1, name, material=0):
    pos = np.array([(x0, 0, 0), (x1, 0, 0), (x1, H, 0), (x0, H, 0)], np.float32)
    return tessera.Mesh(pos, np.array([(0, 1, 2), (0, 2, 3)], np.int32), name=name,
                        material_indices=np.full(2, material, np.int32))


def edge_scene(right="right", materials=("paint", "paint")):
    """Two quads filling the frame, split at x = EDGE, seen straight on: a world unit is a pixel."""
    camera = tessera.Camera(tessera.look_at((W / 2, H / 2, 10), (W / 2, H / 2, 0), up=(0, 1, 0)),
                            tessera.orthographic(W / 2, H / 2, 1.0, 20.0))
    mats = [tessera.Material(n) for n in materials]
    return tessera.Scene([quad(0, EDGE, "left", 0), quad(EDGE, W, right, 1)], mats, [], camera)


def settings(**kw):
    kw.setdefault("passes", ("cryptomatte_object", "cryptomatte_material"))
    return tessera.RenderSettings(width=W, height=H, lighting="UNLIT", **kw)


# MurmurHash3_x86_32 test vectors published with SMHasher's algorithm (hex digests)
VECTORS = [(b"", 0, 0x00000000), (b"", 1, 0x514E28B7), (b"", 0xFFFFFFFF, 0x81F16F39),
           (b"\0\0\0\0", 0, 0x2362F9DE), (b"aaaa", 0x9747B28C, 0x5A97808A), (b"aaa", 0x9747B28C, 0x283E0130),
           (b"aa", 0x9747B28C, 0x5D211726), (b"a", 0x9747B28C, 0x7FA09EA6), (b"abcd", 0x9747B28C, 0xF0478627),
           (b"abc", 0x9747B28C, 0xC84A62DD), (b"ab", 0x9747B28C, 0x74875592),
           (b"Hello, world!", 0x9747B28C, 0x24884CBA),
           (b"The quick brown fox jumps over the lazy dog", 0x9747B28C, 0x2FA826CD)]


@pytest.mark.parametrize("data, seed, digest", VECTORS)
def test_murmur3_matches_the_published_vectors(data, seed, digest):
    assert cm.murmur3_32(data, seed) == digest


def test_ids_and_metadata_match_the_specification_s_examples():
    # the specification's manifest: {"bunny":"13851a76", "default":"42c9679f"}, {"bunny_porcelain_mat":"b24b26d4"}
    assert cm.manifest(["default", "bunny"]) == {"bunny": "13851a76", "default": "42c9679f"}
    assert cm.manifest(["bunny_porcelain_mat"]) == {"bunny_porcelain_mat": "b24b26d4"}
    assert cm.name_id("bunny").view(np.uint32) == 0x13851A76
    meta = cm.metadata("CryptoObject", ["bunny"])
    key = f"{cm.name_hash('CryptoObject'):08x}"[:7]
    assert meta == {f"cryptomatte/{key}/name": "CryptoObject", f"cryptomatte/{key}/hash": "MurmurHash3_32",
                    f"cryptomatte/{key}/conversion": "uint32_to_float32",
                    f"cryptomatte/{key}/manifest": '{"bunny":"13851a76"}'}
    # UTF-8 names are hashed as their bytes and kept readable in the manifest
    assert cm.name_hash("Würfel") == cm.murmur3_32("Würfel".encode("utf-8"))
    assert '"Würfel"' in cm.metadata("CryptoObject", ["Würfel"])[f"cryptomatte/{key}/manifest"]


def test_the_float_conversion_flips_bit_23_of_exponents_0_and_255_only():
    names = [f"object.{i}" for i in range(3000)]
    hashes = np.array([cm.name_hash(n) for n in names], np.uint32)
    exponents = (hashes >> 23) & 0xFF
    ids = np.array([cm.name_id(n) for n in names], np.float32)
    bits = ids.view(np.uint32)
    special = (exponents == 0) | (exponents == 255)
    assert special.any() and not special.all()
    assert np.array_equal(bits[~special], hashes[~special])
    assert np.array_equal(bits[special] ^ hashes[special], np.full(special.sum(), 1 << 23, np.uint32))
    # the same as clamping the exponent to [1, 254] (Blender's rule): normal, finite floats
    assert np.isfinite(ids).all() and (np.abs(ids) >= np.finfo(np.float32).tiny).all()


@pytest.mark.parametrize("samples", [1, 2, 4, 8, 16])
def test_coverage_on_an_edge_is_the_share_of_samples_on_each_side(samples):
    frame = tessera.render(edge_scene(), settings(aa="MSAA" if samples > 1 else "NONE", aa_samples=max(samples, 2)))
    obj = frame.cryptomatte.layers()["CryptoObject"]
    x = sample_offsets(samples)[:, 0] / tessera.limits.SUBPIXEL_ONE if samples > 1 else np.array([0.5])
    left = int((x < EDGE - 8).sum())
    split = {0: (cm.name_id("left"), left / samples), 1: (cm.name_id("right"), 1 - left / samples)}
    ranked = sorted(split.values(), key=lambda p: (-p[1], "left" if p[0] == split[0][0] else "right"))
    ranked = [p for p in ranked if p[1] > 0]
    for rank, (name_id, coverage) in enumerate(ranked):
        assert np.all(obj.ids[:, 8, rank] == name_id)
        assert np.all(obj.coverage[:, 8, rank] == np.float32(coverage))
    assert np.all(obj.coverage[:, 8, len(ranked):] == 0) and np.all(obj.ids[:, 8, len(ranked):] == 0)
    # whole pixels: one name at coverage 1
    assert np.all(obj.ids[:, :8, 0] == cm.name_id("left")) and np.all(obj.ids[:, 9:, 0] == cm.name_id("right"))
    assert np.all(obj.coverage[:, :8, 0] == 1) and np.all(obj.coverage[:, :8, 1:] == 0)
    # the matte a compositor keys: 1 inside, the share on the edge, 0 elsewhere
    matte = obj.matte(["left"])
    assert np.all(matte[:, :8] == 1) and np.all(matte[:, 9:] == 0)
    assert np.all(matte[:, 8] == np.float32(left / samples))
    # both quads share one material: its matte is whole everywhere
    assert np.all(frame.cryptomatte.layers()["CryptoMaterial"].matte(["paint"]) == 1)


def test_ssaa_counts_its_sub_samples():
    frame = tessera.render(edge_scene(), settings(aa="SSAA", aa_samples=16))
    obj = frame.cryptomatte.layers()["CryptoObject"]
    # 4 x 4 sub-pixel centres at 1/8, 3/8, 5/8, 7/8: two of the four columns lie left of 0.4
    assert np.all(obj.matte(["left"])[:, 8] == np.float32(0.5))
    assert np.all(obj.matte(["right"])[:, 8] == np.float32(0.5))


def test_equal_names_count_together_and_ties_go_to_the_first_name():
    # both quads named "same": one id, coverage 1 on the edge
    frame = tessera.render(edge_scene(right="left"), settings(aa="MSAA", aa_samples=8))
    obj = frame.cryptomatte.layers()["CryptoObject"]
    assert np.all(obj.ids[..., 0] == cm.name_id("left")) and np.all(obj.coverage[..., 0] == 1)
    assert obj.names == ("left",)
    # ties are ranked by group, the names sorted: the first name first
    groups = np.array([[[1, 0, 1, 0], [2, 2, 0, 0], [-1, -1, 3, -1]]], np.int32)
    group, count = cm.rank_groups(groups, 4, 3)
    assert group.tolist() == [[[0, 1, -1], [0, 2, -1], [3, -1, -1]]]
    assert count.tolist() == [[[2, 2, 0], [2, 2, 0], [1, 0, 0]]]


def test_levels_set_the_ranks_and_layers_kept():
    scene = edge_scene()
    for levels, layers in ((1, 1), (2, 1), (3, 2), (6, 3), (16, 8)):
        obj = tessera.render(scene, settings(aa="MSAA", aa_samples=4, cryptomatte_levels=levels)
                             ).cryptomatte.layers()["CryptoObject"]
        assert obj.ids.shape == (H, W, levels) and obj.layer_count == layers
    with pytest.raises(ValueError, match="cryptomatte_levels"):
        settings(cryptomatte_levels=0)
    with pytest.raises(ValueError, match="TAA"):
        settings(aa="TAA", aa_samples=4)


def test_material_names_and_no_buffer_unless_asked():
    frame = tessera.render(edge_scene(materials=("red", "blue")), settings(aa="MSAA", aa_samples=4))
    mat = frame.cryptomatte.layers()["CryptoMaterial"]
    assert mat.names == ("blue", "red")
    assert np.all(mat.matte(["red"])[:, :8] == 1) and np.all(mat.matte(["blue"])[:, 9:] == 1)
    plain = tessera.render(edge_scene(), tessera.RenderSettings(width=W, height=H, aa="MSAA", aa_samples=4))
    assert plain.cryptomatte is None
    assert (tessera.frame_memory(settings(aa="MSAA", aa_samples=4))
            - tessera.frame_memory(settings(aa="MSAA", aa_samples=4, passes=())) == W * H * 4 * 4)
    only = tessera.render(edge_scene(), settings(aa="MSAA", aa_samples=4, passes=("cryptomatte_material",)))
    assert tuple(only.cryptomatte.layers()) == ("CryptoMaterial",)


def test_the_asset_layer_keys_each_mesh_by_its_asset():
    """Without a hierarchy each mesh is its own asset; named assets count their meshes together."""
    scene = edge_scene()
    frame = tessera.render(scene, settings(aa="MSAA", aa_samples=8, passes=("cryptomatte_asset",)))
    own = frame.cryptomatte.layers()["CryptoAsset"]
    assert own.names == ("left", "right") and tuple(frame.cryptomatte.layers()) == ("CryptoAsset",)
    assert np.all(own.matte(["left"])[:, :8] == 1) and np.all(own.matte(["right"])[:, 9:] == 1)
    frame.cryptomatte.asset_names = ("robot", "robot")
    shared = frame.cryptomatte.layer("cryptomatte_asset")
    assert shared.names == ("robot",) and np.all(shared.matte(["robot"]) == 1)
    assert np.array_equal(shared.matte(["robot"]), own.matte(["left", "right"]))


def shift(x):
    m = np.eye(4)
    m[0, 3] = x
    return m


def sphere_scene():
    from tessera.shapes import uv_sphere
    camera = tessera.Camera(tessera.look_at((0.3, -4.0, 2.0), (0, 0, 0)), tessera.perspective(0.9, 64 / 48, 0.1, 50))
    p, t, _ = uv_sphere(24, 12, 0.8)
    spheres = [tessera.Mesh(p, t, name=f"ball{i}", matrix=shift(x)) for i, x in enumerate((-0.9, 0.0, 0.9))]
    return tessera.Scene(spheres, [tessera.Material("m")], [], camera)


def test_sample_triangles_are_bit_identical_across_threads_and_raster_paths():
    scene = sphere_scene()
    run = lambda threads: tessera.render(scene, tessera.RenderSettings(  # noqa: E731
        width=64, height=48, aa="MSAA", aa_samples=8, threads=threads, passes=("cryptomatte_object",)))
    frames = [run(n) for n in (1, 2, 3)]
    for f in frames[1:]:
        assert np.array_equal(f.cryptomatte.triangles, frames[0].cryptomatte.triangles)
        a, b = f.cryptomatte.layers()["CryptoObject"], frames[0].cryptomatte.layers()["CryptoObject"]
        assert np.array_equal(a.ids.view(np.uint32), b.ids.view(np.uint32)) and np.array_equal(a.coverage, b.coverage)
    # every sample's triangle is the one the triangle pass names where a pixel shows one triangle only
    both = tessera.render(scene, tessera.RenderSettings(width=64, height=48, aa="MSAA", aa_samples=8,
                                                         passes=("cryptomatte_object", "triangle")))
    t = both.cryptomatte.triangles
    whole = (t == t[..., :1]).all(axis=2)
    assert whole.mean() > 0.5
    assert np.array_equal(t[whole, 0], both.triangle[whole])


def test_exr_holds_the_layers_and_the_header(tmp_path):
    import OpenImageIO as oiio
    frame = tessera.render(edge_scene(), settings(aa="MSAA", aa_samples=8))
    path = tmp_path / "crypto.exr"
    tessera.post.write_image(path, frame, passes=True)
    inp = oiio.ImageInput.open(str(path))
    spec = inp.spec()
    pixels = inp.read_image(oiio.FLOAT)
    inp.close()
    names = list(spec.channelnames)
    layers = frame.cryptomatte.layers()
    for type_name, layer in layers.items():
        for i in range(layer.layer_count):
            at = [names.index(f"{type_name}{i:02d}.{c}") for c in "RGBA"]
            assert all(spec.channelformats[k] == oiio.FLOAT for k in at) if spec.channelformats else True
            assert np.array_equal(pixels[..., at].view(np.uint32), layer.rgba(i).view(np.uint32))
        for key, value in cm.metadata(type_name, layer.names).items():
            assert spec.get_string_attribute(key) == value
    manifest = json.loads(spec.get_string_attribute(next(k for k in cm.metadata("CryptoObject", [])
                                                         if k.endswith("manifest"))))
    assert manifest == cm.manifest(["left", "right"])


def test_a_data_set_sample_carries_the_layers(tmp_path):
    frame = tessera.render(edge_scene(), settings(aa="MSAA", aa_samples=4))
    from tessera.dataset import write_sample
    exr, npz, sidecar = write_sample(tmp_path / "s", frame, edge_scene().camera)
    arrays = np.load(npz)
    layer = frame.cryptomatte.layers()["CryptoMaterial"]
    assert np.array_equal(arrays["CryptoMaterial_coverage"], layer.coverage)
    record = json.loads(open(sidecar).read())
    assert record["cryptomatte"]["CryptoObject"]["manifest"] == cm.manifest(["left", "right"])
    assert record["cryptomatte"]["CryptoObject"]["levels"] == 6
