"""Tessera against Mesa's llvmpipe (through moderngl) and against Blender's
Workbench, on the same work, in one run.

    .venv/bin/python bench/llvmpipe.py [--quick] [--out docs/perf] [--runs N] [--no-blender]

In one process, every scenario is rendered by Tessera's core
(``tessera.render``) and by llvmpipe (``moderngl.create_standalone_context(
backend='egl')``), from the same arrays: the same positions and triangles
(GL draws them indexed; Tessera gets the per-vertex normals and UVs as
per-corner arrays, so it averages nothing), the same camera (Tessera's
``Camera.projection @ Camera.view`` is the GL MVP: Tessera's clip space is
OpenGL's), resolution, MSAA count, background and Blinn-Phong formula

    L = k_a I_a + sum [ k_d (I/r^2) max(0, n.l) + k_s (I/r^2) max(0, n.h)^p ]

evaluated per pixel in GLSL with the interpolated, renormalized world-space
normal, v = normalize(eye - P), 1/r^2 clamped as Tessera does
(LIGHT_MIN_DISTANCE), two-sided lighting (gl_FrontFacing, Tessera's default
two_sided=True) and no culling, into an RGBA32F target (linear float: no
sRGB step on either side). MSAA on the GL side is a multisampled RGBA32F
renderbuffer resolved with ``ctx.copy_framebuffer`` into a single-sample one.

GL conventions matched to Tessera's:
- GL renders the image upside down (the MVP's y row negated, front faces
  clockwise, gl_FrontFacing read accordingly), so GL's bottom row is the
  image's top row and the read-back needs no flip. This also mirrors
  llvmpipe's 4x sample pattern, which uses the D3D/Vulkan (y down) positions
  in GL's y-up window space, into the same pattern Tessera uses (D3D/Vulkan
  standard positions in image space): without the flip, (b) agrees to
  57 dB instead of 69 dB.
- Textures: Tessera's own mip pyramid (``Texture.levels``, row 0 = v = 0,
  as in GL) is uploaded level by level into a GL_RGBA32F texture sampled
  with LINEAR_MIPMAP_LINEAR / LINEAR and REPEAT wrap.
- Both shade once per pixel and triangle: GL at the pixel centre (no sample
  shading), Tessera at the centroid of the triangle's samples (the pixel
  centre when it covers all of them).

Timing, median of the runs after one warm-up, Tessera and GL runs
interleaved so that both see the same machine load:
- Tessera: the whole ``tessera.render(scene, settings)`` call, from arrays
  already in memory (its transform, clipping and triangle setup included);
  the Scene is built once, outside the loop.
- llvmpipe: clear + draw (+ MSAA resolve) + ``ctx.finish()`` + the float32
  RGBA read-back (included; shown separately); the program, VAO, buffers,
  texture and framebuffers are created once, outside the loop.

PSNR is over the display-encoded image (sRGB, RGB, [0, 1], peak 1); 35 dB or
more means both did the same work.

Also: scaling in triangles (10k -> 4M at 1080p) and pixels (640x360 ->
3840x2160 at 1M triangles) with least-squares log-log exponents, Tessera with
1 thread against 2, Tessera's peak RSS in a child process at 3840x2160 with
4x MSAA, and ``bpy.ops.render.render()`` with TESSERA against
BLENDER_WORKBENCH on the same 1M-triangle sphere built in bpy (in this
process, after all GL work; ``--blender-subprocess`` runs it in a child).
``--out DIR`` writes DIR/results.md and DIR/scaling.png.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

import tessera  # noqa: E402
from tessera.shapes import checker, grid_plane, uv_sphere  # noqa: E402
from tessera.texture import linear_to_srgb  # noqa: E402

W1080 = (1920, 1080)
BACKGROUND = (0.05, 0.05, 0.08, 1.0)
AMBIENT = (0.05, 0.05, 0.05)
LIGHT = dict(position=(2.0, -3.0, 3.0), intensity=25.0)
SPHERE_MATERIAL = dict(kd=(0.8, 0.3, 0.2), ks=(0.5, 0.5, 0.5), shininess=60.0)
FOV_Y, NEAR, FAR = 0.8, 0.1, 100.0
SPHERE_EYE = (0.0, -3.2, 1.0)
PSNR_MIN = 35.0
# The targets
TARGET_RATIO = {"a": 0.5, "b": 0.3, "c4": 0.3}
TARGET_EXPONENT = 1.0
TARGET_THREAD_SPEEDUP = 1.8
TARGET_PEAK_BYTES = 2**30
TARGET_BPY_RATIO = 1 / 3
FLOOR_B_MS = (40.0, 55.0)
# Others' CPU (in cores) above which a measurement is flagged as taken on a busy machine
BUSY_CORES = 0.25

# ------------------------------------------------------------------ scenes


@dataclass
class GLMesh:
    """What GL draws: indexed vertices (positions, normals, optional UVs)."""
    positions: np.ndarray   # (V, 3) float32
    normals: np.ndarray     # (V, 3) float32
    indices: np.ndarray     # (T, 3) int32
    uvs: Optional[np.ndarray] = None  # (V, 2) float32


@dataclass
class Case:
    key: str
    label: str
    scene: tessera.Scene
    gl: GLMesh
    width: int
    height: int
    samples: int = 1
    threads: int = 0
    texture: Optional[tessera.Texture] = None

    @property
    def triangles(self) -> int:
        return len(self.gl.indices)

    def settings(self, threads: Optional[int] = None) -> tessera.RenderSettings:
        return tessera.RenderSettings(
            self.width, self.height, aa="MSAA" if self.samples > 1 else "NONE",
            aa_samples=self.samples if self.samples > 1 else 4,
            background=BACKGROUND, threads=self.threads if threads is None else threads)


_SPHERES: dict = {}


def sphere_arrays(rings: int):
    """uv_sphere(2 rings, rings): about 4 rings^2 triangles; unit normals per vertex."""
    if rings not in _SPHERES:
        p, t, _ = uv_sphere(2 * rings, rings)
        n = (p / np.linalg.norm(p, axis=1, keepdims=True)).astype(np.float32)
        _SPHERES[rings] = (p, t, n)
    return _SPHERES[rings]


def camera(eye, target, aspect, up=(0.0, 0.0, 1.0)) -> tessera.Camera:
    return tessera.Camera(tessera.look_at(eye, target, up), tessera.perspective(FOV_Y, aspect, NEAR, FAR))


def sphere_case(key, label, rings, size=W1080, samples=1, threads=0) -> Case:
    p, t, n = sphere_arrays(rings)
    W, H = size
    mesh = tessera.Mesh(p, t, name="sphere", normals=n[t])
    scene = tessera.Scene([mesh], [tessera.Material("sphere", **SPHERE_MATERIAL)],
                          [tessera.PointLight(**LIGHT)], camera(SPHERE_EYE, (0, 0, 0), W / H), ambient=AMBIENT)
    return Case(key, label, scene, GLMesh(p, n, t), W, H, samples, threads)


def fill_case(key, label, samples) -> Case:
    """A 71 x 71-quad plane (10,082 triangles) facing the camera and filling the whole 1080p view."""
    p, t, _ = grid_plane(3.6, 71)
    n = np.tile(np.float32([0, 0, 1]), (len(p), 1))
    W, H = W1080
    cam = camera((0.0, 0.0, 2.0), (0.0, 0.0, 0.0), W / H, up=(0.0, 1.0, 0.0))
    mat = tessera.Material("wall", kd=(0.6, 0.65, 0.7), ks=(0.4, 0.4, 0.4), shininess=40)
    scene = tessera.Scene([tessera.Mesh(p, t, name="wall", normals=n[t])], [mat],
                          [tessera.PointLight((0.4, 0.3, 1.2), 3.0)], cam, ambient=AMBIENT)
    return Case(key, label, scene, GLMesh(p, n, t), W, H, samples)


def textured_case(key, label) -> Case:
    """A checker floor (200 x 200 quads, 80k triangles, 1024^2 texture, 100 repeats) to the horizon."""
    size, repeat = 200.0, 100.0
    p, t, uv = grid_plane(size, 200, uv_repeat=repeat)
    uv_v = np.zeros((len(p), 2), np.float32)
    uv_v[t.ravel()] = uv.reshape(-1, 2)
    assert np.array_equal(uv_v[t], uv), "grid_plane's UVs are not per vertex"
    n = np.tile(np.float32([0, 0, 1]), (len(p), 1))
    tex = tessera.Texture.from_array(checker(1024, 16), colorspace="linear", name="checker")
    W, H = W1080
    cam = camera((0.0, -8.0, 1.5), (0.0, 0.0, 0.5), W / H)
    mat = tessera.Material("floor", kd=tex, ks=(0.2, 0.2, 0.2), shininess=30)
    scene = tessera.Scene([tessera.Mesh(p, t, name="floor", normals=n[t], uvs=uv)], [mat],
                          [tessera.PointLight((0.0, 0.0, 4.0), 40.0)], cam, ambient=(0.1, 0.1, 0.1))
    return Case(key, label, scene, GLMesh(p, n, t, uv_v), W, H, 1, texture=tex)


# ---------------------------------------------------------------- llvmpipe

_VS = """#version 330
uniform mat4 mvp;
in vec3 in_pos;
in vec3 in_normal;
#ifdef TEXTURED
in vec2 in_uv;
out vec2 v_uv;
#endif
out vec3 v_pos;
out vec3 v_normal;
void main() {
    v_pos = in_pos;
    v_normal = in_normal;
#ifdef TEXTURED
    v_uv = in_uv;
#endif
    gl_Position = mvp * vec4(in_pos, 1.0);
}
"""

_FS = """#version 330
uniform vec3 eye;
uniform vec3 light_pos;
uniform vec3 light_I;
uniform vec3 kd;
uniform vec3 ks;
uniform vec3 ambient;
uniform float shininess;
uniform float r2_min;
in vec3 v_pos;
in vec3 v_normal;
#ifdef TEXTURED
uniform sampler2D tex;
in vec2 v_uv;
#endif
out vec4 color;
void main() {
    vec3 n = normalize(v_normal);
    // Two-sided lighting: back faces light with the flipped normal. (The image
    // is drawn upside down, so front_face is 'cw': gl_FrontFacing means the
    // viewer's counter-clockwise front faces, as in Tessera.)
    if (!gl_FrontFacing) n = -n;
    vec3 kd_ = kd;
#ifdef TEXTURED
    kd_ *= texture(tex, v_uv).rgb;
#endif
    vec3 d = light_pos - v_pos;
    float r2 = dot(d, d);
    vec3 l = d * inversesqrt(r2);
    float scale = 1.0 / max(r2, r2_min);
    vec3 v = normalize(eye - v_pos);
    vec3 h = normalize(l + v);
    float ndl = max(dot(n, l), 0.0);
    float ndh = max(dot(n, h), 0.0);
    vec3 c = kd_ * ambient                      // k_a = k_d (Tessera's ka=None)
           + kd_ * light_I * (ndl * scale)
           + ks * light_I * (pow(ndh, shininess) * scale);
    color = vec4(c, 1.0);
}
"""


class GL:
    """One llvmpipe context for the whole run."""

    def __init__(self):
        import moderngl  # noqa: PLC0415 - only the parent process needs it
        self.mgl = moderngl
        self.ctx = moderngl.create_standalone_context(backend="egl")
        self.renderer = self.ctx.info["GL_RENDERER"]
        self.version = self.ctx.info["GL_VERSION"]
        self.moderngl_version = moderngl.__version__
        self.programs = {}
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.disable(moderngl.CULL_FACE)
        self.ctx.front_face = "cw"   # the image is drawn upside down: the viewer's CCW is GL's CW

    def program(self, textured: bool):
        if textured not in self.programs:
            head = "#version 330\n#define TEXTURED\n" if textured else "#version 330\n"
            self.programs[textured] = self.ctx.program(
                vertex_shader=_VS.replace("#version 330\n", head),
                fragment_shader=_FS.replace("#version 330\n", head))
        return self.programs[textured]

    def prepare(self, case: Case) -> "GLScene":
        return GLScene(self, case)


class GLScene:
    """VAO, buffers, texture and framebuffers of one case, created once."""

    def __init__(self, gl: GL, case: Case):
        self.gl, self.case = gl, case
        ctx, mgl = gl.ctx, gl.mgl
        scene = case.scene
        mesh = case.gl
        textured = mesh.uvs is not None
        prog = self.prog = gl.program(textured)
        cols = [mesh.positions, mesh.normals] + ([mesh.uvs] if textured else [])
        self.vbo = ctx.buffer(np.ascontiguousarray(np.concatenate(cols, axis=1), np.float32).tobytes())
        self.ibo = ctx.buffer(np.ascontiguousarray(mesh.indices, np.int32).tobytes())
        fmt, names = ("3f 3f 2f", ("in_pos", "in_normal", "in_uv")) if textured else ("3f 3f", ("in_pos", "in_normal"))
        self.vao = ctx.vertex_array(prog, [(self.vbo, fmt, *names)], index_buffer=self.ibo, index_element_size=4)
        cam = scene.camera
        flip_y = np.diag([1.0, -1.0, 1.0, 1.0])
        self.mvp = (flip_y @ cam.projection @ cam.view).T.astype(np.float32).tobytes()  # column-major
        light = scene.lights[0]
        mat = scene.materials[0]
        self.uniforms = dict(eye=tuple(cam.position), light_pos=tuple(light.position),
                             light_I=tuple(light.intensity * light.color), kd=tuple(mat.kd_value),
                             ks=tuple(mat.ks), ambient=tuple(scene.ambient), shininess=float(mat.shininess),
                             r2_min=float(np.float32(tessera.limits.LIGHT_MIN_DISTANCE)) ** 2)
        self.texture = None
        if textured:
            t = case.texture
            self.texture = ctx.texture((t.width, t.height), 4, t.levels[0].tobytes(), dtype="f4")
            self.texture.build_mipmaps()          # allocates every level; overwritten with Tessera's own
            for i, level in enumerate(t.levels):
                self.texture.write(np.ascontiguousarray(level).tobytes(), level=i)
            self.texture.filter = (mgl.LINEAR_MIPMAP_LINEAR, mgl.LINEAR)
            self.texture.repeat_x = self.texture.repeat_y = True
            self.texture.anisotropy = 1.0
        W, H, S = case.width, case.height, case.samples
        self.single = ctx.framebuffer(ctx.renderbuffer((W, H), 4, dtype="f4"),
                                      ctx.depth_renderbuffer((W, H)) if S == 1 else None)
        self.multi = (ctx.framebuffer(ctx.renderbuffer((W, H), 4, samples=S, dtype="f4"),
                                      ctx.depth_renderbuffer((W, H), samples=S)) if S > 1 else None)

    def render(self):
        """(image (H, W, 4) float32 top row first, total seconds, read-back seconds)."""
        gl = self.gl
        for name, value in self.uniforms.items():
            self.prog[name].value = value
        self.prog["mvp"].write(self.mvp)
        if self.texture is not None:
            self.texture.use(0)
            self.prog["tex"].value = 0
        target = self.multi or self.single
        start = time.perf_counter()
        target.use()
        target.clear(*BACKGROUND, depth=1.0)
        self.vao.render(gl.mgl.TRIANGLES)
        if self.multi is not None:
            gl.ctx.copy_framebuffer(self.single, self.multi)
        gl.ctx.finish()
        drawn = time.perf_counter()
        data = self.single.read(components=4, dtype="f4")
        end = time.perf_counter()
        image = np.frombuffer(data, np.float32).reshape(self.case.height, self.case.width, 4)
        return image, end - start, end - drawn

    def release(self):
        for obj in (self.vao, self.vbo, self.ibo, self.texture, self.single, self.multi):
            if obj is not None:
                obj.release()


# ------------------------------------------------------------------ measuring

STAGES = ("transform", "clip", "setup", "bin", "raster+shade")


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    """PSNR of the display-encoded (sRGB) RGB images, peak 1."""
    x = linear_to_srgb(a[..., :3])
    y = linear_to_srgb(b[..., :3])
    mse = float(np.mean((x - y) ** 2))
    return float("inf") if mse == 0 else 10 * np.log10(1.0 / mse)


def load() -> float:
    return os.getloadavg()[0]


_CLK_TCK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def cpu_snapshot():
    """(wall s, busy CPU s of the whole machine incl. steal, CPU s of this process and its children)."""
    with open("/proc/stat") as f:
        fields = [int(x) for x in f.readline().split()[1:]]
    idle = fields[3] + (fields[4] if len(fields) > 4 else 0)
    t = os.times()
    return (time.perf_counter(), (sum(fields[:8]) - idle) / _CLK_TCK,
            t.user + t.system + t.children_user + t.children_system)


def others_cores(before) -> float:
    """Cores' worth of CPU that others (not this benchmark) used since ``before``: the load it shared."""
    after = cpu_snapshot()
    wall = after[0] - before[0]
    return max(0.0, ((after[1] - before[1]) - (after[2] - before[2])) / wall) if wall > 0 else 0.0


@dataclass
class Result:
    case: Case
    tessera_ms: float
    gl_ms: Optional[float]
    gl_read_ms: Optional[float]
    psnr: Optional[float]
    stages_ms: dict
    other_ms: float
    runs: int
    load: tuple
    tessera_all: list = field(default_factory=list)
    gl_all: list = field(default_factory=list)
    others: float = 0.0

    @property
    def ratio(self):
        return self.tessera_ms / self.gl_ms if self.gl_ms else None


def measure(case: Case, gl: Optional[GL], runs: int, log=print) -> Result:
    """Warm up both, then `runs` interleaved runs of each; medians."""
    load_before = load()
    cpu_before = cpu_snapshot()
    settings = case.settings()
    gs = gl.prepare(case) if gl is not None else None
    frame = tessera.render(case.scene, settings)        # warm-up
    image = gs.render()[0].copy() if gs is not None else None
    t_times, g_times, g_reads, stage_runs, other = [], [], [], {s: [] for s in STAGES}, []
    ran = set()
    for _ in range(runs):
        start = time.perf_counter()
        frame = tessera.render(case.scene, settings)
        t_times.append(time.perf_counter() - start)
        for s in STAGES:
            stage_runs[s].append(frame.report.seconds(s))
            if frame.report.ran(s):
                ran.add(s)
        other.append(t_times[-1] - sum(stage_runs[s][-1] for s in STAGES))
        if gs is not None:
            image, total, read = gs.render()
            g_times.append(total)
            g_reads.append(read)
    quality = psnr(frame.color, image) if gs is not None else None
    if gs is not None:
        gs.release()
    med = lambda xs: statistics.median(xs) * 1e3  # noqa: E731
    r = Result(case, med(t_times), med(g_times) if g_times else None, med(g_reads) if g_reads else None,
               quality, {s: med(v) if s in ran else None for s, v in stage_runs.items()}, med(other), runs,
               (load_before, load()), [x * 1e3 for x in t_times], [x * 1e3 for x in g_times],
               others_cores(cpu_before))
    log(format_result(r))
    return r


def measure_threads(case: Case, runs: int, log=print) -> dict:
    """Tessera alone, threads=1 and threads=2 interleaved."""
    load_before = load()
    cpu_before = cpu_snapshot()
    s1, s2 = case.settings(threads=1), case.settings(threads=2)   # no warm-up: the process is warm
    t1, t2, r1, r2 = [], [], [], []
    for _ in range(runs):
        for s, times, raster in ((s1, t1, r1), (s2, t2, r2)):
            start = time.perf_counter()
            frame = tessera.render(case.scene, s)
            times.append(time.perf_counter() - start)
            raster.append(frame.report.seconds("raster+shade"))
    out = dict(label=case.label, one_ms=statistics.median(t1) * 1e3, two_ms=statistics.median(t2) * 1e3,
               raster_one_ms=statistics.median(r1) * 1e3, raster_two_ms=statistics.median(r2) * 1e3,
               load=(load_before, load()), runs=runs, others=others_cores(cpu_before))
    out["speedup"] = out["one_ms"] / out["two_ms"]
    out["raster_speedup"] = out["raster_one_ms"] / out["raster_two_ms"]
    log(f"  threads {case.label}: 1 thread {out['one_ms']:.0f} ms, 2 threads {out['two_ms']:.0f} ms, "
        f"speed-up {out['speedup']:.2f}x (raster+shade alone {out['raster_one_ms']:.0f} -> "
        f"{out['raster_two_ms']:.0f} ms, {out['raster_speedup']:.2f}x)  "
        f"target >= {TARGET_THREAD_SPEEDUP}x {pass_fail(out['speedup'] >= TARGET_THREAD_SPEEDUP)}  "
        f"[load {out['load'][0]:.2f}->{out['load'][1]:.2f}, others {out['others']:.2f} cores]")
    return out


def pass_fail(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def local_exponents(xs, ys) -> list:
    """Slopes between consecutive points on log-log."""
    lx, ly = np.log(np.asarray(xs, float)), np.log(np.asarray(ys, float))
    return [float(v) for v in np.diff(ly) / np.diff(lx)]


def fit_exponent(xs, ys) -> float:
    slope, _ = np.polyfit(np.log(np.asarray(xs, float)), np.log(np.asarray(ys, float)), 1)
    return float(slope)


HEADER = (f"{'scenario':<34} {'tris':>9} {'size':>9} {'AA':>3} {'Tessera':>9} {'llvmpipe':>9} {'(read)':>7} "
          f"{'ratio':>6} {'target':>13} {'PSNR':>6}  | {'transf':>6} {'clip':>6} {'setup':>6} {'bin':>6} "
          f"{'r+shade':>7} {'other':>6}  load (others)")


def _ms(v: Optional[float], width: int = 0) -> str:
    """A stage's median ms, or '-' for a stage that was left out (skipped) in every run."""
    return f"{'-':>{width}}" if v is None else f"{v:{width}.0f}"


def format_result(r: Result) -> str:
    c = r.case
    target = TARGET_RATIO.get(c.key)
    if r.ratio is None:
        tgt = ""
    elif target is None:
        tgt = "-"
    else:
        tgt = f"<={target} {pass_fail(r.ratio <= target)}"
    gl = f"{r.gl_ms:9.1f} {r.gl_read_ms:7.1f}" if r.gl_ms else f"{'-':>9} {'-':>7}"
    ratio = f"{r.ratio:6.3f}" if r.ratio else f"{'-':>6}"
    q = f"{r.psnr:6.1f}" if r.psnr is not None else f"{'-':>6}"
    if r.psnr is not None and r.psnr < PSNR_MIN:
        q += "!"
    st = " ".join(_ms(r.stages_ms[s], 7 if s == "raster+shade" else 6) for s in STAGES)
    return (f"{c.label:<34} {c.triangles:>9} {c.width:>4}x{c.height:<4} {c.samples:>3} {r.tessera_ms:9.1f} {gl} "
            f"{ratio} {tgt:>13} {q}  | {st} {r.other_ms:6.0f}  {r.load[0]:.2f}->{r.load[1]:.2f} ({r.others:.2f})")


# ------------------------------------------------------------------ memory (child process)

def _status_bytes(name: str) -> int:
    """A /proc/self/status field (VmRSS, VmHWM) in bytes: this process's own memory since its exec."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(name + ":"):
                return int(line.split()[1]) * 1024
    raise RuntimeError(f"/proc/self/status has no {name}")


def memory_child(npz: str) -> None:
    """Runs in a child: build the 1M sphere from saved arrays, render 3840x2160 MSAA 4, print peak RSS."""
    data = np.load(npz)
    p, t, n = data["p"], data["t"], data["n"]
    W, H = 3840, 2160
    mesh = tessera.Mesh(p, t, name="sphere", normals=n[t])
    scene = tessera.Scene([mesh], [tessera.Material("sphere", **SPHERE_MATERIAL)],
                          [tessera.PointLight(**LIGHT)], camera(SPHERE_EYE, (0, 0, 0), W / H), ambient=AMBIENT)
    settings = tessera.RenderSettings(W, H, aa="MSAA", aa_samples=4, background=BACKGROUND)
    del data, p, n
    before = _status_bytes("VmRSS")
    before_peak = _status_bytes("VmHWM")
    start = time.perf_counter()
    frame = tessera.render(scene, settings)
    seconds = time.perf_counter() - start
    peak = _status_bytes("VmHWM")
    # ru_maxrss is not used: Linux carries the forking parent's high-water mark
    # across exec into the child's ru_maxrss (here: the whole benchmark's RSS).
    print(json.dumps(dict(peak=peak, before=before, before_peak=before_peak, seconds=seconds, triangles=len(t),
                          estimate=tessera.estimate_memory(scene, settings),
                          covered=int(frame.report.counters.get("shades", 0)))))


def measure_memory(log=print) -> dict:
    p, t, n = sphere_arrays(500)
    with tempfile.TemporaryDirectory(prefix="tessera-bench-") as tmp:
        npz = os.path.join(tmp, "sphere.npz")
        np.savez(npz, p=p, t=t, n=n)
        out = subprocess.run([sys.executable, os.path.abspath(__file__), "--memory-child", npz],
                             capture_output=True, text=True, timeout=900)
    if out.returncode != 0:
        raise RuntimeError(f"memory child failed:\n{out.stdout}\n{out.stderr}")
    m = json.loads(out.stdout.strip().splitlines()[-1])
    log(f"  peak RSS, 3840x2160 MSAA 4, {m['triangles']} triangles: {m['peak'] / 2**20:.0f} MiB "
        f"(process before the render {m['before'] / 2**20:.0f} MiB; render {m['seconds']:.2f} s; "
        f"Tessera's own estimate {m['estimate'] / 2**20:.0f} MiB)  target <= 1 GiB "
        f"{pass_fail(m['peak'] <= TARGET_PEAK_BYTES)}")
    return m


# ------------------------------------------------------------------ Blender

def blender_child(npz: str, runs: int, warmup: bool) -> None:
    data = np.load(npz)
    res = blender_bench(data["p"], data["t"], runs, log=lambda s: print(s, file=sys.stderr), warmup=warmup)
    print(json.dumps(res))


def blender_bench(p: np.ndarray, t: np.ndarray, runs: int, log=print, warmup: bool = True) -> dict:
    """bpy.ops.render.render() with TESSERA and BLENDER_WORKBENCH on the 1M sphere, 1920x1080."""
    os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="tessera-bench-user-"))
    import bpy  # noqa: PLC0415
    from mathutils import Matrix  # noqa: PLC0415

    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    import tessera_addon as addon  # noqa: PLC0415 - the checkout's add-on (scripts/setup.sh installs it)
    if not hasattr(bpy.types.Scene, "tessera"):
        addon.register()
    scene = bpy.context.scene
    W, H = W1080
    start = time.perf_counter()
    me = bpy.data.meshes.new("sphere")
    me.vertices.add(len(p))
    me.vertices.foreach_set("co", p.astype(np.float32).ravel())
    me.loops.add(3 * len(t))
    me.loops.foreach_set("vertex_index", t.astype(np.int32).ravel())
    me.polygons.add(len(t))
    me.polygons.foreach_set("loop_start", np.arange(0, 3 * len(t), 3, dtype=np.int32))
    me.update()
    me.shade_smooth()
    obj = bpy.data.objects.new("sphere", me)
    scene.collection.objects.link(obj)
    mat = bpy.data.materials.new("sphere")
    if bpy.app.version < (5, 0, 0):
        mat.use_nodes = True
    bsdf = mat.node_tree.nodes.get("Principled BSDF")
    bsdf.inputs["Base Color"].default_value = (*SPHERE_MATERIAL["kd"], 1.0)
    mat.diffuse_color = (*SPHERE_MATERIAL["kd"], 1.0)
    me.materials.append(mat)
    light = bpy.data.objects.new("light", bpy.data.lights.new("light", "POINT"))
    light.data.energy = LIGHT["intensity"] * 4 * np.pi ** 2     # the exporter's I = P / (4 pi^2)
    light.location = LIGHT["position"]
    scene.collection.objects.link(light)
    cam_t = camera(SPHERE_EYE, (0, 0, 0), W / H)
    cam = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    cam.data.sensor_fit = "VERTICAL"
    cam.data.angle_y = FOV_Y
    cam.data.clip_start, cam.data.clip_end = NEAR, FAR
    cam.matrix_world = Matrix(np.linalg.inv(cam_t.view).tolist())
    scene.collection.objects.link(cam)
    scene.camera = cam
    world = bpy.data.worlds.new("world")
    world.color = AMBIENT
    if world.node_tree is not None and "Background" in world.node_tree.nodes:
        world.node_tree.nodes["Background"].inputs["Color"].default_value = (*AMBIENT, 1.0)
    scene.world = world
    scene.render.resolution_x, scene.render.resolution_y = W, H
    scene.render.resolution_percentage = 100
    scene.view_settings.view_transform = "Standard"
    built = time.perf_counter() - start
    log(f"  bpy scene: {len(me.polygons)} triangles built with foreach_set in {built:.2f} s "
        f"(Blender {bpy.app.version_string}); Workbench with its default shading (studio light)")

    def configure(engine, aa):
        scene.render.engine = engine
        if engine == "TESSERA":
            scene.tessera.aa = "NONE" if aa == 0 else "MSAA"
            if aa:
                scene.tessera.aa_samples = aa
        else:
            scene.display.render_aa = "OFF" if aa == 0 else str(aa)

    exports = []

    def render_once(engine, aa):
        configure(engine, aa)
        captured = io.StringIO()   # the engine prints its render report: keep the benchmark's output readable
        with contextlib.redirect_stdout(captured):
            start = time.perf_counter()
            bpy.ops.render.render()
            seconds = time.perf_counter() - start
        for line in captured.getvalue().splitlines():
            if line.startswith("Tessera: exported in "):
                exports.append(float(line.split()[3]))
        return seconds

    results = []
    for aa in (0, 8):
        load_before = load()
        cpu_before = cpu_snapshot()
        del exports[:]
        times = {"TESSERA": [], "BLENDER_WORKBENCH": []}
        first = {e: render_once(e, aa) for e in times} if warmup else None
        del exports[:]
        for _ in range(runs):
            for e in times:
                times[e].append(render_once(e, aa))
        row = dict(aa=aa, tessera_s=statistics.median(times["TESSERA"]),
                   workbench_s=statistics.median(times["BLENDER_WORKBENCH"]),
                   first_tessera_s=first and first["TESSERA"], first_workbench_s=first and first["BLENDER_WORKBENCH"],
                   runs=runs, load=(load_before, load()), export_ms=statistics.median(exports),
                   others=others_cores(cpu_before))
        row["ratio"] = row["tessera_s"] / row["workbench_s"]
        results.append(row)
        log(format_blender(row))
    import gpu  # noqa: PLC0415
    try:
        renderer = gpu.platform.renderer_get()
    except Exception:  # noqa: BLE001 - informational only
        renderer = "unknown"
    log(f"  Blender's GPU backend (Workbench): {renderer}")
    return dict(rows=results, blender=bpy.app.version_string, built_s=built, triangles=len(t), gpu=renderer)


def format_blender(row) -> str:
    t_aa = "Tessera NONE vs Workbench 'OFF'" if row["aa"] == 0 else "Tessera MSAA 8 vs Workbench '8'"
    return (f"  bpy.ops.render.render(), {t_aa}: Tessera {row['tessera_s']:.2f} s, Workbench "
            f"{row['workbench_s']:.2f} s, ratio {row['ratio']:.3f}  target <= 1/3 "
            f"{pass_fail(row['ratio'] <= TARGET_BPY_RATIO)}  (Tessera's scene export {row['export_ms']:.0f} ms; "
            + (f"first renders {row['first_tessera_s']:.2f} / {row['first_workbench_s']:.2f} s, not counted; "
               if row["first_tessera_s"] is not None else "no warm-up; ")
            + f"median of {row['runs']}; load {row['load'][0]:.2f}->{row['load'][1]:.2f}, others "
              f"{row['others']:.2f} cores)")


def measure_blender(runs: int, subprocess_mode: bool, warmup: bool = True, log=print) -> dict:
    p, t, _ = sphere_arrays(500)
    if not subprocess_mode:
        try:
            res = blender_bench(p, t, runs, log, warmup)
            res["where"] = "in the benchmark's process"
            return res
        except Exception as e:  # noqa: BLE001 - fall back to a child process
            log(f"  bpy in this process failed ({type(e).__name__}: {e}); retrying in a child process")
    with tempfile.TemporaryDirectory(prefix="tessera-bench-") as tmp:
        npz = os.path.join(tmp, "sphere.npz")
        np.savez(npz, p=p, t=t)
        out = subprocess.run([sys.executable, os.path.abspath(__file__), "--blender-child", npz,
                              "--runs", str(runs)] + ([] if warmup else ["--quick"]),
                             capture_output=True, text=True, timeout=1800)
    if out.returncode != 0:
        raise RuntimeError(f"Blender child failed:\n{out.stdout}\n{out.stderr}")
    res = json.loads(out.stdout.strip().splitlines()[-1])
    for line in out.stderr.splitlines():
        if line.startswith("  "):
            log(line)
    res["where"] = "in a child process"
    return res


# ------------------------------------------------------------------ output

def machine_info() -> dict:
    cpu = platform.processor()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
            f.seek(0)
            avx2 = "avx2" in f.read()
    except OSError:
        avx2 = None
    so = tessera._kernels.__file__
    try:
        head = subprocess.run(["git", "-C", REPO, "log", "-1", "--format=%h %cd", "--date=format:%Y-%m-%d %H:%M"],
                              capture_output=True, text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", REPO, "status", "--porcelain", "--", "core"],
                               capture_output=True, text=True, timeout=10).stdout.strip()
        head = f"{head}{', core/ modified' if dirty else ''}"
    except (OSError, subprocess.SubprocessError):
        head = "unknown"
    build = f"kernels built {time.strftime('%Y-%m-%d %H:%M', time.localtime(os.path.getmtime(so)))}, repo at {head}"
    return dict(cpu=cpu, cores=os.cpu_count(), avx2=avx2, python=platform.python_version(),
                numpy=np.__version__, tessera=tessera.__version__, build=build)


def write_outputs(out_dir, info, results, tri_series, px_series, exps, threads, memory, blender, checks,
                  floor, elapsed, quick):
    os.makedirs(out_dir, exist_ok=True)
    md = []
    md.append("# Tessera against llvmpipe and Workbench\n")
    md.append(f"Generated by `.venv/bin/python bench/llvmpipe.py{' --quick' if quick else ''} --out {out_dir}` "
              f"on {time.strftime('%Y-%m-%d %H:%M')}, in {elapsed:.0f} s. "
              f"{info['cpu']}, {info['cores']} cores (AVX2: {info['avx2']}), shared with other work: "
              f"load average {info['load_start'][0]:.2f} / {info['load_start'][1]:.2f} / "
              f"{info['load_start'][2]:.2f} at the start, {info['load_end'][0]:.2f} / {info['load_end'][1]:.2f} / "
              f"{info['load_end'][2]:.2f} at the end. GL: {info['gl_renderer']}, {info['gl_version']}, "
              f"moderngl {info['moderngl']}. Tessera {info['tessera']} ({info['build']}), Python {info['python']}, "
              f"NumPy {info['numpy']}.\n")
    md.append(f"Medians of {results[0].runs} runs after a warm-up, Tessera and llvmpipe interleaved. Tessera: "
              "the whole `tessera.render` call from arrays in memory. llvmpipe: clear, draw, MSAA resolve, "
              "`ctx.finish()` and the float32 read-back (shown apart); buffers created once. PSNR of the "
              "sRGB-encoded images (>= 35 dB: the same work). Stage times are Tessera's `frame.report` "
              "(medians); '-' is a stage the report lists as skipped; *other* is the rest of the call (texture packing, materials and lights, two-sided facing, "
              "frame buffers). *load* is the 1-minute load average before and after the scenario (it counts this "
              "benchmark's own threads: about 2 while it renders); *others* is the CPU, in cores, that other "
              "processes took meanwhile (/proc/stat less this process's own CPU time).\n")
    md.append("| scenario | triangles | size | MSAA | Tessera ms | llvmpipe ms (read-back) | Tessera/llvmpipe | "
              "target | PSNR dB | transform | clip | setup | bin | raster+shade | other | load (others) |")
    md.append("| --- | ---: | --- | ---: | ---: | ---: | ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |")
    for r in results:
        c = r.case
        target = TARGET_RATIO.get(c.key)
        tgt = f"<= {target}: {pass_fail(r.ratio <= target)}" if target is not None else "-"
        st = " | ".join(_ms(r.stages_ms[s]) for s in STAGES)
        md.append(f"| {c.label} | {c.triangles:,} | {c.width}x{c.height} | {c.samples if c.samples > 1 else '-'} | "
                  f"{r.tessera_ms:.1f} | {r.gl_ms:.1f} ({r.gl_read_ms:.1f}) | {r.ratio:.3f} | {tgt} | "
                  f"{r.psnr:.1f} | {st} | {r.other_ms:.0f} | {r.load[0]:.2f}->{r.load[1]:.2f} ({r.others:.2f}) |")
    md.append("")
    md.append("## Scaling\n")
    md.append("![Time against triangles and pixels, log-log](scaling.png)\n")
    md.append("| series | point | Tessera ms | llvmpipe ms | ratio |")
    md.append("| --- | --- | ---: | ---: | ---: |")
    for name, series in (("triangles, 1920x1080", tri_series), ("pixels, 1M triangles", px_series)):
        for r in series:
            point = f"{r.case.triangles:,} triangles" if series is tri_series else f"{r.case.width}x{r.case.height}"
            md.append(f"| {name} | {point} | {r.tessera_ms:.1f} | {r.gl_ms:.1f} | {r.ratio:.3f} |")
    md.append("")
    md.append("Least-squares exponents of time against size on log-log (target <= 1.0 for Tessera):\n")
    md.append("| against | Tessera | llvmpipe |")
    md.append("| --- | ---: | ---: |")
    md.append(f"| triangles | {exps['tri_tessera']:.2f} | {exps['tri_gl']:.2f} |")
    md.append(f"| pixels | {exps['px_tessera']:.2f} | {exps['px_gl']:.2f} |")
    md.append("")
    for name in ("triangles", "pixels"):
        md.append(f"Slopes between neighbouring points, against {name}: Tessera "
                  + ", ".join(f"{v:.2f}" for v in exps[f"local_{name}_Tessera"]) + "; llvmpipe "
                  + ", ".join(f"{v:.2f}" for v in exps[f"local_{name}_llvmpipe"]) + ".\n")
    md.append("## Threads, memory, Blender\n")
    for th in threads:
        md.append(f"- Tessera threads=1 against threads=2, {th['label']}: {th['one_ms']:.0f} ms -> {th['two_ms']:.0f} ms, "
                  f"**{th['speedup']:.2f}x** (raster+shade alone {th['raster_speedup']:.2f}x); target >= 1.8x.")
    if memory:
        md.append(f"- Peak RSS of a child process rendering 3840x2160 with 4x MSAA, 1M triangles: "
                  f"**{memory['peak'] / 2**20:.0f} MiB** (the process held {memory['before'] / 2**20:.0f} MiB "
                  f"before the render); target <= 1 GiB.")
    if blender:
        for row in blender["rows"]:
            t_aa = "Tessera NONE vs Workbench 'OFF'" if row["aa"] == 0 else "Tessera MSAA 8 vs Workbench '8'"
            md.append(f"- `bpy.ops.render.render()` on the 1M-triangle sphere at 1920x1080 (Blender "
                      f"{blender['blender']}, {blender['where']}), {t_aa}: Tessera {row['tessera_s']:.2f} s, "
                      f"Workbench {row['workbench_s']:.2f} s, ratio **{row['ratio']:.3f}**; target <= 1/3 "
                      f"(median of {row['runs']}; Tessera's scene export {row['export_ms']:.0f} ms of it; "
                      f"Workbench on {blender['gpu']}).")
    md.append("")
    if info.get("busy_note"):
        md.append(f"**Note:** {info['busy_note']}\n")
    md.append("## Targets\n")
    for name, ok, detail in checks:
        md.append(f"- {pass_fail(ok)}: {name} ({detail})")
    md.append(f"\nThe rough floor for (b), {FLOOR_B_MS[0]:.0f}-{FLOOR_B_MS[1]:.0f} ms (1M triangle setups, "
              f"8.3M samples, one shade per pixel): floor/Tessera = {floor[0]:.3f}-{floor[1]:.3f}.\n")
    with open(os.path.join(out_dir, "results.md"), "w") as f:
        f.write("\n".join(md))
    plot(os.path.join(out_dir, "scaling.png"), tri_series, px_series, exps)


def _short(n: int) -> str:
    return f"{n / 1e6:.0f}M" if n >= 950_000 else f"{n / 1e3:.0f}k"


def plot(path, tri_series, px_series, exps):
    import matplotlib  # noqa: PLC0415
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415
    import matplotlib.ticker  # noqa: PLC0415,F401
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, series, xlab, key, title in (
            (axes[0], tri_series, "triangles", "tri", "1920x1080, no AA"),
            (axes[1], px_series, "pixels", "px", "1M triangles, no AA")):
        xs = [r.case.triangles if key == "tri" else r.case.width * r.case.height for r in series]
        ax.loglog(xs, [r.tessera_ms for r in series], "o-", label=f"Tessera (exponent {exps[key + '_tessera']:.2f})")
        ax.loglog(xs, [r.gl_ms for r in series], "s--", label=f"llvmpipe (exponent {exps[key + '_gl']:.2f})")
        names = [_short(r.case.triangles) if key == "tri" else f"{r.case.width}x{r.case.height}" for r in series]
        ax.xaxis.set_major_locator(matplotlib.ticker.FixedLocator(xs))
        ax.xaxis.set_major_formatter(matplotlib.ticker.FixedFormatter(names))
        ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
        ax.yaxis.set_major_locator(matplotlib.ticker.LogLocator(subs=(1.0, 2.0, 5.0)))
        ax.yaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:g}"))
        ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        if key == "px":
            plt.setp(ax.get_xticklabels(), rotation=20)
        ax.set_xlabel(xlab)
        ax.set_ylabel("time (ms, median)")
        ax.set_title(f"time against {xlab} ({title})")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ------------------------------------------------------------------ main

def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="fewer sizes and runs: a check in under 2 minutes")
    parser.add_argument("--out", help="write OUT/results.md and OUT/scaling.png")
    parser.add_argument("--runs", type=int, help="timed runs per measurement (default 5, --quick 3)")
    parser.add_argument("--no-blender", action="store_true", help="leave out the bpy.ops.render.render() part")
    parser.add_argument("--blender-subprocess", action="store_true", help="run the bpy part in a child process")
    parser.add_argument("--memory-child", metavar="NPZ", help=argparse.SUPPRESS)
    parser.add_argument("--blender-child", metavar="NPZ", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.memory_child:
        return memory_child(args.memory_child)
    if args.blender_child:
        return blender_child(args.blender_child, args.runs or 3, warmup=not args.quick)

    t_start = time.perf_counter()
    quick = args.quick
    runs = args.runs or (3 if quick else 5)
    bpy_runs = 1 if quick else max(3, runs)
    info = machine_info()
    info["load_start"] = os.getloadavg()
    gl = GL()
    info.update(gl_renderer=gl.renderer, gl_version=gl.version, moderngl=gl.moderngl_version)
    print(f"Tessera {tessera.__version__} ({info['build']}) against {gl.renderer} ({gl.version}), moderngl {gl.moderngl_version}")
    print(f"{info['cpu']}, {info['cores']} cores, AVX2 {info['avx2']}; load average "
          + " ".join(f"{x:.2f}" for x in info["load_start"]) + f"; LP_NUM_THREADS={os.environ.get('LP_NUM_THREADS', 'unset (all cores)')}")
    print(f"medians of {runs} runs after a warm-up, Tessera and llvmpipe interleaved; times in ms; "
          "llvmpipe includes the read-back (shown apart); PSNR in dB on sRGB")
    print()
    print(HEADER)

    # Process warm-up: a throw-away 1M-triangle case, rendered twice by each and freed, so that (a), the
    # first case measured, does not run on a heap and page cache no render has touched yet (each case
    # also has its own warm-up render in measure()).
    warm = sphere_case("warm-up", "warm-up", 500)
    gs = gl.prepare(warm)
    for _ in range(2):
        tessera.render(warm.scene, warm.settings())
        gs.render()
    gs.release()
    del warm, gs

    # (a)-(e)
    results = []
    results.append(measure(sphere_case("a", "(a) sphere 1M, no AA", 500), gl, runs))
    results.append(measure(sphere_case("b", "(b) sphere 1M, MSAA 4", 500, samples=4), gl, runs))
    results.append(measure(fill_case("c1", "(c) fill 10k, no AA", 1), gl, runs))
    results.append(measure(fill_case("c4", "(c) fill 10k, MSAA 4", 4), gl, runs))
    d_rings = 707 if quick else 1000
    results.append(measure(sphere_case("d", f"(d) sphere {'2M' if quick else '4M'}, no AA", d_rings), gl, runs))
    results.append(measure(textured_case("e", "(e) trilinear checker floor, no AA"), gl, runs))
    by_key = {r.case.key: r for r in results}

    # (f) scaling
    print()
    print("(f) scaling")
    scale_runs = runs
    tri_rings = (50, 250, 500, 707) if quick else (50, 100, 250, 500, 707, 1000)
    tri_series = []
    for rings in tri_rings:
        if rings == 500:
            tri_series.append(by_key["a"])
        elif rings == d_rings:
            tri_series.append(by_key["d"])
        else:
            tri_series.append(measure(sphere_case("f", f"(f) sphere {4 * rings * (rings - 1):,}", rings), gl, scale_runs))
    sizes = ((640, 360), (1920, 1080), (3840, 2160)) if quick else \
        ((640, 360), (1280, 720), (1920, 1080), (2560, 1440), (3840, 2160))
    px_series = []
    for size in sizes:
        if size == W1080:
            px_series.append(by_key["a"])
        else:
            px_series.append(measure(sphere_case("f", f"(f) sphere 1M at {size[0]}x{size[1]}", 500, size=size),
                                     gl, scale_runs))
    exps = dict(tri_tessera=fit_exponent([r.case.triangles for r in tri_series], [r.tessera_ms for r in tri_series]),
                tri_gl=fit_exponent([r.case.triangles for r in tri_series], [r.gl_ms for r in tri_series]),
                px_tessera=fit_exponent([r.case.width * r.case.height for r in px_series],
                                        [r.tessera_ms for r in px_series]),
                px_gl=fit_exponent([r.case.width * r.case.height for r in px_series], [r.gl_ms for r in px_series]))
    print(f"  exponent of time against triangles ({tri_series[0].case.triangles:,} -> {tri_series[-1].case.triangles:,}, "
          f"1080p): Tessera {exps['tri_tessera']:.2f}  target <= {TARGET_EXPONENT} "
          f"{pass_fail(exps['tri_tessera'] <= TARGET_EXPONENT)}; llvmpipe {exps['tri_gl']:.2f}")
    print(f"  exponent of time against pixels ({sizes[0][0]}x{sizes[0][1]} -> {sizes[-1][0]}x{sizes[-1][1]}, 1M "
          f"triangles): Tessera {exps['px_tessera']:.2f}  target <= {TARGET_EXPONENT} "
          f"{pass_fail(exps['px_tessera'] <= TARGET_EXPONENT)}; llvmpipe {exps['px_gl']:.2f}")
    for name, series, size_of in (("triangles", tri_series, lambda c: c.triangles),
                                  ("pixels", px_series, lambda c: c.width * c.height)):
        xs = [size_of(r.case) for r in series]
        for who, attr in (("Tessera", "tessera_ms"), ("llvmpipe", "gl_ms")):
            slopes = local_exponents(xs, [getattr(r, attr) for r in series])
            exps[f"local_{name}_{who}"] = slopes
            print(f"  local exponents against {name}, {who}: " + ", ".join(f"{v:.2f}" for v in slopes))
    threads = [measure_threads(sphere_case("a", "(a) sphere 1M, no AA", 500), runs)]
    if not quick:
        threads.append(measure_threads(sphere_case("b", "(b) sphere 1M, MSAA 4", 500, samples=4), runs))
    threads.append(measure_threads(fill_case("c4", "(c) fill 10k, MSAA 4", 4), runs))

    # all GL work is done: the context goes before bpy brings its own
    for prog in gl.programs.values():
        prog.release()
    gl.ctx.release()

    print()
    print("memory")
    memory = measure_memory()

    blender = None
    if not args.no_blender:
        print()
        print("Blender")
        blender = measure_blender(bpy_runs, args.blender_subprocess, warmup=not quick)

    # targets
    b = by_key["b"]
    floor_lo, floor_hi = FLOOR_B_MS[0] / b.tessera_ms, FLOOR_B_MS[1] / b.tessera_ms
    checks = []
    for key in ("a", "b", "c4"):
        r = by_key[key]
        checks.append((f"Tessera/llvmpipe <= {TARGET_RATIO[key]} in {r.case.label}", r.ratio <= TARGET_RATIO[key],
                       f"{r.ratio:.3f}: {r.tessera_ms:.0f} / {r.gl_ms:.0f} ms"))
    for r in results + [x for x in tri_series + px_series if x not in results]:
        if r.psnr < PSNR_MIN:
            checks.append((f"PSNR >= {PSNR_MIN} dB in {r.case.label}", False, f"{r.psnr:.1f} dB"))
    checks.append((f"PSNR >= {PSNR_MIN} dB in every scenario",
                   all(r.psnr >= PSNR_MIN for r in results + tri_series + px_series),
                   f"lowest {min(r.psnr for r in results + tri_series + px_series):.1f} dB"))
    checks.append(("exponent of time against triangles <= 1.0", exps["tri_tessera"] <= TARGET_EXPONENT,
                   f"{exps['tri_tessera']:.2f}"))
    checks.append(("exponent of time against pixels <= 1.0", exps["px_tessera"] <= TARGET_EXPONENT,
                   f"{exps['px_tessera']:.2f}"))
    for th in threads:
        checks.append((f">= 1.8x from the second thread, {th['label']}", th["speedup"] >= TARGET_THREAD_SPEEDUP,
                       f"{th['speedup']:.2f}x"))
    checks.append(("peak memory <= 1 GiB at 3840x2160, 4x MSAA, 1M triangles", memory["peak"] <= TARGET_PEAK_BYTES,
                   f"{memory['peak'] / 2**20:.0f} MiB"))
    if blender:
        for row in blender["rows"]:
            checks.append((f"bpy render Tessera/Workbench <= 1/3, AA {'off' if row['aa'] == 0 else '8'}",
                           row["ratio"] <= TARGET_BPY_RATIO, f"{row['ratio']:.3f}"))
    print()
    print(f"(b) against the rough floor of {FLOOR_B_MS[0]:.0f}-{FLOOR_B_MS[1]:.0f} ms: floor/Tessera = "
          f"{floor_lo:.3f}-{floor_hi:.3f} ({100 * floor_lo:.1f}-{100 * floor_hi:.1f} % of the floor reached)")
    print()
    print("targets")
    for name, ok, detail in checks:
        print(f"  {pass_fail(ok)}  {name}: {detail}")
    busy = [r for r in results + tri_series + px_series if r.others > BUSY_CORES]
    busy_threads = [th for th in threads if th["others"] > BUSY_CORES]
    info["busy_note"] = ""
    if busy or busy_threads:
        worst = max([r.others for r in busy] + [th["others"] for th in busy_threads])
        info["busy_note"] = (f"Other processes took more than {BUSY_CORES} cores during "
                             f"{len(busy)} of {len(set(map(id, results + tri_series + px_series)))} measurements"
                             f"{' and the thread comparison' if busy_threads else ''} (up to {worst:.2f} cores): "
                             "those times are pessimistic, and a 2-thread speed-up cannot show while "
                             "another process holds a core.")
        print()
        print("note: " + info["busy_note"])
    info["load_end"] = os.getloadavg()
    elapsed = time.perf_counter() - t_start
    print()
    print(f"load average at the end " + " ".join(f"{x:.2f}" for x in info["load_end"]) +
          f"; whole run {elapsed:.0f} s")
    if args.out:
        write_outputs(args.out, info, results, tri_series, px_series, exps, threads, memory, blender, checks,
                      (floor_lo, floor_hi), elapsed, quick)
        print(f"wrote {os.path.join(args.out, 'results.md')} and {os.path.join(args.out, 'scaling.png')}")


if __name__ == "__main__":
    main()
