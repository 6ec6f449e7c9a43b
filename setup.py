"""Builds the C kernels as one stable-ABI (abi3) extension, so a single binary
serves CPython 3.11 to 3.13 (Blender 4.2 LTS to 5.3). Beside the binary it
writes the digest of the sources it was built from (scripts/kernel_sources.py),
which the tests check against the checkout."""
import os
import runpy

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

HERE = os.path.dirname(os.path.abspath(__file__))
kernel_sources = runpy.run_path(os.path.join(HERE, "scripts", "kernel_sources.py"))


class build_ext_with_stamp(build_ext):
    """build_ext that writes the sources' digest beside each binary it builds or copies in place
    (an editable install builds elsewhere and copies the binary into core/)."""

    def build_extension(self, ext):
        super().build_extension(ext)
        _write_stamp(os.path.dirname(self.get_ext_fullpath(ext.name)))

    def copy_extensions_to_source(self):
        super().copy_extensions_to_source()
        build_py = self.get_finalized_command("build_py")
        for ext in self.extensions:
            _write_stamp(build_py.get_package_dir(ext.name.rpartition(".")[0]))


def _write_stamp(folder):
    with open(os.path.join(folder, kernel_sources["STAMP"]), "w") as fh:
        fh.write(kernel_sources["digest"]())


kernels = Extension(
    "tessera._kernels",
    # One translation unit that includes the per-stage files, so the compiler
    # can inline texture sampling and shading into the tile loops (module.c).
    sources=["core/kernels/module.c"],
    depends=[os.path.relpath(str(p), HERE) for p in kernel_sources["sources"]()],
    define_macros=[("Py_LIMITED_API", "0x030B0000")],
    py_limited_api=True,
    extra_compile_args=["-O3", "-std=c11", "-pthread", "-fno-math-errno", "-fno-trapping-math", "-Wall", "-Wextra", "-Wno-unused-parameter"],
    extra_link_args=["-pthread", "-lm"],
)

setup(ext_modules=[kernels], cmdclass={"build_ext": build_ext_with_stamp},
      options={"bdist_wheel": {"py_limited_api": "cp311"}})
