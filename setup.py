"""Builds the C kernels as one stable-ABI (abi3) extension, so a single binary
serves CPython 3.11 to 3.13 (Blender 4.2 LTS to 5.3). Beside the binary it
writes the digest of the sources it was built from (scripts/kernel_sources.py),
which the tests check against the checkout.

The binary is compiled once per state of the sources: it is kept in
``.kernel-cache/`` (or ``$TESSERA_KERNEL_CACHE``) under a key of the sources'
digest, the compile options and the compiler's version, and the next build of
the same sources (the wheel, then the editable install into each environment)
copies it instead of compiling again. One binary for every interpreter is what
the Blender extension ships anyway. The translation units compile in parallel,
one a core."""
import concurrent.futures
import hashlib
import os
import runpy
import shutil
import subprocess

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

HERE = os.path.dirname(os.path.abspath(__file__))
kernel_sources = runpy.run_path(os.path.join(HERE, "scripts", "kernel_sources.py"))
CACHE = os.environ.get("TESSERA_KERNEL_CACHE") or os.path.join(HERE, ".kernel-cache")


class build_ext_with_stamp(build_ext):
    """build_ext that reuses a cached binary of the same sources, compiles the translation
    units in parallel otherwise, and writes the sources' digest beside each binary it builds
    or copies in place (an editable install builds elsewhere and copies the binary into core/)."""

    def build_extension(self, ext):
        target = self.get_ext_fullpath(ext.name)
        cached = os.path.join(CACHE, _cache_key(self.compiler, ext), os.path.basename(target))
        os.makedirs(os.path.dirname(target), exist_ok=True)
        if os.path.isfile(cached):
            shutil.copyfile(cached, target)
            print(f"tessera: kernels of these sources reused from {cached}")
        else:
            self.compiler.compile = _parallel_compile.__get__(self.compiler)
            super().build_extension(ext)
            os.makedirs(os.path.dirname(cached), exist_ok=True)
            shutil.copyfile(target, cached + ".part")
            os.replace(cached + ".part", cached)   # a build cut short leaves no cache entry
        _write_stamp(os.path.dirname(target))

    def copy_extensions_to_source(self):
        super().copy_extensions_to_source()
        build_py = self.get_finalized_command("build_py")
        for ext in self.extensions:
            _write_stamp(build_py.get_package_dir(ext.name.rpartition(".")[0]))


def _cache_key(compiler, ext) -> str:
    """What decides the binary: the sources, our options and the compiler (not the
    interpreter's own CFLAGS, which differ between the two environments)."""
    cc = compiler.compiler_so[0]
    try:
        version = subprocess.run([cc, "--version"], capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        version = cc
    parts = [kernel_sources["digest"](), repr(ext.sources), repr(ext.define_macros), repr(ext.extra_compile_args),
             repr(ext.extra_link_args), version]
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:20]


def _parallel_compile(self, sources, output_dir=None, macros=None, include_dirs=None, debug=False,
                      extra_preargs=None, extra_postargs=None, depends=None):
    """CCompiler.compile with the objects compiled side by side, one a core."""
    macros, objects, extra_postargs, pp_opts, build = self._setup_compile(
        output_dir, macros, include_dirs, sources, depends, extra_postargs)
    cc_args = self._get_cc_args(pp_opts, debug, extra_preargs)

    def one(obj):
        src, ext = build[obj]
        self._compile(obj, src, ext, cc_args, extra_postargs, pp_opts)

    with concurrent.futures.ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
        list(pool.map(one, objects))
    return objects


def _write_stamp(folder):
    with open(os.path.join(folder, kernel_sources["STAMP"]), "w") as fh:
        fh.write(kernel_sources["digest"]())


kernels = Extension(
    "tessera._kernels",
    # Translation units that each include their stages' files, so the compiler
    # can inline sampling and shading into their loops (core/kernels/module.c).
    sources=kernel_sources["translation_units"](HERE),
    depends=[os.path.relpath(str(p), HERE) for p in kernel_sources["sources"]()],
    define_macros=[("Py_LIMITED_API", "0x030B0000")],
    py_limited_api=True,
    extra_compile_args=["-O3", "-std=c11", "-pthread", "-fno-math-errno", "-fno-trapping-math", "-Wall", "-Wextra", "-Wno-unused-parameter"],
    extra_link_args=["-pthread", "-lm"],
)

setup(ext_modules=[kernels], cmdclass={"build_ext": build_ext_with_stamp},
      options={"bdist_wheel": {"py_limited_api": "cp311"}})
