"""The data passes from one rasterization: distance, triangle and mesh, each
from the pixel's one triangle (never a blend), checked against analytic scenes."""
import numpy as np
import pytest

import tessera
from analytic import pixel_centres, ray_plane, rays
from tessera.shapes import uv_sphere

W, H = 64, 48


def plane(size=20.0, z=0.0, name="plane"):
    s = size / 2
    pos = np.array([(-s, -s, z), (s, -s, z), (s, s, z), (-s, s, z)], np.float32)
    return tessera.Mesh(pos, np.array([(0, 1, 2), (0, 2, 3)], np.int32), name=name)


def scene_with(meshes, camera):
    return tessera.Scene(meshes, [tessera.Material("m", kd=(0.5, 0.5, 0.5))], [], camera)


def tilted_camera(orthographic=False):
    view = tessera.look_at((1.0, -4.0, 3.0), (0.3, 0.2, 0.0))
    projection = (tessera.orthographic(3.0, 2.25, 0.1, 50.0) if orthographic
                  else tessera.perspective(0.9, W / H, 0.1, 50.0))
    return tessera.Camera(view, projection)


@pytest.mark.parametrize("orthographic", [False, True])
def test_distance_on_a_tilted_plane_is_the_ray_length(orthographic):
    camera = tilted_camera(orthographic)
    frame = tessera.render(scene_with([plane()], camera),
                           tessera.RenderSettings(width=W, height=H, passes=("depth", "distance")))
    sx, sy = pixel_centres(W, H)
    origin, direction = rays(camera, W, H, sx, sy)
    hit = ray_plane(origin, direction, (0, 0, 0), (0, 0, 1))
    eye = camera.position
    expected = np.linalg.norm(hit - eye, axis=-1)   # from the camera centre (orthographic too)
    covered = np.isfinite(frame.depth)
    assert covered.mean() > 0.5 and (np.isinf(frame.distance) == ~covered).all()
    np.testing.assert_allclose(frame.distance[covered], expected[covered], rtol=2e-5)
    # depth is not distance: they agree only on the view axis
    assert (frame.distance[covered] >= frame.depth[covered] * (1 - 1e-6)).all()
    assert not np.allclose(frame.distance[covered], frame.depth[covered], rtol=1e-3)


def test_distance_alone_is_background_inf_and_leaves_depth_out():
    camera = tessera.Camera(tessera.look_at((0, -5, 0.5), (0, 0, 0.5)), tessera.perspective(0.6, W / H, 0.1, 50))
    small = plane(size=1.0)
    small.matrix = np.array([[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0.5], [0, 0, 0, 1]], np.float64)
    frame = tessera.render(scene_with([small], camera), tessera.RenderSettings(width=W, height=H,
                                                                                passes=("distance",)))
    assert frame.depth is None and frame.distance is not None
    covered = frame.color[..., 3] > 0
    assert covered.any() and (~covered).any()
    assert np.isinf(frame.distance[~covered]).all()
    assert frame.distance[covered] == pytest.approx(5.0, rel=0.02)
    assert frame.report.ran("distance pass")


def sphere_and_plane():
    p, t, _ = uv_sphere(32, 16, 0.8)
    ball = tessera.Mesh(p.astype(np.float32), t, name="ball",
                        matrix=np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.8], [0, 0, 0, 1]], np.float64))
    return [plane(size=4.0), ball]


@pytest.mark.parametrize("aa,samples", [("NONE", 1), ("MSAA", 4), ("SSAA", 4)])
def test_triangle_and_mesh_passes_name_the_pixel_s_own_triangle(aa, samples):
    meshes = sphere_and_plane()
    camera = tilted_camera()
    settings = tessera.RenderSettings(width=W, height=H, aa=aa, aa_samples=samples,
                                      passes=("triangle", "mesh", "depth"))
    frame = tessera.render(scene_with(meshes, camera), settings)
    counts = [len(m.triangles) for m in meshes]
    first = np.cumsum([0] + counts)
    tri, mesh = frame.triangle, frame.mesh
    assert tri.dtype == np.int32 and mesh.dtype == np.int32
    assert ((tri == -1) == (mesh == -1)).all()
    assert tri.min() >= -1 and tri.max() < sum(counts)
    # the mesh pass is the triangle's mesh
    ids = tri[tri >= 0]
    assert np.array_equal(np.searchsorted(first, ids, side="right") - 1, mesh[tri >= 0])
    assert set(np.unique(mesh)) == {-1, 0, 1}
    # the background is where no triangle covers, and the depth comes from that triangle
    assert np.isinf(frame.depth[tri == -1]).all() and np.isfinite(frame.depth[tri >= 0]).all()


def test_triangle_ids_are_the_triangles_that_cover_the_pixel_centres():
    """Two triangles of a quad, each its own half of the image: every pixel's id is the half it is in."""
    camera = tessera.Camera(tessera.look_at((0, 0, 5), (0, 0, 0), (0, 1, 0)), tessera.orthographic(2, 1.5, 0.1, 10))
    frame = tessera.render(scene_with([plane(size=8.0)], camera),
                           tessera.RenderSettings(width=W, height=H, passes=("triangle",)))
    sx, sy = pixel_centres(W, H)
    x, y = (sx / W * 2 - 1) * 2, (sy / H * 2 - 1) * 1.5   # world x, y of each pixel centre
    expected = np.where(y < x, 0, 1)                       # triangle 0 is below the diagonal y = x
    off_diagonal = np.abs(y - x) > 0.1
    assert np.array_equal(frame.triangle[off_diagonal], expected[off_diagonal])
    assert frame.mesh is None


def test_new_passes_are_bit_identical_across_thread_counts():
    meshes = sphere_and_plane()
    scene = scene_with(meshes, tilted_camera())
    frames = [tessera.render(scene, tessera.RenderSettings(width=W, height=H, aa="MSAA", aa_samples=4, threads=n,
                                                           passes=("distance", "triangle", "mesh")))
              for n in (1, 2, 3)]
    for f in frames[1:]:
        for name in ("distance", "triangle", "mesh"):
            assert np.array_equal(getattr(f, name), getattr(frames[0], name)), name


def test_passes_are_written_to_exr_and_read_back(tmp_path):
    meshes = sphere_and_plane()
    frame = tessera.render(scene_with(meshes, tilted_camera()),
                           tessera.RenderSettings(width=W, height=H, passes=("distance", "triangle", "mesh")))
    frame.distance[frame.triangle < 0] = np.inf
    path = tmp_path / "passes.exr"
    tessera.post.write_image(path, frame, passes=True)
    names = tessera.post.channel_names(path)
    assert {"distance", "triangle", "mesh"} <= set(names)
    import OpenImageIO as oiio
    pixels = oiio.ImageBuf(str(path)).get_pixels(oiio.FLOAT)
    assert np.array_equal(pixels[..., names.index("triangle")], frame.triangle.astype(np.float32))
    assert np.array_equal(pixels[..., names.index("mesh")], frame.mesh.astype(np.float32))
    assert np.array_equal(pixels[..., names.index("distance")], frame.distance)


def test_memory_estimate_counts_the_new_passes():
    base = tessera.frame_memory(tessera.RenderSettings(width=100, height=100))
    more = tessera.frame_memory(tessera.RenderSettings(width=100, height=100,
                                                       passes=("distance", "triangle", "mesh")))
    assert more - base == 100 * 100 * (4 + 4 + 4 + 4)     # depth for distance, distance, ids, mesh beside triangle


def test_camera_conventions_project_as_the_renderer_does():
    """K and the OpenCV extrinsics put world points where the renderer's projection puts them
    (pixel centres at integer coordinates, v down), shift included."""
    from tessera.camera import camera_conventions, to_clip
    P = tessera.perspective(0.9, W / H, 0.1, 50.0)
    P[0, 2], P[1, 2] = 0.12, -0.07                        # a lens shift
    camera = tessera.Camera(tessera.look_at((1.0, -4.0, 3.0), (0.3, 0.2, 0.0)), P)
    c = camera_conventions(camera, W, H)
    points = np.random.default_rng(3).uniform(-1, 1, (50, 3))
    clip = to_clip(points, camera)
    ndc = clip[:, :2] / clip[:, 3:]
    u_render = (ndc[:, 0] + 1) / 2 * W - 0.5               # screen x (pixel i spans [i, i+1]) to OpenCV u
    v_render = (1 - ndc[:, 1]) / 2 * H - 0.5
    cam = (np.c_[points, np.ones(50)] @ c["world_to_camera_opencv"].T)[:, :3]
    assert (cam[:, 2] > 0).all()                          # OpenCV looks down +z
    uv = cam @ c["K"].T
    np.testing.assert_allclose(uv[:, 0] / uv[:, 2], u_render, atol=1e-9)
    np.testing.assert_allclose(uv[:, 1] / uv[:, 2], v_render, atol=1e-9)
    np.testing.assert_allclose(c["camera_to_world_opengl"][:3, 3], (1.0, -4.0, 3.0), atol=1e-12)
    ortho = camera_conventions(tessera.Camera(camera.view, tessera.orthographic(2, 1.5, 0.1, 9)), W, H)
    assert ortho["K"] is None and ortho["orthographic"]


def test_a_sample_is_written_as_exr_npz_and_a_sidecar_that_states_its_conventions(tmp_path):
    import json
    from tessera.camera import camera_conventions
    from tessera.dataset import write_sample
    camera = tilted_camera()
    frame = tessera.render(scene_with(sphere_and_plane(), camera),
                           tessera.RenderSettings(width=W, height=H, passes=("depth", "distance", "normal",
                                                                             "triangle", "mesh")))
    exr, npz, sidecar = write_sample(tmp_path / "frame_0001", frame, camera)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["frame_0001.exr", "frame_0001.json", "frame_0001.npz"]
    arrays = np.load(npz)
    for name in ("color", "depth", "distance", "normal", "triangle", "mesh"):
        assert np.array_equal(arrays[name], getattr(frame, name)), name
    record = json.loads(open(sidecar).read())
    assert set(record["passes"]) == {"depth", "distance", "normal", "triangle", "mesh"}
    assert "axial" in record["passes"]["depth"]["meaning"] and record["passes"]["mesh"]["background"] == -1
    K = camera_conventions(camera, W, H)["K"]
    assert np.allclose(record["camera"]["K_opencv"], K) and np.allclose(arrays["K_opencv"], K)
    assert np.allclose(np.array(record["camera"]["camera_to_world_blender"])[:3, 3], camera.position)
    assert {"distance", "triangle", "mesh", "Z"} <= set(tessera.post.channel_names(exr))


def test_a_sample_into_a_missing_folder_fails_clearly_and_leaves_nothing(tmp_path):
    from tessera.dataset import write_npz
    camera = tilted_camera()
    frame = tessera.render(scene_with([plane()], camera), tessera.RenderSettings(width=8, height=6))
    with pytest.raises(ValueError, match="does not exist"):
        write_npz(tmp_path / "missing" / "f.npz", frame, camera)
    assert list(tmp_path.iterdir()) == []


def grid_plane(cells=24, size=20.0):
    """A plane of cells x cells quads (two triangles each), so most edge pixels lie inside the surface."""
    xs = np.linspace(-size / 2, size / 2, cells + 1)
    gx, gy = np.meshgrid(xs, xs)
    positions = np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], -1).astype(np.float32)
    a = (np.arange(cells)[None, :] + (cells + 1) * np.arange(cells)[:, None]).ravel()
    quads = np.stack([a, a + 1, a + cells + 2, a + cells + 1], -1)
    triangles = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]]).astype(np.int32)
    return tessera.Mesh(positions, triangles, name="grid")


@pytest.mark.parametrize("samples", [2, 4, 8, 16])
def test_msaa_data_passes_are_the_pixel_centre_s_surface(samples):
    """Under MSAA an edge pixel between two triangles of one surface shows the centre's point, as a ray
    through the centre would (never its samples' centroid): depth, distance and normal match the
    analytic ray-plane hit on the pixels whose centre lies in a triangle one of the samples hit."""
    camera = tessera.Camera(tessera.look_at((4.2, -5.4, 3.6), (0.3, 0.8, 0.4)),
                            tessera.perspective(0.7, 4 / 3, 0.1, 100.0))
    width, height = 160, 120
    settings = tessera.RenderSettings(width=width, height=height, aa="MSAA", aa_samples=samples,
                                      passes=("depth", "distance", "normal", "triangle"))
    frame = tessera.render(scene_with([grid_plane()], camera), settings)
    sx, sy = pixel_centres(width, height)
    origin, direction = rays(camera, width, height, sx, sy)
    hit = ray_plane(origin, direction, (0, 0, 0), (0, 0, 1))
    expected_depth = -(hit @ camera.view[2, :3] + camera.view[2, 3])
    covered = np.isfinite(frame.depth)
    inner = covered & (np.abs(hit[..., :2]) < 10).all(-1)     # the centre's ray hits the plane
    relative = np.abs(frame.depth - expected_depth)[inner] / expected_depth[inner]
    # the only others: centres in a small far triangle none of the samples hit
    assert inner.sum() > 10000 and np.median(relative) < 1e-6
    assert (relative < 2e-5).mean() > 0.985 and relative.max() < 1e-2
    distance = np.linalg.norm(hit - camera.position, axis=-1)
    assert (np.abs(frame.distance - distance)[inner] / distance[inner] < 2e-5).mean() > 0.985
    assert np.allclose(np.abs(frame.normal[inner]), (0, 0, 1), atol=1e-6)
    # the triangle pass names the triangle holding the centre, but where no sample hit that one
    # (2 samples miss most small triangles): there the main triangle's plane stood in
    cells = 24
    u = (hit[..., 0] + 10) / 20 * cells
    v = (hit[..., 1] + 10) / 20 * cells
    cell = np.floor(v).astype(int) * cells + np.floor(u).astype(int)
    upper = (u - np.floor(u)) < (v - np.floor(v))            # the quad's (0, 2, 3) half
    expected_triangle = cell + upper * cells * cells
    exact = inner & (np.abs(frame.depth - expected_depth) / expected_depth < 2e-5)
    assert (frame.triangle[exact] == expected_triangle[exact]).mean() > 0.98
