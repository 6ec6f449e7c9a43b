"""The kernels stay inside the buffers they are handed, and renderers that run at
once share nothing they can spoil for each other.

Each case runs in a child process with every kernel argument in guarded memory
(tests/guarded_kernels.py): a read or write past a buffer's end faults there on
every run, whatever the heap looks like, and the child's exit code says so. What
the guarded kernels render must equal, bit for bit, what the plain ones render."""
import os
import subprocess
import sys
import textwrap

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))

SCENES = textwrap.dedent("""
    import pickle
    import numpy as np
    import tessera
    from tessera.demo import demo_scene
    from tessera.shapes import uv_sphere

    def sphere_scene():
        pos, tris, _ = uv_sphere(40, 20)
        colors = np.broadcast_to(np.float32([0.9, 0.5, 0.2]), (len(tris), 3, 3))
        mesh = tessera.Mesh(pos, tris, name="sphere", colors=colors)
        camera = tessera.Camera(tessera.look_at((0, -4, 1), (0, 0, 0)), tessera.perspective(0.8, 4 / 3, 0.1, 100))
        return tessera.Scene([mesh], [tessera.Material("m", kd=(0.8, 0.3, 0.2), ks=(0.5,) * 3, shininess=30)],
                             [tessera.PointLight((2, -3, 3), 30.0), tessera.SunLight((0, 0.3, -1), 1.0)],
                             camera, ambient=(0.05,) * 3)

    # each scene pickled, so that every request can take a copy of its own (as each
    # 3D view's sync does)
    BLOBS = [pickle.dumps(demo_scene(96, 54)), pickle.dumps(sphere_scene())]
    def fresh(i):
        return pickle.loads(BLOBS[i])
""")

MATRIX = SCENES + textwrap.dedent("""
    import itertools, sys
    frames = []
    cases = itertools.product(range(len(BLOBS)), ("PHONG", "GOURAUD", "FLAT"), ("BLINN_PHONG", "UNLIT"),
                              (("NONE", 1), ("MSAA", 4)), ((), ("depth", "normal", "uv", "mesh_index", "coverage")))
    for scene, shading, lighting, (aa, samples), passes in cases:
        settings = tessera.RenderSettings(width=96, height=54, shading=shading, lighting=lighting, aa=aa,
                                          aa_samples=samples, passes=passes, background=(0.1, 0.1, 0.1, 1))
        frame = tessera.render(fresh(scene), settings)
        frames.append(np.concatenate([frame.color.ravel()] + [getattr(frame, p).ravel().astype(np.float64)
                                                            for p in passes]))
    np.save(sys.argv[1], np.concatenate(frames))
""")

INTERLEAVED = SCENES + textwrap.dedent("""
    import sys, threading
    settings = [tessera.RenderSettings(width=96, height=54, shading=s, background=(0.1, 0.1, 0.1, 1))
                for s in ("PHONG", "GOURAUD", "FLAT")]
    # what each (scene, settings) gives rendered alone: TAA of 2 sub-frames, as the
    # progressive renderer's final step is
    import dataclasses
    alone = {(m, s): tessera.render(fresh(m), dataclasses.replace(settings[s], aa="TAA", aa_samples=2)).color
             for m in range(len(BLOBS)) for s in range(len(settings))}
    renderers = [tessera.ProgressiveRenderer() for _ in range(3)]
    wrong, failed = [], []

    def drive(i):
        try:
            for k in range(6):
                m, s = (i + k) % len(BLOBS), (i + 2 * k) % len(settings)
                g = renderers[i].request(fresh(m), settings[s], samples=2, preview_divisor=2)
                frame = renderers[i].wait(g, timeout=300, final=True)
                if frame is None or frame.generation != g or not (frame.color == alone[m, s]).all():
                    wrong.append((i, k, m, s))
        except Exception as e:  # reported below: a thread's exception is not the process's exit code
            failed.append(repr(e))

    threads = [threading.Thread(target=drive, args=(i,)) for i in range(len(renderers))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for r in renderers:
        r.close()
    print("wrong", wrong, "failed", failed, "errors", [r.error() for r in renderers if r.error()])
    sys.exit(1 if wrong or failed else 0)
""")


def run_child(code, *args, guarded=True, timeout=600):
    prelude = (f"import sys; sys.path.insert(0, {HERE!r}); import guarded_kernels; guarded_kernels.install()\n"
               if guarded else "")
    return subprocess.run([sys.executable, "-X", "faulthandler", "-c", prelude + code, *map(str, args)],
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=timeout)


def test_a_guarded_copy_faults_one_byte_past_its_end():
    """The harness itself: reading past a guarded array's end kills the process."""
    code = textwrap.dedent("""
        import ctypes, numpy as np, guarded_kernels
        a = guarded_kernels.guarded_copy(np.arange(16, dtype=np.float32))
        assert a.tolist() == list(range(16))
        ctypes.c_float.from_address(a.ctypes.data + a.nbytes - 4).value     # the last element: fine
        print("inside", flush=True)
        ctypes.c_char.from_address(a.ctypes.data + a.nbytes + 64).value      # past the alignment slack
    """)
    done = run_child(code)
    assert "inside" in done.stdout
    assert done.returncode == -11, done.stdout[-2000:]


def test_every_shading_lighting_aa_and_pass_stays_inside_the_kernel_buffers(tmp_path):
    guarded = run_child(MATRIX, tmp_path / "guarded.npy")
    assert guarded.returncode == 0, f"exit {guarded.returncode}:\n{guarded.stdout[-3000:]}"
    plain = run_child(MATRIX, tmp_path / "plain.npy", guarded=False)
    assert plain.returncode == 0, plain.stdout[-3000:]
    import numpy as np   # noqa: PLC0415
    a, b = np.load(tmp_path / "guarded.npy"), np.load(tmp_path / "plain.npy")
    assert a.shape == b.shape and a.size > 0
    assert np.array_equal(a, b, equal_nan=False)


@pytest.mark.parametrize("guarded", [True, False], ids=["guarded", "plain"])
def test_renderers_each_with_its_own_scene_copies_interleaved_from_threads(guarded):
    """Three progressive renderers, as three 3D views in Rendered mode, each given a
    fresh copy of one of two scenes with each request, from three threads at once:
    none crashes and each final frame is the one its scene gives rendered alone."""
    done = run_child(INTERLEAVED, guarded=guarded)
    assert done.returncode == 0, f"exit {done.returncode}:\n{done.stdout[-3000:]}"
    assert "wrong [] failed []" in done.stdout
