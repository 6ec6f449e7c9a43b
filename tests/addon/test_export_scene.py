"""Scene export, the rest of the scene: instances, the camera's projection and film, the world,
lights (converted, in instances, photometry against Eevee)."""
import math
import os
import tempfile

import OpenImageIO as oiio
import bpy
import numpy as np
import pytest
from bpy_extras.object_utils import world_to_camera_view
from mathutils import Vector

import tessera

from export_scenes import (
    PI, add_camera, add_light, clean, cube, export, mesh_named, new_world, plane, principled, top_camera
)
from export_scenes import scene  # noqa: F401 - fixtures

# ---------------------------------------------------------------- instances

def test_collection_instances_share_arrays(scene):
    coll = bpy.data.collections.new("Src")
    bpy.context.scene.collection.children.link(coll)
    bpy.context.view_layer.layer_collection.children["Src"].exclude = True
    me = bpy.data.meshes.new("tri")
    me.from_pydata([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [], [(0, 1, 2)])
    src = bpy.data.objects.new("Tri", me)
    coll.objects.link(src)
    for i in range(4):
        e = bpy.data.objects.new(f"Inst{i}", None)
        e.instance_type, e.instance_collection = "COLLECTION", coll
        e.location = (2 * i, 0, 0)
        scene.collection.objects.link(e)
    ex = export()
    assert len(ex.scene.meshes) == 4
    assert sorted(m.name for m in ex.scene.meshes) == [f"Inst{i}/Tri" for i in range(4)]
    first = ex.scene.meshes[0]
    assert all(m.positions is first.positions and m.normals is first.normals for m in ex.scene.meshes)
    assert sorted(m.matrix[0, 3] for m in ex.scene.meshes) == [0, 2, 4, 6]


def test_shared_mesh_with_object_linked_materials(scene):
    a = cube(scene, "A")
    b = bpy.data.objects.new("B", a.data)                       # the same mesh data block
    b.location = (4, 0, 0)
    scene.collection.objects.link(b)
    a.data.materials.append(principled("Data"))
    b.material_slots[0].link = "OBJECT"
    b.material_slots[0].material = principled("Override")
    ex = export()
    ma, mb = mesh_named(ex, "A"), mesh_named(ex, "B")
    assert ma.positions is mb.positions and ma.triangles is mb.triangles
    names = [m.name for m in ex.scene.materials]
    assert names[ma.material_indices[0]] == "Data" and names[mb.material_indices[0]] == "Override"


def test_geometry_node_instances(scene):
    bpy.ops.mesh.primitive_plane_add(size=2)
    pl = bpy.context.active_object
    src = cube(scene, "Src", location=(0, 0, -50))
    ng = bpy.data.node_groups.new("inst", "GeometryNodeTree")
    ng.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    ng.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    gi, go = ng.nodes.new("NodeGroupInput"), ng.nodes.new("NodeGroupOutput")
    iop = ng.nodes.new("GeometryNodeInstanceOnPoints")
    info = ng.nodes.new("GeometryNodeObjectInfo")
    info.inputs["Object"].default_value = src
    ng.links.new(gi.outputs[0], iop.inputs["Points"])
    ng.links.new(info.outputs["Geometry"], iop.inputs["Instance"])
    ng.links.new(iop.outputs[0], go.inputs[0])
    pl.modifiers.new("gn", "NODES").node_group = ng
    ex = export()
    inst = [m for m in ex.scene.meshes if m.name == "Plane"]     # geometry-node instances carry the instancer's name
    assert len(inst) == 4
    assert all(m.positions is inst[0].positions for m in inst)
    corners = sorted((round(m.matrix[0, 3]), round(m.matrix[1, 3])) for m in inst)
    assert corners == [(-1, -1), (-1, 1), (1, -1), (1, 1)]
    assert len(mesh_named(ex, "Src").triangles) == 12
    # the instancer's own (empty) mesh adds nothing
    assert len(ex.scene.meshes) == 5


def test_negative_scale_is_front_facing_and_lit():
    """A mirrored plane must survive backface culling and be lit like the original."""
    def render(scale_x):
        s = clean(32, 32)
        top_camera(s)
        obj = plane(s)
        obj.scale = (scale_x, 1, 1)
        obj.data.materials.append(principled("W", Base_Color=(1, 1, 1, 1), Specular_IOR_Level=0.0))
        add_light(s, "SUN", energy=PI)
        ex = export()
        m = mesh_named(ex, "Plane")
        f = tessera.render(ex.scene, tessera.RenderSettings(32, 32, backface_culling=True, two_sided=False))
        return np.linalg.det(m.matrix[:3, :3]), f.color[16, 16]
    det_plain, c_plain = render(1)
    det_mirror, c_mirror = render(-1)
    assert det_plain > 0 > det_mirror
    assert c_plain[3] == 1 and c_mirror[3] == 1                  # drawn, not culled
    assert np.allclose(c_mirror[:3], 1.0, atol=1e-5)             # lit from the front: E = S/pi = 1
    assert np.allclose(c_mirror, c_plain, atol=1e-6)


# ---------------------------------------------------------------- camera

def _project(ex, points):
    cam = ex.scene.camera
    clip = np.c_[points, np.ones(len(points))] @ (cam.projection @ cam.view).T
    ndc = clip[:, :3] / clip[:, 3:4]
    return np.c_[(ndc[:, 0] + 1) / 2 * ex.width, (ndc[:, 1] + 1) / 2 * ex.height]


CAMERAS = {
    "perspective": dict(),
    "lens_shift": dict(shift_x=0.2, shift_y=-0.15),
    "horizontal_fit": dict(sensor_fit="HORIZONTAL", lens=35),
    "vertical_fit": dict(sensor_fit="VERTICAL", sensor_height=20, lens=40),
    "ortho": dict(type="ORTHO", ortho_scale=7.0),
    "ortho_shift": dict(type="ORTHO", ortho_scale=5.0, shift_x=-0.1, shift_y=0.3),
}


@pytest.mark.parametrize("size,aspect", [((64, 48), (1, 1)), ((50, 90), (1, 1)), ((80, 40), (2, 1)),
                                         ((60, 60), (1, 3))])
@pytest.mark.parametrize("kind", sorted(CAMERAS))
def test_camera_projection_matches_world_to_camera_view(kind, size, aspect):
    s = clean(*size)
    s.render.pixel_aspect_x, s.render.pixel_aspect_y = aspect
    cam = add_camera(s, location=(1, -7, 2), rotation=(1.35, 0.1, 0.3), clip_start=0.05, clip_end=80,
                     **CAMERAS[kind])
    cam.scale = (2, 2, 2)    # the camera's scale does not change what it sees
    ex = export()
    rng = np.random.default_rng(1)
    pts = rng.uniform(-3, 3, (200, 3)) + (0.5, 0, 1)
    expected = np.array([world_to_camera_view(s, cam, Vector(p))[:] for p in pts])
    ours = _project(ex, pts)
    inside = (expected[:, 2] > 0.05)
    assert inside.sum() > 150
    assert np.allclose(ours[inside], expected[inside, :2] * size, atol=1e-3)
    proj = ex.scene.camera.projection
    if CAMERAS[kind].get("type") == "ORTHO":
        assert np.allclose(proj[3], (0, 0, 0, 1))
    else:
        assert np.allclose(proj[3], (0, 0, -1, 0))
    # near and far: clip start/end map to NDC z = -1 and +1 along the view axis
    view_pt = lambda d: np.linalg.inv(ex.scene.camera.view) @ np.array([0, 0, -d, 1])  # noqa: E731
    for d, z in ((0.05, -1), (80, 1)):
        c = proj @ ex.scene.camera.view @ view_pt(d)
        assert c[2] / c[3] == pytest.approx(z, abs=1e-6)


def test_resolution_percentage_and_region():
    s = clean(200, 100)
    add_camera(s)
    s.render.resolution_percentage = 50
    ex = export()
    assert (ex.width, ex.height) == (100, 50) and ex.region is None
    s.render.resolution_percentage = 100
    s.render.use_border = True
    s.render.border_min_x, s.render.border_max_x = 0.25, 0.75
    s.render.border_min_y, s.render.border_max_y = 0.5, 1.0
    ex = export()
    assert ex.region == (50, 50, 150, 100)
    s.render.border_min_x, s.render.border_max_x = 0.333, 0.6667
    s.render.border_min_y, s.render.border_max_y = 0.0, 0.2
    assert export().region == (66, 0, 133, 20)                    # truncated, as Blender does
    s.render.border_max_y = 0.001
    with pytest.raises(ValueError, match="border"):
        export()


def test_film_transparent_and_world_background(scene):
    world = new_world("W")
    scene.world = world
    bg = world.node_tree.nodes["Background"]
    bg.inputs["Color"].default_value = (0.2, 0.4, 0.1, 1)
    bg.inputs["Strength"].default_value = 2.0
    ex = export()
    assert np.allclose(ex.scene.ambient, (0.4, 0.8, 0.2))
    assert np.allclose(ex.background, (0.4, 0.8, 0.2, 1))
    scene.render.film_transparent = True
    ex = export()
    assert ex.background == (0, 0, 0, 0)
    assert np.allclose(ex.scene.ambient, (0.4, 0.8, 0.2))        # the world still lights
    scene.world = None
    ex = export()
    assert np.allclose(ex.scene.ambient, 0)


def test_world_with_linked_color_warns(scene):
    world = new_world("Sky")
    scene.world = world
    tree = world.node_tree
    sky = tree.nodes.new("ShaderNodeTexEnvironment")
    tree.links.new(sky.outputs["Color"], tree.nodes["Background"].inputs["Color"])
    tree.nodes["Background"].inputs["Color"].default_value = (0.1, 0.1, 0.1, 1)
    ex = export()
    assert np.allclose(ex.scene.ambient, 0.1)
    assert any("Sky" in w for w in ex.warnings)


def test_ambient_lights_a_white_surface_with_the_world_radiance():
    s = clean(16, 16)
    top_camera(s)
    obj = plane(s, size=4)
    obj.data.materials.append(principled("W", Base_Color=(0.5, 0.5, 0.5, 1), Specular_IOR_Level=0.0))
    world = new_world("W")
    s.world = world
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.3, 0.3, 0.3, 1)
    ex = export()
    f = tessera.render(ex.scene, tessera.RenderSettings(16, 16, background=ex.background))
    assert np.allclose(f.color[8, 8, :3], 0.5 * 0.3, atol=1e-6)     # albedo x L


# ---------------------------------------------------------------- lights

def test_light_conversion(scene):
    add_light(scene, "POINT", location=(1, 2, 3), energy=1000, color=(1, 0.5, 0.25))
    add_light(scene, "SUN", rotation=(PI / 2, 0, 0), energy=5)
    add_light(scene, "SPOT", location=(0, 0, 4), energy=800, spot_size=0.9, spot_blend=0.3)
    add_light(scene, "AREA", location=(0, 0, 3), energy=500, size=0.5)
    bright = add_light(scene, "POINT", energy=10, exposure=2.0)
    bright.name = "Exposed"
    ex = export()
    by_name = {light.name: light for light in ex.scene.lights}
    point, sun, spot, area = by_name["POINT"], by_name["SUN"], by_name["SPOT"], by_name["AREA"]
    assert isinstance(point, tessera.PointLight)
    assert point.intensity == pytest.approx(1000 / (4 * PI ** 2))
    assert np.allclose(point.position, (1, 2, 3)) and np.allclose(point.color, (1, 0.5, 0.25))
    assert isinstance(sun, tessera.SunLight) and sun.irradiance == pytest.approx(5 / PI)
    assert np.allclose(sun.direction, (0, 1, 0), atol=1e-7)       # -Z rotated 90 degrees about X
    assert isinstance(spot, tessera.SpotLight)
    assert spot.intensity == pytest.approx(800 / (4 * PI ** 2))
    assert spot.cone_angle == pytest.approx(0.9) and spot.blend == pytest.approx(0.3)
    assert np.allclose(spot.direction, (0, 0, -1))
    assert isinstance(area, tessera.SpotLight)
    assert area.intensity == pytest.approx(500 / PI ** 2) and area.cone_angle == pytest.approx(PI)
    assert any("AREA" in w and "approximated" in w for w in ex.warnings)
    assert by_name["Exposed"].intensity == pytest.approx(40 / (4 * PI ** 2))
    assert len([w for w in ex.warnings if "approximated" in w]) == 1


def test_lights_inside_collection_instances_use_the_instance_matrix(scene):
    coll = bpy.data.collections.new("Lamps")
    scene.collection.children.link(coll)
    bpy.context.view_layer.layer_collection.children["Lamps"].exclude = True
    lamp = bpy.data.objects.new("Lamp", bpy.data.lights.new("Lamp", "POINT"))
    lamp.location = (0, 0, 1)
    coll.objects.link(lamp)
    for i in range(3):
        e = bpy.data.objects.new(f"I{i}", None)
        e.instance_type, e.instance_collection = "COLLECTION", coll
        e.location = (5 * i, 0, 0)
        scene.collection.objects.link(e)
    ex = export()
    assert sorted(tuple(np.round(light.position, 6)) for light in ex.scene.lights) == \
        [(0, 0, 1), (5, 0, 1), (10, 0, 1)]


def test_zero_scale_instances_are_skipped(scene):
    cube(scene, "Kept")
    gone = cube(scene, "Gone", location=(4, 0, 0))
    gone.scale = (0, 0, 0)
    ex = export()
    assert [m.name for m in ex.scene.meshes] == ["Kept"]
    assert any("Gone" in n and "zero scale" in n for n in ex.notes)


def test_camera_invisible_objects_are_skipped(scene):
    a = cube(scene, "Seen")
    b = cube(scene, "Unseen", location=(4, 0, 0))
    b.visible_camera = False
    ex = export()
    assert [m.name for m in ex.scene.meshes] == [a.name]


# ---------------------------------------------------------------- photometry against Eevee

EEVEE_SIZE = (32, 24)


def _photometric_scene(kind):
    """A white Lambert plane (base colour 1, specular 0, roughness 1) under one light, black world."""
    s = clean(*EEVEE_SIZE)
    s.render.engine = "BLENDER_EEVEE_NEXT" if (4, 2, 0) <= bpy.app.version < (5, 0, 0) else "BLENDER_EEVEE"
    s.eevee.taa_render_samples = 4
    s.view_settings.view_transform = "Standard"
    world = new_world("Black")
    world.color = (0, 0, 0)
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0, 0, 0, 1)
    world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0
    s.world = world
    top_camera(s, height=5, ortho_scale=3)
    obj = plane(s, size=4)
    obj.data.materials.append(principled("White", Base_Color=(1, 1, 1, 1), Roughness=1.0,
                                         Specular_IOR_Level=0.0))
    if kind == "POINT":
        light = add_light(s, "POINT", location=(0, 0, 2), energy=1000, shadow_soft_size=0.0, use_shadow=False)
        # the centre pixel (row 12, column 16) is half a pixel off the light's axis in x and y
        px = 3.0 / EEVEE_SIZE[0]
        d2 = 2.0 ** 2 + 2 * (px / 2) ** 2
        expected = 1000 / (4 * PI ** 2) * (2.0 / math.sqrt(d2)) / d2
    else:
        light = add_light(s, "SUN", rotation=(0.4, 0, 0), energy=3, angle=0.0, use_shadow=False)
        expected = 3 / PI * math.cos(0.4)
    if hasattr(light.data, "use_soft_falloff"):
        light.data.use_soft_falloff = False
    return s, expected


@pytest.fixture(scope="module")
def eevee_results():
    """Eevee and Tessera centre values for a point and a sun (rendered once per session: ~5 s each)."""
    out = {}
    with tempfile.TemporaryDirectory() as d:
        for kind in ("POINT", "SUN"):
            s, expected = _photometric_scene(kind)
            ex = export()
            f = tessera.render(ex.scene, tessera.RenderSettings(*EEVEE_SIZE, lighting="BLINN_PHONG",
                                                                shading="PHONG", background=ex.background))
            s.render.image_settings.file_format = "OPEN_EXR"
            s.render.filepath = os.path.join(d, f"{kind}.exr")
            assert bpy.ops.render.render(write_still=True) == {"FINISHED"}
            inp = oiio.ImageInput.open(s.render.filepath)
            eevee = inp.read_image(format="float")
            inp.close()
            out[kind] = dict(eevee=eevee, tessera=f.color, expected=expected, ks=ex.scene.materials[0].ks)
    return out


@pytest.mark.slow      # its fixture renders with Eevee
@pytest.mark.parametrize("kind", ["POINT", "SUN"])
def test_white_diffuse_plane_matches_eevee(eevee_results, kind):
    r = eevee_results[kind]
    h, w = EEVEE_SIZE[1] // 2, EEVEE_SIZE[0] // 2
    eevee, ours = float(r["eevee"][h, w, 0]), float(r["tessera"][h, w, 0])
    print(f"{kind}: Eevee {eevee:.4f}, Tessera {ours:.4f}, formula {r['expected']:.4f}, "
          f"ratio {ours / eevee:.4f}")
    assert np.allclose(r["ks"], 0)                               # specular IOR level 0: no k_s
    assert ours == pytest.approx(r["expected"], rel=1e-4)
    assert ours == pytest.approx(eevee, rel=0.05)
    # and over the whole frame: the point light's falloff too
    ratio = r["tessera"][..., 0] / np.maximum(r["eevee"][..., 0], 1e-6)
    assert np.median(np.abs(ratio - 1)) < 0.05
