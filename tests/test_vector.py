"""The vector pass (Cycles' Vector): each pixel's surface point's motion to the previous and
from the next frame, in pixels, checked against a pinhole camera worked out here: the pixel
centre's ray meets the plane, the point rides the object's (or the vertices') motion, and each
frame's camera projects it (u = W/2 + f x/-z, v = H/2 + f y/-z, y up)."""
import numpy as np
import pytest

import tessera
from tessera.shapes import uv_sphere

W, H = 64, 48
FOV = 0.8


def rotation(axis, angle):
    axis = np.asarray(axis, np.float64) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def pose(rot=np.eye(3), move=(0, 0, 0)):
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = rot, move
    return m


def camera_at(eye, target):
    return tessera.Camera(tessera.look_at(eye, target), tessera.perspective(FOV, W / H, 0.1, 100.0))


def quad(size=6.0):
    s = size / 2
    positions = np.array([(-s, -s, 0), (s, -s, 0), (s, s, 0), (-s, s, 0)], np.float32)
    return positions, np.array([(0, 1, 2), (0, 2, 3)], np.int32)


def render(meshes, camera, previous=None, next=None, **settings):
    scene = tessera.Scene(meshes, [tessera.Material("m")], [], camera,
                          previous_camera=previous, next_camera=next)
    settings.setdefault("passes", ("vector", "depth"))
    return tessera.render(scene, tessera.RenderSettings(width=W, height=H, **settings))


# The expected values: a pinhole camera, independent of the renderer's matrices.
FOCAL = (H / 2) / np.tan(FOV / 2)


def pinhole(camera, points):
    """Raster (u, v) of world points: pixels from the bottom-left corner, y up."""
    c = points @ camera.view[:3, :3].T + camera.view[:3, 3]
    return np.stack([W / 2 + FOCAL * c[..., 0] / -c[..., 2], H / 2 + FOCAL * c[..., 1] / -c[..., 2]], axis=-1)


def pixel_rays(camera, jitter=(0.0, 0.0)):
    """Raster positions of the (unshifted camera's) sample of every pixel, top row first, and
    each one's world ray: origin, direction."""
    r, c = np.mgrid[0:H, 0:W]
    u, v = c + 0.5 - jitter[0], (H - 1 - r) + 0.5 - jitter[1]
    d = np.stack([(u - W / 2) / FOCAL, (v - H / 2) / FOCAL, -np.ones_like(u)], axis=-1)
    to_world = np.linalg.inv(camera.view)
    return np.stack([u, v], axis=-1), to_world[:3, 3], d @ to_world[:3, :3].T


def hit_plane(origin, direction, matrix):
    """World points where the rays meet the plane z = 0 of an object at ``matrix``."""
    normal, point = matrix[:3, 2], matrix[:3, 3]
    t = ((point - origin) @ normal) / (direction @ normal)
    return origin + t[..., None] * direction


def expected_vector(raster, points_prev, points_next, camera_prev, camera_next):
    return np.concatenate([pinhole(camera_prev, points_prev) - raster, raster - pinhole(camera_next, points_next)],
                          axis=-1)


def carried(points, matrix_from, matrix_to):
    """World points of an object at ``matrix_from`` moved with it to ``matrix_to``."""
    m = matrix_to @ np.linalg.inv(matrix_from)
    return points @ m[:3, :3].T + m[:3, 3]


CAMERA = camera_at((0.5, -7.0, 4.0), (0.0, 0.0, 0.0))
CAMERA_PREV = camera_at((0.2, -7.3, 4.1), (0.1, 0.0, 0.0))
CAMERA_NEXT = camera_at((0.9, -6.8, 3.8), (-0.1, 0.1, 0.0))
PLANE_NOW = pose(rotation((0.2, 1, 0.1), 0.3), (0.1, 0.3, 0.2))
PLANE_PREV = pose(rotation((0.2, 1, 0.1), 0.25) @ rotation((0, 0, 1), -0.05), (-0.2, 0.35, 0.1))
PLANE_NEXT = pose(rotation((0.2, 1, 0.1), 0.38), (0.35, 0.2, 0.3))


def moving_plane():
    positions, triangles = quad()
    return tessera.Mesh(positions, triangles, name="plane", matrix=PLANE_NOW,
                        previous=tessera.MeshPose(PLANE_PREV), next=tessera.MeshPose(PLANE_NEXT))


@pytest.mark.parametrize("aa,samples", [("NONE", 1), ("MSAA", 4), ("SSAA", 9)])
def test_camera_and_object_motion_on_a_plane_are_the_pinhole_s(aa, samples):
    frame = render([moving_plane()], CAMERA, CAMERA_PREV, CAMERA_NEXT, aa=aa, aa_samples=samples)
    raster, origin, direction = pixel_rays(CAMERA)
    now = hit_plane(origin, direction, PLANE_NOW)
    want = expected_vector(raster, carried(now, PLANE_NOW, PLANE_PREV), carried(now, PLANE_NOW, PLANE_NEXT),
                           CAMERA_PREV, CAMERA_NEXT)
    covered = np.isfinite(frame.depth)
    assert frame.vector.shape == (H, W, 4) and frame.vector.dtype == np.float32
    assert 0.2 < covered.mean() < 0.95
    assert np.abs(want[covered]).max() > 3     # a motion of several pixels, in every component
    assert (np.abs(want[covered]).min(axis=0) > 0.05).all() or (np.abs(want[covered]).mean(axis=0) > 0.5).all()
    np.testing.assert_allclose(frame.vector[covered], want[covered], atol=2e-4, rtol=0)
    assert (frame.vector[~covered] == 0).all()    # background: no motion, as Cycles writes it
    assert frame.report.ran("vector pass")


def test_only_the_camera_moving_and_only_the_object_moving():
    positions, triangles = quad()
    still = tessera.Mesh(positions, triangles, name="still", matrix=PLANE_NOW)
    raster, origin, direction = pixel_rays(CAMERA)
    now = hit_plane(origin, direction, PLANE_NOW)
    frame = render([still], CAMERA, CAMERA_PREV, CAMERA_NEXT)
    covered = np.isfinite(frame.depth)
    np.testing.assert_allclose(frame.vector[covered], expected_vector(raster, now, now, CAMERA_PREV,
                                                                      CAMERA_NEXT)[covered], atol=2e-4, rtol=0)
    # the object alone: the still camera stands for both frames
    frame = render([moving_plane()], CAMERA)
    want = expected_vector(raster, carried(now, PLANE_NOW, PLANE_PREV), carried(now, PLANE_NOW, PLANE_NEXT),
                           CAMERA, CAMERA)
    np.testing.assert_allclose(frame.vector[covered], want[covered], atol=2e-4, rtol=0)


def test_nothing_moving_is_exactly_zero_and_a_still_mesh_beside_a_moving_one_stays_zero():
    positions, triangles = quad(2.0)
    left = tessera.Mesh(positions, triangles, name="left", matrix=pose(move=(-1.5, 0, 0)))
    right = tessera.Mesh(positions, triangles, name="right", matrix=pose(move=(1.5, 0, 0)),
                         previous=tessera.MeshPose(pose(move=(1.2, 0, 0))))
    frame = render([left, right], CAMERA)
    covered = np.isfinite(frame.depth)
    right_half = np.zeros((H, W), bool)
    right_half[:, W // 2 + 2:] = True
    assert (frame.vector[~right_half] == 0).all()
    moved = covered & right_half
    assert moved.sum() > 50 and (frame.vector[moved, 0] < -1).all()       # it came from the left
    assert (frame.vector[..., 2:] == 0).all()                               # no next pose: still
    assert (render([left], CAMERA).vector == 0).all()


def test_a_deforming_mesh_moves_its_surface_points_with_their_vertices():
    positions, triangles = quad()
    # an affine deformation of every vertex moves each point of the plane by the same map
    shear = np.array([[1.1, 0.2, 0.0], [-0.1, 0.9, 0.0], [0.05, 0.1, 1.0]])
    offset = np.array([0.2, -0.3, 0.4])
    before = positions.astype(np.float64) @ shear.T + offset
    after = positions.astype(np.float64) @ np.linalg.inv(shear).T - offset
    mesh = tessera.Mesh(positions, triangles, name="cloth", matrix=PLANE_NOW,
                        previous=tessera.MeshPose(PLANE_PREV, before), next=tessera.MeshPose(positions=after))
    frame = render([mesh], CAMERA, CAMERA_PREV, CAMERA_NEXT)
    raster, origin, direction = pixel_rays(CAMERA)
    now = hit_plane(origin, direction, PLANE_NOW)
    local = carried(now, PLANE_NOW, np.eye(4))
    prev = (local @ shear.T + offset) @ PLANE_PREV[:3, :3].T + PLANE_PREV[:3, 3]
    nxt = (local @ np.linalg.inv(shear).T - offset) @ PLANE_NOW[:3, :3].T + PLANE_NOW[:3, 3]
    covered = np.isfinite(frame.depth)
    want = expected_vector(raster, prev, nxt, CAMERA_PREV, CAMERA_NEXT)
    np.testing.assert_allclose(frame.vector[covered], want[covered], atol=2e-4, rtol=0)


def test_a_non_affine_deformation_follows_each_triangle_s_own_vertices():
    """One triangle whose vertices move apart unevenly: the point keeps its barycentrics
    (solved here from the ray and the triangle), not a rigid motion."""
    p = np.array([(-2, -1.5, 0), (2.5, -1, 0), (0, 2, 0)], np.float64)
    moved = p + np.array([(0.3, 0.0, 0.1), (-0.2, 0.4, 0.0), (0.0, -0.5, 0.6)])
    mesh = tessera.Mesh(p, [(0, 1, 2)], name="tri", previous=tessera.MeshPose(positions=moved))
    camera = camera_at((0.0, -1.0, 8.0), (0.0, 0.0, 0.0))
    frame = render([mesh], camera)
    raster, origin, direction = pixel_rays(camera)
    covered = np.isfinite(frame.depth)
    assert covered.sum() > 200
    # barycentrics: origin + t d = p0 + b1 (p1 - p0) + b2 (p2 - p0)
    system = np.stack([np.broadcast_to(p[1] - p[0], direction.shape), np.broadcast_to(p[2] - p[0], direction.shape),
                       -direction], axis=-1)
    rhs = np.broadcast_to(origin - p[0], direction.shape)[..., None]
    b1, b2, _ = np.moveaxis(np.linalg.solve(system, rhs)[..., 0], -1, 0)
    before = (1 - b1 - b2)[..., None] * moved[0] + b1[..., None] * moved[1] + b2[..., None] * moved[2]
    want = pinhole(camera, before) - raster
    np.testing.assert_allclose(frame.vector[covered][:, :2], want[covered], atol=2e-4, rtol=0)
    assert np.abs(want[covered]).max() > 2


def test_a_jittered_pass_reports_the_motion_of_the_point_its_ray_hit():
    """TAA's sub-frames shift the image: the point hit at a pixel centre is the unshifted camera's
    point at centre - jitter, and that is where "now" is."""
    jitter = (0.3, -0.2)
    scene = tessera.Scene([moving_plane()], [tessera.Material("m")], [], CAMERA,
                          previous_camera=CAMERA_PREV, next_camera=CAMERA_NEXT)
    frame = tessera.pipeline.render_pass(scene, tessera.RenderSettings(W, H, passes=("vector", "depth")),
                                         jitter=jitter)
    raster, origin, direction = pixel_rays(CAMERA, jitter)
    now = hit_plane(origin, direction, PLANE_NOW)
    want = expected_vector(raster, carried(now, PLANE_NOW, PLANE_PREV), carried(now, PLANE_NOW, PLANE_NEXT),
                           CAMERA_PREV, CAMERA_NEXT)
    covered = np.isfinite(frame.depth)
    np.testing.assert_allclose(frame.vector[covered], want[covered], atol=2e-4, rtol=0)
    # TAA's passes are its first sub-frame's: within a jitter's worth (half a pixel) of that
    taa = render([moving_plane()], CAMERA, CAMERA_PREV, CAMERA_NEXT, aa="TAA", aa_samples=4)
    both = covered & np.isfinite(taa.depth)
    assert both.mean() > 0.2 and np.abs(taa.vector[both] - want[both]).max() < 0.05


def test_an_orthographic_camera_moving_sideways_moves_everything_alike():
    view = tessera.look_at((0, -5, 5), (0, 0, 0))
    projection = tessera.orthographic(4.0, 3.0, 0.1, 50.0)
    shifted = view.copy()
    shifted[0, 3] -= 0.5            # the previous camera stood 0.5 further right
    camera, previous = tessera.Camera(view, projection), tessera.Camera(shifted, projection)
    positions, triangles = quad()
    frame = render([tessera.Mesh(positions, triangles)], camera, previous)
    covered = np.isfinite(frame.depth)
    # 0.5 units of an 8-unit-wide view are W / 16 pixels; the point then was further left
    np.testing.assert_allclose(frame.vector[covered, 0], -0.5 * W / 8.0, atol=1e-4)
    np.testing.assert_allclose(frame.vector[covered, 1:], 0, atol=1e-4)


def test_render_border_leaves_the_rest_zero_and_instances_share_their_arrays():
    positions, triangles = quad(1.5)
    meshes = [tessera.Mesh(positions, triangles, name=f"i{i}", matrix=pose(move=(x, 0, 0)),
                           previous=tessera.MeshPose(pose(move=(x - 0.2, 0.1, 0))))
              for i, x in enumerate((-2.0, 0.0, 2.0))]
    whole = render(meshes, CAMERA)
    region = (8, 6, 40, 30)
    part = render(meshes, CAMERA, region=region)
    inside = np.zeros((H, W), bool)
    inside[H - region[3]:H - region[1], region[0]:region[2]] = True
    assert (part.vector[~inside] == 0).all()
    np.testing.assert_array_equal(part.vector[inside], whole.vector[inside])
    assert (np.abs(whole.vector[..., 0]) > 0.5).sum() > 100


def test_the_pass_is_bit_identical_for_any_thread_count():
    p, t, _ = uv_sphere(48, 24, 1.2)
    wobble = p * (1 + 0.05 * np.sin(5 * p[:, :1]))
    ball = tessera.Mesh(p.astype(np.float32), t, name="ball", matrix=pose(move=(0, 0, 1)),
                        previous=tessera.MeshPose(pose(rotation((0, 0, 1), 0.1), (0.2, 0, 1)), wobble),
                        next=tessera.MeshPose(pose(move=(-0.1, 0.1, 1.1))))
    positions, triangles = quad()
    frames = [render([moving_plane(), ball], CAMERA, CAMERA_PREV, CAMERA_NEXT, threads=n, aa="MSAA",
                     aa_samples=4).vector for n in (1, 2, 3, 7)]
    assert np.abs(frames[0]).max() > 1
    for other in frames[1:]:
        np.testing.assert_array_equal(frames[0], other)


def test_not_asked_for_costs_no_buffer_and_is_reported_skipped():
    frame = render([moving_plane()], CAMERA, CAMERA_PREV, passes=("depth",))
    assert frame.vector is None and frame.triangle is None
    assert frame.report.skipped("vector pass")
    with_vector = tessera.RenderSettings(W, H, passes=("vector",))
    assert tessera.frame_memory(with_vector) - tessera.frame_memory(tessera.RenderSettings(W, H)) == W * H * 20
    # asked for alone, it does not hand out the triangle pass it starts from
    alone = render([moving_plane()], CAMERA, CAMERA_PREV, passes=("vector",))
    assert alone.triangle is None and alone.depth is None and np.abs(alone.vector).max() > 1


def test_poses_and_cameras_are_validated_by_name():
    positions, triangles = quad()
    with pytest.raises(ValueError, match=r"mesh 'cloth': previous.positions has 3 vertices, the mesh has 4"):
        tessera.Mesh(positions, triangles, name="cloth", previous=tessera.MeshPose(positions=positions[:3]))
    with pytest.raises(ValueError, match=r"mesh 'cloth': next.matrix: expected a 4x4 matrix"):
        tessera.Mesh(positions, triangles, name="cloth", next=tessera.MeshPose(np.eye(3)))
    with pytest.raises(ValueError, match=r"mesh 'cloth': next must be a MeshPose, got ndarray"):
        tessera.Mesh(positions, triangles, name="cloth", next=np.eye(4))
    bad = positions.copy()
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match=r"mesh 'cloth': previous.positions: element \(1, 2\) is nan"):
        tessera.Mesh(positions, triangles, name="cloth", previous=tessera.MeshPose(positions=bad))
    with pytest.raises(ValueError, match=r"scene 's': previous_camera must be a Camera, got ndarray"):
        tessera.Scene([], [], [], CAMERA, previous_camera=np.eye(4), name="s")
    # a previous scale of 0 (an object that grew from nothing) is a real pose
    tessera.Mesh(positions, triangles, previous=tessera.MeshPose(np.diag([0.0, 0.0, 0.0, 1.0])))


def test_a_sample_holds_the_vector_pass_in_exr_npz_and_states_its_convention(tmp_path):
    import json

    import OpenImageIO as oiio
    from tessera.dataset import write_sample
    frame = render([moving_plane()], CAMERA, CAMERA_PREV, CAMERA_NEXT)
    exr, npz, sidecar = write_sample(tmp_path / "frame_0002", frame, CAMERA)
    names = tessera.post.channel_names(exr)
    pixels = oiio.ImageBuf(exr).get_pixels(oiio.FLOAT)
    stored = np.stack([pixels[..., names.index(f"vector.{c}")] for c in "XYZW"], axis=-1)
    assert np.array_equal(stored, frame.vector) and np.array_equal(np.load(npz)["vector"], frame.vector)
    convention = json.loads(open(sidecar).read())["passes"]["vector"]
    assert "(previous - now)" in convention["meaning"] and "y up" in convention["units"]
    assert convention["background"] == [0.0, 0.0, 0.0, 0.0]
