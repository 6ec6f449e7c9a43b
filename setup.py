"""Builds the C kernels as one stable-ABI (abi3) extension, so a single binary
serves CPython 3.11 to 3.13 (Blender 4.2 LTS to 5.3)."""
import glob

from setuptools import Extension, setup

kernels = Extension(
    "tessera._kernels",
    # One translation unit that includes the per-stage files, so the compiler
    # can inline texture sampling and shading into the tile loops (module.c).
    sources=["core/kernels/module.c"],
    depends=sorted(glob.glob("core/kernels/*.[ch]")),
    define_macros=[("Py_LIMITED_API", "0x030B0000")],
    py_limited_api=True,
    extra_compile_args=["-O3", "-std=c11", "-pthread", "-fno-math-errno", "-fno-trapping-math", "-Wall", "-Wextra", "-Wno-unused-parameter"],
    extra_link_args=["-pthread", "-lm"],
)

setup(ext_modules=[kernels], options={"bdist_wheel": {"py_limited_api": "cp311"}})
