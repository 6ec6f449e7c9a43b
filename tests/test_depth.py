"""The depth buffer (reversed Z) and clipping in homogeneous space."""
import numpy as np
import pytest

import tessera
from tessera.clip import clip_triangles
from tessera.depth import reversed_depth
from tessera.plan import Reason


def _plane(z, half, name, material):
    p = np.array([[-half, -half, z], [half, -half, z], [half, half, z], [-half, half, z]], np.float64)
    return tessera.Mesh(p, [[0, 1, 2], [0, 2, 3]], name=name, material_indices=[material, material])


@pytest.mark.parametrize("distance", [10.0, 1000.0, 5000.0, 50000.0])
def test_reversed_z_keeps_order_over_a_clip_range_of_1e_minus4_to_1e5(distance):
    # Two parallel squares 0.02 % of the distance apart; the nearer (green) is
    # smaller, so the far one (red) shows around it. Standard float z_ndc
    # rounds both to the same value at these distances.
    cam = tessera.Camera(tessera.look_at((0, 0, 0), (0, 0, -1), (0, 1, 0)),
                         tessera.perspective(np.radians(30), 1, 1e-4, 1e5))
    far = _plane(-distance * 1.0002, distance * 0.2, "far", 0)
    near = _plane(-distance, distance * 0.1, "near", 1)
    mats = [tessera.Material("red", kd=(1, 0, 0)), tessera.Material("green", kd=(0, 1, 0))]
    for order in ([far, near], [near, far]):
        frame = tessera.render(tessera.Scene(order, mats, [], cam),
                               tessera.RenderSettings(32, 32, lighting="UNLIT", passes=("depth",)))
        c = frame.color
        assert (c[12:20, 12:20, 1] == 1).all() and (c[12:20, 12:20, 0] == 0).all()
        assert c[16, 6, 0] == 1 and c[16, 6, 1] == 0
        # the depth pass is the axial camera distance
        assert np.isclose(frame.depth[16, 16], distance, rtol=1e-5)
        assert np.isclose(frame.depth[16, 6], distance * 1.0002, rtol=1e-5)
    # the key itself: strictly ordered in float32
    clip = np.array([[0, 0, *(cam.projection @ [0, 0, -d, 1])[2:]] for d in (distance, distance * 1.0002)])
    keys = reversed_depth(clip).astype(np.float32)
    assert keys[0] > keys[1] > 0


def test_background_depth_is_infinite():
    cam = tessera.Camera(tessera.look_at((0, 0, 5), (0, 0, 0), (0, 1, 0)), tessera.perspective(1.0, 1, 0.1, 100))
    frame = tessera.render(tessera.Scene([_plane(0, 0.5, "sq", 0)], [], [], cam),
                           tessera.RenderSettings(32, 32, passes=("depth",)))
    assert np.isinf(frame.depth[0, 0]) and np.isclose(frame.depth[16, 16], 5.0, rtol=1e-6)


def test_floor_through_the_camera_is_clipped_at_the_near_plane():
    # A floor that extends behind the camera (vertices with w < 0): the part in
    # front renders with the right depth everywhere, nothing behind leaks in.
    W, H = 64, 48
    eye = np.array([0.0, 0.0, 1.0])
    cam = tessera.Camera(tessera.look_at(eye, (0, 10, 0.6)), tessera.perspective(np.radians(70), W / H, 0.05, 200))
    floor = tessera.Mesh([[-50, -50, 0], [50, -50, 0], [50, 50, 0], [-50, 50, 0]], [[0, 1, 2], [0, 2, 3]], name="floor")
    frame = tessera.render(tessera.Scene([floor], [], [], cam), tessera.RenderSettings(W, H, passes=("depth",)))
    assert frame.report.plan.reason("clip") is Reason.TRIANGLES_CROSS
    inv = np.linalg.inv(cam.projection @ cam.view)
    checked = 0
    for r in range(H):
        for c in range(W):
            ndc = np.array([(c + 0.5) / W * 2 - 1, (H - 1 - r + 0.5) / H * 2 - 1, 1, 1])
            p = inv @ ndc
            d = p[:3] / p[3] - eye
            t = -eye[2] / d[2] if d[2] < 0 else np.inf
            hit = eye + t * d
            inside = t < np.inf and (np.abs(hit[:2]) < 50).all()
            axial = -(cam.view[2, :3] @ hit + cam.view[2, 3]) if inside else np.inf
            if inside and axial < 200:
                assert frame.color[r, c, 3] == 1
                assert np.isclose(frame.depth[r, c], axial, rtol=1e-4), (r, c)
                checked += 1
            elif not inside:
                assert frame.color[r, c, 3] == 0 and np.isinf(frame.depth[r, c])
    assert checked > W * H // 3


def test_clipping_never_divides_by_w_at_or_below_zero(rng):
    clip = rng.normal(size=(500, 3, 4)) * [3, 3, 3, 1.5]
    out, bary, orig, _ = clip_triangles(clip, 64, 64)
    assert (out[..., 3] > 0).all()
    assert ((out[..., 2] >= -out[..., 3] - 1e-9) & (out[..., 2] <= out[..., 3] + 1e-9)).all()
    # every clipped vertex is the barycentric combination of its original triangle
    assert np.allclose(np.einsum("nkj,njc->nkc", bary, clip[orig]), out)
    assert np.allclose(bary.sum(axis=2), 1)


def test_clipping_keeps_the_winding(rng):
    clip = rng.normal(size=(300, 3, 4)) * [1, 1, 1, 0.8] + [0, 0, 0, 0.5]
    out, bary, orig, _ = clip_triangles(clip, 64, 64)

    def signed_area(c):
        s = c[..., :2] / c[..., 3:4]
        return (s[:, 1, 0] - s[:, 0, 0]) * (s[:, 2, 1] - s[:, 0, 1]) - (s[:, 1, 1] - s[:, 0, 1]) * (s[:, 2, 0] - s[:, 0, 0])

    # triangles entirely in front of the camera keep their sign after clipping
    front = (clip[..., 3] > 0).all(axis=1)
    sign_in = np.sign(signed_area(clip[front]))
    lookup = dict(zip(np.nonzero(front)[0], sign_in))
    sel = np.array([o in lookup for o in orig])
    sign_out = np.sign(signed_area(out[sel]))
    nonzero = np.abs(signed_area(out[sel])) > 1e-9
    assert (sign_out[nonzero] == np.array([lookup[o] for o in orig[sel]])[nonzero]).all()
