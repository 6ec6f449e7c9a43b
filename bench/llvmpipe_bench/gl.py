"""llvmpipe's side: the same scene drawn through moderngl, with Tessera's formula in GLSL.

One GLSL program per (textured, number of lights); one draw per mesh with its
material's uniforms and texture; point lights as uniform arrays. See the
package's docstring (bench/llvmpipe.py) for the conventions matched.
"""
from __future__ import annotations

import os
import time

import numpy as np

import tessera

from .scenes import BACKGROUND, Case

_VS = """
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

_FS = """
uniform vec3 eye;
uniform vec3 light_pos[NUM_LIGHTS];
uniform vec3 light_I[NUM_LIGHTS];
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
    vec3 v = normalize(eye - v_pos);
    vec3 c = kd_ * ambient;                     // k_a = k_d (Tessera's ka=None)
    for (int i = 0; i < NUM_LIGHTS; ++i) {
        vec3 d = light_pos[i] - v_pos;
        float r2 = dot(d, d);
        vec3 l = d * inversesqrt(r2);
        float scale = 1.0 / max(r2, r2_min);
        vec3 h = normalize(l + v);
        float ndl = max(dot(n, l), 0.0);
        float ndh = max(dot(n, h), 0.0);
        c += kd_ * light_I[i] * (ndl * scale) + ks * light_I[i] * (pow(ndh, shininess) * scale);
    }
    color = vec4(c, 1.0);
}
"""


def llvmpipe_threads() -> int:
    """How many of this process's threads are llvmpipe's rasterizer threads (named llvmpipe-N)."""
    count = 0
    for task in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{task}/comm") as f:
                count += f.read().startswith("llvmpipe-")
        except OSError:      # the thread ended meanwhile
            pass
    return count


class GL:
    """One llvmpipe context (LP_NUM_THREADS is read when the process's first one is created)."""

    def __init__(self):
        import moderngl  # noqa: PLC0415 - only the processes that draw need it
        self.mgl = moderngl
        self.ctx = moderngl.create_standalone_context(backend="egl")
        self.renderer = self.ctx.info["GL_RENDERER"]
        self.version = self.ctx.info["GL_VERSION"]
        self.moderngl_version = moderngl.__version__
        # GL_MAX_TEXTURE_MAX_ANISOTROPY; 1.0 (or less) means no anisotropic filtering
        self.max_anisotropy = float(self.ctx.max_anisotropy)
        self.programs = {}
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.disable(moderngl.CULL_FACE)
        self.ctx.front_face = "cw"   # the image is drawn upside down: the viewer's CCW is GL's CW
        self.ctx.finish()
        self.threads = llvmpipe_threads()

    @property
    def anisotropy(self) -> float:
        """The ratio GL's anisotropic filter is given: Tessera's MAX_ANISOTROPY, or less if GL offers less."""
        return min(float(tessera.limits.MAX_ANISOTROPY), self.max_anisotropy)

    def program(self, textured: bool, lights: int):
        key = (textured, lights)
        if key not in self.programs:
            head = f"#version 330\n#define NUM_LIGHTS {lights}\n" + ("#define TEXTURED\n" if textured else "")
            self.programs[key] = self.ctx.program(vertex_shader=head + _VS, fragment_shader=head + _FS)
        return self.programs[key]

    def prepare(self, case: Case) -> "GLScene":
        return GLScene(self, case)

    def release(self):
        for prog in self.programs.values():
            prog.release()
        self.programs.clear()
        self.ctx.release()


class _GLDraw:
    """One mesh's program, buffers, VAO, uniforms and texture."""

    def __init__(self, gl: GL, case: Case, draw, lights: int):
        ctx, mgl = gl.ctx, gl.mgl
        mesh, mat = draw.mesh, case.scene.materials[draw.material]
        textured = mesh.uvs is not None
        if textured != (mat.texture is not None):
            raise ValueError(f"{case.label}: material '{mat.name}' and its mesh disagree on being textured")
        self.prog = gl.program(textured, lights)
        cols = [mesh.positions, mesh.normals] + ([mesh.uvs] if textured else [])
        self.vbo = ctx.buffer(np.ascontiguousarray(np.concatenate(cols, axis=1), np.float32).tobytes())
        self.ibo = ctx.buffer(np.ascontiguousarray(mesh.indices, np.int32).tobytes())
        fmt, names = ("3f 3f 2f", ("in_pos", "in_normal", "in_uv")) if textured else ("3f 3f", ("in_pos", "in_normal"))
        self.vao = ctx.vertex_array(self.prog, [(self.vbo, fmt, *names)], index_buffer=self.ibo,
                                    index_element_size=4)
        self.uniforms = dict(kd=tuple(mat.kd_value), ks=tuple(mat.ks), shininess=float(mat.shininess))
        self.texture = None
        if textured:
            t = mat.texture
            self.texture = ctx.texture((t.width, t.height), 4, t.levels[0].tobytes(), dtype="f4")
            self.texture.build_mipmaps()          # allocates every level; overwritten with Tessera's own
            for i, level in enumerate(t.levels):
                self.texture.write(np.ascontiguousarray(level).tobytes(), level=i)
            self.texture.filter = (mgl.LINEAR_MIPMAP_LINEAR, mgl.LINEAR)
            self.texture.repeat_x = self.texture.repeat_y = True
            self.texture.anisotropy = gl.anisotropy if case.texture_filter == "ANISOTROPIC" else 1.0

    def release(self):
        for obj in (self.vao, self.vbo, self.ibo, self.texture):
            if obj is not None:
                obj.release()


class GLScene:
    """A case's draws and framebuffers, created once; render() is what is timed."""

    def __init__(self, gl: GL, case: Case):
        if case.texture_filter not in ("TRILINEAR", "ANISOTROPIC"):
            raise ValueError(f"{case.label}: GL matches only Tessera's TRILINEAR and ANISOTROPIC filters")
        if case.texture_filter == "ANISOTROPIC" and gl.max_anisotropy <= 1.0:
            raise ValueError(f"{case.label}: {gl.renderer} offers no anisotropic filtering")
        self.gl, self.case = gl, case
        ctx = gl.ctx
        scene = case.scene
        if not all(isinstance(light, tessera.PointLight) for light in scene.lights) or not scene.lights:
            raise ValueError(f"{case.label}: the GL side draws point lights only (at least one)")
        self.draws = [_GLDraw(gl, case, d, len(scene.lights)) for d in case.draws]
        cam = scene.camera
        flip_y = np.diag([1.0, -1.0, 1.0, 1.0])
        self.mvp = (flip_y @ cam.projection @ cam.view).T.astype(np.float32).tobytes()  # column-major
        self.light_pos = np.float32([light.position for light in scene.lights]).tobytes()
        self.light_I = np.float32([light.intensity * light.color for light in scene.lights]).tobytes()
        self.shared = dict(eye=tuple(cam.position), ambient=tuple(scene.ambient),
                           r2_min=float(np.float32(tessera.limits.LIGHT_MIN_DISTANCE)) ** 2)
        W, H, S = case.width, case.height, case.samples
        self.single = ctx.framebuffer(ctx.renderbuffer((W, H), 4, dtype="f4"),
                                      ctx.depth_renderbuffer((W, H)) if S == 1 else None)
        self.multi = (ctx.framebuffer(ctx.renderbuffer((W, H), 4, samples=S, dtype="f4"),
                                      ctx.depth_renderbuffer((W, H), samples=S)) if S > 1 else None)

    def render(self):
        """(image (H, W, 4) float32 top row first, total seconds, read-back seconds)."""
        gl = self.gl
        target = self.multi or self.single
        start = time.perf_counter()
        target.use()
        target.clear(*BACKGROUND, depth=1.0)
        for d in self.draws:
            prog = d.prog
            for name, value in self.shared.items():
                prog[name].value = value
            for name, value in d.uniforms.items():
                prog[name].value = value
            prog["mvp"].write(self.mvp)
            prog["light_pos"].write(self.light_pos)
            prog["light_I"].write(self.light_I)
            if d.texture is not None:
                d.texture.use(0)
                prog["tex"].value = 0
            d.vao.render(gl.mgl.TRIANGLES)
        if self.multi is not None:
            gl.ctx.copy_framebuffer(self.single, self.multi)
        gl.ctx.finish()
        drawn = time.perf_counter()
        data = self.single.read(components=4, dtype="f4")
        end = time.perf_counter()
        image = np.frombuffer(data, np.float32).reshape(self.case.height, self.case.width, 4)
        return image, end - start, end - drawn

    def release(self):
        for d in self.draws:
            d.release()
        for obj in (self.single, self.multi):
            if obj is not None:
                obj.release()
