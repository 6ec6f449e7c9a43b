"""Builds the C kernels as one stable-ABI (abi3) extension, so a single binary
serves CPython 3.11 to 3.13 (Blender 4.2 LTS to 5.3)."""
from setuptools import Extension, setup

kernels = Extension(
    "tessera._kernels",
    # One translation unit that includes the per-stage files, so the compiler
    # can inline texture sampling and shading into the tile loops.
    sources=["core/kernels/module.c"],
    depends=[
        "core/kernels/limits.h",
        "core/kernels/bin.c",
        "core/kernels/setup.c",
        "core/kernels/transform.c",
        "core/kernels/raster.c",
        "core/kernels/interpolate.c",
        "core/kernels/texture.c",
        "core/kernels/shade.c",
        "core/kernels/resolve.c",
        "core/kernels/post.c",
    ],
    define_macros=[("Py_LIMITED_API", "0x030B0000")],
    py_limited_api=True,
    extra_compile_args=["-O3", "-std=c11", "-pthread", "-fno-math-errno", "-fno-trapping-math", "-Wall", "-Wextra", "-Wno-unused-parameter"],
    extra_link_args=["-pthread", "-lm"],
)

setup(ext_modules=[kernels], options={"bdist_wheel": {"py_limited_api": "cp311"}})
