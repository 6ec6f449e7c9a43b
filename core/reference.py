"""A small pure-NumPy reference of the per-pixel stage (raster, depth,
interpolation, texture, shading, resolve), written from the formulas rather
than from the C code. Tests render small scenes both ways and compare.

It consumes the same setup as the kernel (pipeline.prepare), so the two differ
only in the per-pixel work. It is slow (a Python loop over triangles) and
meant for frames of a few thousand pixels.

Also the triangle setup with its clipping in NumPy (clip.py and
raster.setup_triangles), which the kernels' setup (setup.c, clip.c) equals
bit for bit.
"""
from __future__ import annotations

import numpy as np

from . import limits as L
from .interpolate import perspective_weights
from .frame import Frame
from .clip import clip_planes, clip_triangles
from .pipeline import prepare
from .raster import ScreenTriangles, setup_triangles
from .samples import sample_offsets
from .scene import RenderSettings, Scene
from .shade import blinn_phong_terms
from .texture import mip_level, sample, sample_anisotropic


def setup_screen_triangles(clip_vertices, corner_vertex, width, height, backface_culling=False, region=None):
    """raster.setup_screen_triangles in NumPy: (ScreenTriangles, plane cuts, triangles clipped)."""
    corners = clip_vertices[corner_vertex]
    x, y, z, w = (corners[..., k] for k in range(4))
    gx, gy = clip_planes(width, height)[[2, 4], 3]
    crossing = ((z + w < 0) | (w - z < 0) | (gx * w - x < 0) | (x + gx * w < 0) | (gy * w - y < 0)
                | (y + gy * w < 0)).any(axis=1)
    plain, picked = np.flatnonzero(~crossing), np.flatnonzero(crossing)
    whole = setup_triangles(corners[plain], None, None, width, height, backface_culling, region)
    whole.orig = plain[whole.orig].astype(np.int32)
    parts, cuts = [whole], 0
    if len(picked):
        clip, bary, orig, cuts = clip_triangles(corners[picked], width, height)
        parts.append(setup_triangles(clip, bary, picked[orig].astype(np.int32), width, height, backface_culling,
                                     region))
    order = np.argsort(np.concatenate([t.orig for t in parts]), kind="stable")
    fields = ("xy", "screen", "bbox", "depth", "inv_w", "piece", "orig")
    merged = {k: np.ascontiguousarray(np.concatenate([getattr(t, k) for t in parts])[order]) for k in fields}
    counts = {k: sum(getattr(t, k) for t in parts) for k in ("culled", "degenerate", "offscreen")}
    return ScreenTriangles(**merged, piece_bary=parts[-1].piece_bary if len(picked) else np.zeros((0, 9)),
                           **counts), cuts, len(picked)


def edge_functions(xy: np.ndarray, px: np.ndarray, py: np.ndarray):
    """The notes' cross products for the three edges, int64; edge k is opposite vertex k."""
    v = xy.astype(np.int64).reshape(3, 2)
    out = []
    for k in range(3):
        a, b = v[(k + 1) % 3], v[(k + 2) % 3]
        out.append((b[0] - a[0]) * (py - a[1]) - (b[1] - a[1]) * (px - a[0]))
    return out


def top_left_bias(xy: np.ndarray):
    v = xy.astype(np.int64).reshape(3, 2)
    bias = []
    for k in range(3):
        a, b = v[(k + 1) % 3], v[(k + 2) % 3]
        dx, dy = b[0] - a[0], b[1] - a[1]
        bias.append(0 if (dy < 0 or (dy == 0 and dx < 0)) else -1)
    return bias


def rasterize(tris, width, height, offsets):
    """Visibility per sample: (H, W, S) depth keys and triangle ids, y up."""
    S = len(offsets)
    depth = np.full((height, width, S), -np.inf, np.float32)
    ids = np.full((height, width, S), -1, np.int32)
    for t in range(len(tris)):
        x0, y0, x1, y1 = (int(c) for c in tris.bbox[t])
        if x0 >= x1 or y0 >= y1:
            continue
        py, px = np.mgrid[y0:y1, x0:x1]
        sx = (px[..., None].astype(np.int64) << L.SUBPIXEL_BITS) + offsets[:, 0]
        sy = (py[..., None].astype(np.int64) << L.SUBPIXEL_BITS) + offsets[:, 1]
        e = edge_functions(tris.xy[t], sx, sy)
        bias = top_left_bias(tris.xy[t])
        inside = (e[0] + bias[0] >= 0) & (e[1] + bias[1] >= 0) & (e[2] + bias[2] >= 0)
        xy = tris.xy[t].astype(np.int64)
        area2 = (xy[2] - xy[0]) * (xy[5] - xy[1]) - (xy[3] - xy[1]) * (xy[4] - xy[0])
        d = tris.depth[t].astype(np.float64)
        key = ((e[0] * d[0] + e[1] * d[1] + e[2] * d[2]) * (1.0 / area2)).astype(np.float32)
        region_depth = depth[y0:y1, x0:x1]
        win = inside & (key > region_depth)
        region_depth[win] = key[win]
        ids[y0:y1, x0:x1][win] = t
    return depth, ids


def _exact_triangles(tris, t):
    """The screen triangles t that interpolation uses, and twice their signed areas."""
    xy = tris.screen[t].reshape(-1, 3, 2)   # unsnapped vertices, as the kernel interpolates

    def area(xy):
        return ((xy[:, 1, 0] - xy[:, 0, 0]) * (xy[:, 2, 1] - xy[:, 0, 1])
                - (xy[:, 1, 1] - xy[:, 0, 1]) * (xy[:, 2, 0] - xy[:, 0, 0]))

    area2 = area(xy)
    # exactly collinear before snapping (not after: setup kept it): the snapped triangle
    flat = ~(area2 != 0)
    if flat.any():
        xy = np.where(flat[:, None, None], tris.xy[t].reshape(-1, 3, 2) / L.SUBPIXEL_ONE, xy)
        area2 = area(xy)
    return xy, area2


def _barycentrics(tris, t, sx, sy):
    """Perspective-correct weights of the original corners and their screen derivatives."""
    xy, area2 = _exact_triangles(tris, t)

    def weights(px, py):
        lam, dlx, dly = [], [], []
        for k in range(3):
            a, b = xy[:, (k + 1) % 3], xy[:, (k + 2) % 3]
            ca, cb = -(b[:, 1] - a[:, 1]), b[:, 0] - a[:, 0]
            lam.append((ca * (px - a[:, 0]) + cb * (py - a[:, 1])) / area2)
            dlx.append(ca / area2)
            dly.append(cb / area2)
        return (np.stack(x, axis=1) for x in (lam, dlx, dly))

    sx, sy = np.broadcast_to(sx, area2.shape).astype(np.float64), np.broadcast_to(sy, area2.shape).astype(np.float64)
    lam, dlx, dly = weights(sx, sy)
    # a covered sample outside the exact triangle (snapping moved an edge past
    # it) is moved to the triangle's nearest point, on an edge: no extrapolation
    outside = (lam < 0).any(axis=1)
    if outside.any():
        best = np.full(len(sx), np.inf)
        px, py = sx.copy(), sy.copy()
        for k in range(3):
            a, e = xy[:, k], xy[:, (k + 1) % 3] - xy[:, k]
            len2 = (e * e).sum(axis=1)
            u = np.where(len2 > 0, ((sx - a[:, 0]) * e[:, 0] + (sy - a[:, 1]) * e[:, 1]) / np.where(len2 > 0, len2, 1), 0)
            u = np.clip(u, 0, 1)
            qx, qy = a[:, 0] + u * e[:, 0], a[:, 1] + u * e[:, 1]
            d2 = (qx - sx) ** 2 + (qy - sy) ** 2
            closer = d2 < best
            best, px, py = np.where(closer, d2, best), np.where(closer, qx, px), np.where(closer, qy, py)
        moved, _, _ = weights(px, py)
        moved = np.maximum(moved, 0)
        lam = np.where(outside[:, None], moved / moved.sum(axis=1, keepdims=True), lam)
    inv_w = tris.inv_w[t].astype(np.float64)
    w3 = perspective_weights(lam, inv_w)
    den = (lam * inv_w).sum(axis=1, keepdims=True)
    dwx = (dlx * inv_w - w3 * (dlx * inv_w).sum(axis=1, keepdims=True)) / den
    dwy = (dly * inv_w - w3 * (dly * inv_w).sum(axis=1, keepdims=True)) / den
    bary = tris.barycentrics(t)
    to_orig = lambda w: np.einsum("nk,nkj->nj", w, bary)  # noqa: E731
    return to_orig(w3), to_orig(dwx), to_orig(dwy)


def _holds_point(tris, t, sx, sy):
    """Whether screen point (sx, sy) lies in each exact triangle t (its edges included)."""
    xy, area2 = _exact_triangles(tris, t)
    inside = np.ones(len(t), bool)
    for k in range(3):
        a, b = xy[:, (k + 1) % 3], xy[:, (k + 2) % 3]
        inside &= (-(b[:, 1] - a[:, 1]) * (sx - a[:, 0]) + (b[:, 0] - a[:, 0]) * (sy - a[:, 1])) / area2 >= 0
    return inside


def _interp(corner, w, k):
    return np.einsum("nj,njc->nc", w, corner.reshape(-1, 3, k).astype(np.float64))


def shade_points(p, t, sx, sy):
    """Shade points (triangle id t, screen position sx, sy): (color, normal, uv, depth)."""
    scene, settings, corners, tris = p.scene, p.settings, p.corners, p.tris
    orig = tris.orig[t]
    w, wx, wy = _barycentrics(tris, t, sx, sy)
    mats = corners.material[orig]
    kd = np.stack([scene.materials[m].kd_value for m in mats]) if len(mats) else np.zeros((0, 3))
    if corners.has_colors:
        kd = kd * _interp(corners.color[orig], w, 3)
    uv = _interp(corners.uv[orig], w, 2)
    for m in np.unique(mats):
        mat = scene.materials[m]
        if mat.texture is None or id(mat.texture) not in p.resolve.texture_index:
            continue
        sel = mats == m
        filt = mat.filter or settings.texture_filter
        lod = None
        if filt in ("TRILINEAR", "ANISOTROPIC"):
            duv_x = _interp(corners.uv[orig[sel]], wx[sel], 2)
            duv_y = _interp(corners.uv[orig[sel]], wy[sel], 2)
            lod = mip_level(duv_x[:, 0], duv_x[:, 1], duv_y[:, 0], duv_y[:, 1],
                            mat.texture.width, mat.texture.height) + np.float32(settings.lod_bias)
        if filt == "ANISOTROPIC":
            tex = sample_anisotropic(mat.texture, uv[sel, 0], uv[sel, 1], duv_x[:, 0], duv_x[:, 1],
                                     duv_y[:, 0], duv_y[:, 1], mat.wrap, lod_bias=np.float32(settings.lod_bias))
        else:
            tex = sample(mat.texture, uv[sel, 0], uv[sel, 1], filt, mat.wrap, lod)
        kd[sel] *= tex[:, :3]
    P = _interp(corners.position[orig], w, 3)
    facing = p.resolve.facing[orig].astype(np.float64)[:, None] if settings.two_sided else 1.0
    face_n = corners.face_normal[orig].astype(np.float64)
    if settings.shading == "FLAT":
        n = face_n
    else:
        n = _interp(corners.normal[orig], w, 3)
        length = np.linalg.norm(n, axis=1, keepdims=True)
        n = np.where(length > 0, n / np.where(length > 0, length, 1), face_n)
    n = n * facing
    if settings.lighting == "UNLIT":
        emission = np.stack([scene.materials[m].emission for m in mats]) if len(mats) else kd
        color = kd + emission
    else:
        ks = np.stack([scene.materials[m].ks for m in mats])
        shin = np.array([scene.materials[m].shininess for m in mats])
        ka = np.stack([kd[i] if scene.materials[m].ka is None else scene.materials[m].ka
                       for i, m in enumerate(mats)]) if len(mats) else kd
        emission = np.stack([scene.materials[m].emission for m in mats]) if len(mats) else kd
        diffuse = np.zeros_like(kd)
        specular = np.zeros_like(kd)
        if scene.lights:
            if settings.shading == "PHONG":
                at, normal_at = P, n
            elif settings.shading == "GOURAUD":
                at = corners.position[orig].reshape(-1, 3).astype(np.float64)
                normal_at = (corners.normal[orig].reshape(-1, 3, 3) * np.reshape(facing, (-1, 1, 1))).reshape(-1, 3)
            else:
                at = corners.position[orig].reshape(-1, 3, 3).astype(np.float64).mean(axis=1)
                normal_at = face_n * facing
            view = _viewer(p, at)
            shin_at = np.repeat(shin, 3) if settings.shading == "GOURAUD" else shin
            d, s = blinn_phong_terms(at, normal_at, view, scene.lights, shin_at, p.origin)
            if settings.shading == "GOURAUD":
                d = np.einsum("nj,njc->nc", w, d.reshape(-1, 3, 3))
                s = np.einsum("nj,njc->nc", w, s.reshape(-1, 3, 3))
            diffuse, specular = d, s
        color = ka * scene.ambient + emission + kd * diffuse + ks * specular
    row = scene.camera.view[2]
    depth = -(P @ row[:3] + row[3] + row[:3] @ p.origin)
    return np.clip(np.nan_to_num(color), 0, L.COLOR_MAX), n, uv, depth


def _viewer(p, at):
    cam = p.scene.camera
    if cam.orthographic:
        return np.broadcast_to(-cam.forward, at.shape)
    v = (cam.position - p.origin) - at
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def render_reference(scene: Scene, settings: RenderSettings) -> Frame:
    """The whole frame, with the reference per-pixel stage."""
    p = prepare(scene, settings)
    W, H = settings.width, settings.height
    offsets = sample_offsets(settings.samples).astype(np.int64)
    S = len(offsets)
    _, ids = rasterize(p.tris, W, H, offsets)

    # Group samples by (pixel, triangle); shade each group once, at the pixel
    # centre if it covers every sample, else at the centroid of its samples;
    # the pixel is the coverage-weighted mean.
    flat = ids.reshape(-1, S)
    pix, samp = np.nonzero(flat >= 0)
    tri = flat[pix, samp]
    color = np.zeros((H * W, 4))
    normal = np.zeros((H * W, 3))
    uvs = np.zeros((H * W, 2))
    depth = np.full(H * W, np.inf)
    if len(pix):
        key = pix.astype(np.int64) * (len(p.tris) + 1) + tri
        groups, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
        g_pix = groups // (len(p.tris) + 1)
        g_tri = (groups % (len(p.tris) + 1)).astype(np.int64)
        ox = np.bincount(inverse, offsets[samp, 0], minlength=len(groups))
        oy = np.bincount(inverse, offsets[samp, 1], minlength=len(groups))
        full = counts == S   # every sample: the pixel centre (the 16x centroid is off it)
        sx = (g_pix % W) + np.where(full, 0.5, ox / (counts * L.SUBPIXEL_ONE))
        sy = (g_pix // W) + np.where(full, 0.5, oy / (counts * L.SUBPIXEL_ONE))
        c, n, uv, d = shade_points(p, g_tri, sx, sy)
        opaque = np.array([not m.holdout for m in scene.materials], np.float64)
        weight = counts / S * opaque[p.corners.material[p.tris.orig[g_tri]]]
        for k in range(3):
            color[:, k] = np.bincount(g_pix, weight * c[:, k], minlength=H * W)
        color[:, 3] = np.bincount(g_pix, weight, minlength=H * W)
        # passes come from the triangle covering most samples (first on ties)
        first_sample = np.full(len(groups), S)
        np.minimum.at(first_sample, inverse, samp)
        order = np.lexsort((first_sample, -counts, g_pix))
        first = order[np.r_[True, g_pix[order][1:] != g_pix[order][:-1]]]
        normal[g_pix[first]] = n[first]
        uvs[g_pix[first]] = uv[first]
        depth[g_pix[first]] = d[first]
        # ... evaluated at the pixel centre where that triangle does not cover every sample: the
        # nearest triangle holding the centre, else the main one's point nearest it (kernels/resolve.c)
        partial = first[counts[first] != S]
        at = np.nonzero(np.isin(g_pix, g_pix[partial]))[0]
        if len(at):
            cx, cy = (g_pix[at] % W) + 0.5, (g_pix[at] // W) + 0.5
            _, n_c, uv_c, d_c = shade_points(p, g_tri[at], cx, cy)
            holds = _holds_point(p.tris, g_tri[at], cx, cy)
            is_main = np.isin(at, partial)
            # per pixel: holding triangles by depth, then the main one, each tie by first sample
            rank = np.where(holds, d_c, np.where(is_main, np.finfo(np.float64).max, np.inf))
            order = np.lexsort((first_sample[at], rank, g_pix[at]))
            pick = order[np.r_[True, g_pix[at][order][1:] != g_pix[at][order][:-1]]]
            normal[g_pix[at][pick]] = n_c[pick]
            uvs[g_pix[at][pick]] = uv_c[pick]
            depth[g_pix[at][pick]] = d_c[pick]
    covered = (flat >= 0).sum(axis=1)
    color += ((S - covered) / S)[:, None] * settings.background
    flip = lambda a, k: a.reshape(H, W, k)[::-1].astype(np.float32)  # noqa: E731
    passes = settings.passes
    return Frame(color=flip(color, 4),
                 depth=flip(depth, 1)[..., 0] if "depth" in passes else None,
                 normal=flip(normal, 3) if "normal" in passes else None,
                 uv=flip(uvs, 2) if "uv" in passes else None,
                 report=p.report)
