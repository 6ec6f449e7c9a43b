"""llvmpipe on one thread, in a child process, driven over a pipe so its runs interleave with Tessera's.

Mesa's llvmpipe reads LP_NUM_THREADS when its screen is created, which for
moderngl's EGL backend is once per process: after a first context and its
release, a context created with LP_NUM_THREADS=1 in the same process still
runs threads llvmpipe-0 and llvmpipe-1 (counted in /proc/self/task), while a
process started with it runs llvmpipe-0 alone. So the parent starts
``bench/llvmpipe.py --gl-server`` with LP_NUM_THREADS=1 in its environment.
The child rebuilds each case from its spec (scenes.BUILDERS), so nothing but
JSON lines crosses the pipe; images come back through a .npy file for PSNR.

Requests, one JSON object a line on the child's stdin, each answered by one
line on its stdout:
  {"prepare": spec}  -> {"ok": true}            (builds the case, warms up)
  {"render": true}   -> {"total": s, "read": s, "cpu": s}
  {"image": path}    -> {"ok": true}            (the last image, float32 (H, W, 4))
  {"release": true}  -> {"ok": true}
  {"quit": true}     (no answer)
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import numpy as np


def serve(stdin=sys.stdin, stdout=sys.stdout) -> None:
    """The child's loop. stdout carries only the protocol; Mesa's own messages go to stderr."""
    from .gl import GL  # noqa: PLC0415
    from .scenes import build  # noqa: PLC0415
    gl = GL()
    reply = lambda obj: (stdout.write(json.dumps(obj) + "\n"), stdout.flush())  # noqa: E731
    reply(dict(renderer=gl.renderer, lp_num_threads=os.environ.get("LP_NUM_THREADS"), threads=gl.threads))
    scene = image = None
    for line in stdin:
        req = json.loads(line)
        if "quit" in req:
            break
        if "prepare" in req:
            if scene is not None:
                scene.release()
            scene = gl.prepare(build(req["prepare"]))
            image = scene.render()[0]
            reply(dict(ok=True))
        elif "render" in req:
            before = time.process_time()      # every thread of the process, llvmpipe's included
            image, total, read = scene.render()
            reply(dict(total=total, read=read, cpu=time.process_time() - before))
        elif "image" in req:
            np.save(req["image"], np.ascontiguousarray(image))
            reply(dict(ok=True))
        elif "release" in req:
            scene.release()
            scene = image = None
            reply(dict(ok=True))
        else:
            raise ValueError(f"gl server: unknown request {req!r}")
    gl.release()


class GLChild:
    """The parent's handle on a child llvmpipe with ``threads`` rasterizer threads (checked: a
    RuntimeError if the child runs another number)."""

    def __init__(self, entry: str, threads: int = 1):
        env = dict(os.environ, LP_NUM_THREADS=str(threads))
        self.proc = subprocess.Popen([sys.executable, entry, "--gl-server"], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True, env=env)
        hello = self._read()
        self.renderer, self.threads = hello["renderer"], hello["threads"]
        if self.threads != threads:
            self.close()
            raise RuntimeError(f"the llvmpipe child started with LP_NUM_THREADS={threads} runs {self.threads} "
                               "rasterizer threads")

    def _read(self) -> dict:
        line = self.proc.stdout.readline()
        if not line:
            code = self.proc.wait(timeout=30)
            raise RuntimeError(f"the llvmpipe child ended with exit code {code}")
        return json.loads(line)

    def ask(self, **request) -> dict:
        self.proc.stdin.write(json.dumps(request) + "\n")
        self.proc.stdin.flush()
        return self._read()

    def prepare(self, case) -> None:
        self.ask(prepare=list(case.spec))

    def render(self):
        """(total seconds, read-back seconds, the child's CPU seconds) of one frame."""
        r = self.ask(render=True)
        return r["total"], r["read"], r["cpu"]

    def image(self, path: str) -> np.ndarray:
        self.ask(image=path)
        return np.load(path)

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.stdin.write(json.dumps(dict(quit=True)) + "\n")
            self.proc.stdin.close()
            self.proc.wait(timeout=60)
